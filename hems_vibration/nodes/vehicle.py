"""vehicle node: hub-load source -> coupled vehicle ROM -> ``/hems/floor_accel`` (thin shell).

Publishes ``/hems/floor_accel`` (SignalBlock ``<dof>:acc``), ``/hems/hub_loads``
(``hub.fx/fy/fz``; in ``floor_bag`` mode the recorded floor blocks are passed
through and no hub loads exist), ``/clock`` when replaying a bag, the
effective ``/hems/active_layout`` (transient local), the source's end on
``/hems/stream_end`` and its flow-control state on ``/diagnostics``
(``<vehicle fqn>: flow``). The last block carries ``end_of_stream``. Topic names
are relative (:mod:`hems_vibration.nodes.common`): ``/hems/...`` in the root
namespace, ``/heli1/hems/...`` under ``-r __ns:=/heli1``; ``/clock`` likewise
(``/heli1/clock``).

Start, flow and end follow :mod:`hems_vibration.nodes.flow`: the first block is
published only when every node's writers are matched with the readers that must
hear them (in both pacings); then pacing ``fast`` follows the rater's
acknowledgements (at most ``max_in_flight`` ahead; after ``ack_timeout_s``
without one it goes on, and the blocks never acknowledged are counted and
reported), ``realtime`` a wall-clock timer scaled by ``rate_factor``. An
``end_of_stream`` on ``/hems/floor_accel`` that this node did not publish
ends its stream at its next block, marked early.
"""

from __future__ import annotations

import json
import sys
import time
from dataclasses import replace
from collections.abc import Iterator
from typing import Any

from rclpy.node import Node

from hems_vibration import diagnostics
from hems_vibration import pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.nodes import common, convert, flow, params
from hems_vibration.nodes.plot_pub import PlotBatch, PlotPublisher
from hems_vibration.plot_series import Decimator, as_vectors, decimation_factor, sample_times_ns, vector_groups
from hems_vibration.signal_block import Block, to_msg


class VehicleNode(common.GraphNodeMixin, Node):
    def __init__(self, name: str = "vehicle", **kw: Any) -> None:
        super().__init__(name, **common.node_kwargs(kw))
        self.cfg, self.p = params.read_config(self, "vehicle")
        pl.check_source(self.cfg)
        self.models = pl.load_models(self.cfg.models)
        self.layout = self.cfg.initial_layout(self.models)
        from diagnostic_msgs.msg import DiagnosticArray
        from hems_vibration_msgs.msg import CabinLayout, SignalBlock
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import String

        self.pub_floor = self.create_publisher(SignalBlock, common.FLOOR, common.block_qos())
        self.pub_hub = self.create_publisher(SignalBlock, common.HUB, common.block_qos())
        self.pub_layout = self.create_publisher(CabinLayout, common.LAYOUT, common.latched_qos())
        # KEEP_ALL reliable like the blocks: the log holds one /clock message per block
        self.pub_clock = (self.create_publisher(Clock, common.CLOCK, common.block_qos())
                          if self.cfg.source != "model" else None)
        if self.pub_clock is None and self.get_parameter("use_sim_time").value:
            self.get_logger().warning("use_sim_time with the model source: only a bag replay publishes a clock, "
                                      "so ROS clocks that follow it stand at 0")
        self.pub_end = flow.stream_end_publisher(self)
        self.pub_diag = self.create_publisher(DiagnosticArray, common.DIAGNOSTICS, 10)
        # plottable floor series per attachment point (hems_vibration.plot_series, nodes.plot_pub): the
        # batch of each block's points (what the MCAP log records) and a per-point topic per point,
        # created up front for every point a candidate layout uses
        self.plot_batch = PlotBatch(self) if self.p["plot_rate_hz"] else None
        self.pub_floor_plot: dict[str, PlotPublisher] = {}
        self._floor_decim: tuple[tuple[str, ...], Decimator, dict[str, Any]] | None = None  # channels ->
        if self.p["plot_rate_hz"] and self.cfg.source != "floor_bag":
            from hems_vibration.graph_core.models import used_dofs

            for lay in self.models.candidates:
                for point in vector_groups([f"{d}:acc" for d in used_dofs(self.models, lay)]):
                    self._floor_plot_pub(point)
        self.create_subscription(CabinLayout, common.LAYOUT, self._on_layout, common.latched_qos())
        self.create_subscription(String, common.ACK, self._on_ack, common.block_qos())
        # our own floor topic: an end_of_stream on it that we did not publish (a second publisher)
        self.create_subscription(SignalBlock, common.FLOOR, self._on_floor, common.block_qos())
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
        if self.p["plot_rate_hz"]:  # a plot rate that does not divide the source's rate fails at start-up
            decimation_factor(self._next.sample_rate_hz, self.p["plot_rate_hz"], "vehicle plot_rate_hz")
        self.published = -1
        self.acked = -1            # highest block the rater acknowledged
        self._given_up_to = -1     # highest block flow control stopped waiting for (ack timeout)
        self.unacked: set[int] = set()  # blocks given up on and never acknowledged since
        self.ack_timeouts = 0
        self._resync_pending = False  # timed out; the next acknowledgement resynchronises
        self.started = False
        self.ended = False
        self.complete: bool | None = None  # set when finished: the stream ended at the source's end
        self.final: dict[str, Any] | None = None
        self._end_ns = 0  # data time of the end of the latest published block
        self._own_end: tuple[int, int] | None = None
        self._foreign_end: tuple[int, int] | None = None
        self._request: pl.LayoutSpec | None = None
        self._ready: dict[str, int | None] = {}
        self._recording = False  # the advisor said it hosts the MCAP log ("record <layout_id>")
        self._t0_wall = time.monotonic()
        self._progress_wall = self._t0_wall
        self._warn_wall = self._t0_wall
        self._t0_data: int | None = None
        self.pub_layout.publish(convert.layout_to_msg(self.layout, self._next.stamp_ns, effective=True))
        self._ready = self._expected_ready()
        # realtime: one tick per block period (capped at 50 ms), phased in _work so a block is due a
        # quarter period before its tick -- polling at 100 Hz cost this process ~0.03 core for nothing
        self._period_s = min(0.05, max(0.002, self.cfg.block_s / self.p["rate_factor"]))
        self._timer = common.wall_timer(self, 0.002 if self.fast else self._period_s, self._tick)
        common.wall_timer(self, 1.0, self._publish_diagnostics)

    def announce(self) -> None:
        common.ready_line("vehicle")

    # ------------------------------------------------------------- start condition
    def _recorder(self) -> int:
        """1 when an MCAP logger must hear everything: told so, or the advisor said it records."""
        return 1 if self.p["wait_for_recorder"] or self._recording else 0

    def _expected_ready(self) -> dict[str, int | None]:
        """who -> matched readers its writers have (None: no ack yet); see nodes.flow."""
        return {"rater": None, **{s: None for s in self.layout.subject_ids},
                **({"advisor": None} if self.p["min_hub_subscribers"] > 0 else {}),
                **({"recorder": None} if self._recorder() else {})}

    def _needed(self, who: str) -> int:
        rec = self._recorder()
        if who in ("recorder", "advisor"):
            return 0
        if who == "rater":
            return rec           # ratings and VI: the log must hold every one
        return 1 + rec           # a subject's accel: the rater (+ the log)

    def _missing(self) -> list[str]:
        return sorted(w for w, n in self._ready.items() if n is None or n < self._needed(w))

    def _floor_readers(self) -> int:
        want = self.p["min_floor_subscribers"]  # given: every reader of the floor but our own watch
        if want < 0:
            # one per subject; in floor_bag mode the advisor estimates from the floor too; the logger
            want = len(self.layout.placements) + self._recorder() + (
                self.p["min_hub_subscribers"] if self.cfg.source == "floor_bag" else 0)
        return want + 1  # + our own end-of-stream watch

    def _graph_present(self) -> bool:
        rec = self._recorder()
        ok = self.pub_floor.get_subscription_count() >= self._floor_readers()
        if self.cfg.source != "floor_bag":
            ok = ok and self.pub_hub.get_subscription_count() >= self.p["min_hub_subscribers"] + rec
        if self.pub_clock is not None and rec:
            ok = ok and self.pub_clock.get_subscription_count() >= rec
        if rec and self.plot_batch is not None:
            ok = ok and self.plot_batch.get_subscription_count() >= rec
        # the same in both pacings: realtime only changes the pace once started
        return ok and not self._missing()

    # ------------------------------------------------------------- callbacks
    def _on_ack(self, msg: Any) -> None:
        a = flow.parse_ack(msg.data)
        if a is None:
            return
        if a.kind == "block":
            if a.sequence > self.published:
                self.get_logger().warning(f"acknowledgement of block {a.sequence}, which this source has not "
                                          f"published (latest {self.published}): ignored")
                return
            self.unacked.discard(a.sequence)
            if self._resync_pending:  # the first acknowledgement after a timeout: a rater (again)
                self._resync_pending = False
                self.get_logger().info(f"acknowledgements again from block {a.sequence}: flow control "
                                       f"resynchronised ({len(self.unacked)} block(s) never acknowledged)")
                print(f"hems_vibration vehicle resync block={a.sequence} unacked={len(self.unacked)}", flush=True)
            if a.sequence > self.acked:
                self.acked = a.sequence
                self._progress_wall = time.monotonic()
        elif a.kind == "record":
            if a.layout_id == self.layout.layout_id and not self._recording and not self.started:
                self._recording = True  # every writer must now be matched with the log too
                self._ready.setdefault("recorder", None)
                self.get_logger().info("the graph is recorded: waiting for the MCAP log too")
        elif a.layout_id == self.layout.layout_id and a.who in self._ready:
            # no count (the recorder, or a node of before the count): its writers are matched with someone
            self._ready[a.who] = a.matched if a.matched is not None else 1

    def _on_floor(self, msg: Any) -> None:
        if not msg.end_of_stream:
            return
        key = (int(msg.sequence), int(msg.first_sample_index))
        if key == self._own_end or self._foreign_end is not None:
            return
        self._foreign_end = key
        self.get_logger().error(f"{self.pub_floor.topic_name}: an end_of_stream this source did not publish (block {key[0]}, "
                                f"sample {key[1]}; latest published {self.published}): the graph ends its "
                                "stream there, so this source ends too, at its next block; results incomplete")
        print(f"hems_vibration vehicle foreign_end block={key[0]} sample={key[1]} published={self.published}",
              flush=True)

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

    def _tick(self) -> None:
        if self.finished:
            return
        try:
            self._work()
        except InputError as exc:
            self.fail(exc)

    # ------------------------------------------------------------- streaming
    def _base(self) -> int:
        """Flow control counts in-flight blocks from here: acknowledged or given up on."""
        return max(self.acked, self._given_up_to)

    def _work(self) -> None:
        if not self.started:
            if not self._graph_present():
                if time.monotonic() - self._t0_wall > self.p["start_timeout_s"]:
                    raise InputError(f"graph not complete after {self.p['start_timeout_s']} s (floor subscribers "
                                     f"{self.pub_floor.get_subscription_count()} of {self._floor_readers()}, "
                                     f"hub subscribers {self.pub_hub.get_subscription_count()}, not ready: "
                                     f"{self._missing()})")
                return
            self.started = True
            self._t0_wall = self._progress_wall = time.monotonic()
            if not self.fast:
                until = self._timer.time_until_next_call()
                if until is not None:  # this tick's scheduled time, less a quarter period of margin
                    self._t0_wall += until / 1e9 - 1.25 * self._period_s
            self.get_logger().info(f"streaming: source {self.cfg.source}, layout {self.layout.layout_id}, "
                                   f"pacing {self.p['pacing']}")
        if self.ended:
            # after a foreign end the nodes drop our last blocks (their stream has ended): a short wait
            limit = flow.END_CONFIRM_S if self._foreign_end is not None else None
            if not self.fast or self._base() >= self.published or self._timed_out("the end of the stream", limit):
                self._finish()
            return
        budget = 64
        while self._next is not None and budget > 0:
            budget -= 1
            if self._foreign_end is not None:
                self._next = replace(self._next, end_of_stream=True)  # end here too: every node stops
            if self._request is not None:
                if self.fast and self._base() < self.published and not self._timed_out("a layout change"):
                    return  # drain the graph before the layout changes
                self._apply_layout(self._request, self._next)
                self._request = None
            if self.fast and self._missing():
                if not self._timed_out(f"layout acknowledgements from {self._missing()}"):
                    return
                self._ready = {w: self._needed(w) for w in self._ready}  # go on without them
            if self.fast and self.published - self._base() >= self.p["max_in_flight"]:
                if not self._timed_out(f"the rater to acknowledge block {self._base() + 1}"):
                    return
            if not self.fast and not self._due(self._next):
                return
            self._publish(self._next)
            self._progress_wall = time.monotonic()
            self._next = None if self._next.end_of_stream else next(self._source, None)
        if self._next is None:
            self.ended = True

    def _timed_out(self, waiting_for: str, limit_s: float | None = None) -> bool:
        """Fast pacing, blocked: True (and the blocks in flight given up on) after ``ack_timeout_s``
        (or ``limit_s``, if shorter) without progress."""
        now = time.monotonic()
        limit = self.p["ack_timeout_s"] if limit_s is None else min(limit_s, self.p["ack_timeout_s"])
        if now - self._progress_wall > limit:
            lost = [s for s in range(self._base() + 1, self.published + 1)]
            self.unacked.update(lost)
            self._given_up_to = self.published
            self.ack_timeouts += 1
            self._resync_pending = True
            self._progress_wall = now
            span = f"{lost[0]}..{lost[-1]}" if lost else "none"
            self.get_logger().warning(
                f"no progress for {limit:g} s waiting for {waiting_for}: going on without "
                f"(blocks in flight {span}; {len(self.unacked)} never acknowledged so far)")
            print(f"hems_vibration vehicle ack_timeout blocks={span} unacked={len(self.unacked)}", flush=True)
            self._publish_diagnostics()
            return True
        if now - self._warn_wall > self.p["start_timeout_s"]:
            self.get_logger().warning(f"no progress for {now - self._progress_wall:.0f} s: waiting for {waiting_for}")
            self._warn_wall = now
        return False

    def _due(self, b: Block) -> bool:
        if self._t0_data is None:
            self._t0_data = b.stamp_ns
        data_s = (b.end_ns - self._t0_data) / 1e9
        return time.monotonic() - self._t0_wall >= data_s / self.p["rate_factor"]

    def _apply_layout(self, lay: pl.LayoutSpec, at: Block) -> None:
        old = self.layout.layout_id
        self.pipe.set_layout(lay)
        self.layout = lay
        # realtime keeps its pace through a layout change; fast waits for the nodes to follow
        self._ready = self._expected_ready() if self.fast else {}
        self.pub_layout.publish(convert.layout_to_msg(lay, at.stamp_ns, effective=True))
        self.get_logger().info(f"layout {old} -> {lay.layout_id} from sample {at.first_sample_index} "
                               f"(block {at.sequence}): vehicle re-coupled")
        print(f"hems_vibration vehicle layout {lay.layout_id} from_sample {at.first_sample_index} "
              f"block {at.sequence}", flush=True)

    def _publish(self, src: Block) -> None:
        floor = self.pipe.floor_block(src)
        if src.end_of_stream:
            from std_msgs.msg import String

            # the source's word first (latched): a node reaching this end can tell it from another
            self._own_end = (src.sequence, src.first_sample_index)
            end = flow.StreamEnd(src.sequence, src.next_sample_index, complete=self._foreign_end is None)
            self.pub_end.publish(String(data=end.line()))
        if self.pub_clock is not None:
            from rosgraph_msgs.msg import Clock

            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(src.stamp_ns, 1_000_000_000)
            self.pub_clock.publish(c)
        if self.cfg.source != "floor_bag":
            self.pub_hub.publish(to_msg(src))
        self.pub_floor.publish(to_msg(floor))
        self._publish_floor_plot(floor)
        self.published = src.sequence
        self._end_ns = src.end_ns

    def _floor_plot_pub(self, point: str) -> PlotPublisher:
        pub = self.pub_floor_plot.get(point)
        if pub is None:  # a floor bag's points are known from its first block only
            assert self.plot_batch is not None
            pub = self.pub_floor_plot[point] = PlotPublisher(self, common.floor_plot_topic(point), self.plot_batch)
        return pub

    def _publish_floor_plot(self, floor: Block) -> None:
        """The floor block's plot points, per attachment point (a burst per block)."""
        if not self.p["plot_rate_hz"]:
            return
        dec = self._floor_decim
        if dec is None or dec[0] != floor.channels:
            # one filter over every floor channel (one sosfilt per block); a layout that changes the
            # channels starts it anew, in the steady state of the first sample
            q = decimation_factor(floor.sample_rate_hz, self.p["plot_rate_hz"], "vehicle plot_rate_hz")
            dec = self._floor_decim = (floor.channels, Decimator(q, len(floor.channels)),
                                       vector_groups(floor.channels))
        idx, y = dec[1].feed(floor.first_sample_index, floor.data)
        if not len(idx):
            return
        stamps = sample_times_ns(floor.stream_start_ns, idx, floor.sample_rate_hz)
        for point, group in dec[2].items():
            self._floor_plot_pub(point).publish(stamps, as_vectors(y, group), floor.frame_id)
        assert self.plot_batch is not None
        self.plot_batch.flush()

    def _finish(self) -> None:
        self.complete = self._foreign_end is None
        self.final = {"blocks": self.published + 1, "complete": self.complete,
                      "unacknowledged_blocks": sorted(self.unacked), "ack_timeouts": self.ack_timeouts,
                      "foreign_end": None if self._foreign_end is None else
                      {"sequence": self._foreign_end[0], "first_sample_index": self._foreign_end[1]}}
        veh = self.pipe.vehicle
        if veh is not None and veh.schedule is not None:   # scheduled vehicle: its model updates
            self.final["vehicle_updates"] = [[i, c] for i, c in veh.updates]
            self.get_logger().info(f"vehicle family {self.cfg.vehicle_family}: {len(veh.updates)} model "
                                   f"update(s), {veh.update_cpu_s:.2f} s building them")
        self.get_logger().info(f"end of stream after {self.published + 1} blocks"
                               + ("" if self.complete else " (ended early: an end_of_stream from elsewhere)")
                               + (f"; {len(self.unacked)} block(s) never acknowledged" if self.unacked else ""))
        if self.print_final:
            print("hems_vibration vehicle final " + json.dumps(self.final), flush=True)
        self._publish_diagnostics()
        common.flush_publishers([self.pub_floor, self.pub_hub, self.pub_end, self.pub_diag]
                                + ([self.pub_clock] if self.pub_clock is not None else []))
        self.finished = True

    def _publish_diagnostics(self) -> None:
        if not self.started:
            return
        lost = len(self.unacked)
        level = diagnostics.WARN if lost or self.ack_timeouts or self._foreign_end else diagnostics.OK
        msg = (f"{lost} block(s) never acknowledged by the rater" if lost else
               "every block acknowledged" if self.fast else "real-time pacing")
        if self._foreign_end is not None:
            msg += f"; stream ended early at block {self._own_end[0] if self._own_end else '?'} (foreign end_of_stream)"
        st = diagnostics.Status("flow", level, msg, "vehicle", (
            ("pacing", self.p["pacing"]), ("published_blocks", str(self.published + 1)),
            ("acknowledged_up_to", str(self.acked)), ("unacknowledged_blocks", str(lost)),
            ("ack_timeouts", str(self.ack_timeouts)),
            ("complete", "" if self.complete is None else str(self.complete).lower()),
            *self._schedule_values()))
        self.pub_diag.publish(diagnostics.to_diagnostic_array([st], self._end_ns, self.get_fully_qualified_name()))


    def _schedule_values(self) -> tuple[tuple[str, str], ...]:
        """Diagnostic values of a scheduled vehicle: model updates so far and the condition in effect."""
        veh = self.pipe.vehicle
        if veh is None or veh.schedule is None or not veh.updates:
            return ()
        return (("vehicle_updates", str(len(veh.updates))),
                *((f"vehicle_{k}", f"{v:g}") for k, v in veh.updates[-1][1].items()))


def main(args: list[str] | None = None) -> int:
    return common.single_node_main(VehicleNode, args)


if __name__ == "__main__":
    sys.exit(main())
