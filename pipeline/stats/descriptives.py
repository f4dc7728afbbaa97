"""Group descriptives per condition and changes of medians between two conditions.

Two rules, so the report's numbers are unambiguous:

- :func:`describe` summarises each condition on every value available for it (n per row), because
  it describes the condition, not a comparison.
- :func:`median_change` compares two conditions on the subjects that have both (complete cases,
  the same subjects as the test), so its medians equal the test table's medians of the two
  conditions and its n equals the test's n.

Quartiles use numpy's default ``"linear"`` interpolation (Hyndman & Fan type 7, R's default).
SD uses ddof = 1. ``change = median_second - median_first`` in the value's unit;
``change_pct = 100 * change / median_first`` (NaN when median_first is 0).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from pipeline.stats import _table
from pipeline.stats.vocabulary import Vocabulary

DESCRIBE_COLUMNS = ("condition", "n", "median", "q1", "q3", "mean", "sd")


def summary(values: np.ndarray) -> dict[str, float]:
    """n, median, q1, q3, mean, sd of a 1-D sample (NaN statistics for an empty one)."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        nan = float("nan")
        return {"n": 0, "median": nan, "q1": nan, "q3": nan, "mean": nan, "sd": nan}
    q1, med, q3 = np.quantile(v, [0.25, 0.5, 0.75])
    return {
        "n": int(v.size),
        "median": float(med),
        "q1": float(q1),
        "q3": float(q3),
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if v.size > 1 else float("nan"),
    }


def change_pct(first: float, second: float) -> float:
    """100 * (second - first) / first; NaN when first is 0 or either is NaN."""
    if not np.isfinite(first) or not np.isfinite(second) or first == 0:
        return float("nan")
    return float(100.0 * (second - first) / first)


def describe(
    table: pd.DataFrame,
    keys: Sequence[str],
    value_col: str,
    what: str = "input",
    *,
    vocabulary: Vocabulary,
) -> pd.DataFrame:
    """Descriptives per ``keys`` x condition on all available (non-NaN) values.

    Args:
        table: long table with ``subject``, ``condition``, ``keys`` and ``value_col``.
        keys: grouping columns (e.g. task, metric, axis, unit).

    Returns:
        Columns ``keys`` + :data:`DESCRIBE_COLUMNS`, sorted in vocabulary order.
    """
    _table.require_columns(table, ["subject", "condition", *keys, value_col], what)
    _table.check_duplicates(table, ["subject", "condition", *keys], what)
    rows = []
    for group_key, group in table.groupby([*keys, "condition"], sort=False, dropna=False):
        rows.append(
            {
                **dict(zip([*keys, "condition"], group_key, strict=True)),
                **summary(group[value_col].to_numpy(dtype=float)),
            }
        )
    out = pd.DataFrame(rows, columns=[*keys, *DESCRIBE_COLUMNS])
    return _table.sort_rows(out, [*keys, "condition"], vocabulary)


def median_change(
    table: pd.DataFrame,
    keys: Sequence[str],
    value_col: str,
    first: str,
    second: str,
    what: str = "input",
    *,
    vocabulary: Vocabulary,
) -> pd.DataFrame:
    """Medians of ``first`` and ``second`` on complete cases, and their change.

    Returns:
        Columns ``keys`` + ``n, median_<first>, median_<second>, change, change_pct``.
    """
    _table.require_columns(table, ["subject", "condition", *keys, value_col], what)
    _table.check_duplicates(table, ["subject", "condition", *keys], what)
    rows = []
    for group_key, group in table.groupby(list(keys), sort=False, dropna=False):
        group_key = group_key if isinstance(group_key, tuple) else (group_key,)
        values, _, _ = _table.complete_cases(group, value_col, (first, second))
        m1 = float(np.median(values[:, 0])) if len(values) else float("nan")
        m2 = float(np.median(values[:, 1])) if len(values) else float("nan")
        rows.append(
            {
                **dict(zip(keys, group_key, strict=True)),
                "n": len(values),
                f"median_{first}": m1,
                f"median_{second}": m2,
                "change": m2 - m1,
                "change_pct": change_pct(m1, m2),
            }
        )
    cols = [*keys, "n", f"median_{first}", f"median_{second}", "change", "change_pct"]
    return _table.sort_rows(pd.DataFrame(rows, columns=cols), list(keys), vocabulary)


GROUP_KEYS = ("source", "task", "quantity", "axis", "muscle", "condition")
GROUP_COLUMNS = (*GROUP_KEYS, "unit", "n", "median", "q1", "q3")


def _long(source: str, table: pd.DataFrame) -> pd.DataFrame:
    """``table`` (columns ``subject, task, condition, quantity, value``, optionally ``axis``,
    ``muscle``, ``unit``) with ``source`` added and missing labels as empty strings."""
    t = table.assign(source=source, value=pd.to_numeric(table["value"], errors="coerce"))
    for col in ("axis", "muscle"):
        t[col] = t[col].fillna("").astype(str) if col in t.columns else ""
    return t


def group_descriptives(
    kinematics: pd.DataFrame,
    emg_peaks: pd.DataFrame,
    cor_tracking: pd.DataFrame,
    *,
    vocabulary: Vocabulary,
) -> pd.DataFrame:
    """descriptives.csv: n, median, q1, q3 per source x task x quantity x axis x muscle x
    condition, in the unit of the source table's rows.

    ``source`` names the per-subject table described: ``kinematics`` (``quantity`` = its metric),
    ``emg_peaks`` (``quantity`` = ``peak_pct_mvc``, unit % MVC) or ``cor_tracking``. Each
    condition is described on every finite value it has (:func:`summary`); a group whose values
    are all missing keeps a row with n = 0.
    """
    emg = emg_peaks.assign(quantity="peak_pct_mvc", unit="% MVC")
    shaped = {
        "kinematics": kinematics.rename(columns={"metric": "quantity"}),
        "emg_peaks": emg.rename(columns={"peak_pct_mvc": "value"}),
        "cor_tracking": cor_tracking,
    }
    parts = [_long(source, t) for source, t in shaped.items() if not t.empty]
    if not parts:
        return pd.DataFrame(columns=list(GROUP_COLUMNS))
    keys = ["source", "task", "quantity", "axis", "muscle", "unit"]
    out = describe(
        pd.concat(parts, ignore_index=True), keys, "value", "descriptives", vocabulary=vocabulary
    )
    return _table.sort_rows(out[list(GROUP_COLUMNS)], list(GROUP_KEYS), vocabulary)
