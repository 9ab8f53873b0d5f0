"""subject node: one subject's transmissibility on the floor channels it needs (thin shell).

Subscribes ``/hems/floor_accel`` and the effective ``/hems/active_layout``;
publishes ``/hems/subjects/<id>/accel`` (rating-point accelerations, same
indices and stamps as the floor block). Gaps in ``first_sample_index`` are
reported and passed on, never filled. A received block that is malformed,
non-finite, of a foreign stream, out of order or a duplicate is dropped before
the filter sees it and reported (:meth:`~hems_vibration.nodes.common.GraphNodeMixin.block_or_fail`);
downstream it is a gap. A new stream (the old one ended or fell silent: a
restarted vehicle) starts the filter anew, reported. When the layout moves the
subject, its filter starts anew; when it stays, the filter state carries on; a
layout without this subject leaves the node idle.

The process is named ``subject_<id>`` from its ``-p subject_id:=<id>`` argument
(:func:`node_name_from_args`), so six subjects are six distinct nodes.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Sequence
from typing import Any

from rclpy.node import Node

from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import Placement
from hems_vibration.graph_core.models import load_models
from hems_vibration.graph_core.subject_filter import SubjectFilter
from hems_vibration.nodes import common, convert, flow, params
from hems_vibration.signal_block import to_msg


class SubjectNode(common.GraphNodeMixin, Node):
    def __init__(self, subject_id: str | None = None, name: str | None = None, **kw: Any) -> None:
        super().__init__(name or (f"subject_{subject_id}" if subject_id else "subject"), **common.node_kwargs(kw))
        # the /diagnostics publisher now, not at the first block: made there, a reader had not matched
        # it yet when a short run's rejections were reported, and the run ended before the republish
        self._fault_log()
        self.cfg, self.p = params.read_config(self, "subject")
        self.subject_id = subject_id or self.p["subject_id"]
        if not self.subject_id:
            raise InputError(f"node {self.get_name()}: parameter subject_id is empty")
        self.models = load_models(self.cfg.models, vehicle=False)
        from hems_vibration_msgs.msg import CabinLayout, SignalBlock
        from std_msgs.msg import String

        self.pub = self.create_publisher(SignalBlock, common.subject_accel_topic(self.subject_id), common.block_qos())
        self.pub_ack = self.create_publisher(String, common.ACK, common.block_qos())
        self.create_subscription(CabinLayout, common.LAYOUT, self._on_layout, common.latched_qos())
        self.create_subscription(SignalBlock, common.FLOOR, self._on_floor, common.block_qos())
        self.filter: SubjectFilter | None = None
        self.placement: Placement | None = None
        self.layout_id = ""
        self.lost_samples = 0
        # the layout ack: once our output is matched with the rater (and the logger), see nodes.flow
        self._ready = flow.ReadyAck(self, self.subject_id, self.pub_ack, lambda: [self.pub])

    def announce(self) -> None:
        common.ready_line(f"subject {self.subject_id}")

    def _on_layout(self, msg: Any) -> None:
        if not convert.is_effective(msg):
            return
        try:
            lay = convert.layout_from_msg(msg)
            p = lay.placement(self.subject_id)
            if p != self.placement:
                self.filter = SubjectFilter(self.models.element(p)) if p is not None else None
                self.get_logger().info(f"layout {lay.layout_id}: {self.subject_id} "
                                       + (f"at {p.location}" if p else "not in the layout (idle)"))
            else:
                self.get_logger().info(f"layout {lay.layout_id}: {self.subject_id} unchanged, filter state kept")
            self.placement = p
            self.layout_id = lay.layout_id
            if p is not None:
                self._ready.arm(lay.layout_id)
            else:
                self._ready.data()  # idle: nothing to acknowledge
        except InputError as exc:
            self.fail(exc)

    def _on_floor(self, msg: Any) -> None:
        if self.filter is None or self.finished:
            return
        self._ready.data()  # the source has started
        a = self.admit_block(msg, common.FLOOR, self.subject_id)
        if a is None:
            return  # dropped (reported) or failed: the filter state is untouched
        b = a.block
        try:
            if a.new_stream:  # reported by admit_block; the old stream's state means nothing here
                self.filter = SubjectFilter(self.filter.element)
            out, gap = self.filter.step(b)
        except InputError as exc:
            self.fail(exc)
            return
        if gap is not None:
            self.lost_samples += gap.samples
            self.get_logger().warning(
                f"{self.subject_id}: gap of {gap.samples} samples before sample {gap.first_sample_index + gap.samples} "
                f"(dropped blocks; passed on, not filled; {self.lost_samples} lost so far)")
            print(f"hems_vibration subject {self.subject_id} gap samples={gap.samples} "
                  f"at={gap.first_sample_index}", flush=True)
        self.pub.publish(to_msg(out))


def node_name_from_args(args: Sequence[str]) -> str:
    """``subject_<id>`` from the ``-p subject_id:=<id>`` of the ``--ros-args`` in ``args``.

    rclpy names a node before it reads parameters, so the id is taken from the
    command line itself (:func:`hems_vibration.nodes.params.ros_args_in_order`, the last
    one wins); ``subject`` without one. An ``-r __node:=<name>`` remap still overrides
    the name (rcl applies it). Characters a node name cannot hold become ``_``.
    """
    ids = [str(v) for kind, item in params.ros_args_in_order(args) if kind == "param"
           for name, v in [item] if name == "subject_id"]
    return f"subject_{re.sub(r'[^A-Za-z0-9_]', '_', ids[-1])}" if ids and ids[-1] else "subject"


def main(args: list[str] | None = None) -> int:
    argv = list(args) if args is not None else sys.argv
    return common.single_node_main(lambda: SubjectNode(name=node_name_from_args(argv)), args)


if __name__ == "__main__":
    sys.exit(main())
