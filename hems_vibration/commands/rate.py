"""``hems-vibration rate FILE``: ISO 2631-1 rating of recorded accelerations (CSV, HDF5, MATLAB, bag).

The input (formats, dialects, channels, units, time base) is :mod:`hems_vibration.recordings`,
the same readers as ``import``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import mmap
import multiprocessing
import os
import sys
from collections.abc import Sequence
from concurrent.futures import ThreadPoolExecutor
from multiprocessing.connection import Connection
from pathlib import Path

import numpy as np

from hems_vibration import iso2631, wbv_figures, wbv_report
from hems_vibration.bands import third_octave_spectra
from hems_vibration.commands.outputs import atomic_file, check_file_output, check_outputs, write_text
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import ChannelRating, StreamingRater
from hems_vibration.recordings.read import file_format, read_recording
from hems_vibration.recordings.record import (TIME_NAMES, TIME_NS_NAMES, ReadOptions, Recording, accel_si,
                                              gravity_warnings)
from hems_vibration.tables import print_blocks
from hems_vibration.weighting import WEIGHTINGS, get_weighting

HELP = ("rate recorded accelerations (CSV, HDF5, MATLAB .mat, bag) per ISO 2631-1 for a posture: aw, MTVV, VDV, "
        "crest factor, vector sum, MSDV (z), comfort, 1/3-octave spectra; daily A(8)/VDV and the EU 2002/44/EC "
        "verdicts for --exposure; --report DIR writes a report page")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE",
                        help="recording: CSV/text (header row, optional units row), HDF5 (.h5), MATLAB (.mat v5/v7.3) "
                             "or a bag of SignalBlocks; the format is taken from the content, then the extension")
    parser.add_argument("--sample-rate", type=float, metavar="HZ",
                        help="sample rate; without it a time column (s) or the file's sample-rate attribute gives "
                             "the rate; with one, the two must agree")
    parser.add_argument("--force-sample-rate", action="store_true",
                        help="use --sample-rate even where the file's time gives another rate")
    parser.add_argument("--time-column", metavar="NAME",
                        help=f"time column (default: the first named one of {', '.join(TIME_NAMES + TIME_NS_NAMES)})")
    parser.add_argument("--channels", "--columns", dest="columns", action="append", metavar="A,B,...",
                        help="channels to rate, by name or glob pattern ('seat_*'); repeatable "
                             "(default: every channel but the time)")
    parser.add_argument("--units", metavar="UNIT",
                        help="units of channels whose file declares none: m/s2 (default) or g; a unit the file "
                             "declares (units row, 'az [g]' header, units attribute) must agree")
    parser.add_argument("--posture", choices=tuple(iso2631.ASSESSED_POSTURES),
                        help="what is assessed; sets weighting and k per axis (ISO 2631-1): seated-health (x, y Wd "
                             "k 1.4; z Wk k 1; dominant axis), seated-comfort, standing, recumbent (Wd, Wd, Wk, k 1; "
                             f"vector sum). Default: {iso2631.DEFAULT_POSTURE}, said in a notice")
    parser.add_argument("--axis", action="append", default=[], metavar="COL=x|y|z",
                        help="axis of a column (default: from its name: ax, accel_x, seat_x, 3L.x ...); repeatable")
    parser.add_argument("--weighting", action="append", default=[], metavar="[COL=]W",
                        help=f"weighting for all columns or one column ({', '.join(WEIGHTINGS)}), overriding the "
                             "posture's; repeatable")
    parser.add_argument("--k", action="append", default=[], metavar="[COL=]K",
                        help="multiplying factor k for all columns or one column, overriding the posture's; "
                             "repeatable")
    parser.add_argument("--exposure", action="append", default=[], metavar="[TASK=]DURATION",
                        help="daily exposure to this vibration, e.g. 2h30m; one per task of the day (repeatable): "
                             "the daily A(8), daily VDV, EU 2002/44/EC action/limit verdicts and time to reach them")
    parser.add_argument("--settle", type=float, default=0.0, metavar="S",
                        help="seconds at the start run through the filters but left out of the rating")
    parser.add_argument("--max-jitter", type=float, default=0.01, metavar="FRACTION",
                        help="largest accepted deviation of a time step from the mean step (default 0.01)")
    parser.add_argument("--delimiter", help="CSV delimiter, one character (default: detected among , ; and tab)")
    parser.add_argument("--decimal", choices=(".", ","), help="CSV decimal mark (default: detected)")
    parser.add_argument("--units-row", dest="units_row", action="store_true", default=None,
                        help="the CSV row under the header holds units (default: detected)")
    parser.add_argument("--no-units-row", dest="units_row", action="store_false",
                        help="the CSV row under the header is data or an error, never units")
    parser.add_argument("--group", help="HDF5 group holding the channel datasets (default: the root)")
    parser.add_argument("--topic", help="bag topic of SignalBlocks (default: the bag's only one)")
    parser.add_argument("--json", metavar="OUT", help="write per-channel results and band spectra as JSON "
                        "(its directory must exist; never onto FILE)")
    parser.add_argument("--png", metavar="OUT", help="draw the unweighted and weighted one-third-octave spectra")
    parser.add_argument("--report", metavar="DIR",
                        help="write a report into DIR (created): report.json, results.csv, bands.csv, spectra.png, "
                             "running_rms.png and index.html, a page that opens offline")


#: samples rated per chunk: bounded working memory however long the record
CHUNK_ROWS = 1 << 16
#: highest sample rate the digital weightings are designed for: above it the bilinear
#: transform's poles crowd z = 1 and round-off makes the filters wrong (1e9 Hz: 1000 % error)
MAX_SAMPLE_RATE_HZ = 1.0e6


def _option_map(specs: Sequence[str], what: str) -> dict[str | None, str]:
    """``[COL=]VALUE`` options as {COL or None (all columns): VALUE}; a later one wins."""
    out: dict[str | None, str] = {}
    for spec in specs:
        col, sep, value = spec.rpartition("=")
        if sep and not col:
            raise InputError(f"--{what} {spec!r}: empty column name before '='")
        out[col if sep else None] = value
    return out


def _plan(args: argparse.Namespace, channels: Sequence[str]) -> iso2631.AxisPlan:
    """Weighting and k per channel from --posture, --axis, --weighting and --k (errors name the option)."""
    axes = {}
    for spec in args.axis:
        col, sep, ax = spec.rpartition("=")
        if not sep or not col:
            raise InputError(f"--axis {spec!r}: give COL=x|y|z")
        axes[col] = ax.strip().lower()
    ks = {}
    for col, text in _option_map(args.k, "k").items():
        try:
            ks[col] = float(text)
        except ValueError:
            raise InputError(f"--k {text!r}: not a number") from None
    return iso2631.plan_axes(channels, args.posture, axes, _option_map(args.weighting, "weighting"), ks)


def _f(v: float | None, fmt: str = ".4g") -> str:
    return "-" if v is None else format(v, fmt)


def _hours(s: float | None) -> str:
    return "-" if s is None else "never" if math.isinf(s) else f"{s / 3600.0:.4g} h"


def format_report(doc: dict) -> list:
    """The terminal view of the report document: tables (hems_vibration.tables) and lines."""
    from hems_vibration.tables import Column, Table

    blocks: list = [f"note: {n}" for n in doc["notices"]]
    rows = tuple((c["channel"], c["axis"] or "-", c["weighting"], f"{c['k']:g}", _f(c["aw"]), _f(c["mtvv"]),
                  _f(c["vdv"]), _f(c["crest_factor"], ".3g"), _f(c["mtvv_ratio"], ".3g"), _f(c["vdv_ratio"], ".3g"),
                  _f(c["msdv"]), "ok" if c["flags"]["basic_method_valid"] else "NO")
                 for c in doc["channels"])
    cols = ("channel", "axis", "W", "k", "aw m/s2", "MTVV m/s2", "VDV m/s1.75", "CF", "MTVV/aw", "VDV/(aw T^1/4)",
            "MSDV m/s1.5", "basic")
    blocks.append(Table(f"ISO 2631-1 per axis ({doc['settings']['posture']})",
                        tuple(Column(h, "left" if i < 3 else "right") for i, h in enumerate(cols)), rows, keys=1,
                        caption="basic NO: crest factor > 9 or a ratio above 1.5 / 1.75 (ISO 2631-1 6.3.3): "
                                "the rms may underestimate; assess with MTVV and VDV"
                        if any(r[-1] == "NO" for r in rows) else ""))
    a = doc["assessment"]
    parts = [f"{a['kind']} assessment: {_f(a['value'])} m/s2"
             f" ({'vector sum a_v' if a['kind'] == 'comfort' else 'dominant axis ' + str(a['dominant_axis'])})"]
    if a["vector_sum"] is not None:
        parts.append(f"a_v {_f(a['vector_sum'])} m/s2: {'; '.join(a['comfort'])} (ISO 2631-1 Annex C)")
    if a["msdv_z"] is not None:
        parts.append(f"MSDV z {_f(a['msdv_z'])} m/s1.5")
    blocks.append("; ".join(parts))
    blocks += [f"note: {n}" for n in a["notes"]]
    x = doc["exposure"]
    if x is not None:
        tasks = " + ".join(f"{t['label']} {_hours(t['duration_s'])}" for t in x["tasks"])
        if x["a8"] is None:
            blocks.append(f"daily exposure ({tasks}): {x['verdict']}")
        else:
            rows = (("A(8) m/s2", _f(x["a8"]), x["a8_axis"], f"{x['action_a8']:g}", f"{x['limit_a8']:g}",
                     _hours(x["time_to_action_a8_s"]), _hours(x["time_to_limit_a8_s"])),
                    ("VDV m/s1.75", _f(x["vdv"]), x["vdv_axis"], f"{x['action_vdv']:g}", f"{x['limit_vdv']:g}",
                     _hours(x["time_to_action_vdv_s"]), _hours(x["time_to_limit_vdv_s"])))
            cols = ("daily", "value", "axis", "action", "limit", "time to action", "time to limit")
            blocks.append(Table(f"EU 2002/44/EC daily exposure, {tasks}: {x['verdict']}",
                                tuple(Column(h, "left" if i == 0 else "right") for i, h in enumerate(cols)), rows,
                                keys=1))
        blocks += [f"note: {n}" for n in x["notes"]]
    return blocks


def _positive_rate(value: float, what: str) -> float:
    if not (math.isfinite(value) and value > 0):
        raise InputError(f"{what} must be a positive number of Hz, got {value!r}")
    if value > MAX_SAMPLE_RATE_HZ:
        raise InputError(f"{what} {value:g} Hz is too high: the digital weightings are designed for at most "
                         f"{MAX_SAMPLE_RATE_HZ:g} Hz (check the units of the rate or the time column)")
    return value


def _check_options(args: argparse.Namespace) -> None:
    """Option values alone, before any file is opened."""
    if args.sample_rate is not None:
        _positive_rate(args.sample_rate, "--sample-rate")
    if args.force_sample_rate and args.sample_rate is None:
        raise InputError("--force-sample-rate needs --sample-rate HZ")
    if not (math.isfinite(args.settle) and args.settle >= 0):
        raise InputError(f"--settle must be a finite number of seconds >= 0, got {args.settle!r}")
    if not (math.isfinite(args.max_jitter) and args.max_jitter >= 0):
        raise InputError(f"--max-jitter must be a finite fraction >= 0, got {args.max_jitter!r}")


#: a CSV this large is parsed in a forked process while this one imports what rating needs
#: (numpy's tokenizer holds the GIL for the seconds a long file takes; importing scipy.signal
#: takes most of a second; on 2 CPUs the two then overlap)
ASIDE_MIN_BYTES = 8 << 20


def _warm_up(args: argparse.Namespace) -> None:
    """Import, while the file is parsed elsewhere, what the rating and the figures will."""
    from scipy import signal  # noqa: F401 - the whole-record filters (iso2631)

    from hems_vibration.weighting import _sosfilt_in_place

    _sosfilt_in_place()
    if args.png or args.report:
        import matplotlib.backends.backend_agg  # noqa: F401
        import matplotlib.figure  # noqa: F401


def _read_into(conn: Connection, shared: mmap.mmap, path: Path, opts: ReadOptions) -> None:
    """The forked reader: the channels into ``shared``, the rest of the recording (or the error) to ``conn``."""
    try:
        rec = read_recording(path, opts)
        np.frombuffer(shared, dtype=np.float64, count=rec.data.size).reshape(rec.data.shape)[...] = rec.data
        conn.send(("shared", dataclasses.replace(rec, data=np.empty((rec.data.shape[0], 0))), rec.data.shape))
    except BaseException as exc:  # noqa: BLE001 - every outcome goes back to the parent
        try:
            conn.send(("error", exc))
        except Exception:  # an exception that does not pickle: its text
            conn.send(("error", RuntimeError(f"{type(exc).__name__}: {exc}")))
    finally:
        conn.close()


def read_beside_imports(args: argparse.Namespace, opts: ReadOptions) -> Recording:
    """:func:`read_recording` of ``args.file``; a long CSV read by a forked process while this one
    runs :func:`_warm_up` (the same reader: the same numbers, the same errors). The channels come
    back through a shared anonymous mapping made before the fork: a pipe took 0.25-0.4 s for
    86 MB, the mapping none (pages the reader never writes are never allocated)."""
    from hems_vibration.recordings import csv_text

    p = Path(args.file)
    cpus = os.cpu_count() or 1
    size = p.stat().st_size if p.is_file() else 0
    # at most one float64 per 2 bytes of text (a digit and a delimiter): 4 bytes per byte of file
    bound = 4 * size
    ram = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    aside = (cpus >= 2 and ASIDE_MIN_BYTES <= size and bound <= ram // 2 and file_format(p) == "csv"
             and not (size >= csv_text.PARALLEL_MIN_BYTES and cpus >= csv_text.PARALLEL_MIN_CPUS))
    if not aside:  # small, not text, huge, or read in parts by worker processes anyway
        return read_recording(p, opts)
    shared = mmap.mmap(-1, bound)
    ctx = multiprocessing.get_context("fork")
    recv, send = ctx.Pipe(duplex=False)
    reader = ctx.Process(target=_read_into, args=(send, shared, p, opts), name="rate-reader", daemon=True)
    reader.start()
    send.close()
    try:
        _warm_up(args)
        try:
            kind, *rest = recv.recv()
        except EOFError:
            reader.join(10)
            raise RuntimeError(f"{p}: the reading process ended without a result (exit code "
                               f"{reader.exitcode})") from None
    finally:
        recv.close()
        reader.join(10)
        if reader.is_alive():
            reader.kill()
            reader.join()
    if kind == "error":
        raise rest[0]
    meta, shape = rest
    count = int(np.prod(shape))
    return dataclasses.replace(meta, data=np.frombuffer(shared, dtype=np.float64, count=count).reshape(shape))


def rate_chunked(data: np.ndarray, sample_rate_hz: float, channels: Sequence[str], weightings: Sequence[str],
                 k: Sequence[float], settle_s: float = 0.0, chunk: int = CHUNK_ROWS) -> tuple[ChannelRating, ...]:
    """Rate ``data`` [channels x samples] (m/s^2) feeding the rater ``chunk`` samples at a time.

    The same numbers as :func:`rate_record` on the whole record (the rater is
    block-independent) with working memory of one chunk, not several copies of the record.
    """
    rater = StreamingRater(channels, sample_rate_hz, list(weightings), list(k), msdv=True, settle_s=settle_s)
    for a in range(0, data.shape[1], chunk):
        rater.update(data[:, a:a + chunk].T)
    return rater.results()


def run(args: argparse.Namespace) -> int:
    _check_options(args)
    check_outputs({"FILE": args.file}, {"--json": args.json, "--png": args.png, "--report": args.report})
    if args.report and Path(args.report).exists() and not Path(args.report).is_dir():
        raise InputError(f"--report {args.report}: exists and is not a directory")
    for opt in ("json", "png"):
        if getattr(args, opt):
            check_file_output(getattr(args, opt), f"--{opt}")
    opts = ReadOptions(
        channels=tuple(c.strip() for spec in args.columns or () for c in spec.split(",") if c.strip()) or None,
        time_column=args.time_column, sample_rate_hz=args.sample_rate, force_sample_rate=args.force_sample_rate,
        max_jitter=args.max_jitter, delimiter=args.delimiter, decimal=args.decimal, units_row=args.units_row,
        group=args.group, topic=args.topic)
    for spec in args.weighting:
        get_weighting(spec.rpartition("=")[2])  # an unknown name fails now, not after reading the file
    tasks = [iso2631.parse_task(spec, i) for i, spec in enumerate(args.exposure)]
    rec = read_beside_imports(args, opts)
    fs = _positive_rate(rec.sample_rate_hz, f"{rec.source}: the sample rate")
    data, units_used = accel_si(rec, args.units)
    for warning in gravity_warnings(rec, units_used):
        print(warning, file=sys.stderr)
    plan = _plan(args, rec.channels)
    units_text = ", ".join(sorted(set(units_used)))
    n = rec.samples
    skip = int(round(args.settle * fs))
    if n - skip < 2:
        raise InputError(f"--settle {args.settle:g} s leaves {max(n - skip, 0)} of the {n} samples "
                         f"({n / fs:.6g} s) of {rec.source}; at least 2 must remain to rate")
    # the spectra (one FFT per channel for both: on a long record the FFT is most of their cost)
    # are worked out while the rater filters: numpy's FFT and scipy's sosfilt release the GIL
    with ThreadPoolExecutor(1) as pool:
        futures = [pool.submit(third_octave_spectra, data[j, skip:], fs, [(None, 1.0), (p.weighting, p.k)])
                   for j, p in enumerate(plan.settings)]
        ratings = rate_chunked(data, fs, rec.channels, [p.weighting for p in plan.settings],
                               [p.k for p in plan.settings], args.settle)
        spectra = [tuple(f.result()) for f in futures]
    history = None
    if args.report:
        axes = iso2631.assess(plan, wbv_report.axis_values(plan, ratings)).axes
        history = wbv_report.running_history(data, fs, ratings, axes, args.settle)
    measurement = wbv_report.Measurement(rec.source, tuple(rec.channels), n, fs, units_text, args.settle)
    doc = wbv_report.rating_document(measurement, plan, ratings, spectra, tasks, history)
    # every check passed: write the files, then print (no result on screen for a failed run)
    written = []
    if args.json:
        write_text(args.json, json.dumps(doc, indent=1, allow_nan=False) + "\n", "--json")
        written.append(args.json)
    if args.png:
        with atomic_file(args.png, "--png") as tmp:
            wbv_figures.draw_spectra(tmp, doc, spectra)
        written.append(args.png)
    if args.report:
        written += [str(p) for p in wbv_report.write_report(args.report, doc, history, spectra)]
    print(f"{rec.source}: {n} samples at {fs:.6g} Hz ({n / fs:.6g} s), units {units_text}")
    print_blocks(format_report(doc))
    for w in written:
        print(f"wrote {w}")
    return 0
