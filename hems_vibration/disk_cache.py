"""On-disk cache of results that are the same every run (a built model, a designed filter).

An entry is a pickle named ``<name>-<key>.pickle`` in :func:`cache_dir`, where the key is a
content hash of everything the result depends on: the input bytes, the source of the modules
that compute it, the numpy / scipy / Python versions and the BLAS thread settings
(:func:`content_key`). A changed input
is a new key, never a stale result. An unreadable entry is recomputed and overwritten; an
unwritable directory only costs the recomputation. Pickle round trips floats exactly, so a
cached result is bit-identical to a fresh one.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import pickle
import sys
import tempfile
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, TypeVar

from hems_vibration.threads import BLAS_THREAD_VARS

#: environment variable naming the cache directory; ``off`` or empty: no cache
CACHE_ENV = "HEMS_VIBRATION_CACHE_DIR"

T = TypeVar("T")


def cache_dir() -> Path | None:
    """Where caches live: ``$HEMS_VIBRATION_CACHE_DIR`` (``off`` or empty: no cache),
    else ``$XDG_CACHE_HOME/hems_vibration``, else ``~/.cache/hems_vibration``."""
    v = os.environ.get(CACHE_ENV)
    if v is not None:
        return None if v.strip() in ("", "off") else Path(v)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "hems_vibration"


def content_key(modules: Iterable[str], *parts: bytes) -> str:
    """SHA-256 (hex) of ``parts``, the source files of ``modules``, the numpy / scipy /
    Python / pickle versions and the BLAS thread settings: what a cached result is a function of."""
    import numpy
    import scipy

    h = hashlib.sha256()
    for p in parts:
        h.update(len(p).to_bytes(8, "little") + p)
    for name in modules:
        spec = importlib.util.find_spec(name)
        h.update(name.encode() + b"\0" + Path(spec.origin).read_bytes())  # type: ignore[arg-type, union-attr]
    h.update(f"{numpy.__version__} {scipy.__version__} {sys.version} pickle{pickle.HIGHEST_PROTOCOL}".encode())
    # BLAS splits its sums differently by thread count: an eigensolution computed with 2 threads
    # differs from one with 1 in the last bits (a final VI by 8e-11), so they are different keys
    h.update(" ".join(f"{v}={os.environ.get(v)}" for v in BLAS_THREAD_VARS).encode())
    return h.hexdigest()


def cached(name: str, key: str, where: Path | None, build: Callable[[], T],
           valid: Callable[[Any], bool]) -> T:
    """The entry ``name``/``key`` under ``where`` if it is there and ``valid``, else ``build()``
    written there (atomically: a concurrent reader sees the old file or the whole new one)."""
    f = None if where is None else where / f"{name}-{key[:32]}.pickle"
    if f is not None and f.is_file():
        try:
            with f.open("rb") as fh:
                got = pickle.load(fh)
            if valid(got):
                return got
        except Exception:  # truncated / foreign file: rebuild and overwrite it
            pass
    value = build()
    if f is not None:
        try:
            f.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=f.parent, prefix=f.name, suffix=".tmp")
            try:
                with os.fdopen(fd, "wb") as fh:
                    pickle.dump(value, fh, protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(tmp, f)
            except BaseException:
                os.unlink(tmp)
                raise
        except OSError:
            pass
    return value
