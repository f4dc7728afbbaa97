"""SPM step (pipeline.stats.spm) against direct spm1d calls on the same arrays."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

spm1d = pytest.importorskip("spm1d")

from pipeline.kinds.shoulder.statistics.vocabulary import PAPER  # noqa: E402
from pipeline.stats import spm  # noqa: E402

POINTS = 101
SETTINGS = spm.SpmSettings(alpha=0.05, correction="sidak", permutations=200, seed=3)


def _smooth(g: np.random.Generator, n: int, scale: float = 1.0) -> np.ndarray:
    """(n, POINTS) smooth random curves (Gaussian-kernel-smoothed white noise)."""
    x = np.arange(POINTS)
    kernel = np.exp(-0.5 * ((x[:, None] - x[None, :]) / 6.0) ** 2)
    return scale * g.standard_normal((n, POINTS)) @ kernel / 6.0


def _window(lo: float, hi: float) -> np.ndarray:
    x = np.linspace(0, 100, POINTS)
    return ((x >= lo) & (x <= hi)).astype(float)


@pytest.fixture(scope="module")
def curves():
    """(10, 3, POINTS) three conditions; locked has +3 from 40 to 60 % of the cycle."""
    g = np.random.default_rng(11)
    n = 10
    subject = _smooth(g, n, 3.0)
    y = np.stack([subject + _smooth(g, n) for _ in range(3)], axis=1)
    y[:, 2] += 3.0 * _window(40, 60)
    return y


def test_paired_t_equals_direct_spm1d(curves):
    a, b = curves[:, 1], curves[:, 2]
    res = spm.paired_t(a, b, 0.02, parametric=True, s=SETTINGS)
    ref = spm1d.stats.ttest_paired(b, a).inference(0.02, two_tailed=True, interp=True)
    np.testing.assert_allclose(res.statistic, ref.z, rtol=0, atol=1e-10)
    assert res.threshold == pytest.approx(ref.zstar, abs=1e-8)
    assert len(res.clusters) == len(ref.clusters) >= 1
    for c, r in zip(res.clusters, sorted(ref.clusters, key=lambda c: c.endpoints[0]), strict=True):
        assert c.p == pytest.approx(r.P, abs=1e-8)
        assert c.start_pct == pytest.approx(r.endpoints[0], abs=1e-8)  # 101 points: node = %
    # the injected window is found
    c = res.clusters[0]
    assert 35 < c.start_pct < 45 and 55 < c.end_pct < 65 and c.peak_stat > res.threshold


def test_paired_t_statistic_equals_hand_computed_t(curves):
    a, b = curves[:, 0], curves[:, 2]
    d = b - a
    t = d.mean(0) / (d.std(0, ddof=1) / np.sqrt(d.shape[0]))
    res = spm.paired_t(a, b, 0.05, parametric=True, s=SETTINGS)
    np.testing.assert_allclose(res.statistic, t, rtol=1e-10)


def test_nonparametric_paired_t_equals_direct_call_with_same_seed(curves):
    a, b = curves[:, 1], curves[:, 2]
    res = spm.paired_t(a, b, 0.02, parametric=False, s=SETTINGS)
    np.random.seed(SETTINGS.seed)  # noqa: NPY002 (spm1d's permutations use the global generator)
    ref = spm1d.stats.nonparam.ttest_paired(b, a).inference(
        0.02, two_tailed=True, iterations=200, cluster_metric=spm.CLUSTER_METRIC
    )
    np.testing.assert_allclose(res.statistic, ref.z, atol=1e-10)
    assert res.threshold == pytest.approx(ref.zstar, abs=1e-8)
    assert [c.p for c in res.clusters] == pytest.approx(
        [c.P for c in sorted(ref.clusters, key=lambda c: c.endpoints[0])], abs=1e-8
    )
    assert res.test == "snpm-paired-t"


def test_permutation_seed_and_count_change_the_threshold(curves):
    a, b = curves[:, 1], curves[:, 2]
    base = spm.paired_t(a, b, 0.05, parametric=False, s=SETTINGS)
    again = spm.paired_t(a, b, 0.05, parametric=False, s=SETTINGS)
    other_seed = spm.paired_t(
        a, b, 0.05, parametric=False, s=spm.SpmSettings(0.05, "sidak", 200, 4)
    )
    more = spm.paired_t(a, b, 0.05, parametric=False, s=spm.SpmSettings(0.05, "sidak", 1000, 3))
    assert base.threshold == again.threshold
    assert other_seed.threshold != base.threshold
    assert more.threshold != base.threshold


def test_global_random_state_is_restored(curves):
    np.random.seed(5)  # noqa: NPY002
    expected = np.random.random()  # noqa: NPY002
    np.random.seed(5)  # noqa: NPY002
    spm.paired_t(curves[:, 0], curves[:, 1], 0.05, parametric=False, s=SETTINGS)
    assert np.random.random() == expected  # noqa: NPY002


def test_anova1rm_equals_direct_spm1d(curves):
    res = spm.anova1rm(curves, 0.05, parametric=True, s=SETTINGS)
    n = curves.shape[0]
    Y = curves.reshape(n * 3, POINTS)
    A, S = np.tile(np.arange(3), n), np.repeat(np.arange(n), 3)
    ref = spm1d.stats.anova1rm(Y, A, S).inference(0.05, interp=True)
    np.testing.assert_allclose(res.statistic, ref.z, atol=1e-10)
    assert res.threshold == pytest.approx(ref.zstar, abs=1e-8)
    assert [c.p for c in res.clusters] == pytest.approx([c.P for c in ref.clusters], abs=1e-8)
    assert res.clusters and 35 < res.clusters[0].start_pct < 45


def test_nonparametric_anova1rm_matches_spm1d_parts_with_same_seed(curves):
    """spm1d 0.4.55's own inference fails under numpy 2.4 (np.percentile(interpolation=)); the
    reference here is its permuter run with the same seed and the percentile it means."""
    res = spm.anova1rm(curves, 0.05, parametric=False, s=SETTINGS)
    n = curves.shape[0]
    Y = curves.reshape(n * 3, POINTS)
    A, S = np.tile(np.arange(3), n), np.repeat(np.arange(n), 3)
    ref = spm1d.stats.nonparam.anova1rm(Y, A, S)
    np.random.seed(SETTINGS.seed)  # noqa: NPY002
    ref.permuter.build_pdf(SETTINGS.permutations)
    zstar = np.percentile(ref.permuter.Z, 95.0, method="midpoint")
    parametric = spm1d.stats.anova1rm(Y, A, S)
    np.testing.assert_allclose(res.statistic, parametric.z, atol=1e-10)
    assert res.threshold == pytest.approx(zstar, abs=1e-8)
    assert res.test == "snpm-anova1rm" and res.clusters


def test_rm_anova_permutation_statistic_is_spm1ds_bit_for_bit(curves):
    """The permuter's statistic with the QR factor computed once gives exactly spm1d's own
    permutation fields (same draws, same operations)."""
    n = curves.shape[0]
    Y = curves.reshape(n * 3, POINTS)
    A, S = np.tile(np.arange(3), n), np.repeat(np.arange(n), 3)
    ref, fast = (spm1d.stats.nonparam.anova1rm(Y, A, S) for _ in range(2))
    fast.permuter.get_test_stat = spm._rm_teststat(fast.permuter)
    fields = []
    for test in (ref, fast):
        np.random.seed(SETTINGS.seed)  # noqa: NPY002
        test.permuter.build_pdf(SETTINGS.permutations)
        fields.append(test.permuter.ZZ)
    assert fields[0].shape == (SETTINGS.permutations, POINTS)
    np.testing.assert_array_equal(fields[1], fields[0])


def test_rm_anova_of_many_subjects_draws_the_set_permutations():
    """With 60 subjects (180 responses) spm1d's count of permutations overflows to -1; the
    test still draws ``permutations`` of them instead of enumerating all 180! (which never
    ended: the cause of a cohort step of over 30 min at 64 subjects)."""
    g = np.random.default_rng(5)
    y = np.stack([_smooth(g, 60) for _ in range(3)], axis=1)
    n = y.shape[0]
    Y = y.reshape(n * 3, POINTS)
    A, S = np.tile(np.arange(3), n), np.repeat(np.arange(n), 3)
    assert spm1d.stats.nonparam.anova1rm(Y, A, S).nPermUnique == -1
    assert spm._iterations(-1, SETTINGS.permutations) == SETTINGS.permutations
    assert spm._iterations(120, SETTINGS.permutations) == -1
    res = spm.anova1rm(y, 0.05, parametric=False, s=SETTINGS)
    assert res.test == "snpm-anova1rm" and np.isfinite(res.threshold)


def test_corrected_alpha():
    assert spm.corrected_alpha(0.05, 3, "bonferroni") == pytest.approx(0.05 / 3)
    assert spm.corrected_alpha(0.05, 3, "sidak") == pytest.approx(1 - 0.95 ** (1 / 3))
    with pytest.raises(ValueError, match="correction"):
        spm.corrected_alpha(0.05, 3, "holm")


def test_normality_rule_picks_nonparametric_for_skewed_differences(curves):
    g = np.random.default_rng(2)
    a = curves[:, 0]
    b = a + np.exp(3 * g.standard_normal((a.shape[0], 1))) * np.ones(POINTS)  # heavy skew
    assert spm.paired_normal(curves[:, 0], curves[:, 1], 0.05)
    assert not spm.paired_normal(a, b, 0.05)
    assert not spm.paired_normal(a[:5], b[:5], 0.05)  # fewer than 8 subjects: untestable


@pytest.mark.slow
def test_normality_decision_equals_spm1d_inference():
    """The K2 shortcut decides as spm1d's own inference, both ways, on smooth and skewed fields,
    for the paired and the rm-ANOVA normality tests, also inside the margin band around α."""
    g = np.random.default_rng(5)
    decisions, banded = [], 0
    for k in range(40):
        y = _smooth(g, 24, 1.0).reshape(8, 3, POINTS)
        if k % 2:
            y = np.exp(2.0 * y)  # skewed: normality often rejected
        Y, A, S = spm._stack(y)
        fields = [
            spm1d.stats.normality.ttest_paired(y[:, 1], y[:, 0]),
            spm._one_response_per_cell(
                lambda Y=Y, A=A, S=S: spm1d.stats.normality.anova1rm(Y, A, S)
            ),
        ]
        for field in fields:
            p = spm1d.rft1d.chi2.sf_resels(
                float(field.z.max()), field.df[1], field.resels, withBonf=True, nNodes=field.Q
            )
            for alpha in (0.05, 0.01, p):  # alpha = p: inside the band, spm1d's inference decides
                banded += alpha == p
                ref = bool(field.inference(alpha).h0reject)
                assert spm._k2_rejects(field, alpha) == ref
                decisions.append(ref)
    assert banded == 80 and 0 < sum(decisions) < len(decisions)  # both decisions occur
    # and the public rules use it: a rejected field selects the non-parametric branch
    y = np.exp(3.0 * _smooth(g, 24, 1.0)).reshape(8, 3, POINTS)
    ref = spm1d.stats.normality.ttest_paired(y[:, 1], y[:, 0]).inference(0.05).h0reject
    assert spm.paired_normal(y[:, 0], y[:, 1], 0.05) == (not ref)


def _tables(y: np.ndarray) -> tuple[pd.DataFrame, pd.DataFrame]:
    rows, emg = [], []
    for i in range(y.shape[0]):
        for j, c in enumerate(PAPER.condition):
            for k in range(POINTS):
                ident = {"subject": f"sub-{i + 1:02d}", "task": "abd-frontal", "condition": c}
                rows.append({**ident, "quantity": "delta_gh", "axis": "z", "point": k,
                             "mean": y[i, j, k] - y[i, j, 0]})  # fmt: skip
                emg.append({**ident, "muscle": "AD", "point": k, "mean_pct_mvc": 20 + y[i, j, k]})
    return pd.DataFrame(rows), pd.DataFrame(emg)


def test_tables_one_row_per_comparison_without_clusters_and_listwise_drop(curves):
    traj, emg = _tables(curves)
    traj = traj[~((traj["subject"] == "sub-01") & (traj["condition"] == "baseline"))]
    clusters, curve_rows, qc = spm.spm_tables(traj, emg, SETTINGS, vocabulary=PAPER)
    kin = clusters[clusters["quantity"] == "delta_gh"]
    assert set(kin["comparison"]) == {"unlocked-locked", "baseline-unlocked", "baseline-locked"}
    assert (kin["n_subjects"] == 9).all()
    none = kin[kin["comparison"] == "baseline-unlocked"]
    assert len(none) == 1 and none["cluster"].iloc[0] == "" and np.isnan(none["start_pct"].iloc[0])
    assert (clusters.loc[clusters["quantity"] == "emg", "n_subjects"] == 10).all()
    assert list(clusters[clusters["quantity"] == "emg"]["comparison"].unique())[0] == "omnibus"
    [row] = [q for q in qc if q["code"] == "stats-subject-dropped"]
    assert row["subject"] == "sub-01" and row["condition"] == "baseline"
    # ΔP's first point is zero for everyone: not tested
    first = curve_rows[(curve_rows["quantity"] == "delta_gh") & (curve_rows["point"] == 0)]
    assert first["statistic"].isna().all()
    assert len(curve_rows) == (3 + 4) * POINTS
    assert set(clusters.columns) == set(spm.CLUSTER_COLUMNS)


def test_correction_setting_changes_alpha_and_threshold(curves):
    traj, emg = _tables(curves)
    sidak, _, _ = spm.spm_tables(traj, emg, SETTINGS, vocabulary=PAPER)
    bonf, _, _ = spm.spm_tables(
        traj, emg, spm.SpmSettings(0.05, "bonferroni", 200, 3), vocabulary=PAPER
    )
    pair = sidak["comparison"] == "unlocked-locked"
    assert sidak.loc[pair, "alpha"].iloc[0] == pytest.approx(1 - 0.95 ** (1 / 3))
    assert bonf.loc[pair, "alpha"].iloc[0] == pytest.approx(0.05 / 3)
    assert bonf.loc[pair, "threshold"].iloc[0] > sidak.loc[pair, "threshold"].iloc[0]


def test_the_vocabulary_names_the_pairs_and_curves(curves):
    """The library compares the kind's pairs on the kind's curves, under the kind's labels: one
    pair (so tested at the full alpha, m = 1) on a curve tested from its first point; a
    vocabulary without pairs is an error."""
    from dataclasses import replace

    _, emg = _tables(curves)
    renamed = {"baseline": "off", "unlocked": "low", "locked": "high"}
    emg = emg.assign(condition=emg["condition"].map(renamed))
    traj = pd.DataFrame(
        {"subject": f"sub-{i + 1:02d}", "task": "abd-frontal", "condition": c, "quantity": "angle",
         "axis": "", "point": k, "mean": curves[i, j, k]}
        for i in range(curves.shape[0]) for j, c in enumerate(("off", "low", "high"))
        for k in range(POINTS)
    )  # fmt: skip
    words = replace(
        PAPER,
        condition=("off", "low", "high"),
        pairs=(("off", "high"),),
        curves=(("angle", "", 0),),
    )
    clusters, curve_rows, _ = spm.spm_tables(traj, emg, SETTINGS, vocabulary=words)
    assert list(clusters["comparison"].unique()) == ["off-high", "omnibus"]
    angle = clusters[clusters["quantity"] == "angle"]
    assert angle["alpha"].tolist() == [pytest.approx(0.05, abs=1e-15)]
    assert len(curve_rows) == (1 + 2) * POINTS  # the curve; the EMG omnibus and its one pair
    direct = spm.paired_t(curves[:, 0], curves[:, 2], 0.05, parametric=True, s=SETTINGS)
    got = curve_rows.loc[curve_rows["quantity"] == "angle", "statistic"].to_numpy()
    np.testing.assert_allclose(got, direct.statistic, rtol=0, atol=1e-10)  # point 0 tested
    with pytest.raises(ValueError, match="condition pairs"):
        spm.spm_tables(traj, emg, SETTINGS, vocabulary=replace(words, pairs=()))


def test_too_few_subjects_gives_no_test_and_a_qc_warning(curves):
    traj, emg = _tables(curves[:2])
    clusters, curves_rows, qc = spm.spm_tables(traj, emg, SETTINGS, vocabulary=PAPER)
    assert clusters.empty and curves_rows.empty
    assert {q["code"] for q in qc} == {"stats-too-few-subjects"}


def test_families_on_the_run_workers_assemble_to_the_same_tables(curves):
    """Families computed by a local pool of the run's workers, or here in reverse order, give
    the tables (CSV text) and qc of one family after another in this process: each test's
    permutations are seeded, and the rows are assembled in the families' order."""
    from functools import partial

    from pipeline.core.atomic import csv_text
    from pipeline.runner.execute import Executor, map_on

    traj, emg = _tables(curves)
    few, few_emg = _tables(curves[:7] + 0.5)  # 7 subjects: no normality test, permutations
    traj = pd.concat([traj, few.assign(task="flex-sagittal")], ignore_index=True)
    emg = pd.concat([emg, few_emg.assign(task="flex-sagittal")], ignore_index=True)
    families, _ = spm.spm_families(traj, emg, PAPER)
    assert len(families) == 4
    settings = spm.SpmSettings(alpha=0.05, correction="sidak", permutations=60, seed=3)
    serial = spm.spm_tables(traj, emg, settings, vocabulary=PAPER)
    assert set(serial[0]["test"]) >= {"snpm-paired-t", "snpm-anova1rm", "spm-paired-t"}

    def backwards(fn, items):
        return [fn(item) for item in list(items)[::-1]][::-1]

    pooled = spm.spm_tables(
        traj, emg, settings, partial(map_on, Executor("local", jobs=2)), vocabulary=PAPER
    )
    for got in (pooled, spm.spm_tables(traj, emg, settings, backwards, vocabulary=PAPER)):
        assert [csv_text(t) for t in got[:2]] == [csv_text(t) for t in serial[:2]]
        assert got[2] == serial[2]
