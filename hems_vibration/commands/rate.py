"""``hems-vibration rate FILE``: ISO 2631-1 rating of recorded accelerations in a CSV file."""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hems_vibration import iso2631
from hems_vibration.bands import BandSpectrum, third_octave_rms
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import ChannelRating, rate_record
from hems_vibration.weighting import WEIGHTINGS

HELP = "rate recorded accelerations (CSV) per ISO 2631-1: aw, MTVV, VDV, crest factor, MSDV, A(8), comfort, 1/3-octave spectra"

TIME_NAMES = ("time", "t", "time_s", "t_s", "time[s]", "time (s)", "timestamp", "stamp")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="CSV file: a header row of column names, then one row per sample")
    parser.add_argument("--sample-rate", type=float, metavar="HZ",
                        help="sample rate; without it a time column (s) gives the rate")
    parser.add_argument("--time-column", metavar="NAME",
                        help=f"time column (default: the first named one of {', '.join(TIME_NAMES)})")
    parser.add_argument("--columns", action="append", metavar="A,B,...",
                        help="columns to rate (default: every column but the time)")
    parser.add_argument("--units", choices=("m/s2", "g"), default="m/s2", help="units of the data (default m/s2)")
    parser.add_argument("--weighting", action="append", default=[], metavar="[COL=]W",
                        help=f"weighting for all columns or one column ({', '.join(WEIGHTINGS)}; default Wk); repeatable")
    parser.add_argument("--k", action="append", default=[], metavar="[COL=]K",
                        help="posture factor for all columns or one column (default 1); repeatable")
    parser.add_argument("--settle", type=float, default=0.0, metavar="S",
                        help="seconds at the start run through the filters but left out of the rating")
    parser.add_argument("--max-jitter", type=float, default=0.01, metavar="FRACTION",
                        help="largest accepted deviation of a time step from the mean step (default 0.01)")
    parser.add_argument("--delimiter", default=",", help="CSV delimiter (default ,)")
    parser.add_argument("--json", metavar="OUT", help="write per-channel results and band spectra as JSON")
    parser.add_argument("--png", metavar="OUT", help="draw the unweighted and weighted one-third-octave spectra")


@dataclasses.dataclass(frozen=True)
class CsvTable:
    """Numeric CSV contents: column names, data ``[rows x columns]`` and each row's file line number."""

    path: Path
    names: tuple[str, ...]
    data: np.ndarray
    lines: np.ndarray


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def read_csv(path: str | Path, delimiter: str = ",") -> CsvTable:
    """Read a numeric CSV with a header row; errors name file, line, column and value."""
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{p}: cannot read: {exc}") from None
    rows: list[tuple[int, list[str]]] = [
        (i, [c.strip() for c in cells])
        for i, cells in enumerate(csv.reader(text.splitlines(), delimiter=delimiter), start=1)
        if cells and any(c.strip() for c in cells) and not cells[0].lstrip().startswith("#")]
    if not rows:
        raise InputError(f"{p}: no data")
    header_line, header = rows[0]
    if all(_is_number(c) for c in header):
        names = tuple(f"col{j}" for j in range(len(header)))
    else:
        names = tuple(header)
        rows = rows[1:]
        if len(set(names)) != len(names) or any(not n for n in names):
            raise InputError(f"{p}: line {header_line}: column names must be unique and non-empty, got {list(names)}")
    if len(rows) < 2:
        raise InputError(f"{p}: need at least 2 rows of data, got {len(rows)}")
    try:
        data = np.array([cells for _, cells in rows], dtype=float)
        bad = np.argwhere(~np.isfinite(data))
    except ValueError:  # ragged or non-numeric: find the first offending cell
        data, bad = None, np.empty((0, 2), int)
    if data is None or len(bad):
        first = int(bad[0, 0]) if len(bad) else 0
        for line, cells in rows[first:]:
            if len(cells) != len(names):
                raise InputError(f"{p}: line {line}: {len(cells)} values, the header has {len(names)} columns")
            for j, cell in enumerate(cells):
                try:
                    v = float(cell)
                except ValueError:
                    v = math.nan
                if not math.isfinite(v):
                    raise InputError(f"{p}: line {line}, column {names[j]!r}: value {cell!r} is not a finite number")
    return CsvTable(p, names, data, np.array([line for line, _ in rows]))


def sample_rate_from_time(table: CsvTable, column: str, max_jitter: float) -> float:
    """Sample rate (Hz) of a uniformly sampled time column (s); errors report the worst jitter."""
    t = table.data[:, table.names.index(column)]
    dt = np.diff(t)
    if np.any(dt <= 0):
        i = int(np.argmax(dt <= 0)) + 1
        raise InputError(f"{table.path}: line {table.lines[i]}, column {column!r}: time {t[i]:.9g} s does not "
                         f"increase (previous {t[i - 1]:.9g} s)")
    step = (t[-1] - t[0]) / (len(t) - 1)
    dev = np.abs(dt - step)
    i = int(np.argmax(dev))
    if dev[i] > max_jitter * step:
        raise InputError(
            f"{table.path}: column {column!r}: time stamps are not uniform: worst jitter {dev[i]:.6g} s "
            f"({100 * dev[i] / step:.3g} % of the mean step {step:.6g} s) between lines {table.lines[i]} and "
            f"{table.lines[i + 1]}; resample the data or give --sample-rate")
    return 1.0 / step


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


def run(args: argparse.Namespace) -> int:
    table = read_csv(args.file, args.delimiter)
    lower = {n.lower(): n for n in table.names}
    time_col = args.time_column
    if time_col is not None and time_col not in table.names:
        raise InputError(f"{table.path}: --time-column {time_col!r} not found; columns: {', '.join(table.names)}")
    if time_col is None:
        time_col = next((lower[n] for n in TIME_NAMES if n in lower), None)
    if args.sample_rate is not None:
        fs = float(args.sample_rate)
        if not (math.isfinite(fs) and fs > 0):
            raise InputError(f"--sample-rate must be positive, got {args.sample_rate!r}")
    elif time_col is None:
        raise InputError(f"{table.path}: no time column (looked for {', '.join(TIME_NAMES)}); "
                         f"give --time-column NAME or --sample-rate HZ")
    else:
        fs = sample_rate_from_time(table, time_col, args.max_jitter)
    if args.columns:
        channels = [c.strip() for spec in args.columns for c in spec.split(",") if c.strip()]
        missing = [c for c in channels if c not in table.names]
        if missing:
            raise InputError(f"{table.path}: column(s) {', '.join(map(repr, missing))} not found; "
                             f"columns: {', '.join(table.names)}")
    else:
        channels = [n for n in table.names if n != time_col]
    if not channels:
        raise InputError(f"{table.path}: no columns to rate")
    weightings = _per_channel(args.weighting, channels, "Wk", "weighting")
    k_text = _per_channel(args.k, channels, "1", "k")
    try:
        ks = [float(v) for v in k_text]
    except ValueError:
        raise InputError(f"--k: not a number in {k_text}") from None
    acc = iso2631.to_si(table.data[:, [table.names.index(c) for c in channels]], args.units)
    ratings = rate_record(acc, fs, channels, weightings, ks, msdv=True, settle_s=args.settle)
    skip = int(round(args.settle * fs))
    spectra = [(third_octave_rms(acc[skip:, j], fs), third_octave_rms(acc[skip:, j], fs, r.weighting, r.k))
               for j, r in enumerate(ratings)]
    print(f"{table.path}: {len(acc)} samples at {fs:.6g} Hz ({len(acc) / fs:.6g} s), units {args.units}")
    print(format_table(ratings))
    if args.json:
        doc = {"file": str(table.path), "sample_rate_hz": fs, "samples": len(acc), "units": args.units,
               "settle_s": args.settle,
               "channels": [_channel_json(r, u, w) for r, (u, w) in zip(ratings, spectra)]}
        Path(args.json).write_text(json.dumps(_json_safe(doc), indent=1, allow_nan=False) + "\n")
        print(f"wrote {args.json}")
    if args.png:
        draw_spectra(args.png, ratings, spectra, f"{table.path.name}: one-third-octave band rms")
        print(f"wrote {args.png}")
    return 0
