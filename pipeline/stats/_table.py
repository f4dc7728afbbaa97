"""Checks and reshaping of the tidy input tables of the statistics stage (docs/results-tables.md).

The stage receives long tables (one row per subject x task x condition x quantity) and needs, per
comparison, a subjects x conditions matrix of complete cases. This module does that reshaping in
one place so every comparison follows the same rules:

- the ``axis`` column is normalised to ``""`` where it does not apply (pandas reads empty CSV
  cells as NaN);
- a duplicate subject x condition cell is an error (``StageError`` ``stats-duplicate-rows``),
  never averaged;
- a NaN value counts as a missing observation; a subject missing any compared condition is
  dropped from that comparison only (listwise), and the caller reports it as qc.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from pipeline.core.errors import StageError
from pipeline.stats.vocabulary import Vocabulary


def require_columns(table: pd.DataFrame, columns: Sequence[str], what: str) -> None:
    """Raise ``StageError`` (``stats-bad-table``) when ``table`` lacks any of ``columns``."""
    missing = [c for c in columns if c not in table.columns]
    if missing:
        raise StageError(
            "stats-bad-table",
            f"{what} table lacks column(s) {', '.join(missing)}; expected {', '.join(columns)}",
        )


def normalise_axis(table: pd.DataFrame) -> pd.DataFrame:
    """Copy of ``table`` whose ``axis`` column is a string, ``""`` where it does not apply."""
    out = table.copy()
    if "axis" not in out.columns:
        out["axis"] = ""
    out["axis"] = out["axis"].map(
        lambda a: "" if a is None or (isinstance(a, float) and np.isnan(a)) else str(a)
    )
    return out


def check_values(table: pd.DataFrame, value_col: str, what: str) -> None:
    """Raise ``StageError`` (``stats-bad-table``) for values that are not numbers or are infinite.

    NaN is allowed (a missing observation); +-inf is not (an upstream fault, not a measurement).
    """
    values = pd.to_numeric(table[value_col], errors="coerce")
    bad = table[value_col].notna() & values.isna()
    if bad.any():
        raise StageError(
            "stats-bad-table",
            f"{what} table: column {value_col} holds non-numeric values, e.g. "
            f"{table.loc[bad, value_col].iloc[0]!r}",
        )
    if np.isinf(values.to_numpy(dtype=float)).any():
        raise StageError(
            "stats-bad-table", f"{what} table: column {value_col} holds infinite values"
        )


def check_conditions(table: pd.DataFrame, what: str, conditions: Sequence[str]) -> None:
    """Raise ``StageError`` (``stats-bad-table``) for a condition outside ``conditions``."""
    unknown = sorted(set(table["condition"].astype(str)) - set(conditions))
    if unknown:
        raise StageError(
            "stats-bad-table",
            f"{what} table has unknown condition(s) {', '.join(unknown)}; "
            f"expected {', '.join(conditions)}",
        )


def check_duplicates(table: pd.DataFrame, keys: Sequence[str], what: str) -> None:
    """Raise ``StageError`` (``stats-duplicate-rows``) if any ``keys`` combination repeats.

    Duplicates are never averaged: two values for one subject x condition cell mean an upstream
    fault (a trial counted twice), and averaging would hide it and change n silently.
    """
    dup = table.duplicated(subset=list(keys), keep=False)
    if dup.any():
        rows = table.loc[dup, list(keys)].astype(str).drop_duplicates()
        first = ", ".join(f"{k}={v}" for k, v in rows.iloc[0].items())
        raise StageError(
            "stats-duplicate-rows",
            f"{what} table has {int(dup.sum())} rows for {len(rows)} cell(s) that must be unique "
            f"(first: {first}); remove the repeated trial upstream, values are never averaged",
        )


def pivot_grid(
    codes: Sequence[np.ndarray], shape: tuple[int, ...], values: np.ndarray
) -> np.ndarray:
    """The cells of a ``pivot_table`` of ``values`` (mean per cell), without its cost.

    ``codes``: one ``(rows,)`` integer array per axis of ``shape`` (e.g. sorted subject and
    point codes). Returns a ``shape`` float64 array, NaN where no row falls. A cell of several
    rows holds pandas' groupby mean of them in row order, which is what ``pivot_table``
    computes; a cell of one row holds its value.
    """
    grid = np.full(int(np.prod(shape)), np.nan)
    flat = np.ravel_multi_index(tuple(codes), shape) if len(values) else np.zeros(0, np.int64)
    if len(flat) and np.bincount(flat).max() > 1:
        means = pd.Series(values).groupby(flat, sort=True).mean()
        flat, values = means.index.to_numpy(), means.to_numpy(float)
    grid[flat] = values
    return grid.reshape(shape)


def complete_cases(
    group: pd.DataFrame, value_col: str, conditions: Sequence[str]
) -> tuple[np.ndarray, list[str], dict[str, list[str]]]:
    """Subjects x conditions matrix of the subjects that have every condition.

    Args:
        group: rows of one comparison (one task x quantity), columns ``subject``, ``condition``
            and ``value_col``; already checked for duplicates.
        value_col: name of the value column.
        conditions: the compared conditions, in column order.

    Returns:
        ``(values, subjects, dropped)``: ``values`` is ``(n_subjects, len(conditions))`` float64
        with the kept subjects sorted as strings; ``subjects`` their ids (as strings); ``dropped``
        maps each dropped subject to the conditions it lacks (absent or NaN).
    """
    # the three columns only: a take of the whole group is most of this function's cost
    compared = group["condition"].isin(conditions).to_numpy()
    subject = group["subject"].to_numpy()
    condition = group["condition"].to_numpy()[compared]
    value = group[value_col].to_numpy()[compared]
    subjects = sorted({str(s) for s in subject})
    cell = {
        (str(s), c): float(v)
        for s, c, v in zip(subject[compared], condition, value, strict=True)
        if pd.notna(v)
    }
    kept, dropped = [], {}
    for s in subjects:
        lacking = [c for c in conditions if (s, c) not in cell]
        if lacking:
            dropped[s] = lacking
        else:
            kept.append(s)
    values = np.array([[cell[(s, c)] for c in conditions] for s in kept], dtype=float)
    return values.reshape(len(kept), len(conditions)), kept, dropped


def testable_values(
    group: pd.DataFrame,
    value_col: str,
    conditions: Sequence[str],
    *,
    task: str,
    label: str,
    min_subjects: int,
    drops: dict[tuple[str, str, str], list[str]],
    qc: list[dict[str, str]],
) -> np.ndarray | None:
    """The complete-case values of one comparison, or None when too few subjects remain.

    Records in ``drops`` each subject left out (and the conditions it lacks, for
    :func:`dropped_qc`); with fewer than ``min_subjects`` complete subjects appends a
    ``stats-too-few-subjects`` warning to ``qc`` and returns None.
    """
    values, _, dropped = complete_cases(group, value_col, conditions)
    for subject, lacking in dropped.items():
        for condition in lacking:
            drops[(subject, task, condition)].append(label)
    if len(values) >= min_subjects:
        return values
    having = (
        f"both {conditions[0]} and {conditions[1]}"
        if len(conditions) == 2
        else f"all of {', '.join(conditions)}"
    )
    qc.append(
        qc_record(
            "",
            task,
            "",
            "warning",
            "stats-too-few-subjects",
            f"{task} {label}: {len(values)} subject(s) with {having}; at least {min_subjects} "
            "needed, no test run",
        )
    )
    return None


def sort_rows(frame: pd.DataFrame, by: Sequence[str], vocabulary: Vocabulary) -> pd.DataFrame:
    """Rows of ``frame`` sorted by ``by`` in ``vocabulary`` order; the index is reset."""
    if frame.empty:
        return frame.reset_index(drop=True)

    def key(col: pd.Series) -> pd.Series:
        order = vocabulary.order(str(col.name))
        if order is None:
            return col.astype(str)
        # rank known values by vocabulary position, unknown ones after them, alphabetically
        return col.astype(str).map(lambda v: f"0{order.index(v):03d}" if v in order else f"1{v}")

    return frame.sort_values(list(by), key=key, kind="mergesort").reset_index(drop=True)


def qc_record(
    subject: str, task: str, condition: str, severity: str, code: str, message: str
) -> dict[str, str]:
    """One qc.csv row of this stage (docs/results-tables.md: ``stage`` is ``"stats"``)."""
    return {
        "subject": subject,
        "task": task,
        "condition": condition,
        "stage": "stats",
        "severity": severity,
        "code": code,
        "message": message,
    }


def dropped_qc(
    drops: dict[tuple[str, str, str], list[str]], what: str, vocabulary: Vocabulary
) -> list[dict[str, str]]:
    """qc warnings for listwise-dropped subjects, one per subject x task x missing condition.

    Args:
        drops: ``(subject, task, condition) -> [comparison labels]`` collected while comparing.
        what: ``"kinematic"`` or ``"EMG"``, for the message.
        vocabulary: the study's task and condition order of the rows.
    """
    out = []
    tasks, conditions = vocabulary.task, vocabulary.condition
    for (subject, task, condition), labels in sorted(
        drops.items(),
        key=lambda kv: (
            kv[0][0],
            tasks.index(kv[0][1]) if kv[0][1] in tasks else len(tasks),
            kv[0][1],
            conditions.index(kv[0][2]) if kv[0][2] in conditions else 9,
            kv[0][2],
        ),
    ):
        shown = ", ".join(labels)
        out.append(
            qc_record(
                subject,
                task,
                condition,
                "warning",
                "stats-subject-dropped",
                f"{subject} has no {condition} value for {task}; dropped (listwise) from "
                f"{len(labels)} {what} comparison(s): {shown}",
            )
        )
    return out
