"""``hems-vibration monitor``: live tables of VI, per-subject ratings, diagnostics and ranking.

On a terminal the screen is redrawn in place (ANSI home + clear) every
``--period`` s, at the terminal's width (read at every redraw: a resized pane
is followed), in colour; with ``--no-tty`` (or when stdout is not a terminal)
each refresh is printed as plain text after a ``==== monitor`` separator line,
``COLUMNS`` (default 100) wide. Every value shows its age; an input silent for
longer than ``--stale-after`` s (default: a few of its own arrival periods, see
:mod:`hems_vibration.nodes.monitor`) is marked STALE. ``--namespace`` follows a
graph started under a namespace. ``--once`` waits for the first VI message (at
most ``--timeout`` s), prints one screen and exits (exit 1 if none arrived).
SIGINT / SIGTERM end it cleanly (exit 0). Uses the environment's
``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE``.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time

from hems_vibration.errors import InputError

HELP = "show the live vibration index, subject ratings, diagnostics and layout ranking of a running graph"

ANSI_HOME_CLEAR = "\x1b[H\x1b[J"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--period", type=float, default=1.0, help="refresh period, s (default 1)")
    parser.add_argument("--no-tty", action="store_true", help="plain periodic print instead of redrawing")
    parser.add_argument("--once", action="store_true", help="print one screen after the first VI and exit")
    parser.add_argument("--timeout", type=float, default=None,
                        help="with --once: wait at most this long for a VI (default 10 s); "
                             "otherwise: exit after this many seconds (default: run until Ctrl-C)")
    parser.add_argument("--stale-after", type=float, default=None, metavar="S",
                        help="mark an input STALE after S s without data (default: 3 of its own arrival "
                             "periods -- a few block periods for a rating -- and at least 1 s)")
    parser.add_argument("--namespace", default="/", metavar="NS",
                        help="namespace of the graph (as given to 'graph --namespace'; default /)")


def run(args: argparse.Namespace) -> int:
    if not args.period > 0:
        raise InputError(f"monitor --period must be > 0 s, got {args.period}")
    if args.timeout is not None and not args.timeout > 0:
        raise InputError(f"monitor --timeout must be > 0 s, got {args.timeout}")
    if args.stale_after is not None and not args.stale_after > 0:
        raise InputError(f"monitor --stale-after must be > 0 s, got {args.stale_after}")
    from hems_vibration.nodes.common import stop_on_signals

    # our handlers, not rclpy's: see hems_vibration.nodes.common.run_nodes for the races
    with stop_on_signals() as stop:
        return _monitor(args, stop)


def _monitor(args: argparse.Namespace, stop: threading.Event) -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    from hems_vibration import tables
    from hems_vibration.nodes.monitor import Monitor, render

    tty = sys.stdout.isatty() and not args.no_tty
    timeout = args.timeout if args.timeout is not None else (10.0 if args.once else None)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = rclpy.create_node("hems_monitor", namespace=args.namespace)
        except Exception as exc:  # noqa: BLE001 - rclpy's InvalidNamespaceException and kin
            raise InputError(f"monitor --namespace {args.namespace!r}: {exc}") from None
        mon = Monitor(node, stale_after_s=args.stale_after)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        start = time.monotonic()
        next_draw = start

        def screen() -> str:
            return render(mon.state, time.time(), width=tables.output_width(sys.stdout), color=tty)

        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if args.once:
                if mon.state.vi is not None:
                    # a moment for the ratings/diagnostics of the same second to arrive as well
                    end = now + min(args.period, 0.5)
                    while time.monotonic() < end:
                        executor.spin_once(timeout_sec=0.05)
                    print(screen(), flush=True)
                    return 0
                if now - start > timeout:
                    print(f"monitor: no message on {node.resolve_topic_name('hems/vi')} within {timeout:g} s",
                          file=sys.stderr)
                    return 1
                continue
            if now >= next_draw:
                text = screen()
                sys.stdout.write((ANSI_HOME_CLEAR if tty else "==== monitor\n") + text + "\n")
                sys.stdout.flush()
                next_draw = now + args.period
            if timeout is not None and now - start > timeout:
                return 0
        if tty:
            sys.stdout.write("\n")
        return 0
    except (KeyboardInterrupt, ExternalShutdownException):
        if tty:
            sys.stdout.write("\n")
        return 0
    except InputError:
        raise
    except Exception:
        # a signal shut the context down while the executor was building its wait set:
        # rclpy raises RCLError instead of ExternalShutdownException; still a clean stop
        if rclpy.ok():
            raise
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
