"""Column widths and splits of the report's tables, so that no table is cut on the PDF page.

WeasyPrint's automatic table layout measures every cell twice (min- and max-content) and still
lets a table wider than the page run off its edge. Here the widths are estimated from the text
instead: a column needs at least its longest unbreakable word (``_BREAKS``) and would
like its longest cell. Columns are packed into parts that fit ``PAGE_WIDTH_PT``, each part
repeating the key columns (the first ``keys``), and the widths are given to WeasyPrint as a
fixed layout (``<colgroup>``, report.css), which it lays out in one pass.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass

PAGE_WIDTH_PT = 773.0  # A4 landscape, 297 mm less the 2 x 12 mm margins of report.css
FONT_PT = 6.5  # the printed table font size (report.css)
CHAR_EM = 0.66  # widest average advance of DejaVu Sans (bold headers), in em
CELL_PAD_PT = 9.0  # 2 x 4 px padding + borders, in pt
PREFERRED_CHARS = 48  # a long cell wraps beyond this many characters
# Where a line may break (Unicode line breaking, UAX 14): at spaces and after a hyphen that is
# not followed by a digit ("cond-locked" breaks, "sub-01" does not).
_BREAKS = re.compile(r"\s+|(?<=-)(?=[^0-9])")


@dataclass(frozen=True)
class TablePart:
    """Some columns of a table: their indices, widths (% of the table), a caption suffix and an
    id suffix (both empty for a whole table or its first part)."""

    index: tuple[int, ...]
    widths_pct: tuple[float, ...]
    label: str
    id_suffix: str


def _chars_pt(n: int) -> float:
    return n * FONT_PT * CHAR_EM + CELL_PAD_PT


def column_widths(
    columns: Sequence[str], rows: Sequence[Sequence[str]]
) -> list[tuple[float, float]]:
    """(minimum, preferred) width in pt of each column."""
    out = []
    for j, header in enumerate(columns):
        cells = [str(r[j]) for r in rows]
        words = max(len(w) for c in [*cells, header] for w in _BREAKS.split(c))
        longest = max([min(len(c), PREFERRED_CHARS) for c in cells] + [len(header)])
        out.append((_chars_pt(words), _chars_pt(max(words, longest))))
    return out


def _pack(widths: list[tuple[float, float]], keys: int, page: float) -> list[list[int]]:
    """Column indices of each part: key columns first, then as many others as fit ``page``."""
    keys = min(keys, len(widths))
    key_min = sum(w[0] for w in widths[:keys])
    parts, current, used = [], [], key_min
    for j in range(keys, len(widths)):
        if current and used + widths[j][0] > page:
            parts.append(current)
            current, used = [], key_min
        current.append(j)
        used += widths[j][0]
    if current or not parts:
        parts.append(current)
    return [list(range(keys)) + p for p in parts]


def _share(widths: list[tuple[float, float]], page: float) -> list[float]:
    """Widths in % of the table: preferred widths when they fit, else the minimum plus a share
    of the remaining page in proportion to what each column would like more."""
    lo = [w[0] for w in widths]
    hi = [w[1] for w in widths]
    if sum(hi) <= page:
        chosen = hi
    else:
        spare = max(page - sum(lo), 0.0)
        extra = [h - m for m, h in zip(lo, hi, strict=True)]
        total = sum(extra) or 1.0
        chosen = [m + spare * e / total for m, e in zip(lo, extra, strict=True)]
    return [round(100.0 * c / sum(chosen), 2) for c in chosen]


def split_table(
    columns: Sequence[str],
    rows: Sequence[Sequence[str]],
    keys: int = 1,
    page: float = PAGE_WIDTH_PT,
) -> list[TablePart]:
    """The parts to print a table in: one when it fits ``page`` (pt), else several, each with
    the first ``keys`` columns repeated."""
    if not columns:
        return [TablePart((), (), "", "")]
    widths = column_widths(columns, rows)
    packed = _pack(widths, keys, page)
    parts = []
    for n, index in enumerate(packed, start=1):
        label = f" (part {n} of {len(packed)})" if len(packed) > 1 else ""
        suffix = f"-part{n}" if n > 1 else ""
        shares = _share([widths[j] for j in index], page)
        parts.append(TablePart(tuple(index), tuple(shares), label, suffix))
    return parts
