"""rosbag2 bags of the project's messages, written and read without a ROS runtime.

The message types are registered with rosbags from the ``.msg`` files in
``msg_defs/msg`` (one source of truth: the same files rosidl generates the
rclpy classes from). Bags are rosbag2 directories (``metadata.yaml`` + one
storage file), MCAP storage by default, with the message definitions embedded
so Foxglove, ``ros2 bag`` and the ``mcap`` reader decode them.

A bag is written into ``<path>.partial`` and renamed to ``<path>`` only when
complete, so a failed or interrupted write never leaves a file that looks valid.

Every bag follows rosbag2 Jazzy's conventions (``docs/bags.md``): ``metadata.yaml``
version 9 with ``ros_distro: jazzy``; MCAP profile ``ros2``, schemas ``ros2msg``,
messages ``cdr``, a ``rosbag2`` metadata record holding the serialised bag metadata,
and per channel the two metadata entries rosbag2_storage_mcap writes and reads:
``topic_type_hash`` (the RIHS01 hash of the type description, as rosidl computes it)
and ``offered_qos_profiles`` (YAML, as rosbag2 serialises it). rosbags writes the
files; :class:`_Rosbag2Writer` adds what rosbags leaves out.
"""

from __future__ import annotations

import shutil
import struct
import sys
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from functools import lru_cache
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from hems_vibration.errors import InputError
from hems_vibration.signal_block import Block, MalformedBlockError, from_msg, to_bag_msg

#: largest |sample| a recording may hold, in any unit of the project (m, m/s^2, N, rad/s): far
#: beyond any sensor, far below where the squares and 4th powers of the ratings overflow
#: float64 (|x| ~ 1e75). Beyond it the data are corrupt or in the wrong unit, and a rating or
#: simulation of them would be inf/NaN; the recorded-file readers refuse it by name.
MAX_ABS_SAMPLE = 1.0e30

MSG_PACKAGE = "hems_vibration_msgs"
SIGNAL_BLOCK = f"{MSG_PACKAGE}/msg/SignalBlock"
STORAGES = ("mcap", "sqlite3")

#: the ROS distribution the bags are written for (``ros_distro`` of the bag metadata)
ROS_DISTRO = "jazzy"
#: rosbag2 metadata version of ROS 2 Jazzy
METADATA_VERSION = 9

#: data time of the first sample when a source has no absolute time of its own (synthetic
#: flights, recordings with a relative time column or a sample rate only):
#: 2020-01-01T00:00:00Z, in ns since the Unix epoch. Not 0: a bag starting on 1970-01-01
#: reads as a broken clock in every tool that shows dates (Foxglove, ``ros2 bag info``).
DEFAULT_EPOCH_NS = 1_577_836_800 * 1_000_000_000
#: a recording's first time value at or beyond this (2001-09-09T01:46:40Z, 1e9 s) is taken as an
#: absolute Unix time; below it, as time relative to the start of the recording
ABSOLUTE_TIME_MIN_NS = 10**18



def utc_text(t_ns: int) -> str:
    """``t_ns`` (ns since the Unix epoch) as ISO 8601 UTC with ns, e.g. ``2020-01-01T00:00:00.000000000Z``."""
    import datetime as dt

    sec, ns = divmod(int(t_ns), 1_000_000_000)
    return dt.datetime.fromtimestamp(sec, dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S") + f".{ns:09d}Z"


#: RMW_DURATION_INFINITE as rosbag2 serialises it: what the RMW reports for a QoS duration a
#: publisher left unset (no deadline, lifespan or lease), and so what ``ros2 bag record`` writes
INFINITE_DURATION = (9223372036, 854775807)
QOS_HISTORY = ("keep_last", "keep_all", "system_default", "unknown")


@dataclass(frozen=True)
class TopicQos:
    """QoS a topic's publishers offer, recorded in the bag (``offered_qos_profiles``) for ``ros2 bag play``.

    reliable: RELIABLE (else BEST_EFFORT). transient_local: TRANSIENT_LOCAL durability
    (latched, e.g. the active layout), else VOLATILE. history: one of
    :data:`QOS_HISTORY` (``unknown``: the RMW did not report it, as DDS discovery does
    not carry it); depth: history depth as the publisher set it (ignored for
    ``keep_all``). deadline_ns, lifespan_ns, liveliness_lease_ns: ns, None = unset
    (infinite). liveliness: ``automatic`` or ``manual_by_topic``.
    """

    reliable: bool = True
    transient_local: bool = False
    history: str = "keep_all"
    depth: int = 1
    deadline_ns: int | None = None
    lifespan_ns: int | None = None
    liveliness: str = "automatic"
    liveliness_lease_ns: int | None = None
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self) -> None:
        if self.history not in QOS_HISTORY:
            raise InputError(f"QoS history must be one of {', '.join(QOS_HISTORY)}, got {self.history!r}")
        if self.liveliness not in ("automatic", "manual_by_topic", "system_default", "unknown"):
            raise InputError(f"QoS liveliness {self.liveliness!r} is not a ROS 2 liveliness policy")

    def as_rosbag2(self) -> dict[str, Any]:
        """The profile as rosbag2 (metadata version 9) serialises it: keys in its order, policy names."""
        def duration(ns: int | None) -> dict[str, int]:
            sec, nsec = INFINITE_DURATION if ns is None else divmod(int(ns), 1_000_000_000)
            return {"sec": sec, "nsec": nsec}

        return {"history": self.history, "depth": int(self.depth),
                "reliability": "reliable" if self.reliable else "best_effort",
                "durability": "transient_local" if self.transient_local else "volatile",
                "deadline": duration(self.deadline_ns), "lifespan": duration(self.lifespan_ns),
                "liveliness": self.liveliness, "liveliness_lease_duration": duration(self.liveliness_lease_ns),
                "avoid_ros_namespace_conventions": bool(self.avoid_ros_namespace_conventions)}

    def to_rosbags(self) -> Any:
        from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                        QosReliability, QosTime)

        d = self.as_rosbag2()
        return Qos(history=QosHistory[self.history.upper()], depth=d["depth"],
                   reliability=QosReliability[d["reliability"].upper()],
                   durability=QosDurability[d["durability"].upper()],
                   deadline=QosTime(**d["deadline"]), lifespan=QosTime(**d["lifespan"]),
                   liveliness=QosLiveliness[self.liveliness.upper()],
                   liveliness_lease_duration=QosTime(**d["liveliness_lease_duration"]),
                   avoid_ros_namespace_conventions=d["avoid_ros_namespace_conventions"])


#: what the project's nodes offer on a SignalBlock (and every other stream) topic:
#: ``nodes.common.block_qos()`` (RELIABLE, VOLATILE, KEEP_ALL; rclpy's depth 1 kept as set)
BLOCK_QOS = TopicQos()
#: what they offer on a latched topic (active layout, ranking, stream end): ``nodes.common.latched_qos()``
LATCHED_QOS = TopicQos(transient_local=True, history="keep_last", depth=1)


def qos_profiles_yaml(profiles: Sequence[Any]) -> str:
    """``offered_qos_profiles`` as rosbag2 Jazzy writes it into an MCAP channel / sqlite3 topic row.

    rosbag2 serialises the profile list with yaml-cpp (``YAML::Dump`` of a sequence of
    maps, block style, keys in rmw order, no trailing newline); this emits the same text.
    ``profiles``: :class:`TopicQos` or rosbags ``Qos`` objects.
    """
    from rosbags.rosbag2.metadata import dump_qos_v9

    lines: list[str] = []
    for p in profiles:
        d = p.as_rosbag2() if isinstance(p, TopicQos) else dump_qos_v9([p])[0]
        for i, (k, v) in enumerate(d.items()):
            lead = "- " if i == 0 else "  "
            if isinstance(v, dict):
                lines.append(f"{lead}{k}:")
                lines += [f"    {kk}: {vv}" for kk, vv in v.items()]
            else:
                lines.append(f"{lead}{k}: {str(v).lower() if isinstance(v, bool) else v}")
    return "\n".join(lines) if lines else "[]"


def msg_definitions_dir() -> Path:
    """Directory holding the project's ``.msg`` files.

    Source tree / editable install: ``<repo>/msg_defs/msg``; otherwise the
    installed copies (``share/hems_vibration/msg_defs/msg`` or the interface
    package's ``share/hems_vibration_msgs/msg``).
    """
    candidates = [
        Path(__file__).resolve().parents[1] / "msg_defs" / "msg",
        Path(sys.prefix) / "share" / "hems_vibration" / "msg_defs" / "msg",
        Path(sys.prefix) / "share" / MSG_PACKAGE / "msg",
    ]
    for c in candidates:
        if (c / "SignalBlock.msg").is_file():
            return c
    raise FileNotFoundError(
        "hems_vibration_msgs .msg files not found; looked in " + ", ".join(str(c) for c in candidates))


@lru_cache(maxsize=1)
def typestore() -> Any:
    """rosbags typestore of ROS 2 Jazzy plus every ``hems_vibration_msgs`` message."""
    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for path in sorted(msg_definitions_dir().glob("*.msg")):
        types.update(get_types_from_msg(path.read_text(), f"{MSG_PACKAGE}/msg/{path.stem}"))
    store.register(types)
    return store


class _TypestoreIfNeeded:
    """:func:`typestore` for rosbags' ``AnyReader(default_typestore=...)``, built only if asked for.

    The reader uses its default store only for a bag that carries no message definitions
    (rosbag2 before Iron); every MCAP bag the project and ``ros2 bag record`` write carries
    them, and then the reader builds its store from the bag. Building the Jazzy store
    imports rosbags' stores of every ROS 2 release back to Dashing, about 0.16 s of CPU:
    the vehicle node and ``replay`` paid it at every start for a store they never used.
    """

    def __bool__(self) -> bool:
        return True

    @property
    def fielddefs(self) -> Any:
        return typestore().fielddefs


#: ``default_typestore`` of every bag reader here: :func:`typestore`, built only for a bag without definitions
READER_DEFAULT_TYPESTORE = _TypestoreIfNeeded()

#: the two standard types a SignalBlock holds, as ROS 2 defines them (test_messages checks
#: these against rosbags' Jazzy store)
_STD_MSG_DEFS = {"builtin_interfaces/msg/Time": "int32 sec\nuint32 nanosec\n",
                 "std_msgs/msg/Header": "builtin_interfaces/Time stamp\nstring frame_id\n"}


@lru_cache(maxsize=1)
def signal_block_fielddefs() -> dict[str, Any]:
    """rosbags field definitions of ``SignalBlock`` and the types it holds (Time, Header), as
    :func:`typestore` has them, without building that store."""
    types: dict[str, Any] = {}
    for name, text in _STD_MSG_DEFS.items():
        types.update(get_types_from_msg(text, name))
    types.update(get_types_from_msg((msg_definitions_dir() / "SignalBlock.msg").read_text(), SIGNAL_BLOCK))
    return {n: types[n] for n in (*_STD_MSG_DEFS, SIGNAL_BLOCK)}


def _storage_plugin(storage: str) -> Any:
    from rosbags.rosbag2 import StoragePlugin

    if storage not in STORAGES:
        raise InputError(f"bag storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    return StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3


def _jazzy(serialized_metadata: str) -> str:
    # rosbags names itself as the distribution; rosbag2 readers take the field as the ROS distro
    return serialized_metadata.replace("ros_distro: rosbags", f"ros_distro: {ROS_DISTRO}")


#: an MCAP Message record's opcode, length, channel id, sequence, log and publish time (the data follow)
_MCAP_MESSAGE = struct.Struct("<BQHIQQ")
#: rosbags closes an MCAP chunk once it holds more than this
_MCAP_CHUNK_BYTES = 2**20


@lru_cache(maxsize=1)
def _writer_class() -> type:
    """rosbags' ``Writer`` with rosbag2 Jazzy's per-topic metadata and distribution name.

    rosbags 0.11 writes the type hash into ``metadata.yaml`` and the sqlite3 topic
    table but not into the MCAP channel (where rosbag2_storage_mcap reads it from,
    key ``topic_type_hash``), serialises the offered QoS with another YAML layout,
    and writes ``ros_distro: rosbags``. The storage classes below change exactly that.
    """
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.rosbag2.storage_mcap import Channel, McapWriter, write_channel, write_string
    from rosbags.rosbag2.storage_sqlite3 import Sqlite3Writer

    class Rosbag2Mcap(McapWriter):  # type: ignore[misc]
        def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
            # rosbag2_storage_mcap (Jazzy) MCAPStorage::create_topic: these two keys, this order
            meta = BytesIO()
            write_string(meta, "offered_qos_profiles")
            write_string(meta, qos_profiles_yaml(connection.ext.offered_qos_profiles))
            write_string(meta, "topic_type_hash")
            write_string(meta, connection.digest)
            self.channels.append(Channel(connection.id, connection.msgtype, connection.topic,
                                         connection.ext.serialization_format, meta.getvalue()))
            self.channel_stats[connection.id] = 0
            write_channel(self.chunk.bio, self.channels[-1], self.schemas)

        def close(self, version: int, metadata: str) -> None:
            super().close(version, _jazzy(metadata))

        def write_many(self, connection: Any, timestamps_ns: Sequence[int], raws: Sequence[bytes]) -> None:
            """``write`` of each message in turn (``timestamps_ns`` Python ints), in one loop: the same
            records, index and statistics.

            rosbags' ``write`` builds each record from six small writes (~7 us); a plot series logs
            ~1500 points per second of data, one message each.
            """
            cid, pack, n, i = connection.id, _MCAP_MESSAGE.pack, len(raws), 0
            while i < n:
                chunk = self.chunk
                bio, index = chunk.bio, chunk.msgs[cid]
                lo, hi, full = chunk.message_start_time, chunk.message_end_time, False
                while i < n and not full:
                    t, raw = timestamps_ns[i], raws[i]
                    index.append((t, bio.tell()))
                    bio.write(pack(0x05, 22 + len(raw), cid, 0, t, t))
                    bio.write(raw)
                    lo, hi = min(t, lo), max(t, hi)
                    i += 1
                    full = bio.tell() > _MCAP_CHUNK_BYTES
                chunk.message_start_time, chunk.message_end_time = lo, hi
                self.message_start_time = min(lo, self.message_start_time)
                self.message_end_time = max(hi, self.message_end_time)
                if full:
                    self.close_chunk()
            self.channel_stats[cid] += n

    class Rosbag2Sqlite3(Sqlite3Writer):  # type: ignore[misc]
        SQLITE_SCHEMA = Sqlite3Writer.SQLITE_SCHEMA.replace("'rosbags'", f"'{ROS_DISTRO}'")

        def add_connection(self, connection: Any, offered_qos_profiles: str) -> None:
            super().add_connection(connection, qos_profiles_yaml(connection.ext.offered_qos_profiles))

        def close(self, version: int, metadata: str) -> None:
            super().close(version, _jazzy(metadata))

    class Rosbag2Writer(Writer):  # type: ignore[misc]
        STORAGE_PLUGINS = {StoragePlugin.SQLITE3: Rosbag2Sqlite3, StoragePlugin.MCAP: Rosbag2Mcap}

        def close(self) -> None:
            super().close()
            meta = self.path / "metadata.yaml"
            meta.write_text(_jazzy(meta.read_text()))

    return Rosbag2Writer


@contextmanager
def open_writer(path: str | Path, storage: str = "mcap") -> Iterator[Any]:
    """rosbag2 (Jazzy conventions) bag writer on ``<path>.partial``, renamed to ``path`` on success.

    A rosbags ``Writer`` (``add_connection(topic, type, typestore=..., offered_qos_profiles=...)``,
    ``write(connection, log_time_ns, cdr)``). On an exception the partial bag is removed
    and ``path`` is left untouched.
    """
    Writer = _writer_class()

    path = Path(path)
    if path.exists():
        raise InputError(f"{path}: bag already exists (remove it or choose another output)")
    partial = path.with_name(path.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    writer = Writer(partial, version=METADATA_VERSION, storage_plugin=_storage_plugin(storage))
    writer.open()
    try:
        yield writer
    except BaseException:
        try:
            writer.close()
        finally:
            shutil.rmtree(partial, ignore_errors=True)
        raise
    writer.close()
    _rename_bag(partial, path)


def _rename_bag(partial: Path, path: Path) -> None:
    """Move a closed bag directory into place, renaming its storage file too.

    rosbag2 names the storage file after the directory (``<name>.mcap``) and
    records it in ``metadata.yaml``; keep both consistent with the final name.
    """
    meta = partial / "metadata.yaml"
    text = meta.read_text()
    for f in partial.iterdir():
        if f.name.startswith(partial.name) and f.name != "metadata.yaml":
            new = path.name + f.name[len(partial.name):]
            f.rename(partial / new)
            text = text.replace(f.name, new)
    meta.write_text(text)
    partial.rename(path)


def add_connection(writer: Any, topic: str, msgtype: str, *offered: TopicQos) -> Any:
    """Register ``topic`` of ``msgtype`` on an open writer, with its publishers' offered QoS and the type hash."""
    return writer.add_connection(topic, msgtype, typestore=typestore(),
                                 offered_qos_profiles=[q.to_rosbags() for q in offered])


def write_many(writer: Any, connection: Any, timestamps_ns: Sequence[int], raws: Sequence[bytes]) -> None:
    """``writer.write(connection, t, raw)`` for each pair in turn (log times in ns), giving the same bag
    byte for byte; into MCAP without per-message compression in one loop (``Rosbag2Mcap.write_many``)."""
    from rosbags.rosbag2.enums import CompressionMode

    if len(timestamps_ns) != len(raws):
        raise ValueError(f"write_many: {len(timestamps_ns)} timestamps for {len(raws)} messages")
    times = [int(t) for t in timestamps_ns]
    storage = getattr(writer, "storage", None)
    if (hasattr(storage, "write_many") and writer.compression_mode != CompressionMode.MESSAGE
            and connection in writer.connections):
        storage.write_many(connection, times, raws)
        writer.counts[connection.id] += len(raws)
        if raws:   # what rosbags' write keeps per message for metadata.yaml (tested: same bag)
            writer.min_timestamp = min(writer.min_timestamp, min(times))
            writer.max_timestamp = max(writer.max_timestamp, max(times))
        return
    for t, raw in zip(times, raws):   # another storage, or rosbags' own errors
        writer.write(connection, t, raw)


def add_signal_connection(writer: Any, topic: str) -> Any:
    """Register a SignalBlock topic on an open writer, offered as the nodes offer blocks (:data:`BLOCK_QOS`)."""
    return add_connection(writer, topic, SIGNAL_BLOCK, BLOCK_QOS)


def write_block(writer: Any, connection: Any, block: Block) -> None:
    """Serialise one block; the bag (log) time is the block's data-time stamp."""
    store = typestore()
    raw = store.serialize_cdr(to_bag_msg(block, store), SIGNAL_BLOCK)
    writer.write(connection, block.stamp_ns, raw)


def write_blocks(path: str | Path, topic: str, blocks: Iterable[Block], storage: str = "mcap") -> int:
    """Write ``blocks`` as SignalBlock messages on ``topic`` into a new bag; returns the count."""
    n = 0
    with open_writer(path, storage) as writer:
        conn = add_signal_connection(writer, topic)
        for block in blocks:
            write_block(writer, conn, block)
            n += 1
    return n


def _check_bag(path: Path) -> None:
    if not path.exists():
        raise InputError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise InputError(f"{path}: not a rosbag2 bag (no metadata.yaml)")


def topics(path: str | Path) -> dict[str, str]:
    """Topic -> message type of a bag."""
    from rosbags.highlevel import AnyReader

    path = Path(path)
    _check_bag(path)
    try:
        with AnyReader([path], default_typestore=READER_DEFAULT_TYPESTORE) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except InputError:
        raise
    except Exception as exc:  # rosbags raises several types for unreadable bags
        raise InputError(f"{path}: cannot read bag: {exc}") from exc


class _SignalBlockCdr:
    """Little-endian CDR ``SignalBlock`` -> the message rosbags' deserializer makes, 3x faster.

    rosbags' generated deserializer was 40 % of reading a strut bag (55 us per 0.1 s block, most
    of it checking and decoding the 15 strings of every message). This reads the same layout
    (CDR alignment counted from the payload, after the 4-byte encapsulation header) with the
    same checks into the same message classes, the samples a read-only view of the message
    bytes as rosbags makes them. The strings of a stream repeat in every message: where a
    message's string bytes equal the previous message's at the same offsets they are not
    decoded again (equal bytes decode to equal strings). The alignment padding between them is
    left out of that comparison: Fast CDR (what ``ros2 bag record`` stores) does not clear it.
    It decodes only what it is sure of: a message it cannot read exactly (another byte order, a
    bound, string terminator or UTF-8 broken, bytes left over) gives None and goes to rosbags,
    which decodes it or names the fault. Used only where the bag defines the three types as
    the project does (:meth:`usable`).
    """

    _STAMP = struct.Struct("<iI")         # header.stamp sec, nanosec
    _SCALARS = struct.Struct("<QQd")      # sequence, first_sample_index, sample_rate
    _U32 = struct.Struct("<I")
    _TWO_U32 = struct.Struct("<II")       # samples; length of data
    _BASE = 4                             # payload offset: alignment is counted from there
    _FRAME_AT = 12                        # header.frame_id's length field

    def __init__(self, store: Any) -> None:
        types = store.types
        self.time, self.header = types["builtin_interfaces/msg/Time"], types["std_msgs/msg/Header"]
        self.msg = types[SIGNAL_BLOCK]
        # the last decoded strings: frame_id (its bytes, the string, the offset after it) and the
        # channels and units (their offset, the (offset, bytes) runs between padding, the lists, the end)
        self._frame: tuple[bytes, str, int] | None = None
        self._names: tuple[int, tuple[tuple[int, bytes], ...], tuple[list[str], list[str]], int] | None = None

    @staticmethod
    def usable(bag_store: Any) -> bool:
        """Whether a bag's typestore defines the three types as the project does (else rosbags alone)."""
        return all(bag_store.fielddefs.get(n) == d for n, d in signal_block_fielddefs().items())

    def __call__(self, raw: bytes | memoryview) -> Any:
        """The message of ``raw`` (encapsulation header included), or None: leave it to rosbags."""
        try:
            return self._decode(raw if isinstance(raw, bytes) else bytes(raw))
        except (struct.error, UnicodeDecodeError, IndexError, ValueError):
            return None

    @classmethod
    def _align(cls, pos: int, size: int) -> int:
        return ((pos - cls._BASE + size - 1) & -size) + cls._BASE

    def _string(self, raw: bytes, pos: int) -> tuple[str, int]:
        """The string whose (aligned) length field is at ``pos``, and the offset after it."""
        (n,) = self._U32.unpack_from(raw, pos)
        end = pos + 4 + n
        if n < 1 or end > len(raw) or raw[end - 1] != 0:
            raise ValueError("broken string")
        return raw[pos + 4:end - 1].decode(), end

    def _names_run(self, raw: bytes, pos: int) -> tuple[tuple[list[str], list[str]], int,
                                                        tuple[tuple[int, bytes], ...]]:
        """channels and units from ``pos``, the offset after them, and their bytes as ``(offset, bytes)``
        runs without the padding in between."""
        cuts = [pos]   # run start, end, start, ... : each padding ends one run and starts the next

        def aligned(at: int) -> int:
            to = self._align(at, 4)
            if to != at:
                cuts.extend((at, to))
            return to

        lists = []
        for _ in range(2):
            pos = aligned(pos)
            (count,) = self._U32.unpack_from(raw, pos)
            pos += 4
            if count * 5 > len(raw) - pos:
                raise ValueError("broken sequence length")
            out = []
            for _ in range(count):
                text, pos = self._string(raw, aligned(pos))
                out.append(text)
            lists.append(out)
        cuts.append(pos)
        runs = tuple((a, raw[a:b]) for a, b in zip(cuts[::2], cuts[1::2]) if b > a)
        return (lists[0], lists[1]), pos, runs

    def _decode(self, raw: bytes) -> Any:
        if raw[:2] != b"\x00\x01":   # CDR, little endian
            return None
        sec, nanosec = self._STAMP.unpack_from(raw, 4)
        f = self._frame
        if f is not None and raw.startswith(f[0], self._FRAME_AT):
            frame_id, pos = f[1], f[2]
        else:
            frame_id, pos = self._string(raw, self._FRAME_AT)
            self._frame = (raw[self._FRAME_AT:pos], frame_id, pos)
        pos = self._align(pos, 8)
        sequence, first, rate = self._SCALARS.unpack_from(raw, pos)
        pos += 24
        c = self._names
        if c is not None and c[0] == pos and all(raw.startswith(run, at) for at, run in c[1]):
            (channels, units), pos = c[2], c[3]
        else:
            start = pos
            (channels, units), pos, runs = self._names_run(raw, pos)
            self._names = (start, runs, (channels, units), pos)
        pos = self._align(pos, 4)
        samples, size = self._TWO_U32.unpack_from(raw, pos)
        pos += 8
        if size:
            pos = self._align(pos, 8)
        if pos + 8 * size + 1 > len(raw):
            return None
        data = np.frombuffer(raw, dtype=np.float64, count=size, offset=pos)
        pos += 8 * size
        eos = raw[pos] != 0
        if pos + 1 + 3 < len(raw):   # rosbags' size check: at most the alignment padding left over
            return None
        return self.msg(header=self.header(stamp=self.time(sec=sec, nanosec=nanosec), frame_id=frame_id),
                        sequence=sequence, first_sample_index=first, sample_rate=rate, channels=list(channels),
                        units=list(units), samples=samples, data=data, end_of_stream=eos)


def read_blocks(path: str | Path, topic: str | None = None) -> Iterator[Block]:
    """SignalBlocks of ``topic`` (default: the bag's only SignalBlock topic), in bag order.

    Raises :class:`InputError` naming the bag and topic for a missing bag, a missing
    topic, a topic of another type, a truncated/unreadable bag, a sample beyond
    :data:`MAX_ABS_SAMPLE`, a topic without messages (after the iteration: nothing to
    rate is not an all-clear), or a block whose sample rate, channels or units differ
    from the first block's (naming the block's index in the topic and its sequence).
    """
    from rosbags.highlevel import AnyReader

    path = Path(path)
    _check_bag(path)
    try:
        reader = AnyReader([path], default_typestore=READER_DEFAULT_TYPESTORE)
        reader.open()
    except Exception as exc:
        raise InputError(f"{path}: cannot read bag: {exc}") from exc
    try:
        fast = _SignalBlockCdr(reader.typestore) if _SignalBlockCdr.usable(reader.typestore) else None
        conns = [c for c in reader.connections if topic is None or c.topic == topic]
        if topic is not None and not conns:
            have = ", ".join(sorted({c.topic for c in reader.connections})) or "none"
            raise InputError(f"{path}: no topic {topic!r} in the bag (topics: {have})")
        if topic is None:
            conns = [c for c in conns if c.msgtype == SIGNAL_BLOCK]
            if len({c.topic for c in conns}) != 1:
                raise InputError(f"{path}: expected exactly one {SIGNAL_BLOCK} topic, found "
                                 f"{sorted({c.topic for c in conns}) or 'none'}; name one with topic=")
        for c in conns:
            if c.msgtype != SIGNAL_BLOCK:
                raise InputError(
                    f"{path}: topic {c.topic!r} has message type {c.msgtype}, expected {SIGNAL_BLOCK}")
        first: Block | None = None
        count = 0
        try:
            for conn, _t, raw in reader.messages(connections=conns):
                msg = fast(raw) if fast is not None else None
                if msg is None:
                    msg = reader.deserialize(raw, conn.msgtype)
                try:
                    block = from_msg(msg)
                except MalformedBlockError as exc:
                    raise InputError(f"{path}: topic {conn.topic!r}: {exc}") from exc
                if first is None:
                    first = block
                else:
                    _check_same_stream(path, conn.topic, count, first, block)
                _check_magnitude(path, conn.topic, count, block)
                count += 1
                yield block
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"{path}: bag is truncated or corrupt: {exc}") from exc
        if first is None:
            # rating nothing would report every subject as "not uncomfortable"
            names = ", ".join(repr(t) for t in sorted({c.topic for c in conns}))
            raise InputError(f"{path}: topic {names} has no messages: nothing to rate")
    finally:
        reader.close()


def _check_magnitude(path: Path, topic: str, index: int, b: Block) -> None:
    if b.data.size and np.max(np.abs(b.data)) > MAX_ABS_SAMPLE:
        i, j = np.unravel_index(int(np.argmax(np.abs(b.data))), b.data.shape)
        raise InputError(f"{path}: topic {topic!r}: block {index} (sequence {b.sequence}), channel "
                         f"{b.channels[j]!r}, sample {i}: value {b.data[i, j]:.6g} {b.units[j]} is beyond "
                         f"{MAX_ABS_SAMPLE:g} (corrupt data or a wrong unit)")


def _check_same_stream(path: Path, topic: str, index: int, first: Block, b: Block) -> None:
    """A stream keeps its sample rate, channels and units: a change mid-stream is another recording."""
    for field, a, c in (("sample rate (Hz)", first.sample_rate_hz, b.sample_rate_hz),
                        ("channels", first.channels, b.channels), ("units", first.units, b.units)):
        if a != c:
            raise InputError(f"{path}: topic {topic!r}: block {index} (sequence {b.sequence}) changes the "
                             f"{field} from {a!r} to {c!r}; a bag topic must hold one stream (split the "
                             f"recording)")
