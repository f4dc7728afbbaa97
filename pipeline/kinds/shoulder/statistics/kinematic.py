"""Kinematic comparisons: HIL-unlocked vs HIL-locked, paired over subjects (Pan et al. 2023, III-F).

Input: the tidy ``kinematics.csv`` table (docs/results-tables.md) with columns
``subject, task, condition, metric, axis, value, unit``; ``axis`` is ``""`` or NaN where it does
not apply. Every task x metric x axis with values is compared, unlocked against locked
(``limb_angle_rmse``, ``gh_rmse``, ``trunk_rmse`` and ``limb_angle_rom``; baseline rows of
``limb_angle_rom`` are described but not tested).

Rule (see :mod:`pipeline.stats.decision`): Shapiro-Wilk at ``alpha`` on d = locked - unlocked
(``normality = "differences"``) or on each condition's values (``"conditions"``);
paired t (effect Cohen's d_z) if normal, else Wilcoxon signed-rank (effect rank-biserial r).
Positive t, d_z and r mean larger values when locked. ``median_unlocked``, ``median_locked`` and
``change_pct = 100 (median_locked - median_unlocked) / median_unlocked`` use the tested
(complete-case) subjects.

Missing data: a subject lacking either condition (no row or NaN) is dropped from that comparison
only, with a qc warning; fewer than 3 remaining subjects -> no row, a qc warning. Duplicate
subject x condition rows raise ``StageError("stats-duplicate-rows")``.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from pipeline.core.errors import StageError
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.tables import COLUMNS as TABLE_COLUMNS
from pipeline.stats import _table, decision, descriptives
from pipeline.stats.vocabulary import Vocabulary

COLUMNS = TABLE_COLUMNS["stats_kinematics.csv"]  # the kind's table contract, tables.py
INPUT_COLUMNS = TABLE_COLUMNS["kinematics.csv"]
KEYS = ("task", "metric", "axis")
FIRST, SECOND = "unlocked", "locked"


def _prepare(table: pd.DataFrame, vocabulary: Vocabulary) -> pd.DataFrame:
    _table.require_columns(table, [c for c in INPUT_COLUMNS if c != "axis"], "kinematics")
    t = _table.normalise_axis(table)
    _table.check_values(t, "value", "kinematics")
    t["value"] = pd.to_numeric(t["value"])
    _table.check_conditions(t, "kinematics", vocabulary.condition)
    _table.check_duplicates(t, ["subject", "condition", *KEYS], "kinematics")
    units = t.groupby(list(KEYS), sort=False)["unit"].nunique(dropna=False)
    if (units > 1).any():
        task, metric, axis = units[units > 1].index[0]
        raise StageError(
            "stats-bad-table",
            f"kinematics table mixes units for {task} {metric} {axis or '(no axis)'}",
        )
    return t


def _label(metric: str, axis: str) -> str:
    return f"{metric} {axis}" if axis else metric


def compare_kinematics(
    table: pd.DataFrame, *, alpha: float, normality: str, vocabulary: Vocabulary = PAPER
) -> tuple[pd.DataFrame, list[dict[str, str]]]:
    """Unlocked vs locked test for every task x metric x axis of ``table``.

    Args:
        table: tidy kinematics table (module docstring).
        alpha: significance level of the Shapiro-Wilk decision (protocol ``[statistics]``).
        normality: what Shapiro-Wilk tests, one of ``decision.PAIR_NORMALITY_MODES`` (protocol
            ``statistics.kinematic_normality``).

    Returns:
        ``(stats, qc)``: ``stats`` has exactly :data:`COLUMNS` (stats_kinematics.csv), sorted by
        task, metric, axis in vocabulary order; ``qc`` is a list of qc.csv records.
    """
    t = _prepare(table, vocabulary)
    rows, qc = [], []
    drops: dict[tuple[str, str, str], list[str]] = defaultdict(list)
    for (task, metric, axis), group in t.groupby(list(KEYS), sort=False):
        if not group["condition"].isin([FIRST, SECOND]).any():
            continue  # e.g. a baseline-only metric: nothing to compare
        label = _label(metric, axis)
        values = _table.testable_values(
            group, "value", (FIRST, SECOND), task=task, label=label,
            min_subjects=decision.MIN_SUBJECTS, drops=drops, qc=qc,
        )  # fmt: skip
        if values is None:
            continue
        res = decision.compare_pair(values[:, 0], values[:, 1], alpha=alpha, normality=normality)
        if not np.isfinite(res.p):
            qc.append(
                _table.qc_record(
                    "",
                    task,
                    "",
                    "warning",
                    "stats-degenerate",
                    f"{task} {label}: the {FIRST} and {SECOND} values do not differ; p undefined",
                )
            )
        m1, m2 = float(np.median(values[:, 0])), float(np.median(values[:, 1]))
        rows.append(
            {
                "task": task,
                "metric": metric,
                "axis": axis,
                "n": res.n,
                "normality_p": res.normality_p,
                "test": res.test,
                "statistic": res.statistic,
                "p": res.p,
                "effect_size": res.effect_size,
                "effect_size_name": res.effect_size_name,
                "median_unlocked": m1,
                "median_locked": m2,
                "change_pct": descriptives.change_pct(m1, m2),
            }
        )
    stats = _table.sort_rows(pd.DataFrame(rows, columns=list(COLUMNS)), list(KEYS), vocabulary)
    stats["n"] = stats["n"].astype(int)
    return stats, _table.dropped_qc(drops, "kinematic", vocabulary) + qc


def describe_kinematics(table: pd.DataFrame, vocabulary: Vocabulary = PAPER) -> pd.DataFrame:
    """Descriptives per task x metric x axis x condition on all available values.

    Returns:
        Columns ``task, metric, axis, unit, condition, n, median, q1, q3, mean, sd`` (values in
        ``unit``), sorted in vocabulary order.
    """
    return descriptives.describe(
        _prepare(table, vocabulary), [*KEYS, "unit"], "value", "kinematics", vocabulary=vocabulary
    )


def kinematic_changes(table: pd.DataFrame, vocabulary: Vocabulary = PAPER) -> pd.DataFrame:
    """Change of medians from unlocked to locked, on the subjects that have both.

    Returns:
        Columns ``task, metric, axis, unit, n, median_unlocked, median_locked, change,
        change_pct``: ``change`` in ``unit``, ``change_pct`` in % of ``median_unlocked``.
    """
    t = _prepare(table, vocabulary)
    if len(t):  # an empty table keeps its columns (every trial excluded)
        t = t[t.groupby(list(KEYS))["condition"].transform(lambda c: c.isin([FIRST, SECOND]).any())]
    return descriptives.median_change(
        t, [*KEYS, "unit"], "value", FIRST, SECOND, "kinematics", vocabulary=vocabulary
    )
