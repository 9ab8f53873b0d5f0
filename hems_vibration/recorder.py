"""Record already-serialised ROS 2 messages into rosbag2/MCAP bags, without a ROS runtime.

A :class:`Recorder` writes CDR bytes as they arrive (an rclpy subscription with
``raw=True`` hands them over untouched: no deserialisation, no
re-serialisation) into rosbag2 bags with MCAP storage, through the rosbags
``Writer`` (via :func:`hems_vibration.bagio.open_writer`). Each bag holds a
``metadata.yaml`` with the message count per topic and the offered QoS, and the
MCAP file embeds the full message definition of every type (from
:func:`hems_vibration.bagio.typestore`: ROS 2 Jazzy types plus
``hems_vibration_msgs``), so Foxglove, ``ros2 bag`` and the ``mcap`` reader
decode it.

Usage::

    rec = Recorder("out/graph_log", split_bytes=100_000_000)
    rec.add_topic("/hems/vi", "hems_vibration_msgs/msg/VibrationIndex")
    rec.add_topic("/hems/active_layout", "hems_vibration_msgs/msg/CabinLayout",
                  bagio.LATCHED_QOS)
    rec.log("/hems/vi", cdr_bytes, received_ns)   # log time = the message's header stamp
    rec.close()            # -> list of complete bag directories

Splitting: with ``split_bytes`` (serialised payload bytes per bag) and/or
``split_seconds`` (span of message timestamps per bag) the log becomes a
sequence of consecutive, individually complete bags ``<path>_000``,
``<path>_001``, ... (every topic is registered in every bag; a bag is closed
before the message that would exceed the limit is written into the next one).
Without splitting the single bag is ``<path>``.

Completeness: a bag is written into ``<bag>.partial`` and renamed to ``<bag>``
by :meth:`Recorder.close` (or when a split rolls over), after the MCAP summary
and ``metadata.yaml`` are written. A normal stop, SIGINT and SIGTERM are
covered when the host process closes the recorder on the way out (the rclpy
nodes do that: :class:`hems_vibration.nodes.graph_logger.GraphLogger` closes
in the node's ``finally`` and on context shutdown). SIGKILL (or a power loss)
cannot be covered: the bag being written then stays ``<bag>.partial`` — an
MCAP file without summary/footer and with the messages of the last
unfinished chunk (up to ~1 MB) missing, and no ``metadata.yaml`` — so readers
that require a rosbag2 bag reject it and nothing that looks valid is left
behind; bags of earlier splits are complete. ``mcap recover`` can salvage the
finished chunks of such a file.

Time base (``docs/bags.md``): :meth:`Recorder.log` gives a message the log time of
its own data time (header stamp) and an unstamped one the latest data time logged;
:meth:`Recorder.write` takes an explicit log time.

Thread-safe: every public method takes one lock (several rclpy callback threads
may write concurrently). This module does not import rclpy.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping, Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hems_vibration import bagio
from hems_vibration.bagio import TopicQos
from hems_vibration.errors import InputError


class RecorderError(RuntimeError):
    """Use of a recorder outside its contract (unknown topic, write after close)."""


@dataclass(frozen=True)
class _Topic:
    name: str
    msgtype: str
    qos: tuple[TopicQos, ...]  # one profile per publisher, as rosbag2 records them
    stamped: bool  # the message carries its own data time (see carries_data_time)


#: types whose leading time is not data time: a log record is stamped with the wall clock of
#: the log call, so it takes the log time of an unstamped message
NOT_DATA_TIME = frozenset({"rcl_interfaces/msg/Log"})


def carries_data_time(msgtype: str) -> bool:
    """Whether messages of ``msgtype`` carry their own time: a leading ``std_msgs/Header``
    or ``builtin_interfaces/Time`` field (e.g. ``rosgraph_msgs/Clock``), not a log record."""
    fields = bagio.typestore().fielddefs[msgtype][1]
    if msgtype in NOT_DATA_TIME or not fields:
        return False
    _name, (_kind, sub) = fields[0]
    return sub in ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


def cdr_leading_time_ns(raw: bytes | memoryview) -> int | None:
    """The leading ``builtin_interfaces/Time`` of a CDR message (a Header starts with it), ns.

    Read from the bytes without deserialising: 4 bytes encapsulation header (odd id =
    little endian), then ``int32 sec``, ``uint32 nanosec``. Zero is a time like any other
    (the start of a stream in relative time); None for a negative time or a malformed
    message -- those get the log time of unstamped messages.
    """
    b = bytes(raw[:12])
    if len(b) < 12:
        return None
    order = "little" if b[1] & 1 else "big"
    sec = int.from_bytes(b[4:8], order, signed=True)
    nsec = int.from_bytes(b[8:12], order)
    if sec < 0 or nsec >= 1_000_000_000:
        return None
    return sec * 1_000_000_000 + nsec


class _Bag:
    """One open bag: writer, its connections, byte count and time span."""

    def __init__(self, path: Path, storage: str, topics: Mapping[str, _Topic]) -> None:
        self.path = path
        self._stack = ExitStack()
        self.writer = self._stack.enter_context(bagio.open_writer(path, storage))
        self.connections: dict[str, Any] = {}
        self.payload_bytes = 0
        self.first_ns: int | None = None
        self.finished = False
        for t in topics.values():
            self.add(t)

    def add(self, t: _Topic) -> None:
        self.connections[t.name] = bagio.add_connection(self.writer, t.name, t.msgtype, *t.qos)

    def write(self, topic: str, raw: bytes | memoryview, timestamp_ns: int) -> None:
        self.writer.write(self.connections[topic], timestamp_ns, raw)
        self.payload_bytes += len(raw)
        if self.first_ns is None:
            self.first_ns = timestamp_ns

    def write_many(self, topic: str, raws: Sequence[bytes], timestamps_ns: Sequence[int]) -> None:
        """:meth:`write` of each message in turn (the caller checked that none starts a new part)."""
        bagio.write_many(self.writer, self.connections[topic], timestamps_ns, raws)
        self.payload_bytes += sum(map(len, raws))
        if self.first_ns is None and raws:
            self.first_ns = int(timestamps_ns[0])

    def close(self) -> None:
        """Finish the bag; ``finished`` only once that completed.

        An exception that interrupts this (an asynchronous KeyboardInterrupt) can
        leave it unfinished for good; it then stays ``<bag>.partial`` and is not
        reported as complete.
        """
        self._stack.close()
        self.finished = (self.path / "metadata.yaml").is_file()


class Recorder:
    """Records raw CDR messages of named topics into one or more consecutive MCAP bags.

    path: bag directory (``<path>_NNN`` for each part when splitting); must not
    exist. split_bytes: start a new bag before the serialised payload of the
    current one would exceed this many bytes. split_seconds: start a new bag
    before a message whose timestamp is this many seconds or more after the
    bag's first message. storage: ``"mcap"`` (default) or ``"sqlite3"``.
    """

    def __init__(self, path: str | Path, *, split_bytes: int | None = None,
                 split_seconds: float | None = None, storage: str = "mcap") -> None:
        if split_bytes is not None and split_bytes <= 0:
            raise InputError(f"recorder split_bytes must be > 0 bytes, got {split_bytes!r}")
        if split_seconds is not None and not split_seconds > 0:
            raise InputError(f"recorder split_seconds must be > 0 s, got {split_seconds!r}")
        self.path = Path(path)
        self.split_bytes = split_bytes
        self.split_seconds = split_seconds
        self.storage = storage
        self._lock = threading.Lock()
        self._topics: dict[str, _Topic] = {}
        self._counts: dict[str, int] = {}
        self._done: list[Path] = []
        self._latest_data_ns: int | None = None  # newest data time logged (log())
        self._absolute_time: bool | None = None  # log(): the data carry absolute time (None: not known yet)
        self._held: list[tuple[str, bytes, int]] = []  # log(): messages before the time base is known
        self._closed = False
        self._part = 0
        self._bag: _Bag | None = None
        self._bag = self._open_next()

    @property
    def splitting(self) -> bool:
        return self.split_bytes is not None or self.split_seconds is not None

    def _open_next(self) -> _Bag:
        path = self.path.with_name(f"{self.path.name}_{self._part:03d}") if self.splitting else self.path
        self._part += 1
        path.parent.mkdir(parents=True, exist_ok=True)
        return _Bag(path, self.storage, self._topics)

    def add_topic(self, name: str, msgtype: str, qos: TopicQos | Sequence[TopicQos] | None = None) -> None:
        """Register ``name`` with message type ``msgtype`` (``pkg/msg/Name``).

        qos: what its publishers offer (one profile, or one per publisher; default
        :data:`~hems_vibration.bagio.BLOCK_QOS`), recorded as ``offered_qos_profiles``.
        Raises :class:`InputError` for a type the typestore does not know, and for
        a topic already registered with another type; re-adding the same topic
        and type is a no-op.
        """
        profiles = (bagio.BLOCK_QOS,) if qos is None else (qos,) if isinstance(qos, TopicQos) else tuple(qos)
        with self._lock:
            self._check_open()
            old = self._topics.get(name)
            if old is not None:
                if old.msgtype != msgtype:
                    raise InputError(f"recorder: topic {name!r} already recorded as {old.msgtype}, "
                                     f"cannot add it again as {msgtype}")
                return
            if msgtype not in bagio.typestore().fielddefs:
                raise InputError(f"recorder: topic {name!r}: message type {msgtype!r} is unknown "
                                 "(not a ROS 2 Jazzy or hems_vibration_msgs type)")
            topic = _Topic(name, msgtype, profiles, carries_data_time(msgtype))
            assert self._bag is not None
            self._bag.add(topic)
            self._topics[name] = topic
            self._counts[name] = 0

    @staticmethod
    def type_hash(msgtype: str) -> str:
        """RIHS01 hash recorded for ``msgtype`` (``topic_type_hash``; equal to rosidl's, see test_messages)."""
        return bagio.typestore().hash_rihs01(msgtype)

    @property
    def time_base_known(self) -> bool:
        """Whether :meth:`log` knows the data's time base; from then on it never uses ``received_ns``
        (it is known once and for good: the first non-zero stamp decides it)."""
        return self._absolute_time is not None

    def has_topic(self, name: str) -> bool:
        with self._lock:
            return name in self._topics

    def write(self, topic: str, raw: bytes | memoryview, timestamp_ns: int) -> None:
        """Append one serialised (CDR) message of ``topic`` with log time ``timestamp_ns`` (ns)."""
        with self._lock:
            self._check_open()
            if topic not in self._topics:
                raise RecorderError(f"recorder: topic {topic!r} was not added")
            self._write(topic, raw, int(timestamp_ns))
            self._counts[topic] += 1

    def log(self, topic: str, raw: bytes | memoryview, received_ns: int) -> int | None:
        """Append a message with the log time of the bags' one time base (``docs/bags.md``).

        Log time = the message's own data time (header stamp) when its type carries one;
        else the latest data time logged so far (any topic), so unstamped messages
        (acknowledgements, a stream's end) sit where they happened in the data. A zero
        stamp is ROS's "unset" when the data carry absolute time (a node that has seen no
        data yet stamps 0) and time 0 when they are relative (a stream starting at 0):
        which one is decided by the first non-zero stamp (from 2001 on: absolute); until
        then zero-stamped and unstamped messages are held, then written at that first data
        time (absolute) or at 0 (relative). Messages still held at :meth:`close` (nothing
        carried a non-zero time) are written at their ``received_ns`` (the host's clock
        at reception). Returns the log time, None while held.
        """
        with self._lock:
            self._check_open()
            t = self._topics.get(topic)
            if t is None:
                raise RecorderError(f"recorder: topic {topic!r} was not added")
            stamp = cdr_leading_time_ns(raw) if t.stamped else None
            self._counts[topic] += 1
            if self._absolute_time is None:  # time base not known yet
                if not stamp:
                    self._held.append((topic, bytes(raw), int(received_ns)))
                    return None
                self._absolute_time = stamp >= bagio.ABSOLUTE_TIME_MIN_NS
                at = stamp if self._absolute_time else 0
                for h_topic, h_raw, _r in self._held:
                    self._write(h_topic, h_raw, at)
                self._latest_data_ns = at if self._held else stamp
                self._held.clear()
            log_ns = self._placed(stamp)
            self._write(topic, raw, log_ns)
            return log_ns

    def _placed(self, stamp: int | None) -> int:
        """Log time of a message with data time ``stamp`` (None: none) once the time base is known.

        Zero is "unset" in absolute time: it, like no stamp, gets the latest data time logged.
        """
        if stamp is None or (stamp == 0 and self._absolute_time):
            assert self._latest_data_ns is not None
            return self._latest_data_ns
        self._latest_data_ns = max(self._latest_data_ns or 0, stamp)
        return stamp

    def log_many(self, topic: str, raws: Sequence[bytes], stamps_ns: Sequence[int], received_ns: int) -> None:
        """:meth:`log` of several messages of ``topic`` whose header stamps the caller knows (``stamps_ns``,
        ns, one per message): the same log times, without reading each stamp back from the bytes."""
        if len(raws) != len(stamps_ns):
            raise ValueError(f"recorder: {len(raws)} messages but {len(stamps_ns)} stamps for {topic!r}")
        with self._lock:
            t = self._topics.get(topic)
            if self._absolute_time is not None and t is not None and t.stamped:
                self._check_open()
                stamps = [int(st) for st in stamps_ns]
                if self._fits(raws, stamps):
                    # every stamp a data time (> 0: its own log time) and no part boundary inside:
                    # what the loop below does, written in one go
                    assert self._bag is not None
                    self._bag.write_many(topic, raws, stamps)
                    self._counts[topic] += len(raws)
                    self._latest_data_ns = max(self._latest_data_ns or 0, max(stamps))
                    return
                for raw, st in zip(raws, stamps):
                    self._counts[topic] += 1
                    # a negative stamp is no time, as cdr_leading_time_ns reads it
                    self._write(topic, raw, self._placed(st if st >= 0 else None))
                return
        for raw in raws:  # the time base is not known yet (or no such topic): log() decides, or refuses
            self.log(topic, raw, received_ns)

    def _fits(self, raws: Sequence[bytes], stamps_ns: Sequence[int]) -> bool:
        """Whether messages with these data times (ns) all go into the open bag as they are: every stamp
        > 0 (so it is the log time) and none that :meth:`_must_split` would start a new part before."""
        if not raws or min(stamps_ns) <= 0:
            return False
        bag = self._bag
        assert bag is not None
        if self.split_bytes is not None and bag.payload_bytes + sum(map(len, raws)) > self.split_bytes:
            return False
        first = bag.first_ns if bag.first_ns is not None else stamps_ns[0]
        return self.split_seconds is None or max(stamps_ns) - first < self.split_seconds * 1e9

    def _write(self, topic: str, raw: bytes | memoryview, timestamp_ns: int) -> None:
        """Write into the open bag, rolling over to the next part first when a split limit is reached."""
        bag = self._bag
        assert bag is not None
        if bag.first_ns is not None and self._must_split(bag, len(raw), timestamp_ns):
            self._bag = None  # while switching: a failed close must not be retried as "open"
            bag.close()
            if bag.finished:
                self._done.append(bag.path)
            self._bag = bag = self._open_next()
        bag.write(topic, raw, int(timestamp_ns))

    def _must_split(self, bag: _Bag, size: int, timestamp_ns: int) -> bool:
        if self.split_bytes is not None and bag.payload_bytes + size > self.split_bytes:
            return True
        assert bag.first_ns is not None
        return self.split_seconds is not None and timestamp_ns - bag.first_ns >= self.split_seconds * 1e9

    def _check_open(self) -> None:
        if self._closed:
            raise RecorderError(f"recorder {self.path} is closed")
        if self._bag is None:
            raise RecorderError(f"recorder {self.path}: no open bag (switching to the next part failed)")

    @property
    def counts(self) -> dict[str, int]:
        """Messages written per topic (all parts together)."""
        with self._lock:
            return dict(self._counts)

    @property
    def topics(self) -> dict[str, str]:
        """Topic -> message type of the registered topics."""
        with self._lock:
            return {t.name: t.msgtype for t in self._topics.values()}

    @property
    def bag_paths(self) -> list[Path]:
        """Completed bags so far, then (while open) the one being written (final name)."""
        with self._lock:
            return self._done + ([self._bag.path] if self._bag is not None else [])

    @property
    def closed(self) -> bool:
        return self._closed

    def close(self) -> list[Path]:
        """Finish the current bag (summary, metadata.yaml, rename); idempotent.

        Returns every complete bag directory of this recorder, in order.
        """
        with self._lock:
            if not self._closed:
                if self._bag is not None:
                    for h_topic, h_raw, received_ns in self._held:  # no data time ever came
                        self._write(h_topic, h_raw, received_ns)
                self._held.clear()
                self._closed = True
                bag, self._bag = self._bag, None
                if bag is not None:
                    bag.close()
                    if bag.finished:
                        self._done.append(bag.path)
            return list(self._done)

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def message_counts(bags: Iterable[str | Path]) -> dict[str, int]:
    """Messages per topic over consecutive bags (from each bag's metadata), e.g. a split log.

    Raises :class:`InputError` naming the bag when one is missing or unreadable.
    """
    from rosbags.highlevel import AnyReader

    total: dict[str, int] = {}
    for bag in bags:
        bag = Path(bag)
        if not (bag / "metadata.yaml").is_file():
            raise InputError(f"{bag}: not a complete rosbag2 bag (no metadata.yaml)")
        try:
            with AnyReader([bag], default_typestore=bagio.typestore()) as reader:
                for c in reader.connections:
                    total[c.topic] = total.get(c.topic, 0) + c.msgcount
        except Exception as exc:
            raise InputError(f"{bag}: cannot read bag: {exc}") from exc
    return total
