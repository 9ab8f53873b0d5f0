"""Shared plumbing of the node shells: topics, QoS, the ack protocol and ``main()``.

Flow control (fast replay): every node's block topics are RELIABLE + KEEP_ALL
(nothing is dropped from a matched reader's queue), and the vehicle keeps at
most ``max_in_flight`` blocks ahead of the rater's acknowledgements on
``/hems/ack`` (``std_msgs/String``): ``"block <sequence>"`` when the rater has
rated that floor block for every subject, ``"layout <layout_id> <who>"`` when a
node has switched to an effective layout (the vehicle drains the graph and
waits for those before it publishes blocks of a new layout, so every node
applies a layout change at the same block).
"""

from __future__ import annotations

import signal
import sys
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from hems_vibration.errors import InputError
from hems_vibration.signal_block import Block, from_msg

FLOOR = "/hems/floor_accel"
HUB = "/hems/hub_loads"
LAYOUT = "/hems/active_layout"
RANKING = "/hems/layout_ranking"
VI = "/hems/vi"
ACK = "/hems/ack"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"


def subject_accel_topic(subject_id: str) -> str:
    return f"/hems/subjects/{subject_id}/accel"


def subject_rating_topic(subject_id: str) -> str:
    return f"/hems/subjects/{subject_id}/rating"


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


class GraphNodeMixin:
    """``finished``: the node's work is done (finite stream); ``exit_code``: 0 or the error's code."""

    finished: bool = False
    exit_code: int = 0
    print_final: bool = True  # the JSON "final" line (process handshake); the composed graph prints a table

    def fail(self, exc: BaseException, code: int = 2) -> None:
        """Report a fatal input error once and stop the node's work."""
        self.get_logger().error(str(exc))  # type: ignore[attr-defined]
        print(f"hems_vibration {self.get_name()} error: {exc}", file=sys.stderr, flush=True)  # type: ignore
        self.exit_code = code
        self.finished = True

    def block_or_fail(self, msg: Any) -> Block | None:
        """The SignalBlock of ``msg``; None (after :meth:`fail`) for a finished node or a malformed block."""
        if self.finished:
            return None
        try:
            return from_msg(msg)
        except InputError as exc:
            self.fail(exc)
            return None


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
              multithreaded: bool = False, until_finished: Callable[[Sequence[Any]], bool] | None = None) -> int:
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
    """
    # handlers before rclpy.init: a signal during start-up also ends the run cleanly
    with stop_on_signals() as stop:
        return _run_nodes(make, args, multithreaded, until_finished, stop)


def _run_nodes(make: Callable[[], Sequence[Any]], args: Sequence[str] | None, multithreaded: bool,
               until_finished: Callable[[Sequence[Any]], bool] | None, stop: threading.Event) -> int:
    import time

    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=list(args) if args is not None else None, signal_handler_options=SignalHandlerOptions.NO)
    nodes: list[Any] = []
    code = 0
    try:
        try:
            nodes = list(make())
        except InputError as exc:
            print(f"hems_vibration: error: {exc}", file=sys.stderr, flush=True)
            return 2
        ex = MultiThreadedExecutor() if multithreaded else SingleThreadedExecutor()
        for n in nodes:
            ex.add_node(n)
        for n in nodes:
            if hasattr(n, "announce"):
                n.announce()
        done = until_finished or (lambda ns: all(getattr(x, "finished", False) for x in ns))
        try:
            while not stop.is_set() and rclpy.ok() and not done(nodes):
                ex.spin_once(timeout_sec=0.1)
            if not stop.is_set():
                # finished: messages already acknowledged to a reader of this process (e.g. the
                # latched ranking to the MCAP logger) may still wait in its queue -- take them
                drain_until = time.monotonic() + 0.25
                while rclpy.ok() and time.monotonic() < drain_until:
                    ex.spin_once(timeout_sec=0.05)
        except ExternalShutdownException:
            pass  # someone else shut the context down (rclpy.shutdown() from a callback)
        code = max((int(getattr(n, "exit_code", 0)) for n in nodes), default=0)
    finally:
        for n in nodes:
            close = getattr(n, "close", None)
            if close is not None:
                try:
                    close()
                except Exception as exc:  # noqa: BLE001 - report, keep closing the others
                    print(f"hems_vibration: closing {n.get_name()}: {exc}", file=sys.stderr, flush=True)
        for n in nodes:
            try:
                n.destroy_node()
            except Exception:  # noqa: BLE001
                pass
        rclpy.try_shutdown()
    return code


def single_node_main(node_cls: Callable[..., Any], args: Sequence[str] | None = None) -> int:
    """``main()`` of a node executable: one node, exit code of the node."""
    return run_nodes(lambda: [node_cls()], args)
