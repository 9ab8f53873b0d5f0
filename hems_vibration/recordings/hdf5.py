"""HDF5 recordings: one 1-D dataset per channel, in the root or a given group.

A channel's unit is its dataset attribute ``units`` (or ``unit``); the time base is a
``time``/``t``/... dataset (s) or ``time_ns`` (integer ns), or the group attribute
``sample_rate_hz``/``sample_rate``/``fs``; ``start_ns`` (group attribute) is the time
of the first sample. Only the chosen datasets are read.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hems_vibration.recordings.record import (RATE_NAMES, TIME_NAMES, TIME_NS_NAMES, RawChannels, ReadOptions,
                                              RecordingError, find_time_column, select_channels, time_stats)


def _text(value) -> str | None:
    if value is None:
        return None
    if isinstance(value, bytes):
        return value.decode()
    if isinstance(value, np.ndarray):
        return _text(value.reshape(-1)[0]) if value.size else None
    return str(value)


def read_hdf5(path: str | Path, opts: ReadOptions = ReadOptions()) -> RawChannels:
    """Read the chosen channel datasets of an HDF5 file (see the module docstring)."""
    import h5py

    src = str(path)
    try:
        with h5py.File(path, "r") as f:
            if opts.group:
                if opts.group not in f or not isinstance(f[opts.group], h5py.Group):
                    groups = [k for k, v in f.items() if isinstance(v, h5py.Group)]
                    raise RecordingError(f"{src}: no group {opts.group!r} (--group; groups: "
                                         f"{', '.join(groups) or 'none'})")
                g = f[opts.group]
            else:
                g = f
            file_rate, rate_name = None, "sample_rate_hz"
            for key in RATE_NAMES:
                if key in g.attrs:
                    file_rate, rate_name = float(np.asarray(g.attrs[key]).reshape(-1)[0]), key
                    break
            start_ns = int(np.asarray(g.attrs["start_ns"]).reshape(-1)[0]) if "start_ns" in g.attrs else None
            sets = {k: ds for k, ds in g.items() if isinstance(ds, h5py.Dataset)}
            names = list(sets)
            tcol = find_time_column(src, names, opts.time_column)
            if tcol is None:
                tcol = next((n for n in names if n in TIME_NAMES + TIME_NS_NAMES), None)
            channels = select_channels(src, names, opts.channels, exclude=(tcol,) if tcol else ())
            cols, units = [], []
            for k in channels:
                ds = sets[k]
                if ds.dtype.kind not in "fiu" or ds.ndim != 1:
                    raise RecordingError(f"{src}: dataset {k!r} (shape {ds.shape}, {ds.dtype}) is not a 1-D "
                                         "numeric channel")
                cols.append(k)
                units.append(_text(ds.attrs.get("units", ds.attrs.get("unit"))))
            lens = {k: sets[k].shape[0] for k in cols}
            if len(set(lens.values())) > 1:
                raise RecordingError(f"{src}: channel datasets have different lengths "
                                     + ", ".join(f"{k}={v}" for k, v in lens.items()))
            n = next(iter(lens.values()))
            data = np.empty((len(cols), n))
            for j, k in enumerate(cols):
                data[j] = sets[k][()]
            time = None
            if tcol is not None:
                ns = tcol.lower() in TIME_NS_NAMES
                t = np.asarray(sets[tcol][()]).reshape(-1)
                time = time_stats(t.astype(np.int64) if ns else t.astype(float), tcol, ns)
    except RecordingError:
        raise
    except Exception as exc:
        raise RecordingError(f"{src}: cannot read HDF5 file: {exc}") from None
    return RawChannels(src, tuple(channels), tuple(units), data, time, file_rate=file_rate,
                       file_rate_name=rate_name, start_ns=start_ns)
