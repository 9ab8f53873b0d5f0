"""vehicle node: hub-load source -> coupled vehicle ROM -> ``/hems/floor_accel`` (thin shell).

Publishes ``/hems/floor_accel`` (SignalBlock ``<dof>:acc``), ``/hems/hub_loads``
(``hub.fx/fy/fz``; in ``floor_bag`` mode the recorded floor blocks are passed
through and no hub loads exist), ``/clock`` when replaying a bag, and the
effective ``/hems/active_layout`` (transient local). Pacing ``fast`` follows the
rater's acknowledgements (see :mod:`hems_vibration.nodes.common`), ``realtime``
a wall-clock timer scaled by ``rate_factor``. The last block carries
``end_of_stream``.
"""

from __future__ import annotations

import sys
import time
from dataclasses import replace
from collections.abc import Iterator
from typing import Any

from rclpy.node import Node

from hems_vibration import pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.nodes import common, convert, params
from hems_vibration.signal_block import Block, to_msg


class VehicleNode(common.GraphNodeMixin, Node):
    def __init__(self, name: str = "vehicle", **kw: Any) -> None:
        super().__init__(name, **kw)
        self.cfg, self.p = params.read_config(self, "vehicle")
        pl.check_source(self.cfg)
        self.models = pl.load_models(self.cfg.models)
        self.layout = self.cfg.initial_layout(self.models)
        from hems_vibration_msgs.msg import CabinLayout, SignalBlock
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self.pub_floor = self.create_publisher(SignalBlock, common.FLOOR, common.block_qos())
        self.pub_hub = self.create_publisher(SignalBlock, common.HUB, common.block_qos())
        self.pub_layout = self.create_publisher(CabinLayout, common.LAYOUT, common.latched_qos())
        self.pub_clock = self.create_publisher(Clock, common.CLOCK, 10) if self.cfg.source != "model" else None
        self.create_subscription(CabinLayout, common.LAYOUT, self._on_layout, common.latched_qos())
        self.create_subscription(String, common.ACK, self._on_ack, common.block_qos())
        self.pipe = pl.Pipeline(self.cfg, self.models)
        self.fast = self.p["pacing"] == "fast"
        if self.cfg.source == "model" and self.cfg.duration_s == 0 and self.fast:
            raise InputError("an endless model source (duration_s = 0) needs pacing realtime")
        cfg = self.cfg
        if cfg.source == "model" and not self.fast:
            cfg = replace(cfg, duration_s=cfg.duration_s or 1e12)
        self._source: Iterator[Block] = pl.hub_blocks(cfg, self.models, self.layout)[0]
        # open the source now: a missing bag or a wrong message type fails at start-up
        self._next: Block | None = next(self._source, None)
        if self._next is None:
            raise InputError(f"{cfg.bag_path}: no data on {cfg.topic}")
        self.published = -1
        self.acked = -1
        self.started = False
        self.ended = False
        self._request: pl.LayoutSpec | None = None
        self._layout_acks: set[str] = set()
        self._t0_wall = time.monotonic()
        self._progress_wall = self._t0_wall
        self._t0_data: int | None = None
        self.pub_layout.publish(convert.layout_to_msg(self.layout, self._next.stamp_ns, effective=True))
        self._layout_acks = self._expected_layout_acks()
        # realtime: one tick per block period (capped at 50 ms), phased in _work so a block is due a
        # quarter period before its tick -- polling at 100 Hz cost this process ~0.03 core for nothing
        self._period_s = min(0.05, max(0.002, self.cfg.block_s / self.p["rate_factor"]))
        self._timer = self.create_timer(0.002 if self.fast else self._period_s, self._tick)

    def announce(self) -> None:
        common.ready_line("vehicle")

    # ------------------------------------------------------------- callbacks
    def _expected_layout_acks(self) -> set[str]:
        return {"rater", *self.layout.subject_ids} | ({"recorder"} if self.p["wait_for_recorder"] else set())

    def _on_ack(self, msg: Any) -> None:
        parts = msg.data.split()
        if len(parts) == 2 and parts[0] == "block":
            self.acked = max(self.acked, int(parts[1]))
        elif len(parts) == 3 and parts[0] == "layout" and parts[1] == self.layout.layout_id:
            self._layout_acks.discard(parts[2])

    def _on_layout(self, msg: Any) -> None:
        if convert.is_effective(msg):
            return
        try:
            lay = convert.layout_from_msg(msg)
            for p in lay.placements:
                self.models.element(p)  # the request must be buildable
        except InputError as exc:
            self.get_logger().error(f"layout request rejected: {exc}")
            return
        self._request = lay

    def _graph_present(self) -> bool:
        want_floor = self.p["min_floor_subscribers"]
        if want_floor < 0:
            # one per subject; in floor_bag mode the advisor estimates from the floor too
            want_floor = len(self.layout.placements) + (
                self.p["min_hub_subscribers"] if self.cfg.source == "floor_bag" else 0)
        ok = self.pub_floor.get_subscription_count() >= want_floor
        if self.cfg.source != "floor_bag":
            ok = ok and self.pub_hub.get_subscription_count() >= self.p["min_hub_subscribers"]
        if self.fast:
            ok = ok and not self._layout_acks
        return ok

    def _tick(self) -> None:
        if self.finished:
            return
        try:
            self._work()
        except InputError as exc:
            self.fail(exc)

    def _work(self) -> None:
        if not self.started:
            if not self._graph_present():
                if time.monotonic() - self._t0_wall > self.p["start_timeout_s"]:
                    raise InputError(f"graph not complete after {self.p['start_timeout_s']} s (floor subscribers "
                                     f"{self.pub_floor.get_subscription_count()}, layout acks missing "
                                     f"{sorted(self._layout_acks)})")
                return
            self.started = True
            self._t0_wall = time.monotonic()
            if not self.fast:
                until = self._timer.time_until_next_call()
                if until is not None:  # this tick's scheduled time, less a quarter period of margin
                    self._t0_wall += until / 1e9 - 1.25 * self._period_s
            self.get_logger().info(f"streaming: source {self.cfg.source}, layout {self.layout.layout_id}, "
                                   f"pacing {self.p['pacing']}")
        if self.ended:
            if self.acked >= self.published or not self.fast:
                self.get_logger().info(f"end of stream after {self.published + 1} blocks")
                common.flush_publishers([self.pub_floor, self.pub_hub])
                self.finished = True
            return
        budget = 64
        while self._next is not None and budget > 0:
            budget -= 1
            if self._request is not None:
                if self.fast and self.acked < self.published:
                    return  # drain the graph before the layout changes
                self._apply_layout(self._request, self._next)
                self._request = None
            if self.fast and (self._layout_acks or self.published - self.acked >= self.p["max_in_flight"]):
                self._warn_if_stuck()
                return
            if not self.fast and not self._due(self._next):
                return
            self._publish(self._next)
            self._progress_wall = time.monotonic()
            self._next = next(self._source, None)
        if self._next is None:
            self.ended = True

    def _warn_if_stuck(self) -> None:
        now = time.monotonic()
        if now - self._progress_wall > self.p["start_timeout_s"]:
            self.get_logger().warning(
                f"no progress for {now - self._progress_wall:.0f} s: waiting for "
                + (f"layout acknowledgements from {sorted(self._layout_acks)}" if self._layout_acks
                   else f"the rater to acknowledge block {self.acked + 1}"))
            self._progress_wall = now

    def _due(self, b: Block) -> bool:
        if self._t0_data is None:
            self._t0_data = b.stamp_ns
        data_s = (b.end_ns - self._t0_data) / 1e9
        return time.monotonic() - self._t0_wall >= data_s / self.p["rate_factor"]

    def _apply_layout(self, lay: pl.LayoutSpec, at: Block) -> None:
        old = self.layout.layout_id
        self.pipe.set_layout(lay)
        self.layout = lay
        self._layout_acks = self._expected_layout_acks() if self.fast else set()
        self.pub_layout.publish(convert.layout_to_msg(lay, at.stamp_ns, effective=True))
        self.get_logger().info(f"layout {old} -> {lay.layout_id} from sample {at.first_sample_index} "
                               f"(block {at.sequence}): vehicle re-coupled")
        print(f"hems_vibration vehicle layout {lay.layout_id} from_sample {at.first_sample_index} "
              f"block {at.sequence}", flush=True)

    def _publish(self, src: Block) -> None:
        floor = self.pipe.floor_block(src)
        if self.pub_clock is not None:
            from rosgraph_msgs.msg import Clock

            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(src.stamp_ns, 1_000_000_000)
            self.pub_clock.publish(c)
        if self.cfg.source != "floor_bag":
            self.pub_hub.publish(to_msg(src))
        self.pub_floor.publish(to_msg(floor))
        self.published = src.sequence


def main(args: list[str] | None = None) -> int:
    return common.single_node_main(VehicleNode, args)


if __name__ == "__main__":
    sys.exit(main())
