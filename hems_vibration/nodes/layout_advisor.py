"""layout_advisor node: hub-force estimate -> candidate ranking; MCAP log of the graph (thin shell).

Estimates the Nb/rev hub-force phasors over ``advisor_window_s`` of data from
``/hems/hub_loads`` (``floor_bag`` mode: from ``/hems/floor_accel`` by least
squares through the coupled model of the active layout), ranks the candidate
layouts (:func:`hems_vibration.pipeline.rank_layouts`), re-ranks when the estimate
(made every ``rank_period_s`` of data) moves by more than ``rerank_threshold`` — dropping
stale rankings, counted, when it falls behind the stream —, publishes ``/hems/layout_ranking``
(transient local) and logs the measured VI of the active layout (``/hems/vi``)
against its prediction. With ``record_dir`` set it hosts the
:class:`~hems_vibration.nodes.graph_logger.GraphLogger`.

The advisor core (estimate, ~1 s of dense solves per ranking) runs in one worker
thread, fed in block order; its results are applied in the same order by the
executor thread: the worker hands each finished job to the executor as a task
(``executor.create_task``, thread-safe in rclpy's executors, the EventsExecutor
included, which supports no guard conditions). So the logger's callbacks are
never blocked by ranking and a single-threaded executor suffices (rclpy Jazzy's
MultiThreadedExecutor polls busily: 0.46 core instead of 0.11 for this node).
All use of ``self.advisor`` happens in the worker.
"""

from __future__ import annotations

import json
import sys
from collections import deque
from collections.abc import Callable
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

from rclpy.node import Node

from hems_vibration import pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.nodes import common, convert, flow, params


class LayoutAdvisorNode(common.GraphNodeMixin, Node):
    def __init__(self, name: str = "layout_advisor", **kw: Any) -> None:
        super().__init__(name, **common.node_kwargs(kw))
        # the /diagnostics publisher now, not at the first block: made there, a reader had not matched
        # it yet when a short run's rejections were reported, and the run ended before the republish
        self._fault_log()
        self.cfg, self.p = params.read_config(self, "layout_advisor")
        self.models = pl.load_models(self.cfg.models)
        self.layout = self.cfg.initial_layout(self.models)
        self.advisor = pl.Advisor.from_config(self.cfg, self.models, self.layout)
        from hems_vibration_msgs.msg import CabinLayout, LayoutRanking, SignalBlock, VibrationIndex

        # the advisor core's worker; results applied in submission order (see module doc)
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="layout_advisor")
        self._pending: deque[tuple[Future, Callable[[Any], None]]] = deque()
        # bounded work: blocks handed to the worker / started by it (one writer each), and the
        # decided rankings the worker holds back while newer blocks wait (worker-only state)
        self._blocks_in, self._blocks_started = 0, 0
        self._held: list[Any] = []
        self._closing = False
        self.pub_rank = self.create_publisher(LayoutRanking, common.RANKING, common.latched_qos())
        topic = common.FLOOR if self.cfg.source == "floor_bag" else common.HUB
        self._block_sub = self.create_subscription(SignalBlock, topic, self._on_block, common.block_qos())
        self.create_subscription(VibrationIndex, common.VI, self._on_vi, common.block_qos())
        self.create_subscription(CabinLayout, common.LAYOUT, self._on_layout, common.latched_qos())
        self.logger = None
        if self.p["record_dir"]:
            from hems_vibration.nodes.graph_logger import GraphLogger

            # the log is this aircraft's: the topics of the node's namespace only (every topic in the
            # root namespace), so graphs under /heli1 and /heli2 in one domain log apart
            self.logger = GraphLogger(self, self.p["record_dir"], split_bytes=self.p["split_bytes"] or None,
                                      split_seconds=self.p["split_seconds"] or None,
                                      namespace=self.get_namespace())
        from std_msgs.msg import String

        self.pub_ack = self.create_publisher(String, common.ACK, common.block_qos())
        self._ack_layout: str | None = None
        # "layout <id> advisor 0" once our input is matched (the vehicle waits for it), preceded by
        # "record <id>" when we host the log, so the vehicle waits for the log too (nodes.flow)
        self._ready = flow.ReadyAck(self, "advisor", self.pub_ack, lambda: [],
                                    lambda: self._block_sub.get_publisher_count() > 0, min_matched=0,
                                    before=lambda lid: [f"record {lid}"] if self.logger is not None else [])
        if self.logger is not None:
            self._ack_timer = common.wall_timer(self, 0.1, self._ack_recorder)
        self._rating_subs: dict[str, Any] = {}
        self.running: dict[str, float] = {}
        self.measured: float | None = None
        self.predicted: float | None = None
        self.stream_ended = False
        self.stream_complete: bool | None = None  # the end reached is the source's complete one (nodes.flow)
        self._end = flow.StreamEndWatch(self)
        self._ack_sent = 0.0  # wall time of the latest recorder ack (repeated until the log has data)
        self._floor_at_layout = 0  # floor blocks the log held when the latest layout took effect
        self._vi_wait_over = False  # an early end: stopped waiting for a VI up to our end
        self._vi_count = 0
        self._end_sequence = -1
        self.log_settled = self.logger is None  # the log holds the whole stream (or we gave up waiting)
        self.vi_latest_ns = -1  # data stamp of the latest /hems/vi
        self.end_ns = 0
        self.final: dict[str, Any] | None = None

    def announce(self) -> None:
        common.ready_line("layout_advisor")

    def _on_layout(self, msg: Any) -> None:
        if convert.is_effective(msg):
            try:
                self.layout = convert.layout_from_msg(msg)
            except InputError as exc:
                self.get_logger().error(str(exc))
                return
            self._ack_layout = self.layout.layout_id
            self._ready.arm(self.layout.layout_id)
            if self.logger is not None:
                self._floor_at_layout = self.logger.counts.get(self.resolve_topic_name(common.FLOOR), 0)
                self._ack_sent = 0.0
                self._ack_timer.reset()
            self._follow_ratings()
            lay = self.layout
            self._submit(lambda: self.advisor.predicted_vi(lay), lambda v: setattr(self, "predicted", v))

    # ------------------------------------------------------------- worker
    def _submit(self, job: Callable[[], Any], apply: Callable[[Any], None]) -> None:
        """Run ``job`` in the worker; ``apply(result)`` later in the executor thread, in submission order."""
        fut = self._worker.submit(job)
        self._pending.append((fut, apply))
        fut.add_done_callback(self._wake_from_worker)

    def _apply_results(self) -> None:
        while self._pending and self._pending[0][0].done():
            fut, apply = self._pending.popleft()
            try:
                result = fut.result()
            except InputError as exc:
                self.fail(exc)
                continue
            apply(result)

    def _follow_ratings(self) -> None:
        from hems_vibration_msgs.msg import SubjectRating

        for sid in self.layout.subject_ids:
            if sid not in self._rating_subs:
                self._rating_subs[sid] = self.create_subscription(
                    SubjectRating, common.subject_rating_topic(sid),
                    lambda m, s=sid: self.running.__setitem__(s, float(m.running_rms)), common.block_qos())

    def measured_running_vi(self) -> float | None:
        """VI of the active layout from the subjects' latest running rms (tau = 1 s): the *current*
        vibration, comparable with the prediction for the latest hub-force estimate."""
        if not all(s in self.running for s in self.layout.subject_ids):
            return None
        c = pl.cost_vector(self.layout, self.cfg.cost)
        return float(sum(ci * self.running[s] ** 2 for ci, s in zip(c, self.layout.subject_ids)))

    def recorder_topics(self) -> set[str]:
        """Topics (resolved names, as the log keys them) the log must hold before the stream starts
        (nothing published is missed)."""
        t = {common.FLOOR, common.VI, common.LAYOUT}
        if self.cfg.source != "floor_bag":
            t.add(common.HUB)
        if self.cfg.source != "model":
            t.add(common.CLOCK)
        for sid in self.layout.subject_ids:
            t |= {common.subject_accel_topic(sid), common.subject_rating_topic(sid)}
        return {self.resolve_topic_name(x) for x in t}

    def _ack_recorder(self) -> None:
        """``layout <id> recorder`` once the log subscribed every stream topic, matched with its
        publishers (the writers check their side, see nodes.flow); repeated until the log has a
        floor block, as the ack itself may be published before the vehicle's reader is matched."""
        import time

        if self._ack_layout is None or self.logger is None:
            return
        if self.logger.counts.get(self.resolve_topic_name(common.FLOOR), 0) > self._floor_at_layout:
            self._ack_layout = None
            self._ack_timer.cancel()  # the stream flows; until the next layout
            return
        now = time.monotonic()
        if now - self._ack_sent < flow.REPEAT_S:
            return
        topics = self.recorder_topics()
        matched = all(self.logger.matched_publishers(t) > 0 for t in topics)
        if not matched:
            # the stream waits for the log: look for its topics at this timer's pace, not only at the
            # log's discovery period (0.5 s: a composed graph's start-up waited 0.34 s for it)
            self.logger.discover()
            matched = all(self.logger.matched_publishers(t) > 0 for t in topics)
        if matched:
            from std_msgs.msg import String

            self.pub_ack.publish(String(data=f"layout {self._ack_layout} recorder"))
            self._ack_sent = now

    def _on_block(self, msg: Any) -> None:
        b = self.block_or_fail(msg)
        if b is None:
            return
        lay = self.layout
        self._blocks_in += 1
        self._submit(lambda: self._advise(b, lay), lambda res: self._ranked(b, *res))

    def _advise(self, b: Any, lay: Any) -> tuple[list[Any], float | None, int]:
        """Worker: the estimate and decisions for block ``b`` (always, in order), then the rankings.

        Bounded work: when newer blocks already wait for the worker, it has fallen behind
        the stream, so a decided ranking is stale once a newer one is decided; only the
        newest is held and ranked when the worker catches up (the others are dropped and
        counted). The decisions do not depend on that, so the last ranking of a stream is
        the offline twin's.
        """
        self._blocks_started += 1
        self._held += self.advisor.update(b, lay)
        dropped = 0
        while len(self._held) > 1 and self._blocks_in > self._blocks_started:
            self.advisor.drop(self._held.pop(0))
            dropped += 1
        if self._blocks_in > self._blocks_started:
            return [], None, dropped
        rankings = [self.advisor.rank(r) for r in self._held]
        self._held = []
        return rankings, (self.advisor.predicted_vi(lay) if rankings else None), dropped

    def _ranked(self, b: Any, rankings: list[Any], predicted: float | None, dropped: int) -> None:
        """Executor thread: the advisor's results for block ``b`` (in block order)."""
        if dropped:
            self.get_logger().warning(f"advisor behind the stream at {b.end_ns / 1e9:.3f} s: {dropped} stale "
                                      f"ranking(s) dropped ({self.advisor.stats.dropped} in all)")
        for ranking in rankings:
            self.pub_rank.publish(convert.ranking_to_msg(ranking, ranking.stamp_ns))
            self.predicted = predicted
            best = ranking.layouts[0]
            now = self.measured_running_vi()
            self.get_logger().info(f"ranking at {ranking.stamp_ns / 1e9:.3f} s: best {best.layout_id} "
                                   f"(VI {best.vi:.4g}, normalised {best.vi_normalized:.3f}); active "
                                   f"{self.layout.layout_id} predicted VI {self.predicted:.4g}, measured now "
                                   + (f"{now:.4g}" if now is not None else "n/a"))
        if b.end_of_stream:
            self.stream_ended = True
            self.end_ns = b.end_ns
            self._end_sequence = b.sequence
            self._end.confirm(b.sequence, b.next_sample_index, self._stream_end_confirmed)

    def _stream_end_confirmed(self, complete: bool) -> None:
        self.stream_complete = complete
        if not complete:
            # ended elsewhere: the rater's last VI may stop short of our end; wait for it a little only
            self._vi_wait = common.wall_timer(self, flow.END_CONFIRM_S, self._stop_waiting_for_vi)
        self._maybe_finish()

    def _stop_waiting_for_vi(self) -> None:
        self._vi_wait.cancel()
        self._vi_wait_over = True
        self._maybe_finish()

    def _on_vi(self, msg: Any) -> None:
        self.measured = float(msg.vi)
        self._ready.data()  # the stream flows (our own input may be busy in the worker)
        self._vi_count += 1
        # the final VI may arrive before the worker is through the end-of-stream block: keep its stamp
        self.vi_latest_ns = max(self.vi_latest_ns, convert.stamp_ns(msg.header))
        self._maybe_finish()

    def _maybe_finish(self) -> None:
        if self.final is not None or not (self.stream_ended and self.stream_complete is not None
                                          and (self.vi_latest_ns >= self.end_ns or self._vi_wait_over)):
            return
        r = self.advisor.ranking
        self.final = {
            "active_layout": self.layout.layout_id, "complete": self.stream_complete,
            "measured_vi": self.measured,
            "measured_running_vi": self.measured_running_vi(), "predicted_vi": self.predicted,
            "advisor_settled_s": self.advisor.settled_s,
            "rankings_made": self.advisor.stats.ranked, "rankings_dropped": self.advisor.stats.dropped,
            "hub_phasors_n": None if self.advisor.ranked_for is None else
            [[float(abs(z)), float(__import__("numpy").angle(z))] for z in self.advisor.ranked_for],
            "ranking": None if r is None else [
                {"layout_id": s.layout_id, "vi": s.vi, "vi_normalized": s.vi_normalized,
                 "locations": dict(zip(s.subject_ids, s.locations))} for s in r.layouts]}
        self.get_logger().info(f"active layout {self.layout.layout_id}: measured VI {self.measured} over the "
                               f"exposure, {self.final['measured_running_vi']} now (running rms) vs predicted "
                               f"{self.predicted} for the latest hub-force estimate")
        if self.print_final:
            print("hems_vibration layout_advisor final " + json.dumps(self.final), flush=True)
        common.flush_publishers([self.pub_rank])
        if self.logger is not None:
            import time

            # the log's subscriptions may still have the stream's last messages on their way
            self._log_wait_t0 = time.monotonic()
            self._log_timer = common.wall_timer(self, 0.05, self._log_drained)
        elif self.p["exit_on_end"]:
            self.finished = True

    def _log_short(self) -> dict[str, tuple[int, int]]:
        """Stream topics the log holds fewer messages of than were published: topic -> (held, published).

        Published counts as this node saw the stream: one message per source block (the
        end's sequence + 1) on the floor, hub and ``/clock`` topics and each subject's
        output, one more rating per subject (the final one), every VI received, the
        source's end.
        """
        assert self.logger is not None
        n = self._end_sequence + 1  # the source numbers its blocks from 0
        name = self.resolve_topic_name
        want = {t: n for t in self.recorder_topics() if t not in (name(common.VI), name(common.LAYOUT))}
        for sid in self.layout.subject_ids:
            want[name(common.subject_rating_topic(sid))] = n + 1
        want[name(common.VI)] = self._vi_count
        want[name(flow.STREAM_END)] = 1
        counts = self.logger.counts
        return {t: (counts.get(t, 0), k) for t, k in want.items() if counts.get(t, 0) < k}

    def _log_drained(self) -> None:
        import time

        short = self._log_short()
        waited = time.monotonic() - self._log_wait_t0
        if short and waited < flow.LOG_DRAIN_S:
            return
        self._log_timer.cancel()
        if short:  # e.g. a subject dropped blocks, or joined the cabin at a layout change
            self.get_logger().warning(f"closing the log after {waited:.1f} s with fewer messages than published on "
                                      + ", ".join(f"{t} ({a} of {b})" for t, (a, b) in sorted(short.items())))
        self.log_settled = True
        if self.p["exit_on_end"]:
            self.finished = True

    def _wake_from_worker(self, _fut: Future) -> None:
        """Worker thread, a job done: hand its application to the executor -- unless the node is closing.

        A ranking still running at shutdown finishes after the node (and its executor) is
        gone; an exception from here would be printed as a traceback by concurrent.futures
        at every such clean shutdown.
        """
        ex = self.executor
        if self._closing or ex is None:
            return
        try:
            ex.create_task(self.metered(self._apply_results))
        except Exception:  # noqa: BLE001 - shut down between the check and the call: nothing to apply
            pass

    def close(self) -> None:
        self._closing = True  # no more wake-ups from the worker (see _wake_from_worker)
        # the logger first: a ranking still running must not delay a complete log
        self._worker.shutdown(wait=False, cancel_futures=True)
        if self.logger is not None:
            bags = self.logger.close()
            for b in bags or []:
                print(f"hems_vibration layout_advisor recorded {b}", flush=True)


def main(args: list[str] | None = None) -> int:
    made: list[LayoutAdvisorNode] = []

    def make() -> list[LayoutAdvisorNode]:
        made.append(LayoutAdvisorNode())
        return made

    def mark_failed() -> None:
        # a failed run's log is closed readable, but must not look complete
        for n in made:
            for bad in n.logger.mark_incomplete() if n.logger is not None else ():
                print(f"hems_vibration layout_advisor log of the failed run kept as {bad}", file=sys.stderr,
                      flush=True)

    def epilogue(code: int) -> int:
        if code != 0:
            mark_failed()
        return code

    try:
        return common.run_nodes(make, args, epilogue=epilogue, exit_deadline_s=common.process_deadline_s(args))
    except BaseException:
        mark_failed()
        raise


if __name__ == "__main__":
    sys.exit(main())
