"""EMG comparisons: baseline vs unlocked vs locked within subjects (Pan et al. 2023, III-F).

Input: the tidy ``emg_peaks.csv`` table (docs/results-tables.md) with columns
``subject, task, condition, muscle, peak_pct_mvc``. Per task x muscle: an omnibus test over the
three conditions and three post hoc pairs, see :mod:`pipeline.stats.decision` for the rules:
normal -> rm-anova (Mauchly, Greenhouse-Geisser when sphericity is rejected) + paired t;
otherwise friedman + wilcoxon; post hoc p adjusted with ``adjust`` over the three pairs.

Pairs and sign: ``baseline-unlocked``, ``baseline-locked``, ``unlocked-locked``; each effect
(t, d_z, rank-biserial r) is second minus first, so positive = higher EMG in the later-named
condition.

Missing data: a subject lacking any of the three conditions is dropped from that task x muscle
(omnibus and post hoc alike, so every row of a family has the same n), with a qc warning;
fewer than 3 subjects -> no rows, a qc warning. Duplicate subject x condition rows raise
``StageError("stats-duplicate-rows")``.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pandas as pd

from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.tables import COLUMNS as TABLE_COLUMNS
from pipeline.stats import _table, decision, descriptives
from pipeline.stats.vocabulary import Vocabulary

COLUMNS = TABLE_COLUMNS["stats_emg.csv"]  # the kind's table contract, tables.py
INPUT_COLUMNS = TABLE_COLUMNS["emg_peaks.csv"]
KEYS = ("task", "muscle")
CONDITIONS = ("baseline", "unlocked", "locked")
COMPARISON_ORDER = ("omnibus", "baseline-unlocked", "baseline-locked", "unlocked-locked")
VALUE = "peak_pct_mvc"


def _prepare(table: pd.DataFrame, vocabulary: Vocabulary) -> pd.DataFrame:
    _table.require_columns(table, INPUT_COLUMNS, "emg_peaks")
    _table.check_values(table, VALUE, "emg_peaks")
    t = table.copy()
    t[VALUE] = pd.to_numeric(t[VALUE])
    _table.check_conditions(t, "emg_peaks", vocabulary.condition)
    _table.check_duplicates(t, ["subject", "condition", *KEYS], "emg_peaks")
    return t


def compare_emg(
    table: pd.DataFrame,
    *,
    alpha: float,
    adjust: str,
    normality: str,
    vocabulary: Vocabulary = PAPER,
) -> tuple[pd.DataFrame, list[dict[str, str]]]:
    """Omnibus and post hoc tests for every task x muscle of ``table``.

    Args:
        table: tidy EMG peaks table (module docstring).
        alpha: significance level of Shapiro-Wilk and Mauchly's test.
        adjust: ``"bonf"`` (Bonferroni, as in the paper) or ``"holm"``.
        normality: what Shapiro-Wilk tests before choosing rm-anova or friedman:
            ``"conditions"``: each condition's values, all three must have p >= alpha,
            ``normality_p`` = the smallest p; ``"residuals"``: the pooled residuals of the
            additive subject + condition model, one test. The reference protocol uses
            ``"conditions"``: it is the plain reading of Pan et al. 2023 ("the Shapiro-Wilk test was
            used to check the data normality", data of each condition), so replication runs the
            paper's procedure, and it errs towards the rank-based branch when any condition
            looks non-normal. ``"residuals"`` tests the rANOVA's own error assumption and has
            more power (n*k values) but pooled residuals are not independent.

    Returns:
        ``(stats, qc)``: ``stats`` has exactly :data:`COLUMNS` (stats_emg.csv), sorted by task,
        muscle (vocabulary order) and comparison (omnibus first); ``qc`` holds qc.csv records.
    """
    if normality not in decision.NORMALITY_MODES:
        raise ValueError(f"normality must be one of {decision.NORMALITY_MODES}, not {normality!r}")
    if adjust not in ("bonf", "holm"):
        raise ValueError(f"adjust must be 'bonf' or 'holm', not {adjust!r}")
    t = _prepare(table, vocabulary)
    rows, qc = [], []
    drops: dict[tuple[str, str, str], list[str]] = defaultdict(list)
    for (task, muscle), group in t.groupby(list(KEYS), sort=False):
        values = _table.testable_values(
            group, VALUE, CONDITIONS, task=task, label=muscle,
            min_subjects=decision.MIN_SUBJECTS, drops=drops, qc=qc,
        )  # fmt: skip
        if values is None:
            continue
        results = decision.compare_repeated(
            values, CONDITIONS, alpha=alpha, adjust=adjust, normality=normality
        )
        for res in results:
            for note in res.notes:
                qc.append(
                    _table.qc_record(
                        "",
                        task,
                        "",
                        "info",
                        "stats-sphericity",
                        f"{task} {muscle} {res.comparison}: {note}",
                    )
                )
            if not np.isfinite(res.p):
                qc.append(
                    _table.qc_record(
                        "",
                        task,
                        "",
                        "warning",
                        "stats-degenerate",
                        f"{task} {muscle} {res.comparison}: no variation between conditions; "
                        "p undefined",
                    )
                )
            rows.append(
                {
                    "task": task,
                    "muscle": muscle,
                    "comparison": res.comparison,
                    "n": res.n,
                    "normality_p": res.normality_p,
                    "test": res.test,
                    "statistic": res.statistic,
                    "p": res.p,
                    "p_adj": res.p_adj,
                    "effect_size": res.effect_size,
                    "effect_size_name": res.effect_size_name,
                }
            )
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    stats = _sort(frame, vocabulary)
    stats["n"] = stats["n"].astype(int)
    return stats, _table.dropped_qc(drops, "EMG", vocabulary) + qc


def _sort(frame: pd.DataFrame, vocabulary: Vocabulary) -> pd.DataFrame:
    rank = frame["comparison"].map(
        lambda c: COMPARISON_ORDER.index(c) if c in COMPARISON_ORDER else len(COMPARISON_ORDER)
    )
    frame = frame.assign(_rank=rank.astype(int))
    return _table.sort_rows(frame, [*KEYS, "_rank"], vocabulary).drop(columns="_rank")


def describe_emg(table: pd.DataFrame, vocabulary: Vocabulary = PAPER) -> pd.DataFrame:
    """Descriptives (% MVC) per task x muscle x condition on all available values.

    Returns:
        Columns ``task, muscle, condition, n, median, q1, q3, mean, sd``.
    """
    return descriptives.describe(
        _prepare(table, vocabulary), list(KEYS), VALUE, "emg_peaks", vocabulary=vocabulary
    )


def emg_changes(table: pd.DataFrame, vocabulary: Vocabulary = PAPER) -> pd.DataFrame:
    """Change of median peaks for each pair, on the subjects that have both conditions.

    Returns:
        Columns ``task, muscle, comparison, n, median_first, median_second, change,
        change_pct``: ``change`` in % MVC points, ``change_pct`` in % of ``median_first``.
    """
    t = _prepare(table, vocabulary)
    parts = []
    for comparison in COMPARISON_ORDER[1:]:
        first, second = comparison.split("-")
        part = descriptives.median_change(
            t, list(KEYS), VALUE, first, second, "emg_peaks", vocabulary=vocabulary
        )
        part = part.rename(
            columns={f"median_{first}": "median_first", f"median_{second}": "median_second"}
        )
        part.insert(2, "comparison", comparison)
        parts.append(part)
    return _sort(pd.concat(parts, ignore_index=True), vocabulary)
