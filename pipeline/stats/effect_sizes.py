"""Effect sizes reported beside each test, computed here from the data (not read from pingouin).

Sign convention for every paired effect: ``second - first`` of the comparison as named, so a
positive value means the later-named condition is higher (``a-b`` > 0: ``b`` higher).

| test      | effect size            | name in the tables |
| --------- | ---------------------- | ------------------ |
| paired-t  | Cohen's d_z            | ``cohen_dz``       |
| wilcoxon  | matched-pairs rank-biserial correlation | ``rank_biserial`` |
| rm-anova  | partial eta squared    | ``eta2_partial``   |
| friedman  | Kendall's W            | ``kendall_w``      |
"""

from __future__ import annotations

import numpy as np
from scipy import stats as sps

COHEN_DZ = "cohen_dz"
RANK_BISERIAL = "rank_biserial"
ETA2_PARTIAL = "eta2_partial"
KENDALL_W = "kendall_w"


def cohen_dz(first: np.ndarray, second: np.ndarray) -> float:
    """Signed Cohen's d_z: mean(second - first) / SD(second - first), SD with ddof = 1.

    Args:
        first, second: (n,) float64, the same subjects in the same order, n >= 2.

    Returns:
        Dimensionless; NaN when every difference is equal (SD 0).
    """
    d = np.asarray(second, float) - np.asarray(first, float)
    sd = d.std(ddof=1)
    return float(d.mean() / sd) if sd > 0 else float("nan")


def rank_biserial(first: np.ndarray, second: np.ndarray) -> float:
    """Matched-pairs rank-biserial correlation (Kerby's simple difference), in [-1, 1].

    r = (R+ - R-) / (R+ + R-), where R+ and R- are the sums of the ranks of |d| (midranks for
    ties) over positive and negative differences d = second - first. Zero differences are dropped
    first, as the Wilcoxon test does (``zero_method="wilcox"``). NaN when every d is 0.
    """
    d = np.asarray(second, float) - np.asarray(first, float)
    d = d[d != 0]
    if d.size == 0:
        return float("nan")
    ranks = sps.rankdata(np.abs(d))
    r_plus = ranks[d > 0].sum()
    r_minus = ranks[d < 0].sum()
    return float((r_plus - r_minus) / (r_plus + r_minus))


def anova_sums_of_squares(values: np.ndarray) -> tuple[float, float, float]:
    """Sums of squares of a one-way repeated-measures design.

    Args:
        values: (n_subjects, k_conditions) float64, complete.

    Returns:
        ``(ss_conditions, ss_subjects, ss_error)``; ss_error is the condition x subject residual.
    """
    y = np.asarray(values, float)
    n, k = y.shape
    grand = y.mean()
    ss_cond = n * float(((y.mean(axis=0) - grand) ** 2).sum())
    ss_subj = k * float(((y.mean(axis=1) - grand) ** 2).sum())
    ss_total = float(((y - grand) ** 2).sum())
    return ss_cond, ss_subj, ss_total - ss_cond - ss_subj


def eta2_partial(values: np.ndarray) -> float:
    """Partial eta squared of the condition effect: SS_cond / (SS_cond + SS_error).

    The partial (not the generalised) eta squared is reported: it is the share of the
    within-subject variance explained by condition, the quantity most rANOVA software prints.
    (Generalised eta squared would add SS_subjects to the denominator.) NaN if both SS are 0.
    """
    ss_cond, _, ss_err = anova_sums_of_squares(values)
    denom = ss_cond + ss_err
    return float(ss_cond / denom) if denom > 0 else float("nan")


def kendall_w(q: float, n: int, k: int) -> float:
    """Kendall's W from the tie-corrected Friedman chi-square: W = Q / (n (k - 1)), in [0, 1]."""
    return float(q / (n * (k - 1)))
