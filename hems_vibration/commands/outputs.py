"""Output files of the commands: never onto an input, and written whole or not at all.

Every command that writes files (``--json``, ``--csv``, ``--png``, ``--png-dir``,
``-o``, ``--record-dir``) calls :func:`check_outputs` with all its input and output
paths *before* it reads or computes anything, then writes each file through
:func:`atomic_file` (or a directory's files through :func:`atomic_files_in`).

Why both: an output path equal to an input (``replay BAG --json BAG``, ``rate X.csv
--json X.csv``) used to delete or overwrite the recording; and a result written in
place is half a file when the run dies while writing. A temporary file in the same
directory, renamed (``os.replace``, atomic on POSIX) onto the output only once it is
complete, leaves either the old file or the whole new one -- never a partial one.

A missing output *directory* is an error naming the option, except for the
options whose help says they create it (``--png-dir``, ``--record-dir``): creating
``out/typo/`` silently would hide a mistyped path.
"""

from __future__ import annotations

import contextlib
import os
import secrets
import shutil
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from hems_vibration.errors import InputError

PathLike = str | os.PathLike


def _extent(path: Path) -> Path:
    """What an input really occupies: a bag's storage file stands for its whole bag directory."""
    p = path.resolve()
    if p.is_file() and (p.parent / "metadata.yaml").is_file():
        return p.parent
    return p


def _inside(a: Path, b: Path) -> bool:
    """``a`` is ``b`` or lies somewhere under directory ``b`` (both resolved)."""
    return a == b or b in a.parents


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)  # hard links and bind mounts, beyond resolve()
    except OSError:
        return False


def _pairs(d: Mapping[str, PathLike | Iterable[PathLike] | None]) -> list[tuple[str, Path]]:
    out: list[tuple[str, Path]] = []
    for name, v in d.items():
        if v is None or v == "":
            continue
        for p in ([v] if isinstance(v, (str, os.PathLike)) else v):
            out.append((name, Path(p)))
    return out


def check_outputs(inputs: Mapping[str, PathLike | Iterable[PathLike] | None],
                  outputs: Mapping[str, PathLike | Iterable[PathLike] | None]) -> None:
    """Refuse (:class:`InputError`, exit 2) any output that would touch an input or another output.

    ``inputs`` / ``outputs``: option name (``"FILE"``, ``"--json"``) -> path, list of
    paths or None. An output conflicts with an input when it is the same file (symlinks
    and hard links resolved) or lies inside the input (a bag directory; a bag's storage
    file counts as its whole bag directory). Two outputs conflict when they are the
    same path. Directory outputs (``--png-dir``) are passed as the files they will hold.
    """
    ins = [(n, p, _extent(p)) for n, p in _pairs(inputs)]
    outs = [(n, p, p.resolve()) for n, p in _pairs(outputs)]
    for on, op, orr in outs:
        for inn, ip, irr in ins:
            if orr == irr or _same_file(op, ip):
                raise InputError(f"{on} {op}: would overwrite the input {inn} {ip}; choose another output path")
            if _inside(orr, irr):
                raise InputError(f"{on} {op}: would write inside the input {inn} {irr}; "
                                 f"choose an output outside it")
    for i, (an, ap, ar) in enumerate(outs):
        for bn, bp, br in outs[i + 1:]:
            if ar == br or _same_file(ap, bp):
                raise InputError(f"{an} {ap} and {bn} {bp}: the same file; give each output its own path")


def check_file_output(path: PathLike, option: str) -> Path:
    """An output file's directory must exist and the path must not be a directory."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if p.is_dir():
        raise InputError(f"{option} {p}: is a directory; give a file name")
    if not parent.is_dir():
        what = "is not a directory" if parent.exists() else "does not exist"
        raise InputError(f"{option} {p}: directory {parent} {what} (create it first)")
    if not os.access(parent, os.W_OK):
        raise InputError(f"{option} {p}: directory {parent} is not writable")
    return p


def check_dir_output(path: PathLike, option: str, create: bool) -> Path:
    """An output directory: must be a directory; created (with parents) when ``create``."""
    d = Path(path)
    if d.exists() and not d.is_dir():
        raise InputError(f"{option} {d}: exists and is not a directory")
    if not d.exists():
        if not create:
            raise InputError(f"{option} {d}: directory does not exist (create it first)")
        try:
            d.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{option} {d}: cannot create the directory: {exc.strerror}") from None
    return d


def _temp_name(p: Path) -> Path:
    # keeps the suffix: matplotlib picks the image format from it
    return p.with_name(f".{p.stem}.partial-{secrets.token_hex(4)}{p.suffix}")


@contextlib.contextmanager
def atomic_file(path: PathLike, option: str) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; it replaces ``path`` when the block completes.

    On an exception the temporary file is removed and ``path`` is untouched. The
    caller writes the whole file to the yielded path (by name: ``savefig(tmp)``).
    """
    p = check_file_output(path, option)
    tmp = _temp_name(p)
    try:
        yield tmp
        if not tmp.exists():
            raise RuntimeError(f"{option} {p}: nothing was written")
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_text(path: PathLike, text: str, option: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_file(path, option) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return Path(path)


@contextlib.contextmanager
def atomic_files_in(directory: PathLike, option: str, create: bool) -> Iterator[Path]:
    """Yield a staging directory inside ``directory``; its files replace their namesakes on success.

    Each file is renamed on its own (a directory of figures is not one atomic
    unit), but none is moved before all were written.
    """
    d = check_dir_output(directory, option, create)
    stage = d / f".partial-{secrets.token_hex(4)}"
    stage.mkdir()
    try:
        yield stage
        for f in sorted(stage.iterdir()):
            os.replace(f, d / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
