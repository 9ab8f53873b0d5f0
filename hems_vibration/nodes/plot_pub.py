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

from collections.abc import Sequence
from typing import Any

import numpy as np

DEPTH = 1000


def plot_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


class PlotPublisher:
    """The publisher of one plot topic on ``node``."""

    def __init__(self, node: Any, topic: str) -> None:
        from geometry_msgs.msg import Vector3Stamped

        self._cls = Vector3Stamped
        self.pub = node.create_publisher(Vector3Stamped, topic, plot_qos())
        self.published = 0

    def publish(self, stamps_ns: Sequence[int] | np.ndarray, xyz: np.ndarray, frame_id: str) -> None:
        """One message per row of ``xyz`` ``[points x 3]`` (m/s^2), stamped ``stamps_ns`` (data time)."""
        for t, (x, y, z) in zip(stamps_ns, np.asarray(xyz, dtype=float).tolist()):
            m = self._cls()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(int(t), 1_000_000_000)
            m.header.frame_id = frame_id
            m.vector.x, m.vector.y, m.vector.z = x, y, z
            self.pub.publish(m)
        self.published += len(xyz)

    def get_subscription_count(self) -> int:
        return self.pub.get_subscription_count()
