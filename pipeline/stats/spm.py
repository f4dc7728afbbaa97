"""Waveform statistics: one-dimensional statistical parametric mapping (SPM1D) of mean cycles.

Pataky's ``spm1d`` (Pataky, Comput Methods Biomech Biomed Engin 2012; Pataky et al., J Biomech 2015 for the
non-parametric tests) tests a whole time-normalised curve at once and controls the family-wise
error over its points by random field theory (parametric) or by permutation (non-parametric).
Inputs are the tidy ``trajectories.csv`` and ``emg_profiles.csv`` tables (columns ``mean`` /
``mean_pct_mvc`` per ``point``); outputs are the rows of ``spm_clusters.csv`` and
``spm_curves.csv`` (docs/results-tables.md).

Families and tests:

The study kind's ``Vocabulary`` names what is compared: its ``curves`` (quantity, axis) and
its condition ``pairs``; this module knows no study's labels.

- Kinematics, per task and curve of ``vocabulary.curves``: a paired SPM{t} for each pair
  ``first-second`` of ``vocabulary.pairs`` (second minus first, two-tailed). The pairs form a
  family: each is tested at the corrected α.
- EMG, per task and muscle: one-way repeated-measures SPM{F} over ``vocabulary.condition`` at
  α, then the same pairs as post hoc paired SPM{t} at the corrected α.

Correction (protocol ``statistics.spm.correction``): ``bonferroni`` α/m or ``sidak``
1 - (1 - α)^(1/m), m = the number of pairs.

Normality (the paper's rule, as in :mod:`pipeline.stats.decision`): spm1d's D'Agostino-Pearson K2
normality SPM at α, on the paired differences (each kinematic comparison) or on the rm-ANOVA
residuals (each EMG family). Normality rejected at any point, or not testable (fewer than
:data:`MIN_NORMALITY_SUBJECTS` subjects), selects the non-parametric test: ``spm1d.stats.nonparam``
with ``statistics.spm.permutations`` random permutations drawn with ``statistics.spm.seed``
(every permutation when there are no more than that).

Missing data: a subject lacking a compared condition (or with a NaN point) is dropped listwise
from the family, with a qc warning (``stats-subject-dropped``); fewer than 3 subjects: no test,
a qc warning.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial

import numpy as np
import pandas as pd

from pipeline.stats import _table, rft
from pipeline.stats.vocabulary import Vocabulary

OMNIBUS = "omnibus"
EMG_QUANTITY = "emg"
#: Fewest subjects for spm1d's K2 normality test (D'Agostino's skewness test needs 8).
MIN_NORMALITY_SUBJECTS = 8
MIN_SUBJECTS = 3
CORRECTIONS = ("bonferroni", "sidak")
#: Cluster metric of the permutation tests. spm1d 0.4.55's rm-ANOVA permuter computes its default
#: (cluster integral) with ``np.trapz``, which numpy 2.4 removed; the extent metric is used for
#: every non-parametric test so that a family's cluster p-values mean the same thing.
CLUSTER_METRIC = "MaxClusterExtent"
#: Relative band around α in which a normality decision is left to spm1d's full inference.
K2_MARGIN = 0.05

#: spm_clusters.csv and spm_curves.csv (docs/results-tables.md): one row per cluster (or per
#: test without one) and per tested cycle point.
CLUSTER_COLUMNS = (
    "task",
    "quantity",
    "axis",
    "muscle",
    "comparison",
    "test",
    "alpha",
    "threshold",
    "n_subjects",
    "cluster",
    "start_pct",
    "end_pct",
    "peak_stat",
    "p",
)
CURVE_COLUMNS = ("task", "quantity", "axis", "muscle", "comparison", "test", "point", "statistic")


@dataclass(frozen=True)
class SpmSettings:
    """What the SPM step needs from the protocol.

    alpha: family-wise significance level of one comparison family (two-tailed for SPM{t}).
    correction: ``bonferroni`` or ``sidak`` over the family's pairwise comparisons.
    permutations: random permutations of a non-parametric test (all, if there are fewer).
    seed: seed of the permutation draws.
    """

    alpha: float
    correction: str
    permutations: int
    seed: int


@dataclass(frozen=True)
class Cluster:
    """One supra-threshold cluster: extent in % of the cycle, peak statistic and p."""

    start_pct: float
    end_pct: float
    peak_stat: float
    p: float


@dataclass(frozen=True)
class SpmResult:
    """One SPM test: the statistic per point, the critical threshold and the clusters."""

    test: str
    alpha: float
    threshold: float
    statistic: np.ndarray  # (points,)
    clusters: tuple[Cluster, ...]


def corrected_alpha(alpha: float, m: int, correction: str) -> float:
    """Per-comparison α of a family of ``m`` comparisons (``bonferroni`` or ``sidak``)."""
    if correction == "bonferroni":
        return alpha / m
    if correction == "sidak":
        return 1.0 - (1.0 - alpha) ** (1.0 / m)
    raise ValueError(f"correction must be one of {CORRECTIONS}, not {correction!r}")


def _spm1d():
    import spm1d  # imported here: the package is only needed when SPM is enabled

    return spm1d


def _pct(node: float, points: int) -> float:
    return 100.0 * float(node) / (points - 1)


def _clusters(spmi, first: int, points: int) -> tuple[Cluster, ...]:
    """Clusters of an spm1d inference result, as % of the cycle, in order along the cycle.

    ``first``: cycle point of the tested curve's node 0; ``points``: points of the whole cycle.
    """
    z = np.asarray(spmi.z, float)
    out = []
    for c in spmi.clusters:
        a, b = (float(e) for e in c.endpoints)
        inside = z[int(np.ceil(a)) : int(np.floor(b)) + 1]
        sign = getattr(c, "csign", 1)
        peak = float(inside.min() if sign < 0 else inside.max()) if inside.size else float("nan")
        out.append(Cluster(_pct(a + first, points), _pct(b + first, points), peak, float(c.P)))
    return tuple(sorted(out, key=lambda c: c.start_pct))


def _result(spmi, test: str, alpha: float, first: int) -> SpmResult:
    z = np.asarray(spmi.z, float)
    full = np.concatenate([np.full(first, np.nan), z])
    return SpmResult(test, alpha, float(spmi.zstar), full, _clusters(spmi, first, full.size))


def _unreachable(spm, test: str, alpha: float, first: int) -> SpmResult:
    """A permutation test with fewer than 1/alpha permutations: it cannot reject at ``alpha``
    (spm1d refuses to run it); the statistic is reported, the threshold is NaN, no clusters."""
    z = np.concatenate([np.full(first, np.nan), np.asarray(spm.z, float)])
    return SpmResult(test, alpha, float("nan"), z, ())


def _seeded(seed: int, fn):
    """``fn()`` with numpy's global generator seeded (spm1d draws permutations from it); the
    caller's global state is restored afterwards."""
    state = np.random.get_state()  # noqa: NPY002 (spm1d draws from the legacy global generator)
    np.random.seed(seed)  # noqa: NPY002
    try:
        return fn()
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _z_critical(permuter):
    """spm1d 0.4.55's rm-ANOVA permuter's critical value with numpy >= 2.4.

    Its ``get_z_critical`` calls ``np.percentile(..., interpolation="midpoint")``, a keyword numpy
    2.4 removed (TypeError); this is the same percentile with the keyword's replacement.
    """

    def z_critical(alpha: float = 0.05, two_tailed: bool = False):
        perc = [50.0 * alpha, 100.0 * (1 - 0.5 * alpha)] if two_tailed else 100.0 * (1 - alpha)
        return np.percentile(permuter.Z, perc, method="midpoint", axis=0)

    return z_critical


def _rm_teststat(permuter):
    """spm1d's rm-ANOVA permutation statistic, with the design's QR factor computed once.

    spm1d's permuter refits the saturated (n·k, n·k) design for every permutation (two SVDs, a
    QR and an (n·k)² residual-forming matrix): O(n³) each, 44 s for 32 subjects and 1000
    permutations here. Its design matrix does not change when the responses are permuted, so
    this computes the same F field from the same operations as spm1d's ``aov`` (effects
    ``Qᵀ·y``, sums of squares ``C·effects²``, F = MS_A / MS_SA) with ``Qᵀ`` computed once; the
    permutations drawn, and so every number, are spm1d's own (tested bit for bit).
    """
    design = permuter.calc.design
    qt = np.linalg.qr(design.X)[0].T
    c = design.contrasts.C
    df = np.asarray(c.sum(axis=1), dtype=int)
    ((term, error),) = design.f_terms
    i, j = (design.contrasts.term_labels.index(t) for t in (term, error))

    def teststat(ind):
        ss = np.dot(c, np.asarray(np.dot(qt, np.asarray(permuter.Y[list(ind)], float))) ** 2)
        return (ss[i] / df[i]) / (ss[j] / df[j])

    return teststat


def _iterations(total: int, wanted: int) -> int:
    """spm1d's ``iterations``: -1 (every permutation) when there are no more than ``wanted``.

    ``total`` is spm1d's ``nPermUnique``, which is -1 when the count overflows a float (the
    rm-ANOVA's (n·k)! beyond 170 responses, 57 subjects of 3 conditions): that is more than
    ``wanted``, never "every permutation", which would not end.
    """
    return -1 if 0 < total <= wanted else wanted


def paired_normal(first: np.ndarray, second: np.ndarray, alpha: float, skip: int = 0) -> bool:
    """True when spm1d's K2 normality SPM of the paired differences rejects nowhere at α."""
    if first.shape[0] < MIN_NORMALITY_SUBJECTS:
        return False
    spm = _spm1d().stats.normality.ttest_paired(second[:, skip:], first[:, skip:])
    return not _k2_rejects(spm, alpha)


def rm_normal(y: np.ndarray, alpha: float) -> bool:
    """True when spm1d's K2 normality SPM of the rm-ANOVA residuals rejects nowhere at α.

    ``y``: (n_subjects, k_conditions, points).
    """
    if y.shape[0] < MIN_NORMALITY_SUBJECTS:
        return False
    Y, A, S = _stack(y)
    spm = _one_response_per_cell(lambda: _spm1d().stats.normality.anova1rm(Y, A, S))
    return not _k2_rejects(spm, alpha)


def _k2_rejects(spm, alpha: float) -> bool:
    """spm1d's ``spm.inference(alpha).h0reject`` of a K2 normality SPM{X2}, mostly without it.

    The inference searches the RFT threshold with about a hundred evaluations of the survival
    function (a quarter of the SPM step's cost); the decision only needs one, at the field's
    maximum: it rejects when that maximum's RFT p is below α. Within :data:`K2_MARGIN` of α the
    inference itself decides, so that the threshold search's tolerance cannot flip a decision.
    """
    z_max = float(np.max(spm.z))
    p = _spm1d().rft1d.chi2.sf_resels(z_max, spm.df[1], spm.resels, withBonf=True, nNodes=spm.Q)
    if p < alpha * (1.0 - K2_MARGIN):
        return True
    if p > alpha * (1.0 + K2_MARGIN):
        return False
    return bool(spm.inference(alpha).h0reject)


def _rft_threshold(spm):
    """``spm`` (a parametric 1-D SPM{t} or SPM{F}) with its RFT threshold search done by
    :func:`pipeline.stats.rft.spm_isf`: the same threshold, bit for bit, ten times faster.
    Its clusters and their p-values are still spm1d's own."""
    spm._isf = partial(rft.spm_isf, spm)
    return spm


def _one_response_per_cell(fn):
    """``fn()`` without spm1d's warning that each subject x condition has one curve: that is
    this design (one mean cycle per trial), for which its rm-ANOVA is documented."""
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="(?s).*Only one observation per subject")
        return fn()


def _stack(y: np.ndarray):
    """(n, k, Q) -> spm1d's (n*k, Q) responses with condition and subject labels."""
    n, k, q = y.shape
    Y = y.reshape(n * k, q)
    A = np.tile(np.arange(k), n)
    S = np.repeat(np.arange(n), k)
    return Y, A, S


def paired_t(
    first: np.ndarray,
    second: np.ndarray,
    alpha: float,
    *,
    parametric: bool,
    s: SpmSettings,
    skip: int = 0,
) -> SpmResult:
    """Two-tailed paired SPM{t} of ``second - first`` (both (n, points)) at ``alpha``.

    ``skip``: leading points left out of the test (NaN statistic), e.g. the first point of a
    curve offset by it, which is zero for every subject.
    """
    st = _spm1d().stats
    first, second = first[:, skip:], second[:, skip:]
    if parametric:
        spm = _rft_threshold(st.ttest_paired(second, first))
        spmi = spm.inference(alpha, two_tailed=True, interp=True)
        return _result(spmi, "spm-paired-t", alpha, skip)
    spm = st.nonparam.ttest_paired(second, first)
    total = spm.nPermUnique
    if 1.0 / total > alpha:
        return _unreachable(spm, "snpm-paired-t", alpha, skip)
    it = _iterations(total, s.permutations)
    spmi = _seeded(
        s.seed,
        lambda: spm.inference(alpha, two_tailed=True, iterations=it, cluster_metric=CLUSTER_METRIC),
    )
    return _result(spmi, "snpm-paired-t", alpha, skip)


def anova1rm(y: np.ndarray, alpha: float, *, parametric: bool, s: SpmSettings) -> SpmResult:
    """One-way repeated-measures SPM{F} of ``y`` (n_subjects, k_conditions, points) at ``alpha``."""
    st = _spm1d().stats
    Y, A, S = _stack(y)
    if parametric:
        spm = _rft_threshold(_one_response_per_cell(lambda: st.anova1rm(Y, A, S)))
        spmi = spm.inference(alpha, interp=True)
        return _result(spmi, "spm-anova1rm", alpha, 0)
    spm = _one_response_per_cell(lambda: st.nonparam.anova1rm(Y, A, S))
    total = spm.nPermUnique
    if 1.0 / total > alpha:
        return _unreachable(spm, "snpm-anova1rm", alpha, 0)
    it = _iterations(total, s.permutations)
    spm.permuter.get_z_critical = _z_critical(spm.permuter)
    spm.permuter.get_test_stat = _rm_teststat(spm.permuter)
    spmi = _seeded(
        s.seed, lambda: spm.inference(alpha, iterations=it, cluster_metric=CLUSTER_METRIC)
    )
    return _result(spmi, "snpm-anova1rm", alpha, 0)


# ---------------------------------------------------------------------------------------------
# Tables


def _curves(
    group: pd.DataFrame, value: str, conditions: Sequence[str]
) -> tuple[np.ndarray, list[str], dict[str, list[str]]]:
    """(n_subjects, k, points) complete-case curves of one family, kept subjects, dropped ones.

    A subject lacks a condition when it has no curve there or any point is NaN. The cells are
    those of ``pivot_table(index=["subject", "condition"], columns="point", dropna=False)``
    (every subject x condition of the group, every point of it; a duplicate cell averaged).
    """
    subject, subjects = pd.factorize(group["subject"], sort=True)
    condition, present = pd.factorize(group["condition"], sort=True)
    point, points = pd.factorize(group["point"], sort=True)
    rows = (subject >= 0) & (condition >= 0) & (point >= 0)
    shape = (len(subjects), len(present), len(points))
    codes = (subject[rows], condition[rows], point[rows])
    grid = _table.pivot_grid(codes, shape, group[value].to_numpy(float)[rows])
    complete = np.isfinite(grid).all(axis=2)  # (subjects, present conditions)
    ok = pd.DataFrame(
        {
            "subject": np.repeat(subjects.to_numpy(), len(present)),
            "condition": np.tile(present.to_numpy(), len(subjects)),
            "ok": np.where(complete.ravel(), 0.0, np.nan),
        }
    )
    _, kept, dropped = _table.complete_cases(ok, "ok", conditions)
    at = {str(s): i for i, s in enumerate(subjects)}
    columns = [present.get_loc(c) for c in conditions] if kept else []
    y = grid[[at[s] for s in kept]][:, columns] if kept else np.zeros((0, len(conditions), 0))
    return y.reshape(len(kept), len(conditions), len(points)), kept, dropped


def _rows(ident: dict, comparison: str, n: int, res: SpmResult) -> tuple[list, list]:
    base = {**ident, "comparison": comparison, "test": res.test}
    head = {**base, "alpha": res.alpha, "threshold": res.threshold, "n_subjects": n}
    clusters = [{**head, "cluster": i + 1, **vars(c)} for i, c in enumerate(res.clusters)] or [
        {**head, "cluster": "", "start_pct": np.nan, "end_pct": np.nan}
    ]
    curve = [{**base, "point": k, "statistic": float(v)} for k, v in enumerate(res.statistic)]
    return clusters, curve


def _family_pairs(
    y: np.ndarray,
    conditions: Sequence[str],
    pairs: Sequence[tuple[str, str]],
    alpha: float,
    s: SpmSettings,
    parametric=None,
    skip: int = 0,
):
    """The post hoc / kinematic pairs of one family: [(comparison, result)]; ``y``'s second
    axis holds ``conditions`` in order.

    ``parametric`` None: each pair's own normality test decides (kinematics); else the family's.
    """
    a = corrected_alpha(alpha, len(pairs), s.correction)
    out = []
    for first, second in pairs:
        i, j = conditions.index(first), conditions.index(second)
        yi, yj = y[:, i], y[:, j]
        par = paired_normal(yi, yj, alpha, skip) if parametric is None else parametric
        res = paired_t(yi, yj, a, parametric=par, s=s, skip=skip)
        out.append((f"{first}-{second}", res))
    return out


def _too_few(task: str, label: str, n: int, conditions: Sequence[str]) -> dict[str, str]:
    return _table.qc_record(
        "",
        task,
        "",
        "warning",
        "stats-too-few-subjects",
        f"{task} {label}: {n} subject(s) with all of {', '.join(conditions)}; at least "
        f"{MIN_SUBJECTS} needed, no SPM test run",
    )


@dataclass(frozen=True)
class Family:
    """One SPM family: a task's curve (quantity, axis) or muscle profile.

    ``ident``: its task, quantity, axis and muscle columns; ``y``: the complete-case curves
    ``(n_subjects, n_conditions, points)``; ``skip``: leading points not tested (the curve's
    ``skip`` of the vocabulary); ``emg``: an rm-ANOVA family (omnibus, then post hoc pairs);
    ``conditions``: the conditions along ``y``'s second axis; ``pairs``: the (first, second)
    conditions compared pairwise.
    """

    ident: dict
    y: np.ndarray
    skip: int
    emg: bool
    conditions: tuple[str, ...]
    pairs: tuple[tuple[str, str], ...]


def family_rows(family: Family, settings: SpmSettings) -> tuple[list, list]:
    """(spm_clusters rows, spm_curves rows) of one family: its tests, in table order.

    A pure function of its arguments (the permutation draws are seeded per test), so families
    may run in any process and order; ``spm_tables`` assembles them in the fixed order.
    """
    clusters: list = []
    curves: list = []
    y, ident, n = family.y, family.ident, family.y.shape[0]
    if not family.emg:
        pairs = _family_pairs(
            y, family.conditions, family.pairs, settings.alpha, settings, skip=family.skip
        )
        for comparison, res in pairs:
            _extend(clusters, curves, _rows(ident, comparison, n, res))
        return clusters, curves
    par = rm_normal(y, settings.alpha)
    omni = anova1rm(y, settings.alpha, parametric=par, s=settings)
    _extend(clusters, curves, _rows(ident, OMNIBUS, n, omni))
    for comparison, res in _family_pairs(
        y, family.conditions, family.pairs, settings.alpha, settings, parametric=par
    ):
        _extend(clusters, curves, _rows(ident, comparison, n, res))
    return clusters, curves


def spm_families(
    trajectories: pd.DataFrame, emg_profiles: pd.DataFrame, vocabulary: Vocabulary
) -> tuple[list[Family], list[dict[str, str]]]:
    """The families to test, in table order (tasks in ``vocabulary`` order; the vocabulary's
    curves, then muscles), and the qc records of subjects dropped and families with too few
    subjects; each family compares ``vocabulary.condition`` by ``vocabulary.pairs``
    (``ValueError`` when it has none)."""
    conditions, pairs = vocabulary.condition, vocabulary.pairs
    if not pairs:
        raise ValueError("SPM needs the vocabulary's condition pairs (none given)")
    families, qc = [], []
    drops: dict[tuple[str, str, str], list[str]] = defaultdict(list)

    def family(task, label, group, value):
        y, _, dropped = _curves(group, value, conditions)
        for subject, lacking in dropped.items():
            for condition in lacking:
                drops[(subject, task, condition)].append(label)
        if y.shape[0] < MIN_SUBJECTS:
            qc.append(_too_few(task, label, y.shape[0], conditions))
            return None
        return y

    traj = trajectories  # read only: copied to normalise the axis only when one is missing
    if "axis" not in traj.columns or traj["axis"].isna().any():
        traj = _table.normalise_axis(traj)
    for task in _present(traj["task"], vocabulary.task):
        for quantity, axis, skip in vocabulary.curves:
            g = traj[
                (traj["task"] == task) & (traj["quantity"] == quantity) & (traj["axis"] == axis)
            ]
            if g.empty or (y := family(task, f"{quantity} {axis}".strip(), g, "mean")) is None:
                continue
            ident = {"task": task, "quantity": quantity, "axis": axis, "muscle": ""}
            families.append(Family(ident, y, skip, False, conditions, pairs))
    emg = emg_profiles
    for task in _present(emg["task"], vocabulary.task):
        for muscle in _present(emg.loc[emg["task"] == task, "muscle"], vocabulary.muscle):
            g = emg[(emg["task"] == task) & (emg["muscle"] == muscle)]
            if (y := family(task, f"{muscle} profile", g, "mean_pct_mvc")) is None:
                continue
            ident = {"task": task, "quantity": EMG_QUANTITY, "axis": "", "muscle": muscle}
            families.append(Family(ident, y, 0, True, conditions, pairs))
    return families, _table.dropped_qc(drops, "SPM", vocabulary) + qc


def spm_tables(
    trajectories: pd.DataFrame,
    emg_profiles: pd.DataFrame,
    settings: SpmSettings,
    map_fn: Callable = map,
    *,
    vocabulary: Vocabulary,
) -> tuple[pd.DataFrame, pd.DataFrame, list[dict[str, str]]]:
    """spm_clusters.csv and spm_curves.csv from the mean-cycle tables, plus qc records.

    Args:
        trajectories: tidy trajectories.csv (``mean`` per ``point``; deg or mm).
        emg_profiles: tidy emg_profiles.csv (``mean_pct_mvc`` per ``point``; % MVC).
        settings: α, correction, permutations and seed (protocol ``[statistics.spm]``).
        map_fn: ``map_fn(fn, families)`` -> each family's rows in the families' order: the
            builtin ``map`` (this process) or the run's workers (``pipeline.runner.execute``).
        vocabulary: the study's tasks, conditions (compared), muscles, condition pairs and
            curves, in table order.

    Returns:
        ``(clusters, curves, qc)`` with :data:`CLUSTER_COLUMNS` and :data:`CURVE_COLUMNS`.
    """
    families, qc = spm_families(trajectories, emg_profiles, vocabulary)
    if families:
        _spm1d()  # imported once here, before any worker forks, not in each worker
    # The rm-ANOVA families (four tests, permutations) go to the workers first, so that the
    # last family left running alone is a short kinematic one; assembled in the fixed order.
    order = sorted(range(len(families)), key=lambda i: not families[i].emg)
    done = map_fn(partial(family_rows, settings=settings), [families[i] for i in order])
    by_family = dict(zip(order, done, strict=True))
    clusters, curves = [], []
    for i in range(len(families)):
        _extend(clusters, curves, by_family[i])
    return (
        pd.DataFrame(clusters, columns=list(CLUSTER_COLUMNS)),
        pd.DataFrame(curves, columns=list(CURVE_COLUMNS)),
        qc,
    )


def _extend(clusters: list, curves: list, rows: tuple[list, list]) -> None:
    clusters.extend(rows[0])
    curves.extend(rows[1])


def _present(values: pd.Series, order: Sequence[str]) -> list[str]:
    """The distinct ``values`` in vocabulary ``order`` (unknown ones after, alphabetically)."""
    seen = {str(v) for v in values.unique()}  # not per row: the table has 0.5 M at 64 subjects
    return [v for v in order if v in seen] + sorted(seen - set(order))
