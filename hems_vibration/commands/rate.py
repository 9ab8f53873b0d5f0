"""``hems-vibration rate FILE``: ISO 2631-1 rating of recorded accelerations in a CSV file."""

from __future__ import annotations

import argparse
import bisect
import csv
import dataclasses
import itertools
import json
import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from hems_vibration import iso2631
from hems_vibration.bands import BandSpectrum, third_octave_rms
from hems_vibration.commands.outputs import atomic_file, check_file_output, check_outputs, write_text
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import ChannelRating, StreamingRater
from hems_vibration.weighting import WEIGHTINGS, get_weighting

HELP = "rate recorded accelerations (CSV) per ISO 2631-1: aw, MTVV, VDV, crest factor, MSDV, A(8), comfort, 1/3-octave spectra"

TIME_NAMES = ("time", "t", "time_s", "t_s", "time[s]", "time (s)", "timestamp", "stamp")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", metavar="FILE", help="CSV file: a header row of column names, then one row per sample")
    parser.add_argument("--sample-rate", type=float, metavar="HZ",
                        help="sample rate; without it a time column (s) gives the rate; with one, the two must agree")
    parser.add_argument("--force-sample-rate", action="store_true",
                        help="use --sample-rate even where the time column gives another rate")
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
    parser.add_argument("--delimiter", default=",", help="CSV delimiter, one character (default ,)")
    parser.add_argument("--json", metavar="OUT", help="write per-channel results and band spectra as JSON "
                        "(its directory must exist; never onto FILE)")
    parser.add_argument("--png", metavar="OUT", help="draw the unweighted and weighted one-third-octave spectra")


#: rows parsed (and samples rated) per chunk: bounded memory however long the file
CHUNK_ROWS = 1 << 16
#: highest sample rate the digital weightings are designed for: above it the bilinear
#: transform's poles crowd z = 1 and round-off makes the filters wrong (1e9 Hz: 1000 % error)
MAX_SAMPLE_RATE_HZ = 1.0e6
#: --sample-rate may differ this much (relative) from a time column's mean rate: rounding
#: of the time stamps, not a different rate (500 vs 1000 Hz is refused)
RATE_TOLERANCE = 1e-3


@dataclasses.dataclass(frozen=True)
class TimeStats:
    """What the rate and its uniformity check need of a time column (s), gathered in one pass.

    ``min_dt``/``max_dt`` are the extreme steps ``t[i+1] - t[i]`` and ``min_at``/``max_at``
    their ``i`` (data rows, 0-based): the worst deviation from the mean step is at one of
    them. ``stall_at``: first ``i`` with ``t[i] <= t[i-1]`` (or -1), ``stall`` its two values.
    """

    column: str
    first: float
    last: float
    min_dt: float
    min_at: int
    max_dt: float
    max_at: int
    stall_at: int
    stall: tuple[float, float]


class _TimeAccumulator:
    def __init__(self, column: str) -> None:
        self.column = column
        self.n = 0
        self.first = self.last = math.nan
        self.min_dt, self.min_at, self.max_dt, self.max_at = math.inf, -1, -math.inf, -1
        self.stall_at, self.stall = -1, (math.nan, math.nan)

    def update(self, t: np.ndarray) -> None:
        if not len(t):
            return
        if self.n == 0:
            self.first = float(t[0])
            ext, base = t, 0
        else:
            ext, base = np.concatenate(([self.last], t)), self.n - 1
        dt = np.diff(ext)  # dt[i] = step from data row base + i to base + i + 1
        if len(dt):
            i, j = int(np.argmin(dt)), int(np.argmax(dt))
            if dt[i] < self.min_dt:
                self.min_dt, self.min_at = float(dt[i]), base + i
            if dt[j] > self.max_dt:
                self.max_dt, self.max_at = float(dt[j]), base + j
            if self.stall_at < 0 and dt[i] <= 0:
                k = int(np.argmax(dt <= 0))
                self.stall_at, self.stall = base + k + 1, (float(ext[k]), float(ext[k + 1]))
        self.last = float(t[-1])
        self.n += len(t)

    def stats(self) -> TimeStats:
        return TimeStats(self.column, self.first, self.last, self.min_dt, self.min_at, self.max_dt, self.max_at,
                         self.stall_at, self.stall)


@dataclasses.dataclass(frozen=True)
class CsvRecord:
    """The rated columns of a numeric CSV: ``data`` [channels x samples] in the file's units.

    ``names``: every column of the file; ``time``: the time column's summary (None
    without one); ``line(i)`` gives the file line of data row ``i`` (1-based, as an
    editor shows it).
    """

    path: Path
    names: tuple[str, ...]
    channels: tuple[str, ...]
    data: np.ndarray
    time: TimeStats | None
    skips: tuple[tuple[int, int], ...]  # (first data row after, line - row offset from there on)

    @property
    def samples(self) -> int:
        return self.data.shape[1]

    def line(self, row: int) -> int:
        i = bisect.bisect_right([r for r, _ in self.skips], row) - 1
        return row + self.skips[i][1]


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


_NUMBER_START = frozenset("0123456789+-.")


def _skip(line: str, delimiter: str) -> bool:
    """Blank lines, ``#`` comment lines and rows of empty cells carry no data."""
    s = line.strip()
    return not s or s[0] == "#" or (s[0] == delimiter and not s.replace(delimiter, "").strip())


class _Lines:
    """Numbered physical lines of a text file, read a chunk at a time."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            # utf-8-sig: the byte-order mark of an Excel export is not part of the first name
            self._fh = path.open("r", encoding="utf-8-sig", newline="")
        except OSError as exc:
            raise InputError(f"{path}: cannot read: {exc.strerror}") from None
        self._no = 0

    def chunk(self, n: int) -> tuple[int, list[str]]:
        """Up to ``n`` lines and the number of the first (an empty list at the end)."""
        try:
            lines = list(itertools.islice(self._fh, n))
        except UnicodeDecodeError as exc:
            raise InputError(f"{self.path}: after line {self._no}: not UTF-8 text ({exc.reason})") from None
        first = self._no + 1
        self._no += len(lines)
        return first, lines

    def close(self) -> None:
        self._fh.close()


def _cells(text: str, delimiter: str) -> list[str]:
    return [c.strip() for c in next(csv.reader([text], delimiter=delimiter), [])]


def _bad_cell(path: Path, names: Sequence[str], delimiter: str, lines: Sequence[tuple[int, str]]) -> InputError:
    """The error for the first ragged, non-numeric or non-finite row among ``lines``."""
    for no, text in lines:
        cells = _cells(text, delimiter)
        if len(cells) != len(names):
            return InputError(f"{path}: line {no}: {len(cells)} values, the header has {len(names)} columns")
        for name, cell in zip(names, cells):
            try:
                v = float(cell)
            except ValueError:
                v = math.nan
            if not math.isfinite(v):
                return InputError(f"{path}: line {no}, column {name!r}: value {cell!r} is not a finite number")
    return InputError(f"{path}: lines {lines[0][0]}-{lines[-1][0]}: cannot parse as {len(names)} numbers per row")


def read_csv(path: str | Path, delimiter: str = ",",
             select: Callable[[tuple[str, ...]], tuple[str | None, Sequence[str]]] | None = None,
             scale: float = 1.0) -> CsvRecord:
    """Read a numeric CSV with a header row, :data:`CHUNK_ROWS` lines at a time.

    ``select(names) -> (time column or None, channels)`` picks the columns to keep
    once the header is known (default: no time column, every column a channel); its
    errors come before any data is read. Only the channels are stored (float64, times
    ``scale``); the time column is summarised on the fly (:class:`TimeStats`). Blank
    lines, ``#`` lines and rows of empty cells are skipped; a header of numbers is
    data (columns ``col0``, ``col1``, ...). Errors name file, line, column and value.
    Memory: the stored channels plus one chunk, whatever the file size.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(f"{p}: no such file")
    if len(delimiter) != 1 or delimiter in '\r\n"#':
        raise InputError(f"--delimiter {delimiter!r}: must be one character other than a quote, '#' or a newline")
    src = _Lines(p)
    try:
        header: list[str] | None = None
        first, pending = 0, []
        while header is None:
            first, chunk = src.chunk(64)
            if not chunk:
                raise InputError(f"{p}: no data")
            for k, text in enumerate(chunk):
                if not _skip(text, delimiter):
                    header_no, header = first + k, _cells(text, delimiter)
                    first, pending = first + k, chunk[k:]
                    break
        if all(_is_number(c) for c in header):
            names = tuple(f"col{j}" for j in range(len(header)))  # the first row is data
        else:
            names = tuple(header)
            first, pending = first + 1, pending[1:]
            if len(set(names)) != len(names) or any(not n for n in names):
                raise InputError(f"{p}: line {header_no}: column names must be unique and non-empty, got {list(names)}")
        time_col, channels = select(names) if select is not None else (None, names)
        channels = tuple(channels)
        cols = [names.index(c) for c in channels]
        t_acc = _TimeAccumulator(time_col) if time_col is not None else None
        t_idx = names.index(time_col) if time_col is not None else -1
        store: list[list[np.ndarray]] = [[] for _ in channels]
        rows = 0
        skips: list[tuple[int, int]] = []  # (data row, line - row from that row on)
        while True:
            if not pending:
                first, pending = src.chunk(CHUNK_ROWS)
                if not pending:
                    break
            chunk, pending = pending, []
            # fast path: every line starts like a number (no blank, comment or empty-cell row)
            if all(text[0] in _NUMBER_START for text in chunk):
                keep, numbers = chunk, None
            else:
                numbers = [first + k for k, text in enumerate(chunk) if not _skip(text, delimiter)]
                keep = [chunk[no - first] for no in numbers]
                if not keep:
                    continue
            # line = row + offset; the offset changes only after skipped lines
            for i, no in enumerate(numbers or (first,)):
                if not skips or skips[-1][1] != no - rows - i:
                    skips.append((rows + i, no - rows - i))
            try:
                block = np.loadtxt(keep, delimiter=delimiter, dtype=float, ndmin=2, comments=None, quotechar='"')
            except ValueError:
                block = None
            if block is None or block.shape[1] != len(names) or not np.isfinite(block).all():
                raise _bad_cell(p, names, delimiter, list(zip(numbers or range(first, first + len(keep)), keep)))
            for s, j in zip(store, cols):
                s.append(block[:, j] * scale if scale != 1.0 else block[:, j].copy())
            if t_acc is not None:
                t_acc.update(block[:, t_idx])
            rows += len(block)
    finally:
        src.close()
    if rows < 2:
        raise InputError(f"{p}: need at least 2 rows of data, got {rows}")
    data = np.empty((len(channels), rows))
    for j in range(len(channels)):
        np.concatenate(store[j], out=data[j])
        store[j] = []  # free this channel's chunks before the next one is joined
    return CsvRecord(p, names, channels, data, t_acc.stats() if t_acc is not None else None, tuple(skips))


def sample_rate_from_time(rec: CsvRecord, max_jitter: float) -> float:
    """Sample rate (Hz) of a uniformly sampled time column (s); errors report the worst jitter."""
    t = rec.time
    assert t is not None
    if t.stall_at >= 0:
        i = t.stall_at
        raise InputError(f"{rec.path}: line {rec.line(i)}, column {t.column!r}: time {t.stall[1]:.9g} s does not "
                         f"increase (previous {t.stall[0]:.9g} s)")
    step = (t.last - t.first) / (rec.samples - 1)
    hi, lo = t.max_dt - step, step - t.min_dt
    if abs(hi - lo) <= 1e-9 * step:  # one late sample makes both: report the first step, as a scan would
        dev, i = max(hi, lo), min(t.max_at, t.min_at)
    else:
        dev, i = (hi, t.max_at) if hi > lo else (lo, t.min_at)
    if dev > max_jitter * step:
        raise InputError(
            f"{rec.path}: column {t.column!r}: time stamps are not uniform: worst jitter {dev:.6g} s "
            f"({100 * dev / step:.3g} % of the mean step {step:.6g} s) between lines {rec.line(i)} and "
            f"{rec.line(i + 1)}; resample the data or give --sample-rate")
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


def _sample_rate(args: argparse.Namespace, rec: CsvRecord) -> float:
    """The rate of ``--sample-rate`` or the time column; the two must agree unless forced."""
    if rec.time is None:
        if args.sample_rate is None:
            raise InputError(f"{rec.path}: no time column (looked for {', '.join(TIME_NAMES)}); "
                             f"give --time-column NAME or --sample-rate HZ")
        return float(args.sample_rate)
    if args.sample_rate is None:
        return _positive_rate(sample_rate_from_time(rec, args.max_jitter),
                              f"{rec.path}: the sample rate of column {rec.time.column!r}")
    fs = float(args.sample_rate)
    if not args.force_sample_rate:
        t = rec.time
        span = t.last - t.first
        fs_t = (rec.samples - 1) / span if span > 0 else math.nan
        if not (abs(fs - fs_t) <= RATE_TOLERANCE * fs_t):
            raise InputError(
                f"{rec.path}: --sample-rate {fs:g} Hz contradicts column {t.column!r}, whose time stamps give "
                f"{fs_t:.6g} Hz; drop --sample-rate, or add --force-sample-rate to rate at {fs:g} Hz anyway")
    return fs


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


def _check_magnitude(rec: CsvRecord) -> None:
    """Values beyond ``MAX_ABS_SAMPLE`` (the recorded-file bound of :mod:`hems_vibration.bagio`) are a
    units or export problem, and would overflow the VDV's 4th powers."""
    from hems_vibration.bagio import MAX_ABS_SAMPLE

    for j, name in enumerate(rec.channels):
        i = int(np.argmax(np.abs(rec.data[j])))
        if abs(rec.data[j, i]) > MAX_ABS_SAMPLE:
            raise InputError(f"{rec.path}: line {rec.line(i)}, column {name!r}: value {rec.data[j, i]:.6g} m/s2 is "
                             f"beyond {MAX_ABS_SAMPLE:g} m/s2 (the VDV's 4th powers would overflow); check the data "
                             f"and --units")


def run(args: argparse.Namespace) -> int:
    _check_options(args)
    check_outputs({"FILE": args.file}, {"--json": args.json, "--png": args.png})
    for opt in ("json", "png"):
        if getattr(args, opt):
            check_file_output(getattr(args, opt), f"--{opt}")
    scale = iso2631.to_si(np.ones(1), args.units)[0]
    chosen: dict[str, list] = {}

    def select(names: tuple[str, ...]) -> tuple[str | None, list[str]]:
        # every column-name error before a data row is read
        path = Path(args.file)
        lower = {n.lower(): n for n in names}
        time_col = args.time_column
        if time_col is not None and time_col not in names:
            raise InputError(f"{path}: --time-column {time_col!r} not found; columns: {', '.join(names)}")
        if time_col is None:
            time_col = next((lower[n] for n in TIME_NAMES if n in lower), None)
        if args.columns:
            channels = [c.strip() for spec in args.columns for c in spec.split(",") if c.strip()]
            missing = [c for c in channels if c not in names]
            if missing:
                raise InputError(f"{path}: column(s) {', '.join(map(repr, missing))} not found; "
                                 f"columns: {', '.join(names)}")
        else:
            channels = [n for n in names if n != time_col]
        if not channels:
            raise InputError(f"{path}: no columns to rate")
        chosen["weightings"] = _per_channel(args.weighting, channels, "Wk", "weighting")
        k_text = _per_channel(args.k, channels, "1", "k")
        try:
            chosen["k"] = [float(v) for v in k_text]
        except ValueError:
            raise InputError(f"--k: not a number in {k_text}") from None
        for w in chosen["weightings"]:
            get_weighting(w)  # an unknown name fails now, not after reading the file
        return time_col, channels

    rec = read_csv(args.file, args.delimiter, select, scale)
    fs = _sample_rate(args, rec)
    n = rec.samples
    skip = int(round(args.settle * fs))
    if n - skip < 2:
        raise InputError(f"--settle {args.settle:g} s leaves {max(n - skip, 0)} of the {n} samples "
                         f"({n / fs:.6g} s) of {rec.path}; at least 2 must remain to rate")
    _check_magnitude(rec)
    ratings = rate_chunked(rec.data, fs, rec.channels, chosen["weightings"], chosen["k"], args.settle)
    spectra = [(third_octave_rms(rec.data[j, skip:], fs), third_octave_rms(rec.data[j, skip:], fs, r.weighting, r.k))
               for j, r in enumerate(ratings)]
    # every check passed: write the files, then print (no result on screen for a failed run)
    written = []
    if args.json:
        doc = {"file": str(rec.path), "sample_rate_hz": fs, "samples": n, "units": args.units,
               "settle_s": args.settle,
               "channels": [_channel_json(r, u, w) for r, (u, w) in zip(ratings, spectra)]}
        write_text(args.json, json.dumps(_json_safe(doc), indent=1, allow_nan=False) + "\n", "--json")
        written.append(args.json)
    if args.png:
        with atomic_file(args.png, "--png") as tmp:
            draw_spectra(str(tmp), ratings, spectra, f"{rec.path.name}: one-third-octave band rms")
        written.append(args.png)
    print(f"{rec.path}: {n} samples at {fs:.6g} Hz ({n / fs:.6g} s), units {args.units}")
    print(format_table(ratings))
    for w in written:
        print(f"wrote {w}")
    return 0
