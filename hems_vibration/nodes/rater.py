"""rater node: one streaming ISO 2631 rater per subject, the VI per second of data (thin shell).

Subscribes the subject accel topics of the effective layout (re-wired on a
layout change); publishes ``/hems/subjects/<id>/rating`` per subject per block,
``/hems/vi`` per second of data (stamped with data time), the plottable series of
each subject (``hems/subjects/<id>/plot/{accel,running_rms,aw}``, Vector3Stamped per
point, :mod:`hems_vibration.plot_series`: the rating-point acceleration decimated to
``plot_rate_hz``, the rater's own running rms and a_w at ``plot_metrics_rate_hz``), ``/diagnostics``
(:mod:`hems_vibration.diagnostics`) and the acknowledgements on ``/hems/ack``.
Blocks are rated in floor-block order across subjects (a block is rated once
every subject has delivered it or a later one), so the numbers equal
``hems-vibration replay``. At the end of a finite stream it publishes the final
ratings and VI and prints ``hems_vibration rater final <json>``.

Faults: received blocks go through the shared gate (dropped and reported on
``/diagnostics``, see :mod:`hems_vibration.block_gate`). A subject that delivered
nothing for ``stale_s`` of wall time while a block waits for it is rated without:
its span counts as lost (:meth:`~hems_vibration.graph_core.rater_bank.RaterBank.absent`),
the others are rated and acknowledged, the VI goes on with its earlier a_w and
``hems/vi`` on ``/diagnostics`` says it is incomplete, naming who is missing.
When the subject delivers again (a restarted node), its rating resumes; blocks
of the span already declared lost are dropped as ``late``.
"""

from __future__ import annotations

import json
import math
import sys
import time
from collections import deque
from typing import Any

import numpy as np
from rclpy.node import Node

from hems_vibration import diagnostics
from hems_vibration import pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.block_gate import Rejection
from hems_vibration.nodes import common, convert, flow, params
from hems_vibration.nodes.plot_pub import PlotBatch, PlotPublisher
from hems_vibration.plot_series import Decimator, as_vectors, axis_of, decimation_factor, sample_times_ns
from hems_vibration.signal_block import Block


class RaterNode(common.GraphNodeMixin, Node):
    publishes_own_diagnostics = True

    def __init__(self, name: str = "rater", **kw: Any) -> None:
        super().__init__(name, **common.node_kwargs(kw))
        self.cfg, self.p = params.read_config(self, "rater")
        self.models = pl.load_models(self.cfg.models, vehicle=False)
        from diagnostic_msgs.msg import DiagnosticArray
        from hems_vibration_msgs.msg import CabinLayout, SubjectRating, VibrationIndex
        from std_msgs.msg import String

        self.pub_vi = self.create_publisher(VibrationIndex, common.VI, common.block_qos())
        self.pub_diag = self.create_publisher(DiagnosticArray, common.DIAGNOSTICS, 10)
        self.pub_ack = self.create_publisher(String, common.ACK, common.block_qos())
        self._rating_cls = SubjectRating
        self.pub_rating: dict[str, Any] = {}
        # plottable series per subject (hems_vibration.plot_series, nodes.plot_pub): the batch of each
        # block's points (what the MCAP log records), series -> per-point publisher, and the
        # waveform decimator with the subject rater it belongs to (a moved subject starts anew)
        self.plot_batch = PlotBatch(self) if self.p["plot_rate_hz"] or self.p["plot_metrics_rate_hz"] else None
        self.pub_plot: dict[str, dict[str, PlotPublisher]] = {}
        self._decim: dict[str, tuple[Any, Decimator]] = {}
        self.subs: dict[str, Any] = {}
        self.queues: dict[str, deque[Block]] = {}
        self.delivered: dict[str, int] = {}
        self.bank: pl.RaterBank | None = None
        self.layout: pl.LayoutSpec | None = None
        self.watch = diagnostics.InputWatch(self.p["stale_s"])
        self.last: dict[str, pl.RatingValue] = {}
        self.final: dict[str, Any] | None = None
        self.create_subscription(CabinLayout, common.LAYOUT, self._on_layout, common.latched_qos())
        # the layout ack: inputs matched with every subject, outputs with the logger (nodes.flow)
        self._ready = flow.ReadyAck(
            self, "rater", self.pub_ack,
            lambda: [self.pub_vi, *(self.pub_rating[s] for s in self.layout.subject_ids),
                     *([self.plot_batch] if self.plot_batch is not None else [])] if self.layout else [],
            lambda: self.layout is not None and all(self.subs[s].get_publisher_count() > 0
                                                    for s in self.layout.subject_ids), min_matched=0)
        self._end = flow.StreamEndWatch(self)  # is the end we reach the source's complete one?
        common.wall_timer(self, 1.0, self._publish_diagnostics)
        # a dead subject sends no callback: look for stale ones while blocks wait
        self._tick_s = min(0.5, self.p["stale_s"] / 4)
        common.wall_timer(self, self._tick_s, self._check_stale)
        self._missing_reported: set[str] = set()
        self._arrived: dict[int, float] = {}  # block sequence -> wall time its first subject block came
        self._awake_wall = time.monotonic()  # the latest callback of this node
        self._resumed_wall = self._awake_wall  # when this node last came back from a stall of its own

    def announce(self) -> None:
        common.ready_line("rater")

    # ------------------------------------------------------------- layout
    def _on_layout(self, msg: Any) -> None:
        if not convert.is_effective(msg):
            return
        try:
            lay = convert.layout_from_msg(msg)
            if self.bank is None:
                self.bank = pl.RaterBank(self.models, lay, self.cfg.cost, self.cfg.cost_id,
                                         self.cfg.daily_exposure_h * 3600.0)
                self.bank.plot_metrics_rate_hz = self.p["plot_metrics_rate_hz"] or None
            else:
                # new subjects' exposure (and lost data) starts where the layout took effect
                self.bank.set_layout(lay, start_ns=convert.stamp_ns(msg.header))
                self.get_logger().info(f"layout {self.layout.layout_id if self.layout else '?'} -> {lay.layout_id}: "
                                       "rater re-wired (unchanged subjects keep their raters)")
        except InputError as exc:
            self.fail(exc)
            return
        from hems_vibration_msgs.msg import SignalBlock

        for sid in lay.subject_ids:
            if sid not in self.subs:
                self.queues[sid] = deque()
                self.delivered.setdefault(sid, -1)
                self.subs[sid] = self.create_subscription(
                    SignalBlock, common.subject_accel_topic(sid), lambda m, s=sid: self._on_accel(s, m),
                    common.block_qos())
                self.pub_rating[sid] = self.create_publisher(self._rating_cls, common.subject_rating_topic(sid),
                                                             common.block_qos())
                batch = self.plot_batch
                self.pub_plot[sid] = {} if batch is None else {
                    s: PlotPublisher(self, common.subject_plot_topic(sid, s), batch) for s, on in (
                        ("accel", self.p["plot_rate_hz"]), ("running_rms", self.p["plot_metrics_rate_hz"]),
                        ("aw", self.p["plot_metrics_rate_hz"])) if on}
        for sid in list(self.subs):
            if sid not in lay.subject_ids:
                self.watch.forget(common.subject_accel_topic(sid))
            else:
                self.watch.seen(common.subject_accel_topic(sid), time.monotonic())
        self.layout = lay
        self._ready.arm(lay.layout_id)

    # ------------------------------------------------------------- blocks
    def _on_accel(self, sid: str, msg: Any) -> None:
        topic = common.subject_accel_topic(sid)
        self._awake()
        # one stream per graph run: a subject's output never changes stream (a new one needs a new rater)
        b = self.block_or_fail(msg, topic, sid, new_stream_after_s=math.inf)
        if b is None:
            return
        if self._ready.layout_id is not None and self.layout is not None:
            # the stream starts now: the others' silence counts from here, not from the layout
            for s in self.layout.subject_ids:
                self.watch.seen(common.subject_accel_topic(s), time.monotonic())
        self._ready.data()
        self.watch.seen(topic, time.monotonic())
        if self.bank is not None and self.bank.late(sid, b):
            self.report_dropped(Rejection(self.resolve_topic_name(topic), b.sequence, "late", (
                f"samples {b.first_sample_index}..{b.next_sample_index} were declared lost while {sid} was "
                f"silent for more than stale_s = {self.p['stale_s']:g} s"), sid, b.first_sample_index))
            return
        self.queues[sid].append(b)
        self.delivered[sid] = b.sequence
        self._arrived.setdefault(b.sequence, time.monotonic())
        try:
            self._rate_ready()
        except InputError as exc:
            self.fail(exc)

    def _awake(self) -> float:
        """Wall time now; notes a stall of this node itself (no callback for two timer periods).

        Silence is only counted while the rater was running: after its own process was
        descheduled, the subjects' blocks of that time still wait in its queues, unread.
        """
        now = time.monotonic()
        if now - self._awake_wall > 2 * self._tick_s:
            self._resumed_wall = now
        self._awake_wall = now
        return now

    def _check_stale(self) -> None:
        self._awake()
        if self.bank is None or self.layout is None or self.finished or self.final is not None:
            return
        try:
            self._rate_ready()
        except InputError as exc:
            self.fail(exc)

    def _rate_ready(self) -> None:
        from std_msgs.msg import String

        assert self.bank is not None and self.layout is not None
        sids = self.layout.subject_ids
        while True:
            heads = [self.queues[s][0] for s in sids if self.queues[s]]
            if not heads:
                return
            seq = min(h.sequence for h in heads)
            waiting = [s for s in sids if self.delivered.get(s, -1) < seq]
            now = time.monotonic()
            # a subject is waited for until it has been silent for stale_s since its last block *and*
            # since this block came from another subject (before the stream starts everyone is silent:
            # no reason to skip anyone) -- and since the rater itself last stalled (_awake); one
            # already declared absent is not waited for again
            absent = self.bank.missing()
            fresh = now - max(self._arrived.get(seq, now), self._resumed_wall) <= self.p["stale_s"]
            if any(s not in absent and (fresh or not self.watch.stale(common.subject_accel_topic(s), now))
                   for s in waiting):
                return  # someone has not delivered this block yet (and may still)
            like = next(h for h in heads if h.sequence == seq)
            for s in waiting:  # silent for stale_s: rated without, its span lost
                self.bank.absent(s, like)
                if s not in self._missing_reported:
                    self._missing_reported.add(s)
                    since = self.bank.missing().get(s, like.first_sample_index / like.sample_rate_hz)
                    self.get_logger().warning(f"{s}: no data for more than stale_s = {self.p['stale_s']:g} s; "
                                              f"rated without it from data time {since:.3f} s (lost)")
                    print(f"hems_vibration rater missing subject={s} since_s={since:.6g} block={seq}", flush=True)
            for s in sids:
                q = self.queues[s]
                if q and q[0].sequence == seq:
                    b = q.popleft()
                    lost_before = self.bank.raters[s].gaps.lost_samples
                    r = self.bank.feed(s, b)
                    lost = self.bank.raters[s].gaps.lost_samples
                    if lost > lost_before:
                        self.get_logger().warning(f"{s}: {lost - lost_before} samples lost before sample "
                                                  f"{b.first_sample_index}; excluded from exposure")
                        print(f"hems_vibration rater gap subject={s} samples={lost - lost_before} "
                              f"lost_s={r.metrics.lost_s:.6g} exposure_s={r.metrics.exposure_s:.6g}", flush=True)
                    self.last[s] = r
                    self._publish_plot(s, b)
                    self.pub_rating[s].publish(convert.rating_to_msg(r))
                    if s in self._missing_reported:
                        self._missing_reported.discard(s)
                        self.get_logger().info(f"{s}: data again from sample {b.first_sample_index}; "
                                               f"{r.metrics.lost_s:.3f} s lost in all")
                        print(f"hems_vibration rater resumed subject={s} block={seq} "
                              f"lost_s={r.metrics.lost_s:.6g}", flush=True)
            if self.plot_batch is not None:
                self.plot_batch.flush()  # this block's points of every subject, in one message
            for v in self.bank.pop_vi():
                self.pub_vi.publish(convert.vi_to_msg(v))
                self._publish_diagnostics(v.stamp_ns)  # once per second of data too, not only per wall second
            self._arrived = {k: t for k, t in self._arrived.items() if k > seq}
            self.pub_ack.publish(String(data=f"block {seq}"))
            if self.bank.ended:
                end = next(h for h in heads if h.sequence == seq)
                self._end.confirm(end.sequence, end.next_sample_index, self._finish)
                return

    def _publish_plot(self, sid: str, b: Block) -> None:
        """The plot points of subject ``sid``'s rated block ``b`` (a burst per block)."""
        assert self.bank is not None
        sr = self.bank.raters[sid]
        pa = axis_of(sr.channel)
        group = ((0, pa[1]),) if pa is not None else ((0, 2),)  # an axis-less channel: plotted as z
        pubs = self.pub_plot[sid]
        points = self.bank.pop_points(sid)
        if points and "running_rms" in pubs:
            stamps = [p.stamp_ns for p in points]
            pubs["running_rms"].publish(stamps, as_vectors(np.array([[p.running_rms] for p in points]), group),
                                        b.frame_id)
            pubs["aw"].publish(stamps, as_vectors(np.array([[p.aw] for p in points]), group), b.frame_id)
        if "accel" in pubs:
            held = self._decim.get(sid)
            if held is None or held[0] is not sr:
                held = self._decim[sid] = (sr, Decimator(decimation_factor(
                    b.sample_rate_hz, self.p["plot_rate_hz"], "rater plot_rate_hz"), 1))
            idx, y = held[1].feed(b.first_sample_index, b.channel(sr.channel))
            pubs["accel"].publish(sample_times_ns(b.stream_start_ns, idx, b.sample_rate_hz), as_vectors(y, group),
                                  b.frame_id)

    def _finish(self, complete: bool = True) -> None:
        """Final ratings and VI; ``complete``: the stream ended at the source's end (nodes.flow)."""
        assert self.bank is not None
        ratings = self.bank.final_ratings()
        for r in ratings:
            self.pub_rating[r.subject_id].publish(convert.rating_to_msg(r))
        fin = self.bank.final_vi()
        self.pub_vi.publish(convert.vi_to_msg(fin))
        self._publish_diagnostics(fin.stamp_ns)
        self.final = {"layout_id": fin.layout_id, "cost_id": fin.cost_id, "vi": fin.vi,
                      "subject_ids": list(fin.subject_ids), "aw": list(fin.aw), "missing": list(fin.missing),
                      "ratings": [r.as_dict() for r in ratings], "complete": complete}
        if self.print_final:
            print("hems_vibration rater final " + json.dumps(self.final), flush=True)
        if self.p["exit_on_end"]:
            # reliable delivery of the last messages (the vehicle waits for the last ack) before exiting
            common.flush_publishers([self.pub_ack, self.pub_vi, *self.pub_rating.values()])
            self.finished = True

    def _publish_diagnostics(self, stamp_ns: int | None = None) -> None:
        if self.bank is None:
            return
        st = []
        for sid, r in self.last.items():
            if sid not in self.bank.raters:
                continue
            lost = self.bank.raters[sid].gaps.lost_samples
            st.append(diagnostics.subject_status(sid, aw=r.metrics.aw, a8=r.a8, exposure_s=r.metrics.exposure_s,
                                                 role=r.role, location=r.location, comfort=r.comfort,
                                                 lost_samples=lost, lost_s=r.metrics.lost_s, vdv=r.metrics.vdv))
        if self.final is None:
            st += self.watch.statuses(time.monotonic())
        if self.layout is not None:
            st.append(diagnostics.vi_status(self.layout.layout_id, self.layout.subject_ids, self.bank.missing()))
        st += self.fault_statuses()
        t = stamp_ns if stamp_ns is not None else max((r.stamp_ns for r in self.last.values()), default=0)
        self.pub_diag.publish(diagnostics.to_diagnostic_array(st, t, self.get_fully_qualified_name()))


def main(args: list[str] | None = None) -> int:
    return common.single_node_main(RaterNode, args)


if __name__ == "__main__":
    sys.exit(main())
