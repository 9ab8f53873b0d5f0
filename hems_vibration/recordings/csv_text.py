"""CSV / delimited-text recordings, read a few MiB at a time (bounded memory, numpy's C parser).

The dialect is detected from the first lines, or set by options:

- ``#`` comment lines and blank lines anywhere (they shift the line numbers errors report);
- delimiter ``,`` ``;`` or tab (the one that splits the header and the next row alike);
- decimal comma (``0,25;9,81``) where the delimiter is not a comma;
- a header row of names (``az`` or ``az [g]``); a first row of numbers is data
  (columns ``col0``, ``col1``, ...);
- a units row under the header (``s,g,g,g``: every cell a known unit);
- an Excel byte-order mark, CRLF line ends, quoted cells.

Only the chosen channels are stored; the time column is summarised on the fly
(:class:`~hems_vibration.recordings.record.TimeStats`). Errors name file, line,
column and value. Memory: the stored channels plus a few chunks, whatever the file size
(the time column too while a long file's parts are joined). A long file is parsed in
parts, one per CPU, in worker processes where there are 4 CPUs or more: numpy's
tokenizer holds the GIL.
"""

from __future__ import annotations

import csv
import io
import os
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hems_vibration.recordings.record import (TIME_NS_NAMES, LineMap, RawChannels, ReadOptions, RecordingError,
                                              TimeAccumulator, find_time_column, is_unit, select_channels,
                                              split_unit, unit_factor)

#: bytes parsed per chunk: large enough that numpy's parser, not Python, sets the pace;
#: small enough that a few chunks in flight are little next to the stored channels
CHUNK_BYTES = 1 << 20
_HEAD_BYTES = 1 << 16
_DELIMITERS = ("\t", ";", ",")


def _skip(line: str, delimiter: str) -> bool:
    """Blank lines, ``#`` comment lines and rows of empty cells carry no data."""
    s = line.strip()
    return not s or s[0] == "#" or not s.replace(delimiter, "").replace('"', "").strip()


def _cells(text: str, delimiter: str) -> list[str]:
    return [c.strip() for c in next(csv.reader([text], delimiter=delimiter), [])]


def _number(cell: str, decimal: str) -> float | None:
    try:
        return float(cell.replace(",", ".") if decimal == "," else cell)
    except ValueError:
        return None


def _detect_delimiter(header: str, row: str | None) -> str:
    """The delimiter that splits the header and the next row into the same number of cells."""
    for d in _DELIMITERS:
        if header.count(d) and (row is None or row.count(d) == header.count(d)):
            return d
    counts = {d: header.count(d) for d in _DELIMITERS}
    best = max(counts, key=counts.get)
    return best if counts[best] else ","


def _detect_decimal(row: str | None, delimiter: str) -> str:
    if row is None or delimiter == ",":
        return "."
    cells = _cells(row, delimiter)
    comma = any("," in c and _number(c, ",") is not None for c in cells)
    return "," if comma and not any("." in c for c in cells) else "."


def _check_dialect(opts: ReadOptions) -> None:
    d = opts.delimiter
    if d is not None and (len(d) != 1 or d in '\r\n"#'):
        raise RecordingError(f"--delimiter {d!r}: must be one character other than a quote, '#' or a newline")
    if opts.decimal not in (None, ".", ","):
        raise RecordingError(f"--decimal {opts.decimal!r}: must be '.' or ','")
    if opts.decimal == "," and d == ",":
        raise RecordingError("--decimal ',' needs another --delimiter than ','")


class _Head:
    """The first lines of the file with their byte ranges (header, units row and dialect come from them)."""

    def __init__(self, fh, src: str) -> None:
        self.lines: list[tuple[int, int, int, str]] = []  # (line number, start byte, end byte, text)
        buf, pos, rows = b"", 0, 0
        while rows < 3:  # the header, a units row, a data row: enough to decide the dialect
            more = fh.read(_HEAD_BYTES)
            buf += more
            if not self.lines and buf.startswith(b"\xef\xbb\xbf"):
                pos = 3  # an Excel export's byte-order mark is not part of the first name
            while rows < 3:
                nl = buf.find(b"\n", pos)
                if nl < 0 and more:
                    break  # an incomplete line: read on
                if nl < 0 and pos >= len(buf):
                    return
                end = len(buf) if nl < 0 else nl + 1
                no = len(self.lines) + 1
                try:
                    text = buf[pos:end].decode("utf-8").rstrip("\r\n")
                except UnicodeDecodeError as exc:
                    raise RecordingError(f"{src}: line {no}: not UTF-8 text ({exc.reason}); is it a text "
                                         f"(CSV) file?") from None
                self.lines.append((no, pos, end, text))
                rows += not _skip(text, "\x00")
                pos = end
            if not more:
                return

    def rows(self, delimiter: str | None = None) -> list[tuple[int, int, int, str]]:
        """The lines that carry cells (no blank or comment lines)."""
        return [ln for ln in self.lines if not _skip(ln[3], delimiter or "\x00")]


try:
    # numpy's C tokenizer reading a file-like in blocks, as np.loadtxt does for a *path*; for any
    # other object np.loadtxt iterates lines in Python, ~30 % slower. Private, hence the fallback.
    from numpy._core._multiarray_umath import _load_from_filelike
except ImportError:  # pragma: no cover - another numpy
    _load_from_filelike = None

_FLOAT = np.dtype(float)


class _Text:
    """A file-like whose one ``read`` is the chunk's text (no copy into a StringIO buffer)."""

    __slots__ = ("text",)

    def __init__(self, text: str) -> None:
        self.text = text

    def read(self, size: int = -1) -> str:
        text, self.text = self.text, ""
        return text


def _loadtxt(text: str, delimiter: str) -> np.ndarray:
    if _load_from_filelike is not None:
        try:
            return _load_from_filelike(_Text(text), delimiter=delimiter, comment="#", quote='"',
                                       imaginary_unit="j", usecols=None, skiplines=0, max_rows=-1,
                                       converters=None, dtype=_FLOAT, encoding=None, filelike=True,
                                       byte_converters=False)
        except TypeError:  # its signature changed: the public path
            pass
    return np.loadtxt(io.StringIO(text), delimiter=delimiter, comments="#", ndmin=2, dtype=float, quotechar='"')


def _parse(text: str, delimiter: str, ncols: int) -> np.ndarray | None:
    """numpy's C parser on one chunk; None where it cannot (the slow path then names the cell)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # "input contained no data" for a chunk of comments
        try:
            block = _loadtxt(text, delimiter)
        except ValueError:
            return None
    if block.ndim != 2:
        block = block.reshape(len(block), -1) if block.size else block.reshape(0, ncols)
    if block.shape[0] and block.shape[1] != ncols:
        return None
    return block.reshape(-1, ncols)


def _bad_row(src: str, names: Sequence[str], delimiter: str, lines: Sequence[tuple[int, str]]) -> RecordingError:
    """The error for the first ragged or non-numeric row among ``lines`` (number, text)."""
    for no, text in lines:
        cells = _cells(text, delimiter)
        if len(cells) != len(names):
            return RecordingError(f"{src}: line {no} has {len(cells)} values, the header has {len(names)}")
        for name, cell in zip(names, cells):
            try:
                float(cell)
            except ValueError:
                return RecordingError(f"{src}: line {no}, column {name!r}: {cell!r} is not a number")
    return RecordingError(f"{src}: lines {lines[0][0]}-{lines[-1][0]}: cannot parse as {len(names)} numbers per row")


class _Chunks:
    """The data part of the file in pieces that end at a line end, with their first line numbers."""

    def __init__(self, fh, src: str, first_line: int, stop: int) -> None:
        self.fh, self.src, self.next_line, self.stop = fh, src, first_line, stop
        self.rest = b""

    def __iter__(self):
        while True:
            buf = self.fh.read(max(0, min(CHUNK_BYTES, self.stop - self.fh.tell())))
            eof = not buf
            buf = self.rest + buf
            if not buf:
                return
            cut = len(buf) if eof else buf.rfind(b"\n") + 1
            if cut == 0:  # one line longer than a chunk: read on
                self.rest = buf
                continue
            piece, self.rest = buf[:cut], buf[cut:]
            first = self.next_line
            nlines = piece.count(b"\n") + (0 if piece.endswith(b"\n") else 1)
            self.next_line += nlines
            try:
                text = piece.decode("utf-8")
            except UnicodeDecodeError as exc:
                no = first + piece.count(b"\n", 0, exc.start)
                raise RecordingError(f"{self.src}: line {no}: not UTF-8 text ({exc.reason})") from None
            yield first, nlines, text


def read_csv(path: str | Path, opts: ReadOptions = ReadOptions()) -> RawChannels:
    """Read the chosen channels of a delimited-text recording (see the module docstring)."""
    p = Path(path)
    src = str(p)
    _check_dialect(opts)
    try:
        fh = p.open("rb")
    except OSError as exc:
        raise RecordingError(f"{src}: cannot read: {exc.strerror}") from None
    with fh:
        head = _Head(fh, src)
        rows = head.rows(opts.delimiter)
        if not rows:
            raise RecordingError(f"{src}: no data (needs a header row and at least one data row)")
        h_no, h_start, h_end, h_text = rows[0]
        nxt = rows[1][3] if len(rows) > 1 else None
        delim = opts.delimiter or _detect_delimiter(h_text, nxt)
        rows = head.rows(delim)
        header = _cells(h_text, delim)
        # the decimal mark shows in the first row of numbers, which may be the header itself
        numeric_rows = [r for r in rows if all(_number(c, ",") is not None for c in _cells(r[3], delim))]
        decimal = opts.decimal or _detect_decimal(numeric_rows[0][3] if numeric_rows else None, delim)
        data_from, data_line = h_end, h_no + 1
        if all(_number(c, decimal) is not None for c in header):
            names = [f"col{j}" for j in range(len(header))]  # the first row is data
            units: list[str | None] = [None] * len(names)
            data_from, data_line = h_start, h_no
        else:
            names, units = (list(x) for x in zip(*(split_unit(h) for h in header)))
            if any(not n for n in names):
                raise RecordingError(f"{src}: empty column name in the header (line {h_no})")
            dup = next((n for n in names if names.count(n) > 1), None)
            if dup is not None:
                raise RecordingError(f"{src}: column {dup!r} appears more than once in the header (line {h_no})")
            after = [r for r in rows if r[0] > h_no]
            if after:
                u_no, _, u_end, u_text = after[0]
                ucells = _cells(u_text, delim)
                looks = (len(ucells) == len(names) and all(_number(c, decimal) is None for c in ucells)
                         and all(not c or is_unit(c.strip("[]() ")) for c in ucells))
                if opts.units_row is None and looks or opts.units_row:
                    if len(ucells) != len(names):
                        raise RecordingError(f"{src}: line {u_no}: the units row has {len(ucells)} cells for "
                                             f"{len(names)} columns")
                    for j, c in enumerate(ucells):
                        u = c.strip("[]() ") or None
                        if u is not None and units[j] is not None and u != units[j]:
                            raise RecordingError(f"{src}: column {names[j]!r}: the header says [{units[j]}] but "
                                                 f"the units row (line {u_no}) says {u!r}")
                        units[j] = units[j] or u
                    data_from, data_line = u_end, u_no + 1
            elif opts.units_row:
                raise RecordingError(f"{src}: no units row under the header (line {h_no})")
        time_col = find_time_column(src, names, opts.time_column)
        channels = select_channels(src, names, opts.channels, exclude=(time_col,) if time_col else ())
        cols = [names.index(c) for c in channels]
        t_idx = names.index(time_col) if time_col is not None else -1
        t_ns = time_col is not None and time_col.lower() in TIME_NS_NAMES
        t_scale = 1.0
        if time_col is not None and not t_ns and units[t_idx] is not None:
            t_scale = unit_factor(units[t_idx], "time", f"{src}: time column {time_col!r}")
        size = fh.seek(0, 2)
    lay = _Layout(src, delim, decimal, tuple(names), tuple(cols), t_idx, t_ns, t_scale)
    spans = _spans(p, data_from, data_line, size)
    if len(spans) == 1:
        parts = [_parse_span(p, lay, *spans[0])]
    else:
        # numpy's tokenizer holds the GIL: parts of a long file are parsed in processes
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        with ProcessPoolExecutor(len(spans), mp_context=multiprocessing.get_context("fork")) as pool:
            futures = [pool.submit(_parse_span, p, lay, *span) for span in spans]
            parts = [f.result() for f in futures]  # in file order: the first bad line is the one reported
    n = sum(part.samples for part in parts)
    if n == 0:
        raise RecordingError(f"{src}: needs a header row and at least one data row")
    t_acc = TimeAccumulator(time_col, ns=t_ns) if time_col is not None else None
    offsets: list[tuple[int, int]] = []
    base = 0
    for part in parts:
        for first, off in part.offsets:  # line = sample + offset, samples counted from the file's first
            if not offsets or offsets[-1][1] != off - base:
                offsets.append((first + base, off - base))
        if t_acc is not None:
            t_acc.update(part.time)
        base += part.samples
    if len(parts) == 1:
        data = parts[0].data
    else:
        data = np.empty((len(channels), n))
        k = 0
        for part in parts:
            data[:, k:k + part.samples] = part.data
            k += part.samples
            part.data = None  # free each part once copied
    units_kept = tuple(units[c] for c in cols)
    return RawChannels(src, channels, units_kept, data, t_acc.stats() if t_acc is not None else None,
                       LineMap(tuple(offsets)))


#: files with more data than this are parsed in several processes (one per CPU, at most 4) ...
PARALLEL_MIN_BYTES = 48 << 20
#: ... on machines with at least this many CPUs: on 2 CPUs busy with other work the parts cost
#: 0.6 s more CPU (the line count, the transfer back) for no measurable gain in wall time
PARALLEL_MIN_CPUS = 4


def _spans(p: Path, start: int, first_line: int, size: int) -> list[tuple[int, int, int]]:
    """``(start byte, stop byte, first line number)`` of the parts to parse, cut at line ends."""
    cpus = os.cpu_count() or 1
    k = min(cpus, 4)
    if size - start < PARALLEL_MIN_BYTES or cpus < PARALLEL_MIN_CPUS:
        return [(start, size, first_line)]
    cuts = [start]
    with p.open("rb") as fh:
        for i in range(1, k):
            fh.seek(start + (size - start) * i // k)
            fh.readline()  # to the next line start
            cuts.append(max(fh.tell(), cuts[-1]))
        cuts.append(size)
        spans, line = [], first_line
        for a, b in zip(cuts[:-1], cuts[1:]):
            spans.append((a, b, line))
            fh.seek(a)
            left = b - a
            while left > 0:  # line numbers of the next part: the newlines of this one
                buf = fh.read(min(left, 1 << 24))
                left -= len(buf)
                line += buf.count(b"\n")
    return spans


@dataclass(frozen=True)
class _Layout:
    """What parsing a part of the file needs to know of its header (picklable for the worker processes)."""

    src: str
    delim: str
    decimal: str
    names: tuple[str, ...]
    cols: tuple[int, ...]
    t_idx: int
    t_ns: bool
    t_scale: float


@dataclass
class _Part:
    """One part of the file parsed: channels [cols x samples], the time column, line offsets (local samples)."""

    data: np.ndarray | None
    time: np.ndarray | None
    offsets: list[tuple[int, int]]
    samples: int


def _parse_span(p: Path, lay: _Layout, start: int, stop: int, first_line: int) -> _Part:
    """Parse bytes ``start:stop`` of the file (whole lines, the first numbered ``first_line``)."""
    src, delim, names = lay.src, lay.delim, lay.names
    # the channels go straight into one array sized from the part's length per line of the
    # first chunk (grown if that was short): no list of pieces to join at the end
    data = np.empty((len(lay.cols), 0))
    times: list[np.ndarray] = []
    offsets: list[tuple[int, int]] = []
    n = 0
    with p.open("rb") as fh:
        fh.seek(start)
        for first, nlines, text in _Chunks(fh, src, first_line, stop):
            if "\r" in text:
                text = text.replace("\r", "")
            if lay.decimal == ",":
                text = text.replace(",", ".")
            block = _parse(text, delim, len(names))
            if block is not None and len(block) == nlines:
                numbers = None  # every line a row: one offset for the chunk
            else:
                kept = [(first + k, ln) for k, ln in enumerate(text.split("\n")[:nlines]) if not _skip(ln, delim)]
                if block is None or len(block) != len(kept):
                    block = _parse("\n".join(ln for _, ln in kept), delim, len(names)) if kept else None
                    if kept and (block is None or len(block) != len(kept)):
                        raise _bad_row(src, names, delim, kept)
                    if not kept:
                        continue
                numbers = [no for no, _ in kept]
            for i, no in enumerate(numbers if numbers is not None else (first,)):
                if not offsets or offsets[-1][1] != no - n - i:
                    offsets.append((n + i, no - n - i))
            if n + len(block) > data.shape[1]:
                est = int(1.02 * len(block) * (stop - start) / max(len(text), 1)) + 16
                grown = np.empty((len(lay.cols), max(est, int(1.5 * (n + len(block))))))
                grown[:, :n] = data[:, :n]
                data = grown
            for k, j in enumerate(lay.cols):
                data[k, n:n + len(block)] = block[:, j]
            if lay.t_idx >= 0:
                if lay.t_ns:
                    times.append(_int_column(text, delim, lay.t_idx, block, src, numbers, first))
                else:
                    t = block[:, lay.t_idx]
                    times.append(t * lay.t_scale if lay.t_scale != 1.0 else t.copy())
            n += len(block)
    # an estimate more than a few % long would keep its slack for the record's life
    data = data[:, :n] if n >= 0.95 * data.shape[1] else data[:, :n].copy()
    time = (np.concatenate(times) if times else np.empty(0)) if lay.t_idx >= 0 else None
    return _Part(data, time, offsets, n)


def _int_column(text: str, delim: str, k: int, block: np.ndarray, src: str, numbers, first: int) -> np.ndarray:
    """An integer ns time column, exact (float64 holds integers only up to 2**53; epoch ns are ~1.7e18)."""
    col = block[:, k]
    if not np.any(np.abs(col) > 2.0 ** 53):
        return col.astype(np.int64)
    lines = [ln for ln in text.split("\n") if not _skip(ln, delim)]
    out = np.empty(len(lines), dtype=np.int64)
    for i, ln in enumerate(lines):
        cell = _cells(ln, delim)[k]
        try:
            out[i] = int(cell)
        except ValueError:
            no = numbers[i] if numbers is not None else first + i
            raise RecordingError(f"{src}: line {no}: time_ns {cell!r} is not an integer number of ns") from None
    return out
