"""Table views for the report: rows of display strings, and the number formats they use.

A ``TableView`` is what the template renders: a caption, column headers and rows of strings
(already formatted, not yet escaped: the template escapes every cell). Formats: NaN and missing
values show as an en dash; p-values with four decimals (``<0.001`` below that) and Pan et al.'s
significance stars.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from pipeline.reporting.table_layout import TablePart, split_table

#: α divided by these gives the levels of ``*``, ``**`` and ``***`` (Pan et al. Fig. 10 at
#: α = 0.05: 0.05, 0.01, 0.001).
STAR_DIVISORS = (1, 5, 50)


def star_thresholds(alpha: float) -> tuple[float, ...]:
    """The p thresholds of ``*``, ``**`` and ``***`` at significance level ``alpha``."""
    return tuple(alpha / d for d in STAR_DIVISORS)


def stars(p: float, alpha: float) -> str:
    """Significance mark of p at level ``alpha``: one ``*`` per threshold it is at or below."""
    if p is None or not np.isfinite(p):
        return ""
    return "*" * sum(p <= level for level in star_thresholds(alpha))


def stars_legend(alpha: float) -> str:
    """``* p ≤ 0.05, ** p ≤ 0.01, *** p ≤ 0.001`` for ``alpha`` (captions and notes)."""
    return ", ".join(
        f"{'*' * (i + 1)} p ≤ {level:.3g}" for i, level in enumerate(star_thresholds(alpha))
    )


MISSING = "–"


@dataclass(frozen=True)
class TableView:
    """A rendered table: ``rows`` of strings, one per ``columns`` entry; ``row_classes`` are CSS
    classes per row (e.g. ``error``, ``sig``), empty strings where none."""

    caption: str
    columns: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    row_classes: tuple[str, ...] = ()
    note: str = ""
    table_id: str = ""
    numeric: tuple[bool, ...] = field(default=())
    keys: int = 1

    @property
    def empty(self) -> bool:
        return not self.rows

    def parts(self) -> list[tuple[TablePart, tuple[str, ...], list[tuple[str, ...]]]]:
        """(part, its headers, its rows) for printing without a cut (``table_layout``); the
        first ``keys`` columns are repeated in every part."""
        out = []
        for part in split_table(self.columns, self.rows, self.keys):
            headers = tuple(self.columns[j] for j in part.index)
            rows = [tuple(r[j] for j in part.index) for r in self.rows]
            out.append((part, headers, rows))
        return out


def make_view(
    caption: str,
    columns: Sequence[str],
    rows: Sequence[Sequence[str]],
    *,
    row_classes: Sequence[str] | None = None,
    note: str = "",
    table_id: str = "",
    numeric: Sequence[bool] | None = None,
    keys: int = 1,
) -> TableView:
    rows_t = tuple(tuple(str(c) for c in r) for r in rows)
    return TableView(
        caption=caption,
        columns=tuple(columns),
        rows=rows_t,
        row_classes=tuple(row_classes) if row_classes is not None else ("",) * len(rows_t),
        note=note,
        table_id=table_id,
        numeric=tuple(numeric) if numeric is not None else (False,) * len(columns),
        keys=keys,
    )


def is_missing(x) -> bool:
    if x is None:
        return True
    if isinstance(x, str):
        return x == ""
    try:
        return bool(pd.isna(x))
    except (TypeError, ValueError):
        return False


def _number(x) -> float | str | None:
    """``x`` as a finite float; None when missing or not finite; ``x`` as text if not a number."""
    if is_missing(x):
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    return v if math.isfinite(v) else None


def fmt_num(x, digits: int = 2) -> str:
    """A number with ``digits`` decimals; NaN/None/'' as an en dash."""
    v = _number(x)
    return MISSING if v is None else v if isinstance(v, str) else f"{v:.{digits}f}"


def fmt_sig(x, digits: int = 3) -> str:
    """A number with ``digits`` significant figures (for offsets, qualities, ...)."""
    v = _number(x)
    return MISSING if v is None else v if isinstance(v, str) else f"{v:.{digits}g}"


def fmt_p(p, alpha: float) -> str:
    """p with four decimals (``<0.001`` below 0.001) followed by its significance stars at
    level ``alpha``."""
    if is_missing(p):
        return MISSING
    v = float(p)
    if not math.isfinite(v):
        return MISSING
    text = "<0.001" if v < 0.001 else f"{v:.4f}"
    mark = stars(v, alpha)
    return f"{text} {mark}" if mark else text


def fmt_int(x) -> str:
    if is_missing(x):
        return MISSING
    try:
        return str(int(x))
    except (TypeError, ValueError):
        return str(x)


def fmt_text(x) -> str:
    return MISSING if is_missing(x) else str(x)


def median_iqr(summary: Mapping[str, float] | None, digits: int = 1) -> str:
    """``median [q1–q3]`` of a ``descriptives.summary`` dict (en dash when empty)."""
    if not summary or summary.get("n", 0) == 0:
        return MISSING
    return (
        f"{fmt_num(summary['median'], digits)} "
        f"[{fmt_num(summary['q1'], digits)}–{fmt_num(summary['q3'], digits)}]"
    )


#: Display names of ``effect_size_name`` (pipeline.stats.effect_sizes).
EFFECT_NAMES = {
    "cohen_dz": "d_z",
    "rank_biserial": "r",
    "eta2_partial": "η²p",
    "kendall_w": "W",
}


def fmt_effect(value, name) -> str:
    """``d_z = 0.85``: the effect size with its symbol (unknown names shown as given)."""
    if is_missing(value) or not np.isfinite(float(value)):
        return MISSING
    if is_missing(name):
        return f"{float(value):.2f}"
    return f"{EFFECT_NAMES.get(str(name), str(name))} = {float(value):.2f}"


def frame_view(
    caption: str, frame: pd.DataFrame, *, table_id: str = "", note: str = ""
) -> TableView:
    """Any DataFrame as a view: floats with 4 significant figures, booleans as yes/no."""
    rows = []
    for rec in frame.itertuples(index=False):
        cells = []
        for v in rec:
            if isinstance(v, bool | np.bool_):
                cells.append("yes" if v else "no")
            elif isinstance(v, float | np.floating):
                cells.append(fmt_sig(v, 4))
            else:
                cells.append(fmt_text(v))
        rows.append(cells)
    return make_view(caption, list(frame.columns), rows, table_id=table_id, note=note)


def flatten_provenance(provenance: Mapping, prefix: str = "") -> list[tuple[str, str]]:
    """(key, value) rows of a nested provenance dict: nested keys joined by `` / ``, lists by
    commas, in the dict's own order."""
    rows: list[tuple[str, str]] = []
    for key, value in provenance.items():
        name = f"{prefix} / {key}" if prefix else str(key)
        if isinstance(value, Mapping):
            if value:
                rows.extend(flatten_provenance(value, name))
            else:
                rows.append((name, MISSING))
        elif isinstance(value, list | tuple):
            rows.append((name, ", ".join(str(v) for v in value) or MISSING))
        else:
            rows.append((name, fmt_text(value)))
    return rows
