"""Publishing plottable series (:mod:`hems_vibration.plot_series`): batched, and per point on demand.

A node's series points of one block travel in *one* ``hems_vibration_msgs/PlotPoints``
message on :data:`hems_vibration.nodes.common.PLOT_POINTS` (:class:`PlotBatch`). The
graph's MCAP log (:class:`hems_vibration.nodes.graph_logger.GraphLogger`) writes them out
as one ``geometry_msgs/Vector3Stamped`` per point on each series' own topic
(:func:`hems_vibration.nodes.common.subject_plot_topic`,
:func:`~hems_vibration.nodes.common.floor_plot_topic`): ``header.stamp`` the data time of
the point's sample, ``vector.x/y/z`` the axes (NaN: an axis the channels do not have),
``header.frame_id`` the frame of the block the points came from.

Each series' own topic is published as well, point by point, but only while some reader
subscribes to it (a plot tool, the live view's client): one DDS message per point costs
a publisher about 0.1 ms (some 1500 points per second for the demo graph, a third of
its CPU when every point went out), so nobody watching costs nothing. The MCAP log never
subscribes to the per-point topics: it gets the same points from the batch.

QoS: the batch is a block topic (RELIABLE, KEEP_ALL: the log holds every point). The
per-point topics are RELIABLE, KEEP_LAST :data:`DEPTH`, volatile: a bounded history, so
a reader that stops reading (a plot tool) can never hold the writer up; it loses the
oldest points after DEPTH (10 s of points at 100 Hz).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from hems_vibration.signal_block import array_field

DEPTH = 1000


def plot_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class PlotBatch:
    """The :data:`~hems_vibration.nodes.common.PLOT_POINTS` publisher of ``node``: the points
    of every series :meth:`add`-ed since the last :meth:`flush`, in one message."""

    def __init__(self, node: Any) -> None:
        from hems_vibration_msgs.msg import PlotPoints

        from hems_vibration.nodes import common

        self._cls = PlotPoints
        self.pub = node.create_publisher(PlotPoints, common.PLOT_POINTS, common.block_qos())
        self._parts: list[tuple[str, str, np.ndarray, np.ndarray]] = []

    def add(self, topic: str, stamps_ns: np.ndarray, xyz: np.ndarray, frame_id: str) -> None:
        """Points ``xyz`` ``[points x 3]`` of the series on (fully qualified) ``topic``."""
        if len(xyz):
            self._parts.append((topic, frame_id, np.asarray(stamps_ns, dtype=np.int64),
                                np.asarray(xyz, dtype=float)))

    def flush(self) -> None:
        """Publish what was added (nothing: no message)."""
        if not self._parts:
            return
        parts, self._parts = self._parts, []
        m = self._cls()
        m.topics = [p[0] for p in parts]
        m.frame_ids = [p[1] for p in parts]
        m.counts = [len(p[2]) for p in parts]
        stamps = np.concatenate([p[2] for p in parts])
        m.stamps_ns = array_field("q", stamps)
        m.xyz = array_field("d", np.concatenate([p[3] for p in parts]))
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(stamps.min()), 1_000_000_000)
        self.pub.publish(m)

    def get_subscription_count(self) -> int:
        return self.pub.get_subscription_count()


def expand(msg: Any) -> list[tuple[str, np.ndarray, list[bytes]]]:
    """A ``PlotPoints`` message as its series: ``[(topic, stamps_ns, [Vector3Stamped CDR per point])]``.

    Raises ValueError when the counts do not add up to the stamps and values carried.
    """
    counts = [int(c) for c in msg.counts]
    stamps = np.asarray(msg.stamps_ns, dtype=np.int64)
    xyz = np.asarray(msg.xyz, dtype=float)
    if not (len(msg.topics) == len(msg.frame_ids) == len(counts)) or sum(counts) != len(stamps) \
            or xyz.size != 3 * len(stamps):
        raise ValueError(f"PlotPoints: {len(msg.topics)} topics, {len(msg.frame_ids)} frame_ids, counts "
                         f"summing to {sum(counts)}, {len(stamps)} stamps_ns and {xyz.size} xyz values "
                         "do not fit together")
    xyz = xyz.reshape(-1, 3)
    starts = np.cumsum([0, *counts])
    frames = list(msg.frame_ids)
    # one record array per frame, not per series: a real-time block has a few points per series,
    # and building the array cost 20 us whatever its length (365 -> 120 us for a batch of 18 series in 3 frames)
    raws: list[list[bytes]] = [[] for _ in counts]
    for frame_id in dict.fromkeys(frames):
        series = [i for i, f in enumerate(frames) if f == frame_id]
        take = np.concatenate([np.arange(starts[i], starts[i + 1]) for i in series])
        cut, at = points_cdr(stamps[take], xyz[take], frame_id), 0
        for i in series:
            raws[i], at = cut[at:at + counts[i]], at + counts[i]
    return [(topic, stamps[starts[i]:starts[i + 1]], raws[i]) for i, topic in enumerate(msg.topics)]


def points_cdr(stamps_ns: Sequence[int] | np.ndarray, xyz: np.ndarray, frame_id: str) -> list[bytes]:
    """``geometry_msgs/msg/Vector3Stamped`` CDR of each row of ``xyz`` ``[points x 3]``, stamped ``stamps_ns``.

    Written here rather than through rclpy message objects: building one object per point
    cost about twice as much as publishing its bytes (289 vs 113 us per point, measured).
    All points at once in one numpy record array (the messages differ only in stamp and
    vector), cut into one bytes object per message.
    """
    head, tail = _frame_parts(frame_id)
    n = len(xyz)
    rec = np.zeros(n, dtype=np.dtype([("head", "V4"), ("sec", "<i4"), ("nsec", "<u4"), ("tail", f"V{len(tail)}"),
                                      ("xyz", "<f8", (3,))]))
    rec["head"] = np.frombuffer(head, dtype="V4")[0]
    rec["tail"] = np.frombuffer(tail, dtype=f"V{len(tail)}")[0]
    sec, nsec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
    rec["sec"], rec["nsec"] = sec, nsec
    rec["xyz"] = np.asarray(xyz, dtype=float).reshape(n, 3)
    buf, size = rec.tobytes(), rec.dtype.itemsize
    return [buf[i:i + size] for i in range(0, n * size, size)]


class PlotPublisher:
    """One plot series of ``node``: its points go into ``batch``, and out on its own topic
    one message per point while somebody subscribes to it."""

    def __init__(self, node: Any, topic: str, batch: PlotBatch) -> None:
        from geometry_msgs.msg import Vector3Stamped

        self.pub = node.create_publisher(Vector3Stamped, topic, plot_qos())
        self.topic = self.pub.topic_name  # fully qualified: the name the batch carries
        self.batch = batch

    def publish(self, stamps_ns: Sequence[int] | np.ndarray, xyz: np.ndarray, frame_id: str) -> None:
        """Points ``xyz`` ``[points x 3]`` (m/s^2), stamped ``stamps_ns`` (data time)."""
        self.batch.add(self.topic, np.asarray(stamps_ns, dtype=np.int64), xyz, frame_id)
        if self.pub.get_subscription_count():
            for raw in points_cdr(stamps_ns, xyz, frame_id):
                self.pub.publish(raw)


_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian


def _frame_parts(frame_id: str) -> tuple[bytes, bytes]:
    """The bytes before the stamp (encapsulation) and between stamp and vector (frame_id, padding)."""
    f = frame_id.encode() + b"\x00"
    tail = struct.pack("<I", len(f)) + f
    tail += b"\x00" * ((-(8 + len(tail))) % 8)  # the float64s align to 8 from the body's start
    return _CDR_LE, tail


def vector3_stamped_cdr(stamp_ns: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """``geometry_msgs/msg/Vector3Stamped`` serialized as rmw writes it (CDR, little endian)."""
    return points_cdr((stamp_ns,), np.array([[x, y, z]]), frame_id)[0]
