"""Terminal tables that fit the terminal (rendered with ``rich``).

A :class:`Table` is plain data: a title, columns (each header means one thing,
a second header line may carry the quantity or unit) and rows of already
formatted cells. :func:`split_to_width` cuts a table that is too wide for the
terminal into several tables, each repeating the ``keys`` leading columns
(the row's identity, e.g. rank and layout), so no header ever changes meaning
from one part to the next and no number is wrapped across lines.

:func:`render` gives colour and Unicode rules on a terminal and plain ASCII text
with the same content otherwise (a file, a pipe, a test): no ANSI codes, width
from ``COLUMNS`` or :data:`DEFAULT_WIDTH`.
"""

from __future__ import annotations

import io
import os
import shutil
import sys
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import IO, Literal

__all__ = ["Column", "Table", "DEFAULT_WIDTH", "MIN_WIDTH", "output_width", "split_to_width", "render",
           "print_blocks"]

DEFAULT_WIDTH = 100  # columns when stdout is not a terminal and COLUMNS is unset or invalid
MIN_WIDTH = 40  # below this the key columns alone may not fit; narrower requests are raised to it


@dataclass(frozen=True)
class Column:
    """``header`` may hold a newline: first line the thing (``pilot1``), second
    its quantity (``a_w``)."""

    header: str
    align: Literal["left", "right"] = "right"


@dataclass(frozen=True)
class Table:
    """``rows`` of formatted cells, one per column; the first ``keys`` columns
    identify a row and are repeated in every part when the table is split;
    ``caption`` lines are printed under the table (under the last part)."""

    title: str
    columns: tuple[Column, ...]
    rows: tuple[tuple[str, ...], ...]
    keys: int = 0
    caption: str = ""

    def __post_init__(self) -> None:
        n = len(self.columns)
        for i, r in enumerate(self.rows):
            if len(r) != n:
                raise ValueError(f"table {self.title!r}: row {i} has {len(r)} cells for {n} columns")
        if not 0 <= self.keys < max(n, 1):
            raise ValueError(f"table {self.title!r}: keys={self.keys} for {n} columns")


def output_width(stream: IO[str] | None = None) -> int:
    """The terminal's width on a TTY; otherwise ``COLUMNS`` (if a positive
    integer) or :data:`DEFAULT_WIDTH`; never below :data:`MIN_WIDTH`."""
    stream = sys.stdout if stream is None else stream
    if _isatty(stream):
        w = shutil.get_terminal_size((DEFAULT_WIDTH, 24)).columns
    else:
        try:
            w = int(os.environ.get("COLUMNS", ""))
        except ValueError:
            w = DEFAULT_WIDTH
        if w <= 0:
            w = DEFAULT_WIDTH
    return max(MIN_WIDTH, w)


def _isatty(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def _console(file, width: int, color: bool):
    from rich.console import Console

    # explicit: a FORCE_COLOR/TTY_COMPATIBLE environment must not put ANSI codes into a file
    return Console(file=file, width=width, force_terminal=color, color_system="auto" if color else None,
                   no_color=not color, highlight=False, markup=False, emoji=False, soft_wrap=False,
                   legacy_windows=False)


def _column_widths(t: Table) -> list[int]:
    from rich.cells import cell_len

    return [max([cell_len(h) for h in c.header.split("\n")] + [cell_len(r[j]) for r in t.rows])
            for j, c in enumerate(t.columns)]


def _table_text(t: Table, color: bool):
    """``t`` laid out by hand as one rich Text: headers bottom-aligned over a
    rule, cells justified, two cells between columns. rich's own Table measures
    and pads every cell as a renderable, which took seconds for the ranking
    report's tables (about 1 ms a cell); the layout here is the same for a
    fraction of that, and rich still does the colour and the output."""
    from rich.text import Text

    widths = _column_widths(t)
    heads = [c.header.split("\n") for c in t.columns]
    depth = max((len(h) for h in heads), default=0)

    def line(cells: Sequence[str]) -> str:
        out = [cell.ljust(w) if c.align == "left" else cell.rjust(w)
               for cell, w, c in zip(cells, widths, t.columns)]
        return "  ".join(out)

    text = Text(no_wrap=True, overflow="ignore", end="")
    for k in range(depth):
        cells = [h[k - (depth - len(h))] if k >= depth - len(h) else "" for h in heads]
        text.append(line(cells) + "\n", style="bold" if color else "")
    text.append(("\u2500" if color else "-") * _table_width(t) + "\n")
    for r in t.rows:
        text.append(line(r) + "\n")
    text.rstrip()
    return text


def _table_width(t: Table) -> int:
    """Rendered width of ``t`` in terminal cells: the widest header line or cell
    per column, plus two cells between columns (the right padding and the rule
    box's blank divider; no outer edge, no outer padding). test_rank_output
    checks this against rich's rendering."""
    return _span(_column_widths(t))


def _span(widths: Sequence[int]) -> int:
    return sum(widths) + 2 * max(len(widths) - 1, 0)


def _part(t: Table, cols: list[int]) -> Table:
    return replace(t, columns=tuple(t.columns[j] for j in cols), rows=tuple(tuple(r[j] for j in cols) for r in t.rows))


def split_to_width(t: Table, width: int) -> list[Table]:
    """``t`` as one table if it fits ``width`` columns, else as several, each
    with the key columns and as many of the others (in order) as fit; parts are
    titled ``title (1 of n)``. A single column wider than ``width`` is kept whole
    (never cut): the only case in which a part is wider than ``width``."""
    col_w = _column_widths(t)
    if _span(col_w) <= width:
        return [t]
    keys = list(range(t.keys))

    def fits(cols: list[int]) -> bool:
        return _span([col_w[j] for j in cols]) <= width

    groups: list[list[int]] = []
    cur: list[int] = []
    for j in range(t.keys, len(t.columns)):
        if cur and not fits(keys + cur + [j]):
            groups.append(cur)
            cur = []
        cur.append(j)
    if cur:
        groups.append(cur)
    n = len(groups)
    # the same number of parts with evenly shared columns reads better than full parts and a stub
    rest = list(range(t.keys, len(t.columns)))
    sizes = [len(rest) // n + (1 if k < len(rest) % n else 0) for k in range(n)]
    even = [rest[sum(sizes[:k]):sum(sizes[:k + 1])] for k in range(n)]
    if all(fits(keys + g) for g in even):
        groups = even
    parts = []
    for i, g in enumerate(groups):
        p = _part(t, keys + g)
        parts.append(replace(p, title=f"{t.title} ({i + 1} of {n})" if n > 1 else t.title,
                             caption=t.caption if i == n - 1 else ""))
    return parts


def render(blocks: Sequence[Table | str], width: int, color: bool = False) -> str:
    """Text lines and tables, each table split to ``width``; a blank line
    after every table. Plain (``color=False``): ASCII rules, no ANSI codes, no
    trailing spaces. Text lines are wrapped at ``width``."""
    buf = io.StringIO()
    con = _console(buf, width, color)
    from rich.text import Text

    for b in blocks:
        if isinstance(b, str):
            con.print(Text(b), overflow="fold")
            continue
        for part in split_to_width(b, width):
            con.print(Text(part.title, style="bold" if color else ""), overflow="fold")
            # a part that cannot fit (one column wider than the terminal) is printed whole, not folded
            wide = _table_width(part)
            (con if wide <= width else _console(buf, wide, color)).print(_table_text(part, color), crop=False, no_wrap=True)
            if part.caption:
                con.print(Text(part.caption, style="dim" if color else ""), overflow="fold")
            con.print()
    text = buf.getvalue()
    if not color:
        text = "\n".join(line.rstrip() for line in text.splitlines())
    return text.rstrip("\n")


def print_blocks(blocks: Sequence[Table | str], stream: IO[str] | None = None) -> None:
    """:func:`render` to ``stream`` (stdout): colour on a terminal, plain text otherwise."""
    stream = sys.stdout if stream is None else stream
    print(render(blocks, output_width(stream), color=_isatty(stream)), file=stream)
