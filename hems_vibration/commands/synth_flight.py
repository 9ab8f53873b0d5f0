"""``hems-vibration synth-flight``: synthetic strut-elongation (and floor-acceleration) bags."""

from __future__ import annotations

import argparse

import numpy as np

HELP = ("write a SYNTHETIC flight-test bag of strut elongations (topic /hems/strut_elongation, plus "
        "rotor.speed) and optionally floor accelerations, for a documented hover/transition/cruise profile")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("-o", "--output", required=True, help="strut-elongation bag directory to create")
    parser.add_argument("--accel-bag", help="also write the floor accelerations to this bag (/hems/floor_accel)")
    parser.add_argument("--profile", help="flight profile YAML (default config/vehicle/synthetic_flight.yaml)")
    parser.add_argument("--config", help="vehicle YAML (default config/vehicle/demo_helicopter.yaml)")
    parser.add_argument("--sample-rate", type=float, default=1000.0, help="Hz (default 1000)")
    parser.add_argument("--duration", type=float, help="s (default: the profile's length)")
    parser.add_argument("--block-s", type=float, default=0.1, help="block length in s (default 0.1)")
    parser.add_argument("--start-ns", type=int, default=None,
                        help="data time of the first sample, ns since the Unix epoch (default "
                             "1577836800000000000 = 2020-01-01T00:00:00Z, the bags' documented epoch)")
    parser.add_argument("--axes", default="z", help="floor acceleration axes, e.g. z or xyz (default z)")
    parser.add_argument("--points", help="comma-separated attachment points for accelerations (default all)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")


def run(args: argparse.Namespace) -> int:
    from hems_vibration.errors import InputError
    from hems_vibration.vehicle.synthetic import load_profile, synthesize, write_flight_bags

    if not (args.sample_rate > 0 and np.isfinite(args.sample_rate)):
        raise InputError(f"--sample-rate must be > 0, got {args.sample_rate}")
    if any(a not in "xyz" for a in args.axes) or not args.axes:
        raise InputError(f"--axes must be letters of xyz, got {args.axes!r}")
    from hems_vibration.bagio import DEFAULT_EPOCH_NS, utc_text

    start_ns = DEFAULT_EPOCH_NS if args.start_ns is None else args.start_ns
    if start_ns < 0:
        raise InputError(f"--start-ns must be >= 0 ns, got {start_ns}")
    from pathlib import Path

    from hems_vibration.commands.outputs import check_outputs

    check_outputs({"--profile": args.profile, "--config": args.config}, {"-o": args.output, "--accel-bag": args.accel_bag})
    for opt, out in (("-o", args.output), ("--accel-bag", args.accel_bag)):
        if out is not None and not Path(out).parent.is_dir():
            raise InputError(f"{opt} {out}: directory {Path(out).parent} does not exist (create it first)")
    prof = load_profile(args.profile)
    pts = [p.strip() for p in args.points.split(",")] if args.points else None
    fl = synthesize(prof, args.sample_rate, args.duration, args.config, accel_points=pts, accel_axes=args.axes)
    counts = write_flight_bags(fl, args.output, args.accel_bag, block_s=args.block_s,
                               stream_start_ns=start_ns, storage=args.storage)
    n = fl.struts_m.shape[0]
    for path, blocks in counts.items():
        print(f"wrote {path}: {blocks} blocks, {n} samples at {fl.sample_rate_hz:g} Hz ({n / fl.sample_rate_hz:g} s), "
              f"start {utc_text(start_ns)}")
    print(f"profile {prof.name}: " + ", ".join(f"{s.name} {s.duration_s:g} s" for s in prof.segments)
          + f"; rotor speed {fl.speed_ratio.min():.3f}..{fl.speed_ratio.max():.3f} x nominal (SYNTHETIC data)")
    return 0
