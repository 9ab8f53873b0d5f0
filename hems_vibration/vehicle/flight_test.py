"""Flight-test data in: CSV, MATLAB .mat and HDF5 recordings -> SignalBlock bags.

A recording holds uniformly sampled channels (strut elongations or floor
accelerations, optionally a rotor-speed channel) and either a time column
(seconds; epoch or relative) or a declared sample rate. Import maps source
channel names to contract names (``SG_FL=strut1:elongation``,
``acc_3L_z=3L.z:acc``, rotor speed to ``rotor.speed``), converts units to SI
(lengths ``m``, ``mm``, ``um`` -> m; accelerations ``m/s^2``, ``g`` -> m/s^2;
rotor speed ``rad/s``, ``rpm``, ``Hz`` (rev/s) -> rad/s) and writes a rosbag2
bag (MCAP, SignalBlock messages) whose stamps are exact: block stamp = start
time + first_sample_index / sample_rate, start time = the first sample's time.

Layouts read:

- **CSV**: one header row of channel names (``name`` or ``name [unit]``);
  ``#`` comment lines ignored; delimiter ``,`` ``;`` or tab; a time column
  ``time``/``t``/``time_s`` (s) or ``time_ns`` (integer ns), or no time column
  and a given sample rate.
- **MATLAB .mat** (v5/v7/v7.3): either one vector per channel or a matrix
  ``data`` [samples x channels] with ``channels`` (cellstr); time vector
  ``time``/``t`` or scalar ``sample_rate``/``fs``; optional ``units``
  (cellstr, one per channel, same order) and ``start_ns``.
- **HDF5** (``.h5``/``.hdf5``): one 1-D dataset per channel (in the root or a
  given group), unit in the dataset attribute ``units``; ``time`` dataset or
  the group attribute ``sample_rate_hz``.

Errors (all :class:`~hems_vibration.errors.InputError`, message naming the
file): :class:`FlightDataError` (unreadable/malformed file, unknown unit),
:class:`UnknownChannelError`, :class:`NonUniformSamplingError`.
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.signal_block import NS_PER_S, Block, split_record

__all__ = [
    "G0",
    "TOPICS",
    "FlightDataError",
    "UnknownChannelError",
    "NonUniformSamplingError",
    "Recording",
    "ImportResult",
    "read_recording",
    "uniform_rate",
    "unit_factor",
    "kind_of",
    "recording_blocks",
    "import_recording",
]

G0 = 9.80665
ROTOR_SPEED = "rotor.speed"
TOPICS = {"elongation": "/hems/strut_elongation", "accel": "/hems/floor_accel"}
TIME_NAMES = ("time", "t", "time_s", "timestamp")
TIME_NS_NAMES = ("time_ns",)
RATE_NAMES = ("sample_rate", "sample_rate_hz", "fs")
UNITS = {
    "length": {"m": 1.0, "mm": 1e-3, "um": 1e-6},
    "accel": {"m/s^2": 1.0, "m/s2": 1.0, "g": G0},
    "speed": {"rad/s": 1.0, "rpm": 2 * math.pi / 60.0, "hz": 2 * math.pi, "rev/s": 2 * math.pi},
}
SI = {"length": "m", "accel": "m/s^2", "speed": "rad/s"}
_ELONG_RE = re.compile(r"^[A-Za-z0-9_\-]+:elongation$")
_ACC_RE = re.compile(r"^[A-Za-z0-9_\-]+\.(x|y|z):acc$")


class FlightDataError(InputError):
    """A flight-test file that cannot be imported (the message names file and problem)."""


class UnknownChannelError(FlightDataError):
    """A requested channel is not in the file."""


class NonUniformSamplingError(FlightDataError):
    """The time column is not uniformly sampled (or not increasing)."""


@dataclass(frozen=True, eq=False)
class Recording:
    """Raw recording: data ``[samples x channels]`` in source units.

    units: per channel the unit the file declares (``None`` if it does not);
    start_ns: time of the first sample (ns; epoch or relative, as in the file).
    """

    data: np.ndarray
    channels: tuple[str, ...]
    units: tuple[str | None, ...]
    sample_rate_hz: float
    start_ns: int
    source: str
    time_s: np.ndarray | None = None

    @property
    def samples(self) -> int:
        return int(self.data.shape[0])

    def column(self, name: str) -> np.ndarray:
        try:
            return self.data[:, self.channels.index(name)]
        except ValueError:
            raise UnknownChannelError(
                f"{self.source}: no channel {name!r} (channels: {', '.join(self.channels)})") from None


@dataclass(frozen=True)
class ImportResult:
    bag: str
    topic: str
    blocks: int
    samples: int
    sample_rate_hz: float
    channels: tuple[str, ...]
    units: tuple[str, ...]
    start_ns: int
    ignored: tuple[str, ...]


# --------------------------------------------------------------------------- units and kinds

def unit_factor(unit: str, quantity: str, where: str) -> float:
    """SI factor of ``unit`` for ``quantity`` ``length|accel|speed``."""
    table = UNITS[quantity]
    key = unit.strip().lower() if quantity == "speed" else unit.strip()
    if key not in table:
        raise FlightDataError(f"{where}: unit {unit!r} is not a {quantity} unit (use {', '.join(table)})")
    return table[key]


def kind_of(dst: str) -> str:
    """``elongation`` | ``accel`` | ``speed`` for a destination channel name; InputError otherwise."""
    if dst == ROTOR_SPEED:
        return "speed"
    if _ELONG_RE.match(dst):
        return "elongation"
    if _ACC_RE.match(dst):
        return "accel"
    raise FlightDataError(
        f"destination channel {dst!r} is not 'strutN:elongation', '<point>.<x|y|z>:acc' or 'rotor.speed'")


_QUANTITY = {"elongation": "length", "accel": "accel", "speed": "speed"}


# --------------------------------------------------------------------------- time base

def uniform_rate(t: np.ndarray, src: str, rel_tol: float = 0.01) -> float:
    """Sample rate (Hz) of a uniformly sampled time vector (s).

    Each interval must be within ``rel_tol`` of the mean interval; rates within
    1e-6 of a whole number of Hz are snapped to it (the file's decimals).
    """
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size < 2:
        raise FlightDataError(f"{src}: at least two samples are needed, got {t.size}")
    if not np.all(np.isfinite(t)):
        k = int(np.argmax(~np.isfinite(t)))
        raise FlightDataError(f"{src}: time value {t[k]} at sample {k} is not finite")
    dt = np.diff(t)
    if np.any(dt <= 0):
        k = int(np.argmax(dt <= 0))
        raise NonUniformSamplingError(
            f"{src}: time is not increasing at sample {k + 1} ({t[k]!r} -> {t[k + 1]!r} s)")
    mean = (t[-1] - t[0]) / (t.size - 1)
    dev = np.abs(dt - mean) / mean
    if dev.max() > rel_tol:
        k = int(np.argmax(dev))
        raise NonUniformSamplingError(
            f"{src}: non-uniform sampling: interval {dt[k]:.9g} s at sample {k + 1} differs from the mean "
            f"{mean:.9g} s by {100 * dev[k]:.3g} % (> {100 * rel_tol:g} %); resample the data first")
    rate = 1.0 / mean
    if abs(rate - round(rate)) <= 1e-6 * rate:
        rate = float(round(rate))
    return rate


def _time_base(src: str, t: np.ndarray | None, t_ns: np.ndarray | None, rate: float | None,
               start_ns: int | None, n: int, force_rate: bool = False) -> tuple[float, int, np.ndarray | None]:
    """(rate Hz, start ns, time vector or None); a given ``rate`` must agree with the file's time unless forced."""
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise FlightDataError(f"{src}: sample rate must be finite and > 0, got {rate}")
    if t_ns is not None:
        t_ns = np.asarray(t_ns).astype(np.int64).reshape(-1)
        t0 = int(t_ns[0]) if start_ns is None else start_ns
        if force_rate and rate is not None:
            return float(rate), t0, None
        fs = uniform_rate((t_ns - t_ns[0]) / 1e9, src)
        _check_rate(src, fs, rate)
        return fs, t0, None
    if t is not None:
        t0 = int(round(float(t[0]) * NS_PER_S)) if start_ns is None else start_ns
        if force_rate and rate is not None:
            return float(rate), t0, None  # the time column is not this rate's: do not keep it
        fs = uniform_rate(t, src)
        _check_rate(src, fs, rate)
        return fs, t0, np.asarray(t, float)
    if rate is None:
        raise FlightDataError(f"{src}: no time column ({'/'.join(TIME_NAMES)}) and no sample rate given")
    return float(rate), 0 if start_ns is None else start_ns, None


def _check_rate(src: str, fs: float, rate: float | None) -> None:
    if rate is not None and abs(rate - fs) > 1e-6 * fs:
        raise FlightDataError(f"{src}: the time column gives {fs:.9g} Hz but the sample rate (--sample-rate or "
                              f"the file's) is {rate:.9g} Hz; drop one, or add --force-sample-rate to use "
                              f"{rate:.9g} Hz anyway")


# --------------------------------------------------------------------------- readers

_UNIT_RE = re.compile(r"^\s*(.*?)\s*[\[(]\s*([^\])]+?)\s*[\])]\s*$")


def _split_unit(header: str) -> tuple[str, str | None]:
    m = _UNIT_RE.match(header)
    if m:
        return m.group(1), m.group(2)
    return header.strip(), None


def _read_csv(p: Path, src: str, time_column: str | None) -> tuple[list[str], list[str | None], np.ndarray,
                                                                    Any]:
    try:
        text = p.read_text(encoding="utf-8-sig")  # an Excel export's byte-order mark is not a name
    except UnicodeDecodeError:
        raise FlightDataError(f"{src}: not a text (CSV) file") from None
    lines = [(k + 1, ln) for k, ln in enumerate(text.splitlines()) if ln.strip() and not ln.lstrip().startswith("#")]
    if len(lines) < 2:
        raise FlightDataError(f"{src}: needs a header row and at least one data row")
    head_no, head = lines[0]
    delim = "\t" if "\t" in head else (";" if head.count(";") > head.count(",") else ",")
    header = next(csv.reader([head], delimiter=delim))
    names, units = zip(*(_split_unit(h) for h in header))
    names = list(names)
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise FlightDataError(f"{src}: column {dup!r} appears more than once in the header (line {head_no})")
    if any(not n for n in names):
        raise FlightDataError(f"{src}: empty column name in the header (line {head_no})")
    body = "\n".join(ln for _, ln in lines[1:])
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=delim, ndmin=2, dtype=float)
    except ValueError:
        data = None
    if data is None or data.shape[1] != len(names):
        for no, ln in lines[1:]:
            cells = next(csv.reader([ln], delimiter=delim))
            if len(cells) != len(names):
                raise FlightDataError(f"{src}: line {no} has {len(cells)} values, the header has {len(names)}")
            for name, c in zip(names, cells):
                try:
                    float(c)
                except ValueError:
                    raise FlightDataError(f"{src}: line {no}, column {name!r}: {c!r} is not a number") from None
        raise FlightDataError(f"{src}: cannot parse the data rows")
    line_of = [no for no, _ in lines[1:]]
    return names, list(units), data, line_of


def _read_mat(p: Path, src: str) -> tuple[list[str], list[str | None], np.ndarray, dict[str, Any]]:
    from hems_vibration.vehicle.matfile import read_mat

    try:
        v = read_mat(p)
    except FlightDataError:
        raise
    except InputError as exc:
        raise FlightDataError(str(exc)) from None
    meta: dict[str, Any] = {}
    for key in TIME_NAMES + TIME_NS_NAMES + RATE_NAMES + ("start_ns",):
        if key in v and not isinstance(v[key], list):
            meta[key] = np.asarray(v.pop(key), dtype=float if key not in TIME_NS_NAMES + ("start_ns",) else np.int64)
    units_list = v.pop("units", None)
    if "data" in v:
        data = np.asarray(v.pop("data"), dtype=float)
        names = v.pop("channels", None)
        if not isinstance(names, list):
            raise FlightDataError(f"{src}: matrix 'data' needs a cellstr 'channels' with one name per column")
        if data.ndim != 2 or data.shape[1] != len(names):
            if data.ndim == 2 and data.shape[0] == len(names) and data.shape[1] != len(names):
                data = data.T  # channels x samples
            else:
                raise FlightDataError(f"{src}: 'data' has shape {data.shape} for {len(names)} channels")
    else:
        names, cols = [], []
        for k, val in v.items():
            if isinstance(val, list):
                continue
            arr = np.asarray(val)
            if arr.dtype.kind not in "fiub" or min(arr.shape) != 1:
                raise FlightDataError(f"{src}: variable {k!r} with shape {arr.shape} is not a channel vector")
            names.append(k)
            cols.append(arr.reshape(-1).astype(float))
        if not cols:
            raise FlightDataError(f"{src}: no channel vectors found")
        lens = {c.size for c in cols}
        if len(lens) != 1:
            raise FlightDataError(f"{src}: channel vectors have different lengths "
                                  + ", ".join(f"{n}={c.size}" for n, c in zip(names, cols)))
        data = np.column_stack(cols)
    if units_list is not None and len(units_list) != len(names):
        raise FlightDataError(f"{src}: 'units' has {len(units_list)} entries for {len(names)} channels")
    units = list(units_list) if units_list is not None else [None] * len(names)
    return list(names), [u or None for u in units], data, meta


def _read_h5(p: Path, src: str, group: str | None) -> tuple[list[str], list[str | None], np.ndarray, dict]:
    import h5py

    meta: dict[str, Any] = {}
    try:
        with h5py.File(p, "r") as f:
            g = f[group] if group else f
            for key in RATE_NAMES:
                if key in g.attrs:
                    meta[key] = float(np.asarray(g.attrs[key]).reshape(-1)[0])
            if "start_ns" in g.attrs:
                meta["start_ns"] = int(np.asarray(g.attrs["start_ns"]).reshape(-1)[0])
            names, units, cols = [], [], []
            for k, ds in g.items():
                if not isinstance(ds, h5py.Dataset):
                    continue
                arr = np.asarray(ds[()])
                if k in TIME_NAMES:
                    meta[k] = arr.astype(float).reshape(-1)
                    continue
                if k in TIME_NS_NAMES:
                    meta[k] = arr.astype(np.int64).reshape(-1)
                    continue
                if arr.dtype.kind not in "fiu" or arr.ndim != 1:
                    raise FlightDataError(f"{src}: dataset {k!r} (shape {arr.shape}, {arr.dtype}) is not a 1-D "
                                          "numeric channel")
                u = ds.attrs.get("units", ds.attrs.get("unit"))
                if isinstance(u, bytes):
                    u = u.decode()
                names.append(k)
                units.append(str(u) if u is not None else None)
                cols.append(arr.astype(float))
    except FlightDataError:
        raise
    except KeyError:
        raise FlightDataError(f"{src}: no group {group!r}") from None
    except Exception as exc:
        raise FlightDataError(f"{src}: cannot read HDF5 file: {exc}") from None
    if not cols:
        raise FlightDataError(f"{src}: no channel datasets found")
    lens = {c.size for c in cols}
    if len(lens) != 1:
        raise FlightDataError(f"{src}: channel datasets have different lengths "
                              + ", ".join(f"{n}={c.size}" for n, c in zip(names, cols)))
    return names, units, np.column_stack(cols), meta


def read_recording(path: str | Path, time_column: str | None = None, sample_rate_hz: float | None = None,
                   start_ns: int | None = None, group: str | None = None,
                   force_sample_rate: bool = False) -> Recording:
    """Read a CSV / .mat / HDF5 flight-test recording (see module docstring).

    ``sample_rate_hz`` must agree with the file's time base, if it has one, unless
    ``force_sample_rate``.
    """
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise FlightDataError(f"{src}: no such file")
    suffix = p.suffix.lower()
    t = t_ns = None
    rate = sample_rate_hz
    if suffix in (".csv", ".txt", ".tsv"):
        names, units, data, line_of = _read_csv(p, src, time_column)
        tcol = time_column
        if tcol is None:
            tcol = next((n for n in names if n.lower() in TIME_NAMES + TIME_NS_NAMES), None)
        elif tcol not in names:
            raise UnknownChannelError(f"{src}: no time column {tcol!r} (columns: {', '.join(names)})")
        if tcol is not None:
            k = names.index(tcol)
            if tcol.lower() in TIME_NS_NAMES:
                t_ns = data[:, k]
                if np.any(np.abs(t_ns) > 2**53):
                    # float64 cannot hold ns epoch stamps exactly: re-read the column as integers
                    rows = [ln for ln in p.read_text(encoding="utf-8-sig").splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
                    delim = "\t" if "\t" in rows[0] else (";" if rows[0].count(";") > rows[0].count(",") else ",")
                    t_ns = np.array([int(next(csv.reader([r], delimiter=delim))[k]) for r in rows[1:]], dtype=np.int64)
            else:
                t = data[:, k]
            data = np.delete(data, k, axis=1)
            del names[k], units[k]
    elif suffix == ".mat":
        names, units, data, meta = _read_mat(p, src)
        line_of = None
        t = next((meta[k] for k in TIME_NAMES if k in meta), None)
        t_ns = next((meta[k] for k in TIME_NS_NAMES if k in meta), None)
        if rate is None and any(k in meta for k in RATE_NAMES):
            rate = float(next(meta[k] for k in RATE_NAMES if k in meta).reshape(-1)[0])
        if start_ns is None and "start_ns" in meta:
            start_ns = int(np.asarray(meta["start_ns"]).reshape(-1)[0])
        if t is not None:
            t = np.asarray(t, float).reshape(-1)
    elif suffix in (".h5", ".hdf5", ".hdf"):
        names, units, data, meta = _read_h5(p, src, group)
        line_of = None
        t = next((meta[k] for k in TIME_NAMES if k in meta), None)
        t_ns = next((meta[k] for k in TIME_NS_NAMES if k in meta), None)
        if rate is None and any(k in meta for k in RATE_NAMES):
            rate = next(meta[k] for k in RATE_NAMES if k in meta)
        if start_ns is None and "start_ns" in meta:
            start_ns = meta["start_ns"]
    else:
        raise FlightDataError(f"{src}: unknown file type {p.suffix!r} (use .csv, .mat, .h5/.hdf5)")
    if not names:
        raise FlightDataError(f"{src}: no data channels (only a time column)")
    n = data.shape[0]
    for arr, label in ((t, "time"), (t_ns, "time_ns")):
        if arr is not None and np.asarray(arr).size != n:
            raise FlightDataError(f"{src}: {label} has {np.asarray(arr).size} values for {n} samples")
    bad = ~np.isfinite(data)
    if bad.any():
        i, j = (int(x) for x in np.argwhere(bad)[0])
        where = f" (line {line_of[i]})" if line_of else ""
        raise FlightDataError(f"{src}: channel {names[j]!r} has a non-finite value at sample {i}{where}")
    from hems_vibration.bagio import MAX_ABS_SAMPLE

    if data.size and np.max(np.abs(data)) > MAX_ABS_SAMPLE:
        i, j = np.unravel_index(int(np.argmax(np.abs(data))), data.shape)
        where = f" (line {line_of[i]})" if line_of else ""
        raise FlightDataError(f"{src}: channel {names[j]!r}, sample {i}{where}: value {data[i, j]:.6g} is beyond "
                              f"{MAX_ABS_SAMPLE:g} (corrupt data or a wrong unit)")
    fs, t0, tvec = _time_base(src, t, t_ns, rate, start_ns, n, force_sample_rate)
    return Recording(np.ascontiguousarray(data), tuple(names), tuple(units), fs, int(t0), src, tvec)


# --------------------------------------------------------------------------- import

def _parse_pairs(pairs: Mapping[str, str] | Sequence[str] | None, what: str) -> dict[str, str]:
    if pairs is None:
        return {}
    if isinstance(pairs, Mapping):
        return {str(k): str(v) for k, v in pairs.items()}
    out: dict[str, str] = {}
    for p in pairs:
        if "=" not in p:
            raise FlightDataError(f"{what} {p!r}: expected SOURCE=VALUE")
        k, v = p.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def recording_blocks(rec: Recording, mapping: Mapping[str, str] | Sequence[str] | None = None,
                     units: Mapping[str, str] | Sequence[str] | None = None, default_unit: str | None = None,
                     rotor_speed: str | None = None, rotor_speed_unit: str | None = None,
                     kind: str | None = None, block_s: float = 0.1,
                     frame_id: str = "base_link") -> tuple[list[Block], str, tuple[str, ...]]:
    """Blocks of the mapped channels in SI units; returns (blocks, kind, ignored source channels).

    mapping: source -> destination name (``{"SG1": "strut1:elongation"}`` or
    ``["SG1=strut1:elongation"]``); without it, source channels already named
    like destinations are taken. units: per-source unit; default_unit: for
    the others (else the file's own units). rotor_speed: source channel of the
    rotor speed (carried as ``rotor.speed`` in rad/s). kind: ``elongation`` |
    ``accel`` (default: from the destination names).
    """
    src = rec.source
    mp = _parse_pairs(mapping, "channel mapping")
    un = _parse_pairs(units, "unit")
    if not mp:
        mp = {c: c for c in rec.channels if c != ROTOR_SPEED and (_ELONG_RE.match(c) or _ACC_RE.match(c))}
        if not mp:
            raise UnknownChannelError(
                f"{src}: no channel is named like a destination (strutN:elongation, <point>.<axis>:acc); give a "
                f"mapping SOURCE=DESTINATION (channels: {', '.join(rec.channels)})")
    if rotor_speed is not None:
        if rotor_speed in mp:
            raise FlightDataError(f"{src}: channel {rotor_speed!r} is mapped twice (data and rotor speed)")
        mp[rotor_speed] = ROTOR_SPEED
    for s in list(mp) + list(un):
        if s not in rec.channels:
            raise UnknownChannelError(f"{src}: no channel {s!r} (channels: {', '.join(rec.channels)})")
    dsts = list(mp.values())
    if len(set(dsts)) != len(dsts):
        dup = next(d for d in dsts if dsts.count(d) > 1)
        raise FlightDataError(f"{src}: destination {dup!r} is mapped from more than one source channel")
    kinds = {}
    for s, d in mp.items():
        try:
            kinds[s] = kind_of(d)
        except FlightDataError as exc:
            raise FlightDataError(f"{src}: mapping {s}={d}: {exc}") from None
    data_kinds = {k for k in kinds.values() if k != "speed"}
    if not data_kinds:
        raise FlightDataError(f"{src}: only a rotor-speed channel mapped; map strut or acceleration channels too")
    if kind is None:
        if len(data_kinds) > 1:
            raise FlightDataError(f"{src}: mix of strut elongations and accelerations; import them separately")
        kind = data_kinds.pop()
    elif kind not in TOPICS:
        raise FlightDataError(f"kind must be one of {', '.join(TOPICS)}, got {kind!r}")
    elif data_kinds != {kind}:
        bad = next(d for s, d in mp.items() if kinds[s] not in (kind, "speed"))
        raise FlightDataError(f"{src}: destination {bad!r} is not a {kind} channel")
    cols, out_names, out_units = [], [], []
    for s, d in mp.items():
        q = _QUANTITY[kinds[s]]
        unit = un.get(s) or (rotor_speed_unit if d == ROTOR_SPEED else None) or \
            (default_unit if d != ROTOR_SPEED else None) or rec.units[rec.channels.index(s)]
        if unit is None:
            raise FlightDataError(f"{src}: unit of channel {s!r} unknown (the file gives none): "
                                  f"give it (one of {', '.join(UNITS[q])})")
        f = unit_factor(unit, q, f"{src}: channel {s!r}")
        col = rec.column(s)
        cols.append(col * f if f != 1.0 else col.copy())
        out_names.append(d)
        out_units.append(SI[q])
    data = np.column_stack(cols)
    if not (block_s > 0 and math.isfinite(block_s)):
        raise FlightDataError(f"block length must be > 0 s, got {block_s}")
    nb = max(1, int(round(block_s * rec.sample_rate_hz)))
    blocks = split_record(data, out_names, out_units, rec.sample_rate_hz, nb, stream_start_ns=rec.start_ns,
                          frame_id=frame_id)
    ignored = tuple(c for c in rec.channels if c not in mp)
    return blocks, kind, ignored


def import_recording(path: str | Path, out: str | Path, topic: str | None = None, storage: str = "mcap",
                     time_column: str | None = None, sample_rate_hz: float | None = None,
                     start_ns: int | None = None, group: str | None = None, force_sample_rate: bool = False,
                     **kw: Any) -> ImportResult:
    """Read a recording and write it as a SignalBlock bag; keyword arguments as :func:`recording_blocks`."""
    from hems_vibration import bagio

    rec = read_recording(path, time_column=time_column, sample_rate_hz=sample_rate_hz, start_ns=start_ns,
                         group=group, force_sample_rate=force_sample_rate)
    blocks, kind, ignored = recording_blocks(rec, **kw)
    topic = topic or TOPICS[kind]
    n = bagio.write_blocks(out, topic, blocks, storage=storage)
    b0 = blocks[0]
    return ImportResult(str(out), topic, n, rec.samples, rec.sample_rate_hz, b0.channels, b0.units,
                        rec.start_ns, ignored)
