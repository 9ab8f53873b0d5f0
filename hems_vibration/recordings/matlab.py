"""MATLAB .mat recordings (v5/v7 through scipy.io, v7.3 through h5py; see :mod:`hems_vibration.vehicle.matfile`).

Either one vector per channel, or a matrix ``data`` [samples x channels] (or
channels x samples) with a cellstr ``channels``; a time vector ``time``/``t``/... (s)
or ``time_ns`` (ns), or a scalar ``sample_rate_hz``/``sample_rate``/``fs``; optional
``units`` (cellstr, one per channel, in order) and ``start_ns``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.recordings.record import (RATE_NAMES, TIME_NAMES, TIME_NS_NAMES, RawChannels, ReadOptions,
                                              RecordingError, find_time_column, select_channels, time_stats)


def read_matlab(path: str | Path, opts: ReadOptions = ReadOptions()) -> RawChannels:
    """Read the chosen channels of a .mat file (see the module docstring)."""
    from hems_vibration.vehicle.matfile import read_mat

    src = str(path)
    try:
        v: dict[str, Any] = read_mat(path)
    except RecordingError:
        raise
    except InputError as exc:
        raise RecordingError(str(exc)) from None
    scalars = {}
    for key in RATE_NAMES + ("start_ns",):
        if key in v and not isinstance(v[key], list) and np.asarray(v[key]).size == 1:
            scalars[key] = np.asarray(v.pop(key)).reshape(-1)[0]
    units_list = v.pop("units", None)
    if "data" in v:
        data = np.asarray(v.pop("data"), dtype=float)
        names = v.pop("channels", None)
        if not isinstance(names, list):
            raise RecordingError(f"{src}: matrix 'data' needs a cellstr 'channels' with one name per column")
        if data.ndim != 2 or data.shape[1] != len(names):
            if data.ndim == 2 and data.shape[0] == len(names):
                data = data.T  # channels x samples
            else:
                raise RecordingError(f"{src}: 'data' has shape {data.shape} for {len(names)} channels")
        vectors = {n: data[:, j] for j, n in enumerate(names)}
        extra = {k: val for k, val in v.items() if not isinstance(val, list)}
    else:
        vectors, extra, names = {}, {}, []
        for k, val in v.items():
            if isinstance(val, list):
                continue
            arr = np.asarray(val)
            if arr.dtype.kind not in "fiub" or arr.ndim > 2 or min(arr.shape, default=0) != 1:
                raise RecordingError(f"{src}: variable {k!r} with shape {arr.shape} is not a channel vector")
            vectors[k] = arr.reshape(-1)
            names.append(k)
    if units_list is not None and len(units_list) != len(names):
        raise RecordingError(f"{src}: 'units' has {len(units_list)} entries for {len(names)} channels")
    unit_of = dict(zip(names, units_list)) if units_list is not None else {}
    time_vars = {**vectors, **{k: np.asarray(x).reshape(-1) for k, x in extra.items()}}
    tcol = find_time_column(src, list(time_vars), opts.time_column)
    if tcol is None:
        tcol = next((n for n in time_vars if n in TIME_NAMES + TIME_NS_NAMES), None)
    channels = select_channels(src, names, opts.channels, exclude=(tcol,) if tcol else ())
    lens = {k: vectors[k].size for k in channels}
    if len(set(lens.values())) > 1:
        raise RecordingError(f"{src}: channel vectors have different lengths "
                             + ", ".join(f"{k}={n}" for k, n in lens.items()))
    data = np.empty((len(channels), next(iter(lens.values()))))
    for j, k in enumerate(channels):
        data[j] = vectors[k]
    time = None
    if tcol is not None:
        ns = tcol.lower() in TIME_NS_NAMES
        t = time_vars[tcol]
        time = time_stats(t.astype(np.int64) if ns else t.astype(float), tcol, ns)
    rate_key = next((k for k in RATE_NAMES if k in scalars), None)
    return RawChannels(src, tuple(channels), tuple(unit_of.get(k) or None for k in channels), data, time,
                       file_rate=float(scalars[rate_key]) if rate_key else None,
                       file_rate_name=rate_key or "sample_rate_hz",
                       start_ns=int(scalars["start_ns"]) if "start_ns" in scalars else None)
