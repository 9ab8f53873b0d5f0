"""rosbag2 bags of the project's messages, written and read without a ROS runtime.

The message types are registered with rosbags from the ``.msg`` files in
``msg_defs/msg`` (one source of truth: the same files rosidl generates the
rclpy classes from). Bags are rosbag2 directories (``metadata.yaml`` + one
storage file), MCAP storage by default, with the message definitions embedded
so Foxglove, ``ros2 bag`` and the ``mcap`` reader decode them.

A bag is written into ``<path>.partial`` and renamed to ``<path>`` only when
complete, so a failed or interrupted write never leaves a file that looks valid.
"""

from __future__ import annotations

import shutil
import sys
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from functools import lru_cache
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


def _storage_plugin(storage: str) -> Any:
    from rosbags.rosbag2 import StoragePlugin

    if storage not in STORAGES:
        raise InputError(f"bag storage must be one of {', '.join(STORAGES)}, got {storage!r}")
    return StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3


@contextmanager
def open_writer(path: str | Path, storage: str = "mcap") -> Iterator[Any]:
    """rosbags ``Writer`` on ``<path>.partial``, renamed to ``path`` on success.

    On an exception the partial bag is removed and ``path`` is left untouched.
    """
    from rosbags.rosbag2 import Writer

    path = Path(path)
    if path.exists():
        raise InputError(f"{path}: bag already exists (remove it or choose another output)")
    partial = path.with_name(path.name + ".partial")
    if partial.exists():
        shutil.rmtree(partial)
    writer = Writer(partial, version=9, storage_plugin=_storage_plugin(storage))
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


def add_signal_connection(writer: Any, topic: str) -> Any:
    """Register a SignalBlock topic on an open writer."""
    return writer.add_connection(topic, SIGNAL_BLOCK, typestore=typestore())


def write_block(writer: Any, connection: Any, block: Block) -> None:
    """Serialise one block; the bag timestamp is the block's (data-time) stamp."""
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
        with AnyReader([path], default_typestore=typestore()) as reader:
            return {c.topic: c.msgtype for c in reader.connections}
    except InputError:
        raise
    except Exception as exc:  # rosbags raises several types for unreadable bags
        raise InputError(f"{path}: cannot read bag: {exc}") from exc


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
        reader = AnyReader([path], default_typestore=typestore())
        reader.open()
    except Exception as exc:
        raise InputError(f"{path}: cannot read bag: {exc}") from exc
    try:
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
