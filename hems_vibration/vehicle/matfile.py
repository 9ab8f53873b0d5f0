"""Read MATLAB .mat files (v4/v5/v7 through scipy.io, v7.3 = HDF5 through h5py).

:func:`read_mat` returns every top-level variable as a float/integer numpy
array in MATLAB orientation (rows x columns, as MATLAB shows it), or as a list
of strings for cell arrays of char and char matrices. Structs, sparse and
complex data are rejected with a message naming the file and variable.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.errors import InputError

__all__ = ["read_mat", "mat_strings"]


def mat_strings(val: Any, src: str, key: str) -> list[str]:
    """Strings of a scipy.io cell array / char array / str; InputError otherwise."""
    if isinstance(val, str):
        return [val]
    arr = np.asarray(val)
    if arr.dtype.kind in "US":
        if arr.ndim <= 1:
            return [str(s).strip() for s in arr.reshape(-1)]
        return ["".join(r).strip() for r in arr.reshape(arr.shape[0], -1)]
    if arr.dtype == object:
        out = []
        for e in arr.reshape(-1, order="F"):
            e = np.asarray(e)
            if e.dtype.kind in "US":
                out.append("".join(str(x) for x in e.reshape(-1)).strip())
            elif e.size == 0:
                out.append("")
            else:
                raise InputError(f"{src}: variable {key!r}: entries must be strings, got {e!r}")
        return out
    raise InputError(f"{src}: variable {key!r} must be a cell array of strings or a char matrix")


def _h5_value(f: Any, obj: Any, src: str, key: str) -> Any:
    import h5py

    cls = obj.attrs.get("MATLAB_class", b"")
    cls = cls.decode() if isinstance(cls, bytes) else str(cls)
    if obj.attrs.get("MATLAB_empty", 0):
        return [] if cls in ("cell", "char") else np.zeros((0, 0))
    data = obj[()]
    if cls == "cell" or data.dtype == h5py.ref_dtype or data.dtype.kind == "O":
        out = []
        for ref in np.asarray(data).T.reshape(-1):
            s = np.asarray(f[ref][()])
            out.append("".join(chr(int(c)) for c in s.T.reshape(-1) if int(c) != 0).strip())
        return out
    if cls == "char":
        a = np.asarray(data).T
        if a.ndim == 1:
            a = a.reshape(1, -1)
        return ["".join(chr(int(c)) for c in row if int(c) != 0).strip() for row in a]
    arr = np.asarray(data)
    if arr.dtype.names:
        raise InputError(f"{src}: variable {key!r} is complex or compound; only real matrices are supported")
    return arr.T  # HDF5 holds MATLAB's column-major data with reversed dimensions


def read_mat(path: str | Path) -> dict[str, Any]:
    """Top-level variables of a .mat file (numeric arrays 2-D as in MATLAB; strings as lists)."""
    p = Path(path)
    src = str(p)
    if not p.is_file():
        raise InputError(f"{src}: no such file")
    import h5py

    out: dict[str, Any] = {}
    if h5py.is_hdf5(p):
        try:
            with h5py.File(p, "r") as f:
                for k in f.keys():
                    if k.startswith("#"):
                        continue
                    obj = f[k]
                    if isinstance(obj, h5py.Dataset):
                        out[k] = _h5_value(f, obj, src, k)
                    else:
                        raise InputError(f"{src}: variable {k!r} is a struct/group; save plain variables")
        except InputError:
            raise
        except Exception as exc:
            raise InputError(f"{src}: cannot read MATLAB v7.3 (HDF5) file: {exc}") from None
        return out
    import scipy.io

    try:
        raw = scipy.io.loadmat(p, squeeze_me=False, chars_as_strings=True)
    except Exception as exc:
        raise InputError(f"{src}: not a readable MATLAB .mat file: {exc}") from None
    for k, v in raw.items():
        if k.startswith("__"):
            continue
        if isinstance(v, str) or (isinstance(v, np.ndarray) and v.dtype.kind in "USO"):
            out[k] = mat_strings(v, src, k)
        elif isinstance(v, np.ndarray) and v.dtype.names:
            raise InputError(f"{src}: variable {k!r} is a struct; save plain variables")
        elif hasattr(v, "toarray"):
            raise InputError(f"{src}: variable {k!r} is sparse; save full matrices")
        else:
            out[k] = np.asarray(v)
    return out
