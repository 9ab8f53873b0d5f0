"""One entry point for every recording format: :func:`read_recording` (used by ``rate`` and ``import``).

The reader is chosen by the file's content first, so a mislabelled file is still
read by the right reader and never fails with a text decoding error: the HDF5
signature (``\\x89HDF``, also after a user block), the MATLAB header text
(``MATLAB 5.0 MAT-file`` / ``MATLAB 7.3 MAT-file``), the MCAP and SQLite signatures of
bag files, a bag directory (``metadata.yaml``). Then the extension: ``.csv``
``.txt`` ``.tsv`` ``.dat`` are text, ``.mat`` MATLAB, ``.h5`` ``.hdf5`` ``.hdf`` HDF5,
``.mcap`` ``.db3`` a bag.
"""

from __future__ import annotations

from pathlib import Path

from hems_vibration.recordings.record import Recording, ReadOptions, RecordingError, finish

TEXT_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
MAT_SUFFIXES = (".mat",)
HDF5_SUFFIXES = (".h5", ".hdf5", ".hdf")
BAG_SUFFIXES = (".mcap", ".db3")
_HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"


def file_format(path: str | Path) -> str:
    """``csv`` | ``mat`` | ``hdf5`` | ``bag`` for ``path`` (content before extension); RecordingError otherwise."""
    p = Path(path)
    if p.is_dir():
        if (p / "metadata.yaml").is_file() or any(p.glob("*.mcap")) or any(p.glob("*.db3")):
            return "bag"
        raise RecordingError(f"{p}: a directory, but not a bag (no metadata.yaml)")
    if not p.is_file():
        raise RecordingError(f"{p}: no such file")
    try:
        with p.open("rb") as fh:
            head = fh.read(1024 + 8)
    except OSError as exc:
        raise RecordingError(f"{p}: cannot read: {exc.strerror}") from None
    if head.startswith(b"MATLAB"):
        return "mat"  # v5 header text, or v7.3's in the HDF5 user block
    # HDF5 looks for its signature at 0, 512, 1024, ... (after a user block)
    if any(head[k:k + 8] == _HDF5_MAGIC for k in (0, 512, 1024)):
        return "hdf5"
    if head.startswith(b"\x89MCAP") or head.startswith(b"SQLite format 3\x00"):
        return "bag"
    suffix = p.suffix.lower()
    for fmt, suffixes in (("csv", TEXT_SUFFIXES), ("mat", MAT_SUFFIXES), ("hdf5", HDF5_SUFFIXES),
                          ("bag", BAG_SUFFIXES)):
        if suffix in suffixes:
            return fmt
    raise RecordingError(f"{p}: unknown file type {p.suffix!r} (use .csv/.txt/.tsv, .mat, .h5/.hdf5, or a bag)")


def read_recording(path: str | Path, opts: ReadOptions = ReadOptions()) -> Recording:
    """Read the chosen channels of a CSV / MATLAB / HDF5 / bag recording, with its time base decided.

    Values are checked (finite, within ``bagio.MAX_ABS_SAMPLE``); the units stay the
    file's (:attr:`Recording.units`; convert with
    :func:`~hems_vibration.recordings.record.accel_si` or ``unit_factor``).
    """
    fmt = file_format(path)
    if fmt == "csv":
        from hems_vibration.recordings.csv_text import read_csv as reader
    elif fmt == "mat":
        from hems_vibration.recordings.matlab import read_matlab as reader
    elif fmt == "hdf5":
        from hems_vibration.recordings.hdf5 import read_hdf5 as reader
    else:
        from hems_vibration.recordings.bag import read_bag as reader
    return finish(reader(Path(path), opts), opts)
