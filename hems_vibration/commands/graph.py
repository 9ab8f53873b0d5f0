"""``hems-vibration graph``: the whole node graph in one process (composition).

Vehicle, one subject node per subject of the candidate layouts, rater and
layout advisor share one rclpy context and one executor (the
advisor ranks in a worker thread of its own, so the MCAP logger is never
blocked; SIGINT/SIGTERM end it cleanly with a complete log, see
:func:`hems_vibration.nodes.common.run_nodes`). Configuration: the ROS params file of the
graph (``--config``, default ``config/nodes/demo.yaml``) plus options. With a
finite source it ends after the final ratings, VI and ranking, and prints them.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from hems_vibration.commands.replay import (add_config_arguments, check_run_paths, config_from_args,
                                            default_config, format_results, write_json_atomic)

HELP = "run the whole ROS 2 node graph in one process (vehicle, subjects, rater, layout advisor, MCAP log)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--bag", type=Path, default=None, help="replay this bag (strut_bag unless --source)")
    add_config_arguments(parser)
    parser.add_argument("--pacing", choices=("fast", "realtime"), default=None)
    parser.add_argument("--rate-factor", type=float, default=None, help="realtime pacing: data s per wall s")
    parser.add_argument("--duration", type=float, default=None, help="model source: s of data (0 = endless)")
    parser.add_argument("--record-dir", type=Path, default=None,
                        help="write the MCAP log of every topic into a new folder here (created if missing)")
    parser.add_argument("--log-level", choices=("debug", "info", "warn", "error"), default="info",
                        help="ROS log level of the nodes (warn: only problems and the result)")
    parser.add_argument("--live-view", nargs="?", type=int, const=8765, default=None, metavar="PORT",
                        help="also serve the graph's topics to Foxglove on ws://127.0.0.1:PORT (default 8765; "
                             "0 = a free port, printed)")
    parser.add_argument("--namespace", default=None, metavar="NS",
                        help="run the graph under this ROS namespace (e.g. /heli1: topics /heli1/hems/..., "
                             "clock /heli1/clock, the log holds only that namespace's topics)")
    parser.add_argument("--use-sim-time", action="store_true",
                        help="every node's ROS clock follows the replay's clock topic (data time)")


def run(args: argparse.Namespace) -> int:
    from hems_vibration import pipeline as pl

    namespace = namespace_arg(args.namespace) if args.namespace is not None else None  # before any file is read
    cfg = config_from_args(args, args.bag)
    if args.duration is not None:
        cfg = pl.config_from_mapping({**{k: getattr(cfg, k) for k in pl.SCALAR_FIELDS}, "duration_s": args.duration})
    check_run_paths(args, cfg, args.bag, args.record_dir)
    pl.check_source(cfg)
    if args.use_sim_time and cfg.source == "model":
        from hems_vibration.errors import InputError

        # only a replay has a clock to follow: the nodes' ROS clocks would stand at 0
        raise InputError("--use-sim-time: the model source publishes no clock (only a bag replay does: "
                         "source strut_bag or floor_bag)")
    models = pl.load_models(cfg.models)
    from hems_vibration.graph_core.config import graph_nodes

    # the node set the launch file starts too (one definition)
    subject_ids = [n.subject_id for n in graph_nodes(cfg, models) if n.role == "subject"]
    path = args.config if args.config is not None else default_config()
    ros_args = ["--ros-args", "--log-level", args.log_level]
    if namespace is not None:
        ros_args += ["-r", f"__ns:={namespace}"]
    if path is not None:
        ros_args += ["--params-file", str(path)]

    from rclpy.parameter import Parameter

    from hems_vibration.nodes import common
    from hems_vibration.nodes.teardown import TEARDOWN_DEADLINE_S
    from hems_vibration.nodes.layout_advisor import LayoutAdvisorNode
    from hems_vibration.nodes.rater import RaterNode
    from hems_vibration.nodes.subject import SubjectNode
    from hems_vibration.nodes.vehicle import VehicleNode

    graph = [Parameter(k, value=getattr(cfg, k)) for k in pl.SCALAR_FIELDS]
    if args.use_sim_time:
        graph.append(Parameter("use_sim_time", value=True))
    veh = list(graph) + [Parameter("exit_on_end", value=True)]
    if args.pacing is not None:
        veh.append(Parameter("pacing", value=args.pacing))
    if args.rate_factor is not None:
        veh.append(Parameter("rate_factor", value=float(args.rate_factor)))
    adv = list(graph)
    if args.record_dir is not None:
        adv.append(Parameter("record_dir", value=str(args.record_dir)))
        veh.append(Parameter("wait_for_recorder", value=True))
    nodes: dict[str, Any] = {}

    def make() -> list[Any]:
        live = []
        if args.live_view is not None:  # first: a port in use fails before any log file exists
            from hems_vibration.nodes.live_view import LiveViewNode

            live = [LiveViewNode(parameter_overrides=[Parameter("port", value=int(args.live_view))])]
        # the vehicle first: a bad source fails before any log file exists
        nodes["vehicle"] = VehicleNode(parameter_overrides=veh)
        nodes["advisor"] = LayoutAdvisorNode(parameter_overrides=adv)
        nodes["rater"] = RaterNode(parameter_overrides=graph)
        subs = [SubjectNode(subject_id=s, parameter_overrides=graph) for s in subject_ids]
        nodes["rater"].print_final = nodes["advisor"].print_final = nodes["vehicle"].print_final = False
        return [nodes["advisor"], nodes["rater"], *subs, nodes["vehicle"], *live]

    def done(ns: Any) -> bool:
        if any(getattr(n, "exit_code", 0) for n in ns):
            return True
        return (nodes["vehicle"].finished and nodes["rater"].final is not None
                and nodes["advisor"].final is not None and nodes["advisor"].log_settled)

    print(f"hems-vibration graph: source {cfg.source}"
          + (f" ({cfg.bag_path})" if cfg.source != "model" else f" ({cfg.duration_s:g} s of data)")
          + f", {len(subject_ids)} subjects, models {cfg.models}", flush=True)
    try:
        # the results are reported (epilogue) before the DDS teardown, which may be cut short
        return common.run_nodes(make, ros_args, until_finished=done,
                                epilogue=lambda code: _report(args, cfg, nodes, code),
                                exit_deadline_s=TEARDOWN_DEADLINE_S if getattr(args, "process_entry", False) else None)
    except BaseException:
        # an unexpected error (or Ctrl-C before our handlers): the closed log must not look complete
        for bad in _mark_incomplete(nodes.get("advisor")):
            print(f"MCAP log of the failed run kept as {bad}", file=sys.stderr)
        raise


def _report(args: argparse.Namespace, cfg: Any, nodes: dict[str, Any], code: int) -> int:
    """Final ratings, VI, ranking and log paths of a finished run, printed (and ``--json``); the exit code."""
    rater, advisor, vehicle = nodes.get("rater"), nodes.get("advisor"), nodes.get("vehicle")
    complete: bool | None = None
    if code == 0 and rater is not None and rater.final is not None:
        fin = rater.final
        ranking = advisor.final["ranking"] if advisor is not None and advisor.final else None
        # complete: the source reached its end and every node ended there (nodes.flow)
        complete = bool(vehicle is not None and vehicle.complete and fin.get("complete", True)
                        and (advisor is None or advisor.final is None or advisor.final.get("complete", True)))
        print(format_results(fin["ratings"], fin, ranking))
        if not complete:
            vf = vehicle.final if vehicle is not None else None
            print("INCOMPLETE: the stream ended before the end of the source"
                  + (f" (an end_of_stream not from the source at block {vf['foreign_end']['sequence']}; "
                     f"ended at block {vf['blocks'] - 1})" if vf and vf.get("foreign_end") else
                     " (stopped before the source's end)")
                  + ": these results cover only part of it")
        if vehicle is not None and vehicle.unacked:
            print(f"flow control: {len(vehicle.unacked)} block(s) never acknowledged by the rater "
                  f"({vehicle.ack_timeouts} acknowledgement timeout(s))")
        if advisor is not None and advisor.final:
            a = advisor.final
            now = a.get("measured_running_vi")
            print(f"active layout {a['active_layout']}: measured VI {a['measured_vi']:.6g} over the whole exposure, "
                  + (f"{now:.6g} at the end (running rms, tau 1 s)" if now is not None else "")
                  + (f"; predicted {a['predicted_vi']:.6g} for the latest Nb/rev hub-force estimate"
                     if a["predicted_vi"] is not None else "; no prediction (no hub-force estimate settled)"))
        if args.json is not None:
            write_json_atomic(args.json, {"final_vi": {k: fin[k] for k in ("layout_id", "cost_id", "vi",
                                                                          "subject_ids", "aw")},
                                          "ratings": fin["ratings"], "ranking": ranking,
                                          "advisor": advisor.final if advisor else None,
                                          "complete": complete,
                                          "vehicle": vehicle.final if vehicle is not None else None})
    stopped = code == 0 and (rater is None or rater.final is None)
    result = (0 if cfg.source == "model" and cfg.duration_s == 0 else 1) if stopped else code
    if result == 0 and complete is False:
        result = 1  # results written, marked incomplete: the run did not cover the source
    if advisor is not None and advisor.logger is not None:
        for bad in _mark_incomplete(advisor) if result != 0 else ():
            print(f"MCAP log of the failed run kept as {bad}")
        for b in advisor.logger.bag_paths if result == 0 else ():
            print(f"MCAP log: {b}\n  open it in Foxglove: Open local file -> {next(b.glob('*.mcap'), b)}"
                  f"\n  (or: ros2 bag info {b})")
    if stopped:
        print("hems-vibration graph: stopped before the end of the stream (no final ratings)")
    return result


def namespace_arg(text: str) -> str:
    """``--namespace`` as an absolute ROS namespace (``heli1`` -> ``/heli1``); InputError if invalid."""
    from rclpy.exceptions import InvalidNamespaceException
    from rclpy.validate_namespace import validate_namespace

    from hems_vibration.errors import InputError

    ns = text if text.startswith("/") else "/" + text
    try:
        validate_namespace(ns)
    except InvalidNamespaceException as exc:
        raise InputError(f"--namespace {text!r} is not a ROS namespace: {str(exc).splitlines()[0]}") from None
    return ns


def _mark_incomplete(advisor: Any) -> list[Path]:
    """The failed run's MCAP log renamed ``<bag>.incomplete`` (none without a log)."""
    logger = getattr(advisor, "logger", None)
    return logger.mark_incomplete() if logger is not None else []
