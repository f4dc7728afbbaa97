"""Decision rules of Pan et al. 2023 (III-F): Shapiro-Wilk first, then a parametric or rank-based test.

Normality rule: data are taken as normal when the Shapiro-Wilk p-value is >= ``alpha`` (the test
does not reject normality). When normality cannot be tested (fewer than 3 values or zero range)
the rank-based branch is used and ``normality_p`` is NaN.

Two conditions (:func:`compare_pair`), paired over subjects, d = second - first:
    normality test chosen by ``normality`` (see :data:`PAIR_NORMALITY_MODES`: Shapiro-Wilk on d,
    or on each condition); normal -> paired t-test (statistic t, effect Cohen's d_z), otherwise
    Wilcoxon signed-rank test (statistic min(R+, R-), effect matched-pairs rank-biserial r).

Three conditions (:func:`compare_repeated`), within subjects:
    normality test chosen by ``normality`` (see :data:`NORMALITY_MODES`); normal ->
    one-way repeated-measures ANOVA (statistic F, effect partial eta squared). Mauchly's test
    of sphericity at ``alpha``: when it rejects, the Greenhouse-Geisser corrected p is reported
    (F unchanged). Post hoc: paired t-tests for the three pairs. Not normal -> Friedman test
    (statistic tie-corrected chi-square, effect Kendall's W), post hoc Wilcoxon tests.
    Post hoc p-values are adjusted over the three pairs of that family (``"bonf"`` or
    ``"holm"``) and are reported whatever the omnibus result (the paper reports pairwise
    p-values without gating them on the omnibus test). The omnibus row's ``p_adj`` equals its
    ``p`` (a single test). Post hoc rows repeat the omnibus ``normality_p``: the branch is chosen
    once per family.

Wilcoxon options: zeros are dropped (``zero_method="wilcox"``, Wilcoxon's original rule, as in
MATLAB's ``signrank``); the p-value is exact when there are no zeros or ties (n <= 50), an exact
enumeration of all 2**n sign flips of the midranks when there are (n <= 13), otherwise the normal
approximation with tie-corrected variance and a continuity correction. All zero differences: no
test (statistic 0, p NaN).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.stats import _pingouin as engine
from pipeline.stats import effect_sizes as es

PAIRED_T = "paired-t"
WILCOXON = "wilcoxon"
RM_ANOVA = "rm-anova"
FRIEDMAN = "friedman"

#: What Shapiro-Wilk tests before the three-condition choice.
#: ``"conditions"``: each condition's n values separately; normal only if all k tests have
#: p >= alpha; ``normality_p`` is the smallest of the k p-values.
#: ``"residuals"``: the n*k residuals of the additive model y_ij - mean_i - mean_j + grand mean
#: (the errors whose normality the rANOVA assumes), pooled in one test; ``normality_p`` is its p.
NORMALITY_MODES = ("conditions", "residuals")

#: What Shapiro-Wilk tests before the two-condition choice.
#: ``"differences"``: the n paired differences d (the errors whose normality the paired t-test
#: assumes); ``normality_p`` is its p.
#: ``"conditions"``: each condition's n values separately (the plain reading of Pan et al.'s
#: "check the data normality"); normal only if both p >= alpha; ``normality_p`` is the smaller.
PAIR_NORMALITY_MODES = ("differences", "conditions")

#: Minimum subjects for any test (Shapiro-Wilk needs 3).
MIN_SUBJECTS = 3


@dataclass(frozen=True)
class ComparisonResult:
    """One row of a statistics table (without its task / quantity labels).

    Attributes:
        comparison: ``"omnibus"`` or ``"<first>-<second>"`` (empty for a lone pair).
        n: subjects in the test.
        normality_p: Shapiro-Wilk p that chose the branch (NaN: not testable).
        test: ``paired-t``, ``wilcoxon``, ``rm-anova`` or ``friedman``.
        statistic: t, min(R+, R-), F or chi-square.
        p: p-value (for rm-anova, Greenhouse-Geisser corrected when sphericity is rejected).
        p_adj: family-wise adjusted p (post hoc); equal to ``p`` for omnibus and lone pairs.
        effect_size, effect_size_name: see :mod:`pipeline.stats.effect_sizes`.
        notes: human-readable remarks for qc (e.g. the sphericity correction), may be empty.
    """

    comparison: str
    n: int
    normality_p: float
    test: str
    statistic: float
    p: float
    p_adj: float
    effect_size: float
    effect_size_name: str
    notes: tuple[str, ...] = ()


def is_normal(normality_p: float, alpha: float) -> bool:
    """True when Shapiro-Wilk does not reject normality (p >= alpha); NaN counts as not normal."""
    return bool(np.isfinite(normality_p) and normality_p >= alpha)


def _shapiro_or_nan(values: np.ndarray) -> float:
    v = np.asarray(values, float).ravel()
    if v.size < 3 or np.ptp(v) == 0:
        return float("nan")
    return engine.shapiro_p(v)


def _smallest_p(columns) -> float:
    """The smallest Shapiro-Wilk p of several samples; NaN if any is not testable."""
    ps = [_shapiro_or_nan(c) for c in columns]
    return float("nan") if any(np.isnan(ps)) else float(min(ps))


def pair_normality_p(first: np.ndarray, second: np.ndarray, normality: str) -> float:
    """Shapiro-Wilk p for two paired ``(n,)`` samples under ``normality``
    (see :data:`PAIR_NORMALITY_MODES`; NaN if not testable)."""
    first, second = np.asarray(first, float), np.asarray(second, float)
    if normality == "differences":
        return _shapiro_or_nan(second - first)
    if normality == "conditions":
        return _smallest_p((first, second))
    raise ValueError(f"normality must be one of {PAIR_NORMALITY_MODES}, not {normality!r}")


def repeated_normality_p(values: np.ndarray, normality: str) -> float:
    """Shapiro-Wilk p for a ``(n, k)`` matrix under ``normality`` (see :data:`NORMALITY_MODES`)."""
    y = np.asarray(values, float)
    if normality == "conditions":
        return _smallest_p(y.T)
    if normality == "residuals":
        resid = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
        # the residuals of a perfectly additive matrix are zero up to rounding
        if np.ptp(resid) <= 1e-12 * max(1.0, float(np.abs(y).max())):
            return float("nan")
        return _shapiro_or_nan(resid)
    raise ValueError(f"normality must be one of {NORMALITY_MODES}, not {normality!r}")


def _two_sample(first, second, parametric: bool) -> tuple[str, float, float, float, str]:
    """(test, statistic, p, effect, effect name) of one paired comparison."""
    if parametric:
        res = engine.paired_t(first, second)
        return PAIRED_T, res.statistic, res.p, es.cohen_dz(first, second), es.COHEN_DZ
    if np.all(np.asarray(second, float) - np.asarray(first, float) == 0):
        return WILCOXON, 0.0, float("nan"), float("nan"), es.RANK_BISERIAL
    res = engine.wilcoxon(first, second)
    return WILCOXON, res.statistic, res.p, es.rank_biserial(first, second), es.RANK_BISERIAL


def compare_pair(
    first: np.ndarray, second: np.ndarray, *, alpha: float, normality: str, comparison: str = ""
) -> ComparisonResult:
    """Paired comparison of ``second`` against ``first`` (both ``(n,)``, same subject order);
    ``normality`` is one of :data:`PAIR_NORMALITY_MODES`.

    Requires n >= :data:`MIN_SUBJECTS` (the caller reports smaller groups as qc).
    """
    first = np.asarray(first, float)
    second = np.asarray(second, float)
    if first.shape != second.shape or first.ndim != 1:
        raise ValueError(
            f"paired arrays must be 1-D of equal length: {first.shape}, {second.shape}"
        )
    if first.size < MIN_SUBJECTS:
        raise ValueError(f"a paired test needs at least {MIN_SUBJECTS} subjects, got {first.size}")
    norm_p = pair_normality_p(first, second, normality)
    test, stat, p, eff, eff_name = _two_sample(first, second, is_normal(norm_p, alpha))
    return ComparisonResult(comparison, first.size, norm_p, test, stat, p, p, eff, eff_name)


def compare_repeated(
    values: np.ndarray,
    conditions: tuple[str, ...],
    *,
    alpha: float,
    adjust: str,
    normality: str,
) -> list[ComparisonResult]:
    """Omnibus test and post hoc pairs of a ``(n_subjects, k)`` complete matrix.

    Args:
        values: (n, k) float64, one column per condition in the order of ``conditions``.
        conditions: condition names; pairs are named ``"<a>-<b>"`` for a before b in this order,
            and their effect sign is b - a.
        alpha: significance level of Shapiro-Wilk and Mauchly's test.
        adjust: ``"bonf"`` or ``"holm"``, over the k(k-1)/2 post hoc p-values.
        normality: one of :data:`NORMALITY_MODES`.

    Returns:
        ``[omnibus, pair (0,1), pair (0,2), ..., pair (k-2,k-1)]``.
    """
    y = np.asarray(values, float)
    n, k = y.shape
    if k != len(conditions) or k < 3:
        raise ValueError(f"need a (n, k>=3) matrix matching {conditions}, got shape {y.shape}")
    if n < MIN_SUBJECTS:
        raise ValueError(
            f"a repeated-measures test needs at least {MIN_SUBJECTS} subjects, got {n}"
        )
    if adjust not in ("bonf", "holm"):
        raise ValueError(f"adjust must be 'bonf' or 'holm', not {adjust!r}")
    norm_p = repeated_normality_p(y, normality)
    parametric = is_normal(norm_p, alpha)

    notes: list[str] = []
    if parametric:
        aov = engine.rm_anova(y)
        sphericity_rejected = aov.mauchly_p < alpha
        p = aov.p_gg if sphericity_rejected else aov.p_unc
        if sphericity_rejected:
            notes.append(
                f"sphericity rejected (Mauchly W={aov.mauchly_w:.4g}, p={aov.mauchly_p:.4g}); "
                f"Greenhouse-Geisser correction applied (epsilon={aov.eps:.4g})"
            )
        omnibus = ComparisonResult(
            comparison="omnibus",
            n=n,
            normality_p=norm_p,
            test=RM_ANOVA,
            statistic=aov.f,
            p=p,
            p_adj=p,
            effect_size=es.eta2_partial(y),
            effect_size_name=es.ETA2_PARTIAL,
            notes=tuple(notes),
        )
    else:
        fr = engine.friedman(y)
        omnibus = ComparisonResult(
            comparison="omnibus",
            n=n,
            normality_p=norm_p,
            test=FRIEDMAN,
            statistic=fr.q,
            p=fr.p,
            p_adj=fr.p,
            effect_size=es.kendall_w(fr.q, n, k),
            effect_size_name=es.KENDALL_W,
        )

    pairs = [(a, b) for a in range(k) for b in range(a + 1, k)]
    raw = [_two_sample(y[:, a], y[:, b], parametric) for a, b in pairs]
    p_adj = engine.adjust_pvalues(np.array([r[2] for r in raw]), adjust)
    post = [
        ComparisonResult(f"{conditions[a]}-{conditions[b]}", n, norm_p, t, s, p, float(pa), e, en)
        for (a, b), (t, s, p, e, en), pa in zip(pairs, raw, p_adj, strict=True)
    ]
    return [omnibus, *post]
