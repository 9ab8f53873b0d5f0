"""``hems-vibration import``: flight-test CSV / .mat / HDF5 -> SignalBlock bag (MCAP)."""

from __future__ import annotations

import argparse

from hems_vibration.vehicle.flight_test import TOPICS, import_recording

HELP = ("convert recorded strut elongations or floor accelerations (CSV, MATLAB .mat, HDF5) into a "
        "rosbag2 bag of SignalBlock messages (SI units, exact stamps)")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", help="recording: .csv, .mat (v5/v7/v7.3) or .h5/.hdf5")
    parser.add_argument("-o", "--output", required=True, help="bag directory to create (must not exist; its parent must)")
    parser.add_argument("--map", dest="mapping", action="append", default=[], metavar="SRC=DST",
                        help="source channel -> contract name, e.g. SG1=strut1:elongation or A3L=3L.z:acc "
                             "(repeatable; default: channels already named like that)")
    parser.add_argument("--units", dest="default_unit", metavar="UNIT",
                        help="unit of all mapped channels without their own (m, mm, um, m/s^2, g); "
                             "default: the units the file declares")
    parser.add_argument("--unit", dest="units", action="append", default=[], metavar="SRC=UNIT",
                        help="unit of one source channel (repeatable)")
    parser.add_argument("--rotor-speed", metavar="SRC", help="source channel of the rotor speed (-> rotor.speed, rad/s)")
    parser.add_argument("--rotor-speed-unit", metavar="UNIT", help="its unit: rad/s, rpm or Hz (rev/s)")
    parser.add_argument("--kind", choices=sorted(TOPICS), help="elongation or accel (default: from the names)")
    parser.add_argument("--topic", help="topic (default /hems/strut_elongation or /hems/floor_accel)")
    parser.add_argument("--time-column", help="time column/variable in s (default: time, t, time_s, time_ns)")
    parser.add_argument("--sample-rate", type=float, help="sample rate in Hz when the file has no time column "
                        "(with one, the two must agree)")
    parser.add_argument("--force-sample-rate", action="store_true",
                        help="use --sample-rate even where the file's time gives another rate")
    parser.add_argument("--start-ns", type=int, help="data time of the first sample, ns since the Unix epoch "
                        "(default: the file's absolute time -- a time column from 2001-09-09 on, or a start_ns "
                        "attribute; a relative time or none is placed at 2020-01-01T00:00:00Z)")
    parser.add_argument("--group", help="HDF5 group holding the channel datasets")
    parser.add_argument("--block-s", type=float, default=0.1, help="block length in s (default 0.1)")
    parser.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap")
    parser.add_argument("--frame-id", default="base_link")


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hems_vibration.commands.outputs import check_outputs
    from hems_vibration.errors import InputError

    if args.force_sample_rate and args.sample_rate is None:
        raise InputError("--force-sample-rate needs --sample-rate HZ")
    if args.start_ns is not None and args.start_ns < 0:
        raise InputError(f"--start-ns must be >= 0 ns, got {args.start_ns}")
    check_outputs({"INPUT": args.input}, {"-o": args.output})
    parent = Path(args.output).parent
    if not parent.is_dir():
        raise InputError(f"-o {args.output}: directory {parent} does not exist (create it first)")
    res = import_recording(
        args.input, args.output, topic=args.topic, storage=args.storage, time_column=args.time_column,
        sample_rate_hz=args.sample_rate, start_ns=args.start_ns, group=args.group,
        force_sample_rate=args.force_sample_rate, mapping=args.mapping,
        units=args.units, default_unit=args.default_unit, rotor_speed=args.rotor_speed,
        rotor_speed_unit=args.rotor_speed_unit, kind=args.kind, block_s=args.block_s, frame_id=args.frame_id)
    chans = ", ".join(f"{c} [{u}]" for c, u in zip(res.channels, res.units))
    from hems_vibration.bagio import utc_text

    print(f"wrote {res.bag}: topic {res.topic}, {res.blocks} blocks, {res.samples} samples at "
          f"{res.sample_rate_hz:g} Hz ({res.samples / res.sample_rate_hz:g} s), start {res.start_ns} ns "
          f"= {utc_text(res.start_ns)} ({res.start_from})")
    if res.start_from == "default epoch":
        print(f"note: {args.input} has no absolute time; the stream starts at the documented default epoch "
              "(give --start-ns for the recording's real time)")
    print(f"channels: {chans}")
    if res.ignored:
        print(f"not imported: {', '.join(res.ignored)}")
    return 0
