"""Publishing plottable series (:mod:`hems_vibration.plot_series`): one Vector3Stamped per point.

Topic names: :func:`hems_vibration.nodes.common.subject_plot_topic` and
:func:`~hems_vibration.nodes.common.floor_plot_topic`. ``header.stamp`` is the data
time of the point's sample, ``vector.x/y/z`` the axes (NaN: an axis the channels do
not have), ``header.frame_id`` the frame of the block the points came from.

QoS: RELIABLE, KEEP_LAST :data:`DEPTH`, volatile. Reliable, so the MCAP log holds
every point; a bounded history instead of the blocks' KEEP_ALL, so a reader that
stops reading (a plot tool) can never hold the writer up: it loses the oldest points
after DEPTH (10 s of points at 100 Hz; a fast replay has at most max_in_flight
blocks of points outstanding).
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

DEPTH = 1000


def plot_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class PlotPublisher:
    """The publisher of one plot topic on ``node``.

    Points go out as serialized CDR (:func:`vector3_stamped_cdr`): building an rclpy
    message object per point cost about twice as much as the whole publish of its
    bytes (measured 289 vs 113 us per point on the loaded 2-core test machine), and a
    graph publishes some 1500 points per second.
    """

    def __init__(self, node: Any, topic: str) -> None:
        from geometry_msgs.msg import Vector3Stamped

        self.pub = node.create_publisher(Vector3Stamped, topic, plot_qos())
        self.published = 0

    def publish(self, stamps_ns: Sequence[int] | np.ndarray, xyz: np.ndarray, frame_id: str) -> None:
        """One message per row of ``xyz`` ``[points x 3]`` (m/s^2), stamped ``stamps_ns`` (data time)."""
        head, tail = _frame_parts(frame_id)
        for t, row in zip(stamps_ns, np.asarray(xyz, dtype=float).tolist()):
            self.pub.publish(head + struct.pack("<iI", *divmod(int(t), 1_000_000_000)) + tail
                             + struct.pack("<3d", *row))
        self.published += len(xyz)

    def get_subscription_count(self) -> int:
        return self.pub.get_subscription_count()


_CDR_LE = b"\x00\x01\x00\x00"  # encapsulation: plain CDR, little endian


def _frame_parts(frame_id: str) -> tuple[bytes, bytes]:
    """The bytes before the stamp (encapsulation) and between stamp and vector (frame_id, padding)."""
    f = frame_id.encode() + b"\x00"
    tail = struct.pack("<I", len(f)) + f
    tail += b"\x00" * ((-(8 + len(tail))) % 8)  # the float64s align to 8 from the body's start
    return _CDR_LE, tail


def vector3_stamped_cdr(stamp_ns: int, frame_id: str, x: float, y: float, z: float) -> bytes:
    """``geometry_msgs/msg/Vector3Stamped`` serialized as rmw writes it (CDR, little endian)."""
    head, tail = _frame_parts(frame_id)
    return head + struct.pack("<iI", *divmod(int(stamp_ns), 1_000_000_000)) + tail + struct.pack("<3d", x, y, z)
