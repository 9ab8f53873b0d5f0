"""``hems-vibration replay BAG``: the offline twin of the node graph (no DDS).

Reads strut elongations (``strut_bag``) or floor accelerations (``floor_bag``)
from a rosbag2 bag and computes the same per-subject ratings, VI and layout
ranking as the live graph, with a progress bar on stderr. ``--config`` takes
the graph's ROS params file (``config/nodes/*.yaml``); options override it.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

HELP = "rate a recorded bag offline exactly as the live node graph does (ratings, VI, ranking)"


def add_config_arguments(parser: argparse.ArgumentParser) -> None:
    """Options shared with ``hems-vibration graph``."""
    parser.add_argument("--config", type=Path, default=None,
                        help="ROS params file of the graph (default: the shipped config/nodes/demo.yaml)")
    parser.add_argument("--models", default=None, help="models spec: demo, demo_modified, module:function, file.py:function")
    parser.add_argument("--layout-id", default=None, help="initial layout among the candidates")
    parser.add_argument("--source", choices=("model", "strut_bag", "floor_bag"), default=None)
    parser.add_argument("--topic", default=None, help="topic in the bag")
    parser.add_argument("--block-s", type=float, default=None, help="block length, s of data")
    parser.add_argument("--cost-id", default=None, help="cost matrix (equal, patient, two_crew, equipment)")
    parser.add_argument("--vehicle-family", default=None, metavar="SPEC",
                        help="scheduled vehicle (strut_bag): 'demo' (the demo family), a demo-family .yaml or a "
                             "parametric .npz; the ROM follows the bag's flight-condition channels "
                             "(flight.gross_weight, flight.airspeed, rotor.speed); '' = the fixed vehicle")
    parser.add_argument("--json", type=Path, default=None,
                        help="write the results as JSON (atomically; its directory must exist; never onto an input)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="rosbag2 bag: a directory (MCAP or sqlite3 storage) or a single .mcap file")
    add_config_arguments(parser)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--processes", type=int, choices=(1, 2, 3), default=3,
                        help="3 (default): the bag is read and converted in a second process and the layouts "
                             "ranked in a third, beside the rest of the chain; 2: only the bag aside; 1: all in "
                             "one process (the same numbers in every case)")


def default_config() -> Path:
    """The shipped params file (never one in the current directory); InputError when it cannot be found."""
    from hems_vibration.graph_core.config import default_params_file

    return default_params_file()


def config_from_args(args: argparse.Namespace, bag: Path | None) -> Any:
    from hems_vibration import pipeline as pl

    from hems_vibration.nodes.params import check_params_file

    path = args.config if args.config is not None else default_config()
    if path is not None:
        check_params_file(path)  # a misspelt key would otherwise configure nothing, silently
    cfg = pl.config_from_params_file(path) if path is not None else pl.GraphConfig()
    over: dict[str, Any] = {}
    for opt, field in (("models", "models"), ("layout_id", "layout_id"), ("source", "source"),
                       ("topic", "bag_topic"), ("block_s", "block_s"), ("cost_id", "cost_id"),
                       ("vehicle_family", "vehicle_family")):
        v = getattr(args, opt, None)
        if v is not None:
            over[field] = v
    if bag is not None:
        over["bag_path"] = str(bag)
        if over.get("source", cfg.source) == "model":
            over["source"] = "strut_bag"
    return pl.config_from_mapping({**{k: getattr(cfg, k) for k in pl.SCALAR_FIELDS}, **over},
                                  str(path) if path else "options")


def check_run_paths(args: argparse.Namespace, cfg: Any, bag: Path | None,
                    record_dir: Path | None = None) -> None:
    """Refuse outputs onto inputs (the bag, the params file) before anything is read or written."""
    from hems_vibration.commands.outputs import check_dir_output, check_file_output, check_outputs

    path = args.config if args.config is not None else default_config()
    bags = [bag] if bag is not None else ([cfg.bag_path] if cfg.source != "model" and cfg.bag_path else [])
    check_outputs({"BAG": bags, "--config": path}, {"--json": args.json, "--record-dir": record_dir})
    if args.json is not None:
        check_file_output(args.json, "--json")
    if record_dir is not None:
        check_dir_output(record_dir, "--record-dir", create=True)


def write_json_atomic(path: Path, data: Any) -> None:
    """Write ``data`` as JSON via a temporary file, so a failed run never leaves a partial file."""
    from hems_vibration.commands.outputs import write_text

    write_text(path, json.dumps(data, indent=2) + "\n", "--json")


def format_results(ratings: list[dict], vi: dict, ranking: list[dict] | None) -> str:
    lines = [f"{'subject':<10} {'role':<9} {'location':<8} {'W':<5} {'aw m/s2':>9} {'A(8)':>8} "
             f"{'VDV':>8} {'MTVV':>8} {'exp s':>7} {'lost s':>7}  comfort"]
    for r in ratings:
        lines.append(f"{r['subject_id']:<10} {r['role']:<9} {r['location']:<8} {r['weighting']:<5} {r['aw']:9.4f} "
                     f"{'-' if r['a8'] is None else format(r['a8'], '.4f'):>8} {r['vdv']:8.4f} {r['mtvv']:8.4f} {r['exposure_s']:7.1f} "
                     f"{r.get('lost_s', 0.0):7.3f}  {r['comfort']}")
    lines.append(f"VI ({vi['cost_id']}) of layout {vi['layout_id']}: {vi['vi']:.6g} (m/s^2)^2")
    if ranking:
        lines.append(f"{'rank':<5} {'layout':<8} {'VI':>12} {'normalised':>11}")
        for i, s in enumerate(ranking, 1):
            lines.append(f"{i:<5} {s['layout_id']:<8} {s['vi']:12.6g} {s['vi_normalized']:11.4f}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from hems_vibration import pipeline as pl

    cfg = config_from_args(args, args.bag)
    check_run_paths(args, cfg, args.bag)
    res = pl.replay(args.bag, cfg, progress=not args.no_progress, processes=args.processes)
    d = res.as_dict()
    ratings = [r.as_dict() for r in res.ratings]
    vi = {"layout_id": res.final_vi.layout_id, "cost_id": res.final_vi.cost_id, "vi": res.final_vi.vi,
          "subject_ids": list(res.final_vi.subject_ids), "aw": list(res.final_vi.aw)}
    table = format_results(ratings, vi, d["ranking"])
    if args.json is not None:  # the file first: a failed write leaves no result on screen either
        write_json_atomic(args.json, {"final_vi": vi, "ratings": ratings, "ranking": d["ranking"],
                                      "vi_history": d["vi_history"],
                                      # estimates before these data times are marked, not mixed in silently
                                      **{k: d[k] for k in ("hub_settled_s", "hub_unsettled_s", "advisor_settled_s")},
                                      **({"vehicle_updates": d["vehicle_updates"]} if "vehicle_updates" in d else {})})
    if res.vehicle_updates:
        last = res.vehicle_updates[-1]
        table += (f"\nvehicle family {cfg.vehicle_family}: {len(res.vehicle_updates)} model update(s), the last at "
                  f"{last[0]:.3f} s: " + ", ".join(f"{k} = {v:g}" for k, v in last[1].items()))
    print(table)
    return 0
