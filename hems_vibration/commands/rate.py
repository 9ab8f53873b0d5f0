"""``hems-vibration rate FILE``: ISO 2631-1 rating of recorded accelerations (CSV, HDF5, MATLAB, bag).

The input (formats, dialects, channels, units, time base) is :mod:`hems_vibration.recordings`,
the same readers as ``import``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hems_vibration.bands import BandSpectrum, third_octave_rms
from hems_vibration.commands.outputs import atomic_file, check_file_output, check_outputs, write_text
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import ChannelRating, StreamingRater
from hems_vibration.recordings.read import read_recording
from hems_vibration.recordings.record import TIME_NAMES, TIME_NS_NAMES, ReadOptions, accel_si, gravity_warnings
from hems_vibration.weighting import WEIGHTINGS, get_weighting

HELP = ("rate recorded accelerations (CSV, HDF5, MATLAB .mat, bag) per ISO 2631-1: aw, MTVV, VDV, crest factor, "
        "MSDV, A(8), comfort, 1/3-octave spectra")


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
    parser.add_argument("--weighting", action="append", default=[], metavar="[COL=]W",
                        help=f"weighting for all columns or one column ({', '.join(WEIGHTINGS)}; default Wk); repeatable")
    parser.add_argument("--k", action="append", default=[], metavar="[COL=]K",
                        help="posture factor for all columns or one column (default 1); repeatable")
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


#: samples rated per chunk: bounded working memory however long the record
CHUNK_ROWS = 1 << 16
#: highest sample rate the digital weightings are designed for: above it the bilinear
#: transform's poles crowd z = 1 and round-off makes the filters wrong (1e9 Hz: 1000 % error)
MAX_SAMPLE_RATE_HZ = 1.0e6


def _per_channel(specs: Sequence[str], channels: Sequence[str], default: str, what: str) -> list[str]:
    """Resolve ``[COL=]VALUE`` options to one value per channel (a COL= entry wins over a bare one)."""
    base = default
    named: dict[str, str] = {}
    for spec in specs:
        col, sep, value = spec.rpartition("=")
        if not sep:
            base = value
        elif col not in channels:
            raise InputError(f"--{what} {spec!r}: column {col!r} is not rated; rated: {', '.join(channels)}")
        else:
            named[col] = value
    return [named.get(c, base) for c in channels]


def _json_safe(value):
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if isinstance(value, np.ndarray):
        return _json_safe(value.tolist())
    return value


def _channel_json(r: ChannelRating, unweighted: BandSpectrum, weighted: BandSpectrum) -> dict:
    d = dataclasses.asdict(r)
    d.pop("gaps")
    d.pop("gap_s")
    d["comfort"] = list(r.comfort)
    d["flags"] = {**dataclasses.asdict(r.flags), "basic_method_valid": r.flags.basic_method_valid}
    d["bands"] = {"band_n": unweighted.band_n, "centre_hz": unweighted.centre_hz,
                  "unweighted_rms": unweighted.rms, "weighted_rms": weighted.rms,
                  "weighted_with": f"{r.weighting} k={r.k:g} (analog, FFT)"}
    return d


def _flag_text(r: ChannelRating) -> str:
    f = r.flags
    names = [n for n, on in (("CF>9", f.crest_factor_above_9), ("MTVV/aw>1.5", f.mtvv_ratio_above_1_5),
                              ("VDV ratio>1.75", f.vdv_ratio_above_1_75)) if on]
    return ",".join(names) if names else "ok"


def format_table(ratings: Sequence[ChannelRating]) -> str:
    head = ("channel", "W", "k", "aw m/s2", "MTVV", "VDV m/s1.75", "CF", "MSDV m/s1.5", "A(8) m/s2", "basic", "comfort")
    rows = [head] + [
        (r.channel, r.weighting, f"{r.k:g}", f"{r.aw:.4g}", f"{r.mtvv:.4g}", f"{r.vdv:.4g}",
         f"{r.crest_factor:.3g}", f"{r.msdv:.4g}" if r.msdv is not None else "-", f"{r.a8:.4g}",
         _flag_text(r), "; ".join(r.comfort))
        for r in ratings]
    widths = [max(len(row[i]) for row in rows) for i in range(len(head) - 1)]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(row[:-1], widths)) + "  " + row[-1] for row in rows)


def draw_spectra(path: str, ratings: Sequence[ChannelRating],
                 spectra: Sequence[tuple[BandSpectrum, BandSpectrum]], title: str) -> None:
    """One panel per channel: unweighted and weighted one-third-octave band rms (PNG, Agg)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(ratings)
    fig = Figure(figsize=(9, 2.6 * n + 0.6), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 1, squeeze=False)[:, 0]
    for ax, r, (unw, wtd) in zip(axes, ratings, spectra):
        x = np.arange(len(unw.centre_hz))
        ax.bar(x - 0.2, np.nan_to_num(unw.rms), width=0.4, label="unweighted", color="0.6")
        ax.bar(x + 0.2, np.nan_to_num(wtd.rms), width=0.4, label=f"weighted {r.weighting} k={r.k:g}", color="C0")
        ax.set_xticks(x, [f"{c:.3g}" for c in unw.centre_hz], rotation=90, fontsize=7)
        ax.set_ylabel("band rms (m/s$^2$)")
        ax.set_title(f"{r.channel}: aw = {r.aw:.3g} m/s$^2$, VDV = {r.vdv:.3g} m/s$^{{1.75}}$", fontsize=9)
        ax.legend(fontsize=7, loc="upper right")
    axes[-1].set_xlabel("one-third-octave band centre (Hz)")
    fig.suptitle(title, fontsize=9)
    fig.savefig(path, dpi=110)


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
    check_outputs({"FILE": args.file}, {"--json": args.json, "--png": args.png})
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
    rec = read_recording(args.file, opts)
    fs = _positive_rate(rec.sample_rate_hz, f"{rec.source}: the sample rate")
    data, units_used = accel_si(rec, args.units)
    for warning in gravity_warnings(rec, units_used):
        print(warning, file=sys.stderr)
    chosen: dict[str, list] = {"weightings": _per_channel(args.weighting, rec.channels, "Wk", "weighting")}
    k_text = _per_channel(args.k, rec.channels, "1", "k")
    try:
        chosen["k"] = [float(v) for v in k_text]
    except ValueError:
        raise InputError(f"--k: not a number in {k_text}") from None
    units_text = ", ".join(sorted(set(units_used)))
    n = rec.samples
    skip = int(round(args.settle * fs))
    if n - skip < 2:
        raise InputError(f"--settle {args.settle:g} s leaves {max(n - skip, 0)} of the {n} samples "
                         f"({n / fs:.6g} s) of {rec.source}; at least 2 must remain to rate")
    ratings = rate_chunked(data, fs, rec.channels, chosen["weightings"], chosen["k"], args.settle)
    spectra = [(third_octave_rms(data[j, skip:], fs), third_octave_rms(data[j, skip:], fs, r.weighting, r.k))
               for j, r in enumerate(ratings)]
    # every check passed: write the files, then print (no result on screen for a failed run)
    written = []
    if args.json:
        doc = {"file": rec.source, "sample_rate_hz": fs, "samples": n, "units": units_text,
               "settle_s": args.settle,
               "channels": [_channel_json(r, u, w) for r, (u, w) in zip(ratings, spectra)]}
        write_text(args.json, json.dumps(_json_safe(doc), indent=1, allow_nan=False) + "\n", "--json")
        written.append(args.json)
    if args.png:
        with atomic_file(args.png, "--png") as tmp:
            draw_spectra(str(tmp), ratings, spectra, f"{Path(rec.source).name}: one-third-octave band rms")
        written.append(args.png)
    print(f"{rec.source}: {n} samples at {fs:.6g} Hz ({n / fs:.6g} s), units {units_text}")
    print(format_table(ratings))
    for w in written:
        print(f"wrote {w}")
    return 0
