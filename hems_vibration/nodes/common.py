"""Shared plumbing of the node shells: topics, QoS, block admission and ``main()``.

Every node's block topics are RELIABLE + KEEP_ALL (nothing is dropped from a
matched reader's queue). The acknowledgements on ``/hems/ack`` -- when the
source may start, fast pacing's flow control, a layout change applied at the
same block by every node -- and whose end a stream's end is, are
:mod:`hems_vibration.nodes.flow`.
"""

from __future__ import annotations

import functools
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from hems_vibration.block_gate import Admitted, BlockGate, Rejection
from hems_vibration.diagnostics import FaultLog, Status, to_diagnostic_array
from hems_vibration.errors import InputError
from hems_vibration.signal_block import Block

# Topic names are relative: resolved against the node's namespace, so a bare run gives
# ``/hems/vi`` and ``--ros-args -r __ns:=/heli1`` gives ``/heli1/hems/vi`` -- two aircraft share a
# domain, each graph in its own namespace. ``/diagnostics`` stays absolute (the ROS convention: one
# global topic for a diagnostic aggregator), its status names carry each node's fully qualified
# name. The clock is relative too: ``/clock`` in the root namespace (what every ROS tool expects),
# ``<ns>/clock`` under a namespace, so two replays never mix their data times; every node of ours
# maps its time source's ``/clock`` to it (:data:`CLOCK_REMAP`).
FLOOR = "hems/floor_accel"
HUB = "hems/hub_loads"
LAYOUT = "hems/active_layout"
RANKING = "hems/layout_ranking"
VI = "hems/vi"
ACK = "hems/ack"
CLOCK = "clock"
DIAGNOSTICS = "/diagnostics"
#: node-local remap rule: rclpy's time source subscribes the absolute ``/clock``; this rule makes it
#: the node's namespace's clock (the identity in the root namespace)
CLOCK_REMAP = ("--ros-args", "-r", "/clock:=clock")


def subject_accel_topic(subject_id: str) -> str:
    return f"hems/subjects/{subject_id}/accel"


def subject_rating_topic(subject_id: str) -> str:
    return f"hems/subjects/{subject_id}/rating"


def node_kwargs(kw: dict[str, Any]) -> dict[str, Any]:
    """``rclpy.node.Node`` keyword arguments of a graph node: ``kw`` plus :data:`CLOCK_REMAP`.

    The rule is node-local (``cli_args``), so it applies in one process per node and in the
    composed graph alike, after any global remapping (``__ns``) of the command line.
    """
    cli = list(kw.pop("cli_args", None) or [])
    return {**kw, "cli_args": [*cli, *CLOCK_REMAP]}


def wall_timer(node: Any, period_s: float, callback: Callable[[], Any], **kw: Any) -> Any:
    """A timer on the steady (wall) clock, whatever ``use_sim_time`` says.

    The graph's timers poll, repeat acknowledgements, pace real time and notice silence: wall
    time concepts. On the node's ROS clock with ``use_sim_time`` they would stand still until
    the first ``/clock`` -- which the source publishes only once these timers started it.
    """
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME), **kw)


# Plottable series (hems_vibration.plot_series): one geometry_msgs/Vector3Stamped per point,
# header.stamp = data time of the point's sample, x/y/z = the floor/subject axes (NaN: axis not
# measured/rated), so a Foxglove Plot panel or PlotJuggler plots ``.vector.z`` directly.
# Relative names (resolved in the node's namespace: /hems/... without one).
PLOT_SERIES = ("accel", "running_rms", "aw")
#: every series' points of one block in one hems_vibration_msgs/PlotPoints (nodes.plot_pub), which
#: the MCAP log writes out per point; the per-point topics go out only while somebody subscribes
PLOT_POINTS = "hems/plot_points"


def subject_plot_topic(subject_id: str, series: str) -> str:
    """``hems/subjects/<id>/plot/<series>`` (rater), Vector3Stamped, m/s^2.

    ``accel``: the rating-point acceleration (unweighted), anti-aliased and decimated to
    ``plot_rate_hz``; ``running_rms``: running rms of the weighted (x k) acceleration,
    exponential, tau = 1 s, at ``plot_metrics_rate_hz``; ``aw``: a_w of the exposure so far,
    at ``plot_metrics_rate_hz``.
    """
    if series not in PLOT_SERIES:
        raise ValueError(f"plot series {series!r} is not one of {', '.join(PLOT_SERIES)}")
    return f"hems/subjects/{subject_id}/plot/{series}"


def floor_plot_topic(point: str) -> str:
    """``hems/floor_plot/point_<point>`` (vehicle), Vector3Stamped, m/s^2.

    The floor acceleration at attachment point ``<point>`` (channels ``<point>.<axis>:acc``),
    anti-aliased and decimated to ``plot_rate_hz``. ``point_``: a name token must not start
    with a digit (points are named ``1L``, ``2R`` ...); other characters a topic cannot hold
    become ``_``.
    """
    import re

    return "hems/floor_plot/point_" + re.sub(r"[^A-Za-z0-9_]", "_", point)


def block_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def latched_qos() -> Any:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def flush_publishers(pubs: Sequence[Any], timeout_s: float = 5.0) -> None:
    """Wait until every matched reader acknowledged what ``pubs`` (reliable) published."""
    from rclpy.duration import Duration

    for p in pubs:
        try:
            p.wait_for_all_acked(Duration(seconds=timeout_s))
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass


def ready_line(name: str) -> None:
    """The readiness handshake the tests and tools wait for."""
    print(f"hems_vibration {name} ready", flush=True)


# wall seconds of silence after which another stream may replace the one a subject follows (a
# restarted vehicle); shorter would let a rogue publisher take over during a pause of the source
NEW_STREAM_AFTER_S = 5.0


#: the environment variable that makes every graph process print, as it stops spinning, where the
#: CPU of its spin loop went (:class:`CallbackClock`, :func:`_spin`): ``1`` on, unset or ``0`` off
CPU_REPORT_ENV = "HEMS_VIBRATION_CPU_REPORT"


def cpu_report_on() -> bool:
    """Whether :data:`CPU_REPORT_ENV` asks for the CPU report (``1``; unset or ``0``: no; else InputError)."""
    value = os.environ.get(CPU_REPORT_ENV, "0")
    if value not in ("0", "1"):
        raise InputError(f"environment variable {CPU_REPORT_ENV} = {value!r}: must be '0' or '1'")
    return value == "1"


class CallbackClock:
    """Thread CPU time (s) spent inside the callbacks it wrapped: the node's own work.

    Of the spinning thread's CPU, the rest is the executor's (waiting, taking and
    deserialising messages, dispatching). Wrapping costs two ``time.thread_time``
    calls per callback (about 1 us); it is done only while :data:`CPU_REPORT_ENV` is on.
    """

    def __init__(self) -> None:
        self.cpu_s = 0.0
        self.calls = 0

    def wrap(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        """``callback`` timed; its signature kept (rclpy passes MessageInfo by the callback's arity)."""
        @functools.wraps(callback)
        def timed(*args: Any, **kw: Any) -> Any:
            t0 = time.thread_time()
            try:
                return callback(*args, **kw)
            finally:
                self.cpu_s += time.thread_time() - t0
                self.calls += 1

        return timed


class GraphNodeMixin:
    """``finished``: the node's work is done (finite stream); ``exit_code``: 0 or the error's code.

    Received blocks go through :meth:`block_or_fail`: one
    :class:`~hems_vibration.block_gate.BlockGate` per input topic (and subject)
    admits valid blocks of one stream in order; a rejected block is dropped,
    counted and reported (log, a ``hems_vibration <node> dropped ...`` line, the
    ``<node fqn>: faults`` status on ``/diagnostics``, republished every second
    once there is something to report) -- or, with ``bad_block_policy: fail``,
    ends the node (exit 2) as before.
    """

    finished: bool = False
    exit_code: int = 0
    print_final: bool = True  # the JSON "final" line (process handshake); the composed graph prints a table
    # True: the node publishes fault_statuses() with its own periodic /diagnostics (the rater)
    publishes_own_diagnostics: bool = False
    _gates: dict[tuple[str, str], BlockGate] | None = None
    _faults: FaultLog | None = None
    _fault_timer: Any = None
    _data_ns: int = 0  # data time of the latest admitted block (stamp of the fault reports)
    _resolved: dict[str, str] | None = None  # topic -> its resolved name (_resolved_topic)
    callback_clock: CallbackClock | None = None  # the CPU of this node's callbacks, with CPU_REPORT_ENV on

    # ------------------------------------------------------------- callbacks, timed on demand
    def metered(self, callback: Callable[..., Any]) -> Callable[..., Any]:
        """``callback`` timed by the node's :class:`CallbackClock` while :data:`CPU_REPORT_ENV` is on, else itself."""
        if not cpu_report_on():
            return callback
        if self.callback_clock is None:
            self.callback_clock = CallbackClock()
        return self.callback_clock.wrap(callback)

    def create_subscription(self, msg_type: Any, topic: str, callback: Callable[..., Any],
                            *args: Any, **kw: Any) -> Any:
        return super().create_subscription(msg_type, topic, self.metered(callback), *args, **kw)  # type: ignore[misc]

    def create_timer(self, timer_period_sec: float, callback: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        return super().create_timer(timer_period_sec, self.metered(callback), *args, **kw)  # type: ignore[misc]

    def fail(self, exc: BaseException, code: int = 2) -> None:
        """Report a fatal input error once and stop the node's work."""
        self.get_logger().error(str(exc))  # type: ignore[attr-defined]
        print(f"hems_vibration {self.get_name()} error: {exc}", file=sys.stderr, flush=True)  # type: ignore
        self.exit_code = code
        self.finished = True

    # ------------------------------------------------------------- block admission
    def block_or_fail(self, msg: Any, topic: str | None = None, subject: str = "",
                      new_stream_after_s: float = NEW_STREAM_AFTER_S) -> Block | None:
        """The admitted Block of ``msg`` received on ``topic``; None for a finished node or a rejected block.

        ``topic`` None: the node's only SignalBlock subscription. ``subject``: whose
        data the topic carries (reported). ``new_stream_after_s``: see
        :class:`~hems_vibration.block_gate.BlockGate` (fixed when the gate is created).
        """
        a = self.admit_block(msg, topic, subject, new_stream_after_s)
        return None if a is None else a.block

    def admit_block(self, msg: Any, topic: str | None = None, subject: str = "",
                    new_stream_after_s: float = NEW_STREAM_AFTER_S) -> Admitted | None:
        """As :meth:`block_or_fail`, with whether the block starts a new stream (the node reports it)."""
        if self.finished:
            return None
        # reported by its resolved name (``/heli1/hems/floor_accel``): which aircraft's data it was
        topic = self._resolved_topic(topic) if topic else self._block_topic()
        if self._gates is None:
            self._gates = {}
        gate = self._gates.get((topic, subject))
        if gate is None:
            gate = self._gates[(topic, subject)] = BlockGate(topic, subject, new_stream_after_s)
            self._fault_log()  # a node without a /diagnostics publisher of its own makes it at the latest here
        res = gate.admit(msg, time.monotonic())
        if isinstance(res, Rejection):
            self._rejected(res)
            return None
        self._data_ns = max(self._data_ns, res.block.end_ns)
        if res.new_stream:
            self.get_logger().warning(  # type: ignore[attr-defined]
                f"{topic}{f' ({subject})' if subject else ''}: a new stream starts at block {res.block.sequence} "
                f"(sample {res.block.first_sample_index}, stream start {res.block.stream_start_ns} ns)")
        return res

    def _resolved_topic(self, topic: str) -> str:
        """``topic`` resolved in the node's namespace and remappings, which never change once it exists
        (asking rclpy for every block was 1.7 % of the composed graph's CPU)."""
        if self._resolved is None:
            self._resolved = {}
        name = self._resolved.get(topic)
        if name is None:
            name = self._resolved[topic] = self.resolve_topic_name(topic)  # type: ignore[attr-defined]
        return name

    def _block_topic(self) -> str:
        from hems_vibration_msgs.msg import SignalBlock

        # raw subscriptions are a recorder's (the advisor hosts the MCAP logger), not the node's input
        topics = {s.topic_name for s in self.subscriptions  # type: ignore[attr-defined]
                  if s.msg_type is SignalBlock and not getattr(s, "raw", False)}
        return topics.pop() if len(topics) == 1 else "?"

    def _fault_log(self) -> FaultLog:
        if self._faults is None:
            from diagnostic_msgs.msg import DiagnosticArray

            self._faults = FaultLog(self.get_name())  # type: ignore[attr-defined]
            if getattr(self, "pub_diag", None) is None:
                self.pub_diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS, 10)  # type: ignore
        return self._faults

    def fault_statuses(self) -> list[Status]:
        """``faults`` once a block was dropped (for a node's own diagnostics publication)."""
        log = self._faults
        return [log.status()] if log is not None and log.dropped else []

    def _rejected(self, rej: Rejection) -> None:
        if getattr(self, "p", {}).get("bad_block_policy", "drop") == "fail":
            self.fail(InputError(f"{rej.describe()} (bad_block_policy: fail)"))
            return
        self.report_dropped(rej)

    def report_dropped(self, rej: Rejection) -> None:
        """Count, log, print and publish a dropped block (whatever the policy: the caller decided)."""
        log = self._fault_log()
        log.record(rej)
        name = self.get_name()  # type: ignore[attr-defined]
        self.get_logger().warning(f"dropped {rej.describe()}; treated as a gap")  # type: ignore[attr-defined]
        print(f"hems_vibration {name} dropped topic={rej.topic} sequence={rej.sequence} rule={rej.rule} "
              f"subject={rej.subject}", flush=True)
        self._publish_faults()
        if self._fault_timer is None and not self.publishes_own_diagnostics:
            # republished: a reader that matched after the rejection still learns of it
            self._fault_timer = wall_timer(self, 1.0, self._publish_faults)

    def _publish_faults(self) -> None:
        st = self.fault_statuses()
        if st:
            self.pub_diag.publish(to_diagnostic_array(st, self._data_ns,  # type: ignore[attr-defined]
                                                      self.get_fully_qualified_name()))  # type: ignore


@contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """SIGINT/SIGTERM set the yielded Event instead of raising; handlers restored on exit.

    Use with ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)`` and a
    loop that spins with a timeout until the Event is set (see :func:`run_nodes` for
    why rclpy's own handlers are not good enough). Outside the main thread the
    caller owns the signals and the Event is never set by one.
    """
    stop = threading.Event()
    previous: dict[int, Any] = {}
    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, lambda _s, _f: stop.set())
    except ValueError:
        pass  # not the main thread
    try:
        yield stop
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


def run_nodes(make: Callable[[], Sequence[Any]], args: Sequence[str] | None = None,
              multithreaded: bool = False, until_finished: Callable[[Sequence[Any]], bool] | None = None,
              epilogue: Callable[[int], int] | None = None, exit_deadline_s: float | None = None) -> int:
    """rclpy context, create nodes, spin until SIGINT/SIGTERM or finished; clean exit.

    Returns the worst exit code of the nodes (2 for bad input at start-up); 0 after
    SIGINT or SIGTERM. The shutdown is ours, not rclpy's (as in
    :func:`hems_vibration.nodes.graph_logger.main`): rclpy's signal handlers shut the
    context down while the executor may be rebuilding its wait set (it then raises
    "context is not valid" instead of ``ExternalShutdownException``: exit 1 about a
    third of the time), and for SIGINT they chain to Python's KeyboardInterrupt, which
    lands at an arbitrary bytecode -- possibly inside the MCAP logger's ``close()``,
    leaving the log ``.partial``. So the handlers only set an Event; the loop sees it
    within one ``spin_once`` timeout and closes resources (logger first) in order.
    ``multithreaded``: a MultiThreadedExecutor (rclpy Jazzy's polls busily; no node
    of the graph needs it any more).

    ``epilogue(code) -> code``: what the caller does with the closed nodes (results, the
    fate of a failed run's log) before the middleware teardown, which returns the exit
    code. ``exit_deadline_s``: only for a process's own entry point -- from then on the
    process exits with that code within this many s, however the DDS teardown blocks
    (:mod:`hems_vibration.nodes.teardown`). Not armed when an exception propagates.
    """
    # handlers before rclpy.init: a signal during start-up also ends the run cleanly
    with stop_on_signals() as stop:
        return _run_nodes(make, args, multithreaded, until_finished, stop, epilogue, exit_deadline_s)


def _run_nodes(make: Callable[[], Sequence[Any]], args: Sequence[str] | None, multithreaded: bool,
               until_finished: Callable[[Sequence[Any]], bool] | None, stop: threading.Event,
               epilogue: Callable[[int], int] | None, exit_deadline_s: float | None) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Any] = []
    code = 0
    returned = False   # the body ran to its end (no exception on the way out)
    try:
        try:
            ex = make_executor(multithreaded)
            nodes = list(make())
        except InputError as exc:
            print(f"hems_vibration: error: {exc}", file=sys.stderr, flush=True)
            code = 2
        else:
            code = _spin(ex, nodes, until_finished, stop)
        returned = True
    finally:
        for n in nodes:
            close = getattr(n, "close", None)
            if close is not None:
                try:
                    close()
                except Exception as exc:  # noqa: BLE001 - report, keep closing the others
                    print(f"hems_vibration: closing {n.get_name()}: {exc}", file=sys.stderr, flush=True)
        if returned:
            if epilogue is not None:
                code = epilogue(code)
            if exit_deadline_s is not None:
                from hems_vibration.nodes.teardown import exit_by_deadline

                exit_by_deadline(code, exit_deadline_s)
        for n in nodes:
            try:
                n.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown()
    return code


#: how often a spinning process asks whether its context is still up and its nodes are done (s)
SPIN_CHECK_S = 0.01


def _spin(ex: Any, nodes: Sequence[Any], until_finished: Callable[[Sequence[Any]], bool] | None,
          stop: threading.Event) -> int:
    """Spin ``nodes`` on ``ex`` until a signal, the end of the context or ``until_finished``; the worst exit code."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy

    for n in nodes:
        ex.add_node(n)
    report = cpu_report_on()
    since = (time.thread_time(), time.process_time())
    asked = threading.Event()
    if report and threading.current_thread() is threading.main_thread():
        # a report on demand, for a measurement window of the caller's (bench/graph_realtime.py);
        # before the ready line, so a caller that waited for it may signal at once
        signal.signal(signal.SIGUSR1, lambda _sig, _frame: asked.set())
    for n in nodes:
        if hasattr(n, "announce"):
            n.announce()
    done = until_finished or (lambda ns: all(getattr(x, "finished", False) for x in ns))
    check_at = 0.0
    try:
        while not stop.is_set():
            # the EventsExecutor returns after every event (some 800 a second in a graph at 50 ms
            # blocks): asking the context and the nodes each time was 6 % of the composed graph's
            # CPU (py-spy), so they are asked every SPIN_CHECK_S; the stop event, set by a signal or
            # another thread, every time
            now = time.monotonic()
            if now >= check_at:
                if not rclpy.ok() or done(nodes):
                    break
                check_at = now + SPIN_CHECK_S
            try:
                ex.spin_once(timeout_sec=0.1)
            except _rclpy.RCLError:
                if rclpy.ok():
                    raise
                break  # shut down since the last check (the wait-set executors fail on that context)
            if asked.is_set():
                asked.clear()
                print_cpu_report(nodes, since)
        if report:
            print_cpu_report(nodes, since)
        if not stop.is_set():
            # finished: messages already acknowledged to a reader of this process (e.g. the
            # latched ranking to the MCAP logger) may still wait in its queue -- take them
            drain_until = time.monotonic() + 0.25
            while rclpy.ok() and time.monotonic() < drain_until:
                ex.spin_once(timeout_sec=0.05)
    except ExternalShutdownException:
        pass  # someone else shut the context down (rclpy.shutdown() from a callback)
    return max((int(getattr(n, "exit_code", 0)) for n in nodes), default=0)


def print_cpu_report(nodes: Sequence[Any], since: tuple[float, float]) -> None:
    """The ``hems_vibration cpu`` line: where the CPU of a process's spin loop went, s since it began.

    ``since``: ``(time.thread_time(), time.process_time())`` as the loop began. ``spin_s``: CPU
    of the spinning thread; ``callbacks_s``: of that, inside the nodes' callbacks;
    ``executor_s``: the rest; ``other_threads_s``: every other thread of the process (the
    middleware's, a node's worker). Printed when the loop ends and on SIGUSR1; cumulative, so
    two lines give a window.
    """
    spin_s, process_s = time.thread_time() - since[0], time.process_time() - since[1]
    clocks = [c for c in (getattr(n, "callback_clock", None) for n in nodes) if c is not None]
    cb_s = sum(c.cpu_s for c in clocks)
    names = ",".join(n.get_name() for n in nodes)
    print(f"hems_vibration cpu nodes={names} spin_s={spin_s:.4f} callbacks_s={cb_s:.4f} "
          f"executor_s={spin_s - cb_s:.4f} other_threads_s={process_s - spin_s:.4f} "
          f"callbacks={sum(c.calls for c in clocks)}", flush=True)


def make_executor(multithreaded: bool = False) -> Any:
    """The executor of the graph's nodes: rclpy's EventsExecutor (``multithreaded``: its MultiThreadedExecutor).

    rclpy's wait-set executors rebuild the wait set of every subscription, timer and QoS
    event handler at each wake-up, in Python; with a message per wake-up that was most of
    a node's CPU (py-spy of the one-process-per-node graph at 50 ms blocks: 2/3 of the
    layout advisor's samples in ``wait_for_ready_callbacks``). The EventsExecutor (rclpy's
    ``experimental``, C++) is called back per event instead (bench/graph_realtime.py: the
    vehicle 0.110 -> 0.062 cores, each subject 0.031 -> 0.020, the rater 0.21 -> 0.16).
    It supports no guard conditions and passes no MessageInfo (a callback taking one fails
    with a SystemError): none of the nodes uses either.

    The environment variable :data:`EXECUTOR_ENV` = ``single`` gives rclpy's
    SingleThreadedExecutor instead (``events``, the default): for comparing the two (the
    bench's ``--executor``) and as a way back should the experimental one misbehave.
    """
    import os

    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    if multithreaded:
        return MultiThreadedExecutor()
    kind = os.environ.get(EXECUTOR_ENV, "events")
    if kind == "single":
        return SingleThreadedExecutor()
    if kind != "events":
        raise InputError(f"environment variable {EXECUTOR_ENV} = {kind!r}: must be 'events' or 'single'")
    from rclpy.experimental.events_executor import EventsExecutor

    return EventsExecutor()


#: the environment variable that chooses the nodes' executor (:func:`make_executor`)
EXECUTOR_ENV = "HEMS_VIBRATION_EXECUTOR"


def single_node_main(node_cls: Callable[..., Any], args: Sequence[str] | None = None) -> int:
    """``main()`` of a node executable: one node, exit code of the node.

    ``args`` None: the process's own entry point (``sys.argv``), whose DDS teardown gets a
    deadline (:mod:`hems_vibration.nodes.teardown`); explicit ``args`` (a caller in-process) do not.
    """
    return run_nodes(lambda: [node_cls()], args, exit_deadline_s=process_deadline_s(args))


def process_deadline_s(args: Sequence[str] | None) -> float | None:
    """The teardown deadline for a ``main(args)``: armed only for the process entry point (``args`` None)."""
    from hems_vibration.nodes.teardown import TEARDOWN_DEADLINE_S

    return TEARDOWN_DEADLINE_S if args is None else None
