"""What every reader returns, and the decisions all formats share: units, channels, time base.

A :class:`Recording` holds uniformly sampled channels ``[channels x samples]`` in the
units the file declares (``None`` where it declares none) and the sample rate the
time base gives. The time base comes from, in this order of authority:

1. a time column / dataset / variable (``time``, ``t``, ``time_s`` ... in s, or
   ``time_ns`` in integer ns), summarised in one streaming pass (:class:`TimeStats`);
2. a sample-rate attribute of the file (``sample_rate_hz``, ``sample_rate``, ``fs``);
3. a rate the user gives (``--sample-rate``).

Any two that disagree are an error naming both values, unless the user forces
the given rate. A time column must be uniform to ``max_jitter`` of its mean step.
"""

from __future__ import annotations

import bisect
import fnmatch
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.signal_block import NS_PER_S

G0 = 9.80665  # standard gravity, m/s^2 per g
TIME_NAMES = ("time", "t", "time_s", "t_s", "timestamp", "stamp")
TIME_NS_NAMES = ("time_ns",)
RATE_NAMES = ("sample_rate_hz", "sample_rate", "fs")
#: SI factor per unit, per quantity (the unit strings files use)
UNITS = {
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "accel": {"m/s^2": 1.0, "m/s2": 1.0, "m/s²": 1.0, "g": G0},
    "speed": {"rad/s": 1.0, "rpm": 2 * math.pi / 60.0, "hz": 2 * math.pi, "rev/s": 2 * math.pi},
    "time": {"s": 1.0, "ms": 1e-3, "us": 1e-6, "ns": 1e-9},
}
SI = {"length": "m", "accel": "m/s^2", "speed": "rad/s", "time": "s"}
#: relative difference up to which two sample rates are the same rate: the rounding of
#: printed time stamps, not another rate (500 vs 1000 Hz, or 1000 vs 1002 Hz, is refused)
RATE_TOLERANCE = 1e-3
#: rates this close (relative) to a whole number of Hz are that number: the file's
#: decimals, so a time column and a rate attribute of the same data give one rate
SNAP_TOLERANCE = 1e-6
DEFAULT_MAX_JITTER = 0.01


class RecordingError(InputError):
    """A recording that cannot be read (the message names file, place and value)."""


class UnknownChannelError(RecordingError):
    """A requested channel is not in the file."""


class NonUniformSamplingError(RecordingError):
    """The time column is not uniformly sampled (or not increasing)."""


def unit_factor(unit: str, quantity: str, where: str) -> float:
    """SI factor of ``unit`` for ``quantity`` ``length|accel|speed|time``; RecordingError naming ``where``."""
    table = UNITS[quantity]
    key = unit.strip().lower() if quantity in ("speed", "time") else unit.strip()
    if key not in table:
        raise RecordingError(f"{where}: unit {unit!r} is not a {quantity} unit (use {', '.join(table)})")
    return table[key]


def is_unit(text: str) -> bool:
    """Whether ``text`` names a unit of any quantity (a units row of a CSV holds only these)."""
    t = text.strip()
    return any(t in tab or t.lower() in tab for tab in UNITS.values())


_UNIT_RE = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]+?)\s*[\])]\s*$")


def split_unit(header: str) -> tuple[str, str | None]:
    """``'az [g]'`` / ``'az (g)'`` -> ``('az', 'g')``; a plain name has no unit."""
    m = _UNIT_RE.match(header)
    if m and m.group(1):
        return m.group(1), m.group(2)
    return header.strip(), None


# --------------------------------------------------------------------------- time base

@dataclass(frozen=True)
class TimeStats:
    """What the rate and its uniformity check need of a time column (s), gathered in one pass.

    ``min_dt``/``max_dt`` are the extreme steps ``t[i+1] - t[i]`` and ``min_at``/``max_at``
    their ``i`` (samples, 0-based): the worst deviation from the mean step is at one of
    them. ``stall_at``: first ``i`` with ``t[i] <= t[i-1]`` (or -1), ``stall`` its two values.
    ``first_ns``: the first time stamp in ns (exact for an integer ns column).
    """

    column: str
    samples: int
    first: float
    last: float
    min_dt: float
    min_at: int
    max_dt: float
    max_at: int
    stall_at: int
    stall: tuple[float, float]
    first_ns: int
    nonfinite_at: int = -1


class TimeAccumulator:
    """Builds :class:`TimeStats` from consecutive pieces of a time column (s, or int ns)."""

    def __init__(self, column: str, ns: bool = False) -> None:
        self.column, self.ns = column, ns
        self.n = 0
        self.first = self.last = math.nan
        self.first_ns = 0
        self._origin = 0  # ns columns: differences from the first stamp, exact in int64
        self.min_dt, self.min_at, self.max_dt, self.max_at = math.inf, -1, -math.inf, -1
        self.stall_at, self.stall = -1, (math.nan, math.nan)
        self.nonfinite_at = -1

    def update(self, t: np.ndarray) -> None:
        if not len(t):
            return
        if self.ns:
            t = np.asarray(t, dtype=np.int64)
            if self.n == 0:
                self._origin = self.first_ns = int(t[0])
            t = (t - self._origin) / 1e9
        else:
            t = np.asarray(t, dtype=float)
            if self.nonfinite_at < 0 and not np.isfinite(t).all():
                self.nonfinite_at = self.n + int(np.argmax(~np.isfinite(t)))
        if self.n == 0:
            self.first = float(t[0])
            if not self.ns and math.isfinite(self.first):
                self.first_ns = int(round(self.first * NS_PER_S))
            ext, base = t, 0
        else:
            ext, base = np.concatenate(([self.last], t)), self.n - 1
        dt = np.diff(ext)  # dt[i] = step from sample base + i to base + i + 1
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
        return TimeStats(self.column, self.n, self.first, self.last, self.min_dt, self.min_at, self.max_dt,
                         self.max_at, self.stall_at, self.stall, self.first_ns, self.nonfinite_at)


def time_stats(t: np.ndarray, column: str, ns: bool = False) -> TimeStats:
    """:class:`TimeStats` of a whole time vector (s, or int ns with ``ns``)."""
    acc = TimeAccumulator(column, ns)
    acc.update(np.asarray(t).reshape(-1))
    return acc.stats()


@dataclass(frozen=True)
class LineMap:
    """Sample index -> file line (1-based, as an editor shows it) of a text file.

    ``offsets``: ``(first sample, line - sample from there on)``, one entry per
    change (blank and comment lines between data rows shift the offset). Empty for
    binary formats, whose places are sample indices.
    """

    offsets: tuple[tuple[int, int], ...] = ()

    def line(self, sample: int) -> int | None:
        if not self.offsets:
            return None
        i = bisect.bisect_right([r for r, _ in self.offsets], sample) - 1
        return sample + self.offsets[max(i, 0)][1]

    def where(self, sample: int) -> str:
        """``'line N'`` in a text file, ``'sample i'`` otherwise."""
        no = self.line(sample)
        return f"line {no}" if no is not None else f"sample {sample}"


def _snap(rate: float) -> float:
    r = round(rate)
    return float(r) if r > 0 and abs(rate - r) <= SNAP_TOLERANCE * rate else rate


def rate_from_time(src: str, t: TimeStats, lines: LineMap, max_jitter: float = DEFAULT_MAX_JITTER) -> float:
    """Sample rate (Hz) of a uniformly sampled time column; errors name the place of the worst step."""
    col = t.column
    if t.samples < 2:
        raise RecordingError(f"{src}: at least two samples are needed, got {t.samples}")
    if t.nonfinite_at >= 0:
        raise RecordingError(f"{src}: {lines.where(t.nonfinite_at)}, column {col!r}: time value is not finite")
    if t.stall_at >= 0:
        i = t.stall_at
        raise NonUniformSamplingError(
            f"{src}: {lines.where(i)}, column {col!r}: time does not increase at sample {i} "
            f"({t.stall[0]:.9g} -> {t.stall[1]:.9g} s)")
    step = (t.last - t.first) / (t.samples - 1)
    hi, lo = t.max_dt - step, step - t.min_dt
    if abs(hi - lo) <= 1e-9 * step:  # one late sample makes both: report the first step, as a scan would
        dev, i = max(hi, lo), min(t.max_at, t.min_at)
    else:
        dev, i = (hi, t.max_at) if hi > lo else (lo, t.min_at)
    if dev > max_jitter * step:
        dt = t.max_dt if i == t.max_at else t.min_dt
        a, b = lines.line(i), lines.line(i + 1)
        place = f" (between lines {a} and {b})" if a is not None else ""
        raise NonUniformSamplingError(
            f"{src}: column {col!r}: time stamps are not uniform (non-uniform sampling): interval {dt:.9g} s"
            f"{place} at sample {i + 1} differs from the mean step {step:.6g} s; worst jitter {dev:.6g} s "
            f"({100 * dev / step:.3g} % > {100 * max_jitter:g} %); resample the data or give --sample-rate "
            f"with --force-sample-rate")
    return _snap(1.0 / step)


def _same_rate(a: float, b: float) -> bool:
    return abs(a - b) <= RATE_TOLERANCE * max(a, b)


def resolve_rate(src: str, time: TimeStats | None, lines: LineMap, file_rate: float | None,
                 given_rate: float | None, force: bool = False, max_jitter: float = DEFAULT_MAX_JITTER,
                 file_rate_name: str = "sample_rate_hz") -> float:
    """The sample rate (Hz) of a recording from its time column, its rate attribute and a given rate.

    Any two must agree to :data:`RATE_TOLERANCE`; the declared value is then used
    (the given one, else the file's attribute, else the time column's).

    ``force`` makes ``given_rate`` win over the file (the time column is then not checked).
    """
    for value, what in ((file_rate, f"the file's {file_rate_name}"), (given_rate, "--sample-rate")):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise RecordingError(f"{src}: {what} must be a finite number of Hz > 0, got {value!r}")
    if force:
        if given_rate is None:
            raise RecordingError("--force-sample-rate needs --sample-rate HZ")
        return float(given_rate)
    if time is not None:
        fs = rate_from_time(src, time, lines, max_jitter)
        for value, what in ((file_rate, f"the file's {file_rate_name}"), (given_rate, "--sample-rate")):
            if value is not None and not _same_rate(fs, value):
                raise RecordingError(
                    f"{src}: {what} {value:.9g} Hz contradicts column {time.column!r}, whose time stamps give "
                    f"{fs:.9g} Hz; drop one, or add --force-sample-rate to use --sample-rate anyway")
        # a declared rate is exact where printed time stamps carry their rounding
        return float(given_rate if given_rate is not None else file_rate if file_rate is not None else fs)
    if file_rate is not None:
        if given_rate is not None and not _same_rate(file_rate, given_rate):
            raise RecordingError(
                f"{src}: --sample-rate {given_rate:.9g} Hz contradicts the file's {file_rate_name} "
                f"{file_rate:.9g} Hz; drop --sample-rate, or add --force-sample-rate to use it anyway")
        return float(file_rate)
    if given_rate is None:
        raise RecordingError(f"{src}: no time column (looked for {', '.join(TIME_NAMES + TIME_NS_NAMES)}) and "
                             f"no sample rate in the file; give --time-column NAME or --sample-rate HZ")
    return float(given_rate)


# --------------------------------------------------------------------------- channels

def find_time_column(src: str, names: Sequence[str], time_column: str | None) -> str | None:
    """The time column: ``time_column`` if given (must exist), else the first of :data:`TIME_NAMES`."""
    if time_column is not None:
        if time_column not in names:
            raise UnknownChannelError(f"{src}: no time column {time_column!r} (--time-column); "
                                      f"columns: {', '.join(names)}")
        return time_column
    lower = {n.lower(): n for n in reversed(names)}
    return next((lower[n] for n in TIME_NAMES + TIME_NS_NAMES if n in lower), None)


def select_channels(src: str, names: Sequence[str], patterns: Sequence[str] | None,
                    exclude: Sequence[str] = ()) -> tuple[str, ...]:
    """Channels chosen by name or glob pattern (``seat_*``), in the patterns' order, each once.

    Without patterns: every name but ``exclude`` (the time column). A pattern matching
    no channel is an :class:`UnknownChannelError` naming it and the file's channels.
    """
    candidates = [n for n in names if n not in exclude]
    if not patterns:
        chosen = candidates
    else:
        chosen = []
        for p in patterns:
            hits = [p] if p in names else [n for n in candidates if fnmatch.fnmatchcase(n, p)]
            if not hits:
                raise UnknownChannelError(f"{src}: channel {p!r} not found; channels: {', '.join(candidates)}")
            chosen += [h for h in hits if h not in chosen]
    if not chosen:
        raise RecordingError(f"{src}: no data channels (only a time column)")
    return tuple(chosen)


# --------------------------------------------------------------------------- the record

@dataclass(frozen=True, eq=False)
class Recording:
    """Uniformly sampled channels: ``data`` float64 ``[channels x samples]`` in the file's units.

    ``units``: per channel the unit the file declares (``None`` if it does not);
    ``start_ns``: time of the first sample (ns; epoch or relative, as in the file);
    ``lines``: sample -> file line for text files (error messages).
    """

    source: str
    channels: tuple[str, ...]
    units: tuple[str | None, ...]
    data: np.ndarray
    sample_rate_hz: float
    start_ns: int = 0
    lines: LineMap = LineMap()
    time_column: str | None = None

    @property
    def samples(self) -> int:
        return int(self.data.shape[1])

    @property
    def duration_s(self) -> float:
        return self.samples / self.sample_rate_hz

    def column(self, name: str) -> np.ndarray:
        """One channel's samples (a view)."""
        try:
            return self.data[self.channels.index(name)]
        except ValueError:
            raise UnknownChannelError(
                f"{self.source}: no channel {name!r} (channels: {', '.join(self.channels)})") from None

    def where(self, sample: int) -> str:
        return self.lines.where(sample)


def check_values(rec: Recording) -> None:
    """Non-finite samples and samples beyond ``bagio.MAX_ABS_SAMPLE`` are errors naming channel and place."""
    from hems_vibration.bagio import MAX_ABS_SAMPLE

    for j, name in enumerate(rec.channels):
        x = rec.data[j]
        i = int(np.argmax(np.abs(x)))  # NaN wins argmax
        v = float(x[i]) if x.size else 0.0
        if not math.isfinite(v):
            i = int(np.argmax(~np.isfinite(x)))
            raise RecordingError(f"{rec.source}: {rec.where(i)}, column {name!r}: value {str(float(x[i]))!r} is "
                                 f"not a finite number (sample {i})")
        if abs(v) > MAX_ABS_SAMPLE:
            raise RecordingError(f"{rec.source}: {rec.where(i)}, column {name!r}: value {v:.6g} is beyond "
                                 f"{MAX_ABS_SAMPLE:g} (the VDV's 4th powers would overflow): corrupt data or "
                                 f"a wrong unit")


def accel_si(rec: Recording, unit: str | None = None) -> tuple[np.ndarray, tuple[str, ...]]:
    """The channels in m/s^2 ``[channels x samples]`` and the unit each was read in.

    A channel's unit is the file's (units row, ``name [unit]`` header, a dataset's
    ``units`` attribute); ``unit`` (``--units``) is used where the file declares none,
    and must agree with the file where it does. Neither: m/s^2.
    """
    f, used = [], []
    for name, u in zip(rec.channels, rec.units):
        if u is not None and unit is not None and unit_factor(u, "accel", f"{rec.source}: channel {name!r}") != \
                unit_factor(unit, "accel", "--units"):
            raise RecordingError(f"{rec.source}: channel {name!r} is in {u!r} by the file, but --units says "
                                 f"{unit!r}; drop --units or fix the file")
        chosen = u if u is not None else (unit if unit is not None else "m/s^2")
        f.append(unit_factor(chosen, "accel", f"{rec.source}: channel {name!r}"))
        used.append(chosen)
    if all(v == 1.0 for v in f):
        return rec.data, tuple(used)
    return rec.data * np.asarray(f)[:, None], tuple(used)


#: |mean| ranges that betray a unit mistake: 1 g of gravity read as m/s^2 (0.5-1.5) or
#: data declared in g holding ~9.8 (8.5-11)
_GRAVITY_AS_SI = (0.5, 1.5)
_GRAVITY_IN_G = (8.5, 11.0)


def gravity_warnings(rec: Recording, units_used: Sequence[str]) -> list[str]:
    """Warnings for channels whose mean looks like gravity in the other unit (m/s^2 vs g)."""
    out = []
    for name, u, x in zip(rec.channels, units_used, rec.data):
        mean = float(np.mean(x))
        in_g = unit_factor(u, "accel", name) == G0
        lo, hi = _GRAVITY_IN_G if in_g else _GRAVITY_AS_SI
        if lo <= abs(mean) <= hi:
            other = "m/s^2" if in_g else "g"
            out.append(f"warning: {rec.source}: channel {name!r} has mean {mean:.4g} {u}, like 1 g of gravity "
                       f"in {other}: check the units (--units {'m/s2' if in_g else 'g'}?)")
    return out


# --------------------------------------------------------------------------- reading

@dataclass(frozen=True)
class ReadOptions:
    """How to read a recording; ``None`` means "from the file" (detected or declared there).

    channels: names or glob patterns (``seat_*``) to keep, in that order (default:
    every channel but the time). time_column: the time column / dataset / variable
    (s, or integer ns if named ``time_ns``). sample_rate_hz / force_sample_rate: see
    :func:`resolve_rate`. start_ns: time of the first sample (default: the file's).
    group: HDF5 group of the channel datasets. topic: bag topic. delimiter, decimal
    (``.`` or ``,``), units_row (a row of units under the header): the CSV dialect.
    """

    channels: tuple[str, ...] | None = None
    time_column: str | None = None
    sample_rate_hz: float | None = None
    force_sample_rate: bool = False
    max_jitter: float = DEFAULT_MAX_JITTER
    start_ns: int | None = None
    group: str | None = None
    topic: str | None = None
    delimiter: str | None = None
    decimal: str | None = None
    units_row: bool | None = None


@dataclass(frozen=True, eq=False)
class RawChannels:
    """A reader's output before the time base is decided (see :func:`finish`).

    ``time``: the time column's summary (None without one); ``file_rate``: the rate the
    file declares (None if it declares none) under the name ``file_rate_name``;
    ``start_ns``: the file's start time, if it gives one apart from the time column.
    """

    source: str
    channels: tuple[str, ...]
    units: tuple[str | None, ...]
    data: np.ndarray
    time: TimeStats | None = None
    lines: LineMap = LineMap()
    file_rate: float | None = None
    file_rate_name: str = "sample_rate_hz"
    start_ns: int | None = None


def finish(raw: RawChannels, opts: ReadOptions) -> Recording:
    """The :class:`Recording` of a reader's channels: values checked, time base and start decided."""
    n = raw.data.shape[1]
    if raw.time is not None and raw.time.samples != n:
        raise RecordingError(f"{raw.source}: time {raw.time.column!r} has {raw.time.samples} values for {n} samples")
    if n < 2:
        raise RecordingError(f"{raw.source}: at least two samples are needed, got {n}")
    rec = Recording(raw.source, raw.channels, raw.units, raw.data, math.nan, 0, raw.lines,
                    raw.time.column if raw.time is not None else None)
    check_values(rec)
    fs = resolve_rate(raw.source, raw.time, raw.lines, raw.file_rate, opts.sample_rate_hz, opts.force_sample_rate,
                      opts.max_jitter, raw.file_rate_name)
    if opts.start_ns is not None:
        t0 = int(opts.start_ns)
    elif raw.start_ns is not None:
        t0 = int(raw.start_ns)
    elif raw.time is not None:
        t0 = raw.time.first_ns
    else:
        t0 = 0
    return Recording(raw.source, raw.channels, raw.units, raw.data, fs, t0, raw.lines, rec.time_column)
