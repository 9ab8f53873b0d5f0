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
                  TopicQos(transient_local=True))
    rec.write("/hems/vi", cdr_bytes, timestamp_ns)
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

Thread-safe: every public method takes one lock (several rclpy callback threads
may write concurrently). This module does not import rclpy.
"""

from __future__ import annotations

import threading
from collections.abc import Iterable, Mapping
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from hems_vibration import bagio
from hems_vibration.errors import InputError


class RecorderError(RuntimeError):
    """Use of a recorder outside its contract (unknown topic, write after close)."""


@dataclass(frozen=True)
class TopicQos:
    """QoS offered by a topic's publishers, recorded in the bag for ``ros2 bag play``.

    reliable: RELIABLE (else BEST_EFFORT). transient_local: TRANSIENT_LOCAL
    durability (latched, e.g. ``/hems/active_layout``), else VOLATILE.
    depth: history depth, 0 = KEEP_ALL.
    """

    reliable: bool = True
    transient_local: bool = False
    depth: int = 0

    def to_rosbags(self) -> Any:
        from rosbags.interfaces import (Qos, QosDurability, QosHistory, QosLiveliness,
                                        QosReliability, QosTime)

        unset = QosTime(0, 0)  # rmw default = no deadline/lifespan/lease, as rosbag2 writes it
        return Qos(
            history=QosHistory.KEEP_ALL if self.depth == 0 else QosHistory.KEEP_LAST,
            depth=int(self.depth),
            reliability=QosReliability.RELIABLE if self.reliable else QosReliability.BEST_EFFORT,
            durability=QosDurability.TRANSIENT_LOCAL if self.transient_local else QosDurability.VOLATILE,
            deadline=unset, lifespan=unset, liveliness=QosLiveliness.AUTOMATIC,
            liveliness_lease_duration=unset, avoid_ros_namespace_conventions=False)


@dataclass(frozen=True)
class _Topic:
    name: str
    msgtype: str
    qos: TopicQos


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
        self.connections[t.name] = self.writer.add_connection(
            t.name, t.msgtype, typestore=bagio.typestore(), offered_qos_profiles=[t.qos.to_rosbags()])

    def write(self, topic: str, raw: bytes | memoryview, timestamp_ns: int) -> None:
        self.writer.write(self.connections[topic], timestamp_ns, raw)
        self.payload_bytes += len(raw)
        if self.first_ns is None:
            self.first_ns = timestamp_ns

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

    def add_topic(self, name: str, msgtype: str, qos: TopicQos | None = None) -> None:
        """Register ``name`` with message type ``msgtype`` (``pkg/msg/Name``).

        Raises :class:`InputError` for a type the typestore does not know, and for
        a topic already registered with another type; re-adding the same topic
        and type is a no-op.
        """
        qos = qos or TopicQos()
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
            topic = _Topic(name, msgtype, qos)
            assert self._bag is not None
            self._bag.add(topic)
            self._topics[name] = topic
            self._counts[name] = 0

    def has_topic(self, name: str) -> bool:
        with self._lock:
            return name in self._topics

    def write(self, topic: str, raw: bytes | memoryview, timestamp_ns: int) -> None:
        """Append one serialised (CDR) message of ``topic`` stamped ``timestamp_ns`` (ns)."""
        with self._lock:
            self._check_open()
            if topic not in self._topics:
                raise RecorderError(f"recorder: topic {topic!r} was not added")
            bag = self._bag
            assert bag is not None
            if bag.first_ns is not None and self._must_split(bag, len(raw), timestamp_ns):
                self._bag = None  # while switching: a failed close must not be retried as "open"
                bag.close()
                if bag.finished:
                    self._done.append(bag.path)
                self._bag = bag = self._open_next()
            bag.write(topic, raw, int(timestamp_ns))
            self._counts[topic] += 1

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
