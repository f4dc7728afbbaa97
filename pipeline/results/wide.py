"""Wide tables for JASP and SPSS: one row per subject, one column per condition x measure.

The repeated-measures dialogs of JASP and SPSS want each level of the within-subject factor in a
column of its own. Column names are valid SPSS/JASP variable names: the measure's labels and the
condition joined by ``_``, every other character replaced by ``_`` (``abd-frontal`` ->
``abd_frontal``). Values are copied from the long tables, never recomputed.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence

import pandas as pd


def variable_name(parts: Sequence[str]) -> str:
    """A JASP/SPSS variable name from label parts: empty parts dropped, joined by ``_``."""
    name = "_".join(str(p) for p in parts if str(p))
    return re.sub(r"[^A-Za-z0-9_]", "_", name)


def wide_table(
    long: pd.DataFrame, measure: Sequence[str], value: str, unit: str | None = None
) -> tuple[pd.DataFrame, dict[str, str]]:
    """(wide table, column -> unit): one row per subject, one column per measure x condition.

    Columns are ordered by measure, then condition, so a measure's conditions sit side by side.
    ``unit`` None takes each column's unit from the long table's ``unit`` column. A subject
    without a value for a column gets NaN. Raises ValueError when two measures map to one name.
    """
    keys = [*measure, "condition"]
    if long.empty:
        return pd.DataFrame({"subject": pd.Series(dtype=object)}), {"subject": ""}
    cells = long[keys].astype(str).drop_duplicates().sort_values(keys, kind="mergesort")
    names = {tuple(row): variable_name(row) for row in cells.itertuples(index=False)}
    if len(set(names.values())) != len(names):
        raise ValueError(f"measures {keys} do not map to distinct variable names")
    column = [names[tuple(r)] for r in long[keys].astype(str).itertuples(index=False)]
    wide = long.assign(_column=column).pivot(index="subject", columns="_column", values=value)
    out = wide.reindex(columns=list(names.values())).reset_index()
    out.columns.name = None
    if unit is None:
        units = dict(zip(column, long["unit"].astype(str), strict=True))
    else:
        units = dict.fromkeys(column, unit)
    return out, {"subject": ""} | {c: units[c] for c in names.values()}


#: wide table -> (long table, measure columns, value column, unit: None = the long unit column).
WideSpecs = Mapping[str, tuple[str, tuple[str, ...], str, str | None]]


def wide_tables(
    tables: dict[str, pd.DataFrame], specs: WideSpecs
) -> dict[str, tuple[pd.DataFrame, dict]]:
    """Every wide table of ``specs`` (a kind's) whose long table is in ``tables``: name ->
    (table, column -> unit)."""
    return {
        name: wide_table(tables[src], measure, value, unit)
        for name, (src, measure, value, unit) in specs.items()
        if src in tables
    }
