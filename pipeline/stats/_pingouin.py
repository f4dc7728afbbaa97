"""The only module that calls pingouin: turns its result tables into small frozen dataclasses.

Pingouin renamed its output columns between versions (0.5 used ``p-val``, ``p-unc``,
``p-GG-corr``, ``W-spher``; 0.6+ use ``p_val``, ``p_unc``, ``p_GG_corr``, ``W_spher``). Every
column is therefore looked up through :func:`_col`, which accepts either spelling, and nothing
outside this module sees a pingouin table.

Each function takes plain numpy arrays that the caller has already checked (complete cases, no
duplicates): pingouin's repeated-measures functions pivot long tables with ``pivot_table``, which
would average duplicate cells silently, so they are only ever given a wide matrix here.
Effect sizes are not read from pingouin where its definition differs from the one reported
(its ``cohen_d`` is unsigned and uses averaged SDs); see :mod:`pipeline.stats.effect_sizes`.
The paired t and Wilcoxon tests call the scipy functions that pingouin's call, with pingouin's
handling of missing pairs, so their numbers are pingouin's without its extra outputs' cost.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy import stats as sps


def _pg():
    """pingouin, imported on first use (it pulls in matplotlib.pyplot: ~0.4 s)."""
    import pingouin

    return pingouin


#: Wilcoxon signed-rank options used everywhere (documented in :mod:`pipeline.stats.decision`).
WILCOXON_ZERO_METHOD = "wilcox"
WILCOXON_CORRECTION = True
#: Up to this many differences, tied data get the exact permutation distribution (2**n sign
#: flips, enumerated completely because 2**13 < the 9999 resamples allowed).
WILCOXON_MAX_PERMUTATION_N = 13
WILCOXON_MAX_EXACT_N = 50


def _col(frame: pd.DataFrame, name: str) -> float:
    """Value of column ``name`` (0.6+ spelling) in the first row, accepting the 0.5 spelling."""
    for candidate in (name, name.replace("_", "-")):
        if candidate in frame.columns:
            return float(frame[candidate].iloc[0])
    raise KeyError(f"pingouin output has no column {name!r} (columns: {list(frame.columns)})")


@dataclass(frozen=True)
class TwoSample:
    """Result of a paired test of ``second`` against ``first``.

    Attributes:
        statistic: t (paired t, sign of mean(second - first)) or the Wilcoxon two-sided
            statistic min(R+, R-) (no sign).
        p: two-sided p-value.
        method: how the p-value was obtained (``"t"``, ``"exact"``, ``"permutation"``,
            ``"asymptotic"``).
    """

    statistic: float
    p: float
    method: str


@dataclass(frozen=True)
class RmAnova:
    """One-way repeated-measures ANOVA with Mauchly's test and the Greenhouse-Geisser epsilon.

    Attributes:
        f: F statistic; ``df1 = k - 1``, ``df2 = (k - 1)(n - 1)``.
        p_unc: p-value of F on the uncorrected degrees of freedom.
        p_gg: p-value of F on ``eps * df1``, ``eps * df2`` degrees of freedom.
        eps: Greenhouse-Geisser epsilon, in [1/(k-1), 1].
        mauchly_w: Mauchly's W (NaN for k = 2, where sphericity always holds).
        mauchly_p: p-value of Mauchly's test (R's ``mauchly.test`` chi-square approximation).
    """

    f: float
    df1: float
    df2: float
    p_unc: float
    p_gg: float
    eps: float
    mauchly_w: float
    mauchly_p: float


@dataclass(frozen=True)
class Friedman:
    """Friedman test: tie-corrected chi-square ``q`` on ``k - 1`` degrees of freedom."""

    q: float
    dof: float
    p: float


def shapiro_p(values: np.ndarray) -> float:
    """Shapiro-Wilk p-value of a 1-D sample (n >= 3).

    scipy is called directly: ``pingouin.normality`` refuses n = 3, which the stage supports.
    """
    return float(sps.shapiro(np.asarray(values, dtype=float)).pvalue)


def _complete_pairs(first: np.ndarray, second: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(second, first)`` without the pairs where either is NaN (pingouin's ``remove_na``)."""
    x, y = np.asarray(second, float), np.asarray(first, float)
    both = ~(np.isnan(x) | np.isnan(y))
    return (x, y) if both.all() else (x[both], y[both])


def paired_t(first: np.ndarray, second: np.ndarray) -> TwoSample:
    """Paired t-test of ``second - first``: (n,) arrays, same subjects in the same order.

    scipy's ``ttest_rel`` on the complete pairs, NaN for identical samples: the T and p that
    ``pingouin.ttest(paired=True)`` returns (it calls the same function), without its Bayes
    factor and power (15 ms a call, 1.4 s of the paper cohort's statistics).
    """
    x, y = _complete_pairs(first, second)
    if np.array_equal(x, y):
        return TwoSample(statistic=float("nan"), p=float("nan"), method="t")
    res = sps.ttest_rel(x, y)
    return TwoSample(statistic=float(res.statistic), p=float(res.pvalue), method="t")


def wilcoxon_method(diff: np.ndarray) -> str:
    """Which null distribution the Wilcoxon test uses for these differences.

    ``"exact"``: no zero and no tied absolute difference, n <= 50 (the exact signed-rank
    distribution). ``"permutation"``: zeros or ties and n <= 13 (all 2**n sign flips of the
    midranks, with zeros dropped from the statistic: exact given the ties). ``"asymptotic"``:
    otherwise (normal approximation, tie-corrected variance, continuity correction).
    """
    d = np.asarray(diff, float)
    nonzero = d[d != 0]
    has_zero = nonzero.size < d.size
    has_ties = np.unique(np.abs(nonzero)).size < nonzero.size
    if not has_zero and not has_ties and d.size <= WILCOXON_MAX_EXACT_N:
        return "exact"
    if d.size <= WILCOXON_MAX_PERMUTATION_N:
        return "permutation"
    return "asymptotic"


def wilcoxon(first: np.ndarray, second: np.ndarray) -> TwoSample:
    """Wilcoxon signed-rank test of ``second - first`` (two-sided); see :func:`wilcoxon_method`."""
    first = np.asarray(first, float)
    second = np.asarray(second, float)
    method = wilcoxon_method(second - first)
    scipy_method = sps.PermutationMethod(n_resamples=9999) if method == "permutation" else method
    # scipy's test on the complete pairs: what pingouin.wilcoxon returns (it calls the same)
    x, y = _complete_pairs(first, second)
    out = sps.wilcoxon(
        x,
        y,
        alternative="two-sided",
        zero_method=WILCOXON_ZERO_METHOD,
        correction=WILCOXON_CORRECTION,
        method=scipy_method,
    )
    return TwoSample(statistic=float(out.statistic), p=float(out.pvalue), method=method)


def _wide(values: np.ndarray) -> pd.DataFrame:
    values = np.asarray(values, float)
    return pd.DataFrame(values, columns=[f"c{j}" for j in range(values.shape[1])])


def rm_anova(values: np.ndarray) -> RmAnova:
    """One-way repeated-measures ANOVA of a ``(n_subjects, k_conditions)`` complete matrix."""
    with warnings.catch_warnings():
        # pingouin 0.7 calls DataFrame.dropna(inplace=True), deprecated by pandas 3.1
        warnings.filterwarnings("ignore", message="The inplace keyword", module="pingouin")
        out = _pg().rm_anova(_wide(values), correction=True, effsize="np2", detailed=False)
    k = values.shape[1]
    has_mauchly = k >= 3
    return RmAnova(
        f=_col(out, "F"),
        df1=_col(out, "ddof1"),
        df2=_col(out, "ddof2"),
        p_unc=_col(out, "p_unc"),
        p_gg=_col(out, "p_GG_corr") if has_mauchly else _col(out, "p_unc"),
        eps=_col(out, "eps"),
        mauchly_w=_col(out, "W_spher") if has_mauchly else float("nan"),
        mauchly_p=_col(out, "p_spher") if has_mauchly else 1.0,
    )


def friedman(values: np.ndarray) -> Friedman:
    """Friedman chi-square test of a ``(n_subjects, k_conditions)`` complete matrix."""
    out = _pg().friedman(_wide(values), method="chisq")
    return Friedman(q=_col(out, "Q"), dof=_col(out, "ddof1"), p=_col(out, "p_unc"))


def adjust_pvalues(pvals: np.ndarray, method: str) -> np.ndarray:
    """Family-wise adjusted p-values: ``"bonf"`` (p * m, capped at 1) or ``"holm"`` (step-down).

    NaN p-values are left NaN and do not count in m.
    """
    if method not in ("bonf", "holm"):
        raise ValueError(f"adjust must be 'bonf' or 'holm', not {method!r}")
    _, adjusted = _pg().multicomp(np.asarray(pvals, float), method=method)
    return np.asarray(adjusted, dtype=float)
