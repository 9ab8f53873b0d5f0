"""``hems-vibration rank``: rank the cabin layouts of a study on every plant and cost matrix."""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

from hems_vibration.commands.outputs import atomic_file, atomic_files_in, check_file_output, check_outputs
from hems_vibration.errors import InputError

HELP = "rank cabin layouts (rule-based enumeration, coupled harmonic rating, VI per cost matrix)"

#: the demo study inside the package's share directory (source tree or install)
DEFAULT_STUDY = "config/cabin/demo_cabin.yaml"


def default_study() -> Path:
    """The shipped demo study (never one in the current directory); InputError saying where it looked."""
    from hems_vibration.resources import data_path

    try:
        return data_path(DEFAULT_STUDY)
    except (FileNotFoundError, InputError) as exc:
        raise InputError(f"no --config given and the shipped study {DEFAULT_STUDY} was not found ({exc}); "
                         "pass --config FILE") from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", default=None,
                        help=f"study file: cabin, rules, vehicle plants, conditions, costs (default: the shipped "
                             f"{DEFAULT_STUDY})")
    parser.add_argument("--plants", help="comma-separated plant ids (default: all)")
    parser.add_argument("--conditions", help="comma-separated flight condition ids (default: all)")
    parser.add_argument("--missions", help="comma-separated mission ids, or 'none' (default: all the study's "
                        "missions; each needs all its conditions)")
    parser.add_argument("--costs", help="comma-separated cost ids (default: all)")
    parser.add_argument("--baseline", help="normalising layout of the nominal plant, e.g. L3 (default: from the file)")
    parser.add_argument("--phase-samples", type=int, help="sampled hub-load phase sets (default: from the file)")
    parser.add_argument("--top", type=int, default=20, help="rows per table (default: %(default)s; 0 = all)")
    parser.add_argument("--json", metavar="FILE", help="write the full result as JSON (its directory must exist)")
    parser.add_argument("--csv", metavar="FILE", help="write one row per plant x condition x cost x layout "
                        "(its directory must exist)")
    parser.add_argument("--png-dir", metavar="DIR", help="write the four figures there (created if missing)")
    parser.add_argument("--executor", choices=("serial", "process", "dask"), default="process",
                        help="how chunks are evaluated (default: %(default)s; one-chunk runs stay in-process)")
    parser.add_argument("--workers", type=int, help="worker processes / Dask threads")
    parser.add_argument("--scheduler", metavar="ADDRESS", help="Dask scheduler address (implies --executor dask)")
    parser.add_argument("--chunk-size", type=int, default=16384, help="layouts per task (default: %(default)s)")
    parser.add_argument("--quiet", action="store_true", help="no tables, no progress line")


def _select(items, ids: str | None, attr: str, what: str):
    if not ids:
        return tuple(items)
    want = [s.strip() for s in ids.split(",") if s.strip()]
    have = {getattr(x, attr): x for x in items}
    for w in want:
        if w not in have:
            raise InputError(f"--{what}: unknown id {w!r} (known: {', '.join(have)})")
    return tuple(have[w] for w in want)


def run(args: argparse.Namespace) -> int:
    from hems_vibration.layouts.executor import open_executor
    from hems_vibration.layouts.report import report_blocks, write_csv, write_json
    from hems_vibration.tables import print_blocks
    from hems_vibration.layouts.study import load_study, run_study

    t0 = time.perf_counter()
    cfg = Path(args.config) if args.config is not None else default_study()
    if not cfg.is_file():
        raise InputError(f"--config: study file {str(cfg)!r} does not exist")
    if args.chunk_size < 1:
        raise InputError(f"--chunk-size must be >= 1, got {args.chunk_size}")
    if args.phase_samples is not None and args.phase_samples < 0:
        raise InputError(f"--phase-samples must be >= 0, got {args.phase_samples}")
    from hems_vibration.layouts.figures import FIGURE_FILES

    if args.png_dir and Path(args.png_dir).exists() and not Path(args.png_dir).is_dir():
        raise InputError(f"--png-dir {args.png_dir}: exists and is not a directory")
    png_files = [Path(args.png_dir) / f for f in FIGURE_FILES.values()] if args.png_dir else None
    check_outputs({"--config": cfg}, {"--json": args.json, "--csv": args.csv, "--png-dir": png_files})
    for opt in ("json", "csv"):
        if getattr(args, opt):
            check_file_output(getattr(args, opt), f"--{opt}")
    study = load_study(cfg)
    plants = _select(study.plants, args.plants, "plant_id", "plants")
    if args.plants and plants[0] is not study.plants[0]:
        plants = (study.plants[0],) + tuple(p for p in plants if p is not study.plants[0])
    conditions = _select(study.conditions, args.conditions, "condition_id", "conditions")
    missions = () if args.missions is not None and args.missions.strip() == "none" else _select(
        study.missions, args.missions, "mission_id", "missions")
    have = {c.condition_id for c in conditions}
    for m in missions:
        lost = [c for c in m.condition_ids if c not in have]
        if lost:
            raise InputError(f"--conditions: mission {m.mission_id!r} needs condition {lost[0]!r}; select it too, "
                             "or pass --missions none")
    changes = {
        "plants": plants,
        "conditions": conditions,
        "costs": _select(study.costs, args.costs, "cost_id", "costs"),
        "missions": missions,
    }
    if args.baseline:
        changes["baseline"] = study.layouts.index(int(args.baseline) if args.baseline.isdigit() else args.baseline)
    study = dataclasses.replace(study, **changes)
    with open_executor(args.executor, args.workers, args.scheduler) as ex:
        result = run_study(study, ex, chunk_size=args.chunk_size, phase_samples=args.phase_samples,
                           progress=not args.quiet)
    # files first, each complete or not at all; then the tables (nothing printed for a failed run)
    written = []
    if args.json:
        with atomic_file(args.json, "--json") as tmp:
            write_json(result, tmp)
        written.append(args.json)
    if args.csv:
        with atomic_file(args.csv, "--csv") as tmp:
            write_csv(result, tmp)
        written.append(args.csv)
    if args.png_dir:
        from hems_vibration.layouts.figures import write_figures

        with atomic_files_in(args.png_dir, "--png-dir", create=True) as stage:
            names = [p.name for p in write_figures(result, stage).values()]
        written.extend(Path(args.png_dir) / n for n in names)
    if not args.quiet:
        # tables fit the terminal (COLUMNS or 100 when not a TTY): wide ones are split, never wrapped
        print_blocks(report_blocks(result, top=args.top or None))
    for p in written:
        print(f"wrote {p}", file=sys.stderr if args.quiet else sys.stdout)
    if not args.quiet:
        missions = f" (+ {len(study.missions)} missions)" if study.missions else ""
        print(f"ranked {len(study.layouts)} layouts x {len(study.plants)} plants x {len(study.conditions)} "
              f"conditions{missions} x {len(study.costs)} costs in {time.perf_counter() - t0:.1f} s")
    return 0
