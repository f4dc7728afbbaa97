"""EMG comparisons (baseline vs unlocked vs locked) against scipy and statsmodels.

References: ``statsmodels.stats.anova.AnovaRM`` (F, p), Mauchly's W and the Greenhouse-Geisser
epsilon by their formulas (below), ``scipy.stats`` (Shapiro-Wilk, paired t, Wilcoxon,
Friedman) and ``statsmodels.stats.multitest.multipletests`` (Bonferroni, Holm). Pair effects are
second minus first of the pair's name.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.multitest import multipletests

from pipeline.core.errors import StageError
from pipeline.kinds.shoulder.statistics import emg
from pipeline.stats import _pingouin

TOL = dict(rel=1e-8, abs=1e-12)
CONDS = ("baseline", "unlocked", "locked")
PAIRS = ((0, 1), (0, 2), (1, 2))

# normal in every condition, sphericity holds (Mauchly p ~ 0.64), clear condition effect
NORMAL_SPHERICAL = np.array(
    [
        [22.16, 29.47, 33.19],
        [31.67, 35.26, 38.78],
        [36.64, 32.63, 44.94],
        [33.44, 41.16, 38.33],
        [40.33, 38.39, 49.28],
        [31.05, 30.34, 28.61],
        [34.98, 34.94, 42.82],
        [29.52, 30.21, 32.28],
    ]
)
# normal in every condition, sphericity violated (locked differences far more variable)
NORMAL_NONSPHERICAL = np.array(
    [
        [30.4, 31.13, 39.82],
        [28.57, 29.42, 33.14],
        [33.53, 34.74, 33.07],
        [30.65, 32.17, 29.12],
        [25.62, 26.56, 26.88],
        [32.06, 33.74, 37.38],
        [37.2, 37.87, 35.14],
        [35.32, 36.49, 38.06],
    ]
)
# one outlying subject: each condition non-normal, residuals of the additive model normal
OUTLIER_SUBJECT = np.array(
    [
        [20.0, 23.16, 24.91],
        [8.23, 11.74, 16.02],
        [95.33, 98.85, 101.29],
        [27.8, 28.04, 32.81],
        [29.31, 34.0, 33.58],
        [16.29, 20.78, 23.1],
        [19.04, 22.66, 27.81],
        [22.57, 29.67, 28.34],
    ]
)
# each condition normal, residuals non-normal (one subject's unlocked/locked jump)
JUMP_SUBJECT = np.array(
    [
        [20.64, 22.26, 23.25],
        [22.15, 31.83, 33.01],
        [35.62, 37.99, 40.16],
        [28.18, 29.12, 30.71],
        [23.99, 26.92, 26.73],
        [27.97, 30.02, 32.86],
        [32.0, 35.07, 36.24],
        [26.81, 30.04, 31.51],
    ]
)


def emg_table(values, task="abd-frontal", muscle="TD", subjects=None):
    values = np.asarray(values, float)
    subjects = subjects or [f"sub-{i + 1:02d}" for i in range(len(values))]
    return pd.DataFrame(
        [
            dict(subject=s, task=task, condition=c, muscle=muscle, peak_pct_mvc=float(v))
            for s, row in zip(subjects, values, strict=True)
            for c, v in zip(CONDS, row, strict=True)
        ]
    )


def run(values, adjust="bonf", normality="conditions", **kw):
    out, qc = emg.compare_emg(
        emg_table(values, **kw), alpha=0.05, adjust=adjust, normality=normality
    )
    return out, qc


# ---- independent references ----


def helmert(k: int) -> np.ndarray:
    """(k, k-1) orthonormal contrasts."""
    c = np.zeros((k, k - 1))
    for j in range(1, k):
        c[:j, j - 1] = 1.0
        c[j, j - 1] = -float(j)
        c[:, j - 1] /= np.linalg.norm(c[:, j - 1])
    return c


def mauchly_and_gg(y: np.ndarray) -> tuple[float, float, float]:
    """Mauchly's W, its chi-square p (first-order approximation) and the GG epsilon."""
    n, k = y.shape
    d = k - 1
    c = helmert(k)
    m = c.T @ np.cov(y, rowvar=False, ddof=1) @ c
    w = np.linalg.det(m) / (np.trace(m) / d) ** d
    f = 1 - (2 * d**2 + d + 2) / (6 * d * (n - 1))
    chi2 = -(n - 1) * f * np.log(w)
    p = stats.chi2.sf(chi2, d * (d + 1) / 2 - 1)
    eps = np.trace(m) ** 2 / (d * np.trace(m @ m))
    return float(w), float(p), float(eps)


def anova_rm_ref(y: np.ndarray):
    n, k = y.shape
    long = pd.DataFrame(
        {"s": np.repeat(np.arange(n), k), "c": np.tile(np.arange(k), n), "v": y.ravel()}
    )
    t = AnovaRM(long, depvar="v", subject="s", within=["c"]).fit().anova_table
    return (
        float(t["F Value"].iloc[0]),
        float(t["Num DF"].iloc[0]),
        float(t["Den DF"].iloc[0]),
        float(t["Pr > F"].iloc[0]),
    )


def min_condition_sw(y):
    return min(stats.shapiro(y[:, j]).pvalue for j in range(y.shape[1]))


def residual_sw(y):
    r = y - y.mean(axis=1, keepdims=True) - y.mean(axis=0, keepdims=True) + y.mean()
    return stats.shapiro(r.ravel()).pvalue


def rbc(d):
    d = d[d != 0]
    r = stats.rankdata(np.abs(d))
    return (r[d > 0].sum() - r[d < 0].sum()) / r.sum()


def check_parametric_post_hoc(out, y, adjust_sm):
    raw = [stats.ttest_rel(y[:, b], y[:, a]) for a, b in PAIRS]
    adj = multipletests([r.pvalue for r in raw], method=adjust_sm)[1]
    post = out.iloc[1:]
    assert list(post.comparison) == ["baseline-unlocked", "baseline-locked", "unlocked-locked"]
    for (a, b), r, pa, (_, row) in zip(PAIRS, raw, adj, post.iterrows(), strict=True):
        d = y[:, b] - y[:, a]
        assert row["test"] == "paired-t"
        assert row["statistic"] == pytest.approx(r.statistic, **TOL)
        assert row["p"] == pytest.approx(r.pvalue, **TOL)
        assert row["p_adj"] == pytest.approx(pa, **TOL)
        assert row["effect_size"] == pytest.approx(d.mean() / d.std(ddof=1), **TOL)
        assert row["effect_size_name"] == "cohen_dz"


# ---- tests ----


def test_columns_are_the_contract():
    out, _ = run(NORMAL_SPHERICAL)
    assert list(out.columns) == [
        "task",
        "muscle",
        "comparison",
        "n",
        "normality_p",
        "test",
        "statistic",
        "p",
        "p_adj",
        "effect_size",
        "effect_size_name",
    ]


@pytest.mark.parametrize("adjust, adjust_sm", [("bonf", "bonferroni"), ("holm", "holm")])
def test_rm_anova_spherical_n8(adjust, adjust_sm):
    y = NORMAL_SPHERICAL
    w, p_mauchly, _ = mauchly_and_gg(y)
    assert min_condition_sw(y) >= 0.05 and p_mauchly > 0.05
    out, qc = run(y, adjust=adjust)
    omni = out.iloc[0]
    f, df1, df2, p = anova_rm_ref(y)
    assert (omni["comparison"], omni["test"], omni["n"]) == ("omnibus", "rm-anova", 8)
    assert omni["normality_p"] == pytest.approx(min_condition_sw(y), **TOL)
    assert omni["statistic"] == pytest.approx(f, **TOL)
    assert omni["p"] == pytest.approx(p, **TOL)
    assert omni["p_adj"] == pytest.approx(p, **TOL)
    assert omni["effect_size_name"] == "eta2_partial"
    assert omni["effect_size"] == pytest.approx(f * df1 / (f * df1 + df2), **TOL)
    check_parametric_post_hoc(out, y, adjust_sm)
    assert (out.normality_p == omni["normality_p"]).all()
    assert qc == []


def test_mauchly_and_gg_epsilon_of_the_engine_match_formulas():
    for y in (NORMAL_SPHERICAL, NORMAL_NONSPHERICAL):
        w, _, eps = mauchly_and_gg(y)
        res = _pingouin.rm_anova(y)
        assert res.mauchly_w == pytest.approx(w, **TOL)
        assert res.eps == pytest.approx(eps, **TOL)


def test_rm_anova_sphericity_violated_uses_greenhouse_geisser():
    y = NORMAL_NONSPHERICAL
    w, p_mauchly, eps = mauchly_and_gg(y)
    assert min_condition_sw(y) >= 0.05 and p_mauchly < 0.001
    out, qc = run(y, adjust="holm")
    omni = out.iloc[0]
    f, df1, df2, p_unc = anova_rm_ref(y)
    p_gg = stats.f.sf(f, eps * df1, eps * df2)
    assert omni["test"] == "rm-anova"
    assert omni["statistic"] == pytest.approx(f, **TOL)
    assert omni["p"] == pytest.approx(p_gg, **TOL)
    assert omni["p"] != pytest.approx(p_unc, rel=1e-3)
    check_parametric_post_hoc(out, y, "holm")
    assert [q["code"] for q in qc] == ["stats-sphericity"]
    assert qc[0]["severity"] == "info" and f"epsilon={eps:.4g}" in qc[0]["message"]


def test_friedman_branch_n8_with_wilcoxon_post_hoc():
    y = OUTLIER_SUBJECT
    assert min_condition_sw(y) < 0.05
    out, _ = run(y, adjust="bonf", normality="conditions")
    omni = out.iloc[0]
    ref = stats.friedmanchisquare(*y.T)
    assert omni["test"] == "friedman"
    assert omni["normality_p"] == pytest.approx(min_condition_sw(y), **TOL)
    assert omni["statistic"] == pytest.approx(ref.statistic, **TOL)
    assert omni["p"] == pytest.approx(ref.pvalue, **TOL)
    assert omni["effect_size_name"] == "kendall_w"
    assert omni["effect_size"] == pytest.approx(ref.statistic / (8 * 2), **TOL)
    raw = [stats.wilcoxon(y[:, b], y[:, a], zero_method="wilcox", method="exact") for a, b in PAIRS]
    adj = multipletests([r.pvalue for r in raw], method="bonferroni")[1]
    for (a, b), r, pa, (_, row) in zip(PAIRS, raw, adj, out.iloc[1:].iterrows(), strict=True):
        assert row["test"] == "wilcoxon"
        assert row["statistic"] == pytest.approx(r.statistic, **TOL)
        assert row["p"] == pytest.approx(r.pvalue, **TOL)
        assert row["p_adj"] == pytest.approx(pa, **TOL)
        assert row["effect_size"] == pytest.approx(rbc(y[:, b] - y[:, a]), **TOL)


def test_normality_modes_test_different_things():
    # conditions: the outlying subject makes each condition non-normal -> friedman
    out_c, _ = run(OUTLIER_SUBJECT, normality="conditions")
    # residuals: the subject effect is removed first -> normal -> rm-anova
    out_r, _ = run(OUTLIER_SUBJECT, normality="residuals")
    assert residual_sw(OUTLIER_SUBJECT) >= 0.05
    assert out_c.iloc[0]["test"] == "friedman" and out_r.iloc[0]["test"] == "rm-anova"
    assert out_r.iloc[0]["normality_p"] == pytest.approx(residual_sw(OUTLIER_SUBJECT), **TOL)
    f, _, _, p = anova_rm_ref(OUTLIER_SUBJECT)
    assert out_r.iloc[0]["statistic"] == pytest.approx(f, **TOL)
    # and the reverse case
    assert min_condition_sw(JUMP_SUBJECT) >= 0.05 and residual_sw(JUMP_SUBJECT) < 0.05
    assert run(JUMP_SUBJECT, normality="conditions")[0].iloc[0]["test"] == "rm-anova"
    out_r2, _ = run(JUMP_SUBJECT, normality="residuals")
    assert out_r2.iloc[0]["test"] == "friedman"
    assert out_r2.iloc[0]["normality_p"] == pytest.approx(residual_sw(JUMP_SUBJECT), **TOL)


def test_friedman_with_ties_and_zero_differences():
    # integer scores: ties within subjects and between pairs, zero differences
    y = np.array(
        [[1, 2, 2], [2, 2, 3], [1, 3, 9], [2, 2, 2], [1, 2, 3], [3, 3, 8], [1, 1, 2], [2, 3, 30]],
        dtype=float,
    )
    assert min_condition_sw(y) < 0.05
    out, _ = run(y, adjust="holm")
    ref = stats.friedmanchisquare(*y.T)
    assert out.iloc[0]["test"] == "friedman"
    assert out.iloc[0]["statistic"] == pytest.approx(ref.statistic, **TOL)
    assert out.iloc[0]["p"] == pytest.approx(ref.pvalue, **TOL)
    perm = stats.PermutationMethod(n_resamples=9999)
    raw = [
        stats.wilcoxon(y[:, b], y[:, a], zero_method="wilcox", method=perm).pvalue for a, b in PAIRS
    ]
    adj = multipletests(raw, method="holm")[1]
    assert np.allclose(out.iloc[1:]["p"], raw, rtol=1e-8, atol=0)
    assert np.allclose(out.iloc[1:]["p_adj"], adj, rtol=1e-8, atol=0)


def test_n3_rm_anova_and_friedman():
    y = NORMAL_SPHERICAL[:3]
    assert min_condition_sw(y) >= 0.05
    out, _ = run(y)
    f, _, _, p = anova_rm_ref(y)
    _, p_mauchly, eps = mauchly_and_gg(y)
    expected_p = p if p_mauchly >= 0.05 else stats.f.sf(f, 2 * eps, 4 * eps)
    assert out.iloc[0]["test"] == "rm-anova" and out.iloc[0]["n"] == 3
    assert out.iloc[0]["statistic"] == pytest.approx(f, **TOL)
    assert out.iloc[0]["p"] == pytest.approx(expected_p, **TOL)
    y_skew = np.array([[1.0, 2.0, 3.0], [1.001, 2.2, 3.1], [5.0, 9.0, 20.0]])
    assert min_condition_sw(y_skew) < 0.05
    out, _ = run(y_skew)
    ref = stats.friedmanchisquare(*y_skew.T)
    assert out.iloc[0]["test"] == "friedman"
    assert out.iloc[0]["p"] == pytest.approx(ref.pvalue, **TOL)
    assert (out.iloc[1:]["p"] == 0.25).all()  # exact Wilcoxon, 3 same-sign differences


def test_missing_subject_dropped_from_the_whole_family():
    table = emg_table(NORMAL_SPHERICAL)
    table = table[~((table.subject == "sub-02") & (table.condition == "unlocked"))]
    out, qc = emg.compare_emg(table, alpha=0.05, adjust="bonf", normality="conditions")
    y = np.delete(NORMAL_SPHERICAL, 1, axis=0)
    f, _, _, _ = anova_rm_ref(y)
    assert (out.n == 7).all()
    assert out.iloc[0]["statistic"] == pytest.approx(f, **TOL)
    # baseline-locked is unaffected by the missing unlocked value, but uses the same subjects
    assert out.iloc[2]["p"] == pytest.approx(stats.ttest_rel(y[:, 2], y[:, 0]).pvalue, **TOL)
    assert [(q["subject"], q["task"], q["condition"], q["code"]) for q in qc] == [
        ("sub-02", "abd-frontal", "unlocked", "stats-subject-dropped")
    ]


def test_too_few_subjects_and_duplicates():
    out, qc = run(NORMAL_SPHERICAL[:2])
    assert out.empty and [q["code"] for q in qc] == ["stats-too-few-subjects"]
    table = emg_table(NORMAL_SPHERICAL)
    table = pd.concat([table, table.iloc[[0]].assign(peak_pct_mvc=99.0)], ignore_index=True)
    with pytest.raises(StageError) as err:
        emg.compare_emg(table, alpha=0.05, adjust="bonf", normality="conditions")
    assert err.value.code == "stats-duplicate-rows"


def test_bad_settings_raise():
    with pytest.raises(ValueError):
        run(NORMAL_SPHERICAL, normality="groups")
    with pytest.raises(ValueError):
        run(NORMAL_SPHERICAL, adjust="fdr")


def test_rows_sorted_and_deterministic():
    parts = [
        emg_table(NORMAL_SPHERICAL, task=t, muscle=m)
        for t in ("flex-horizontal", "abd-frontal")
        for m in ("PM", "TD", "AD")
    ]
    table = pd.concat(parts, ignore_index=True)
    a, _ = emg.compare_emg(table, alpha=0.05, adjust="holm", normality="residuals")
    b, _ = emg.compare_emg(
        table.sample(frac=1, random_state=7), alpha=0.05, adjust="holm", normality="residuals"
    )
    assert a.to_csv(index=False) == b.to_csv(index=False)
    assert list(dict.fromkeys(zip(a.task, a.muscle, strict=True))) == [
        ("abd-frontal", "TD"),
        ("abd-frontal", "AD"),
        ("abd-frontal", "PM"),
        ("flex-horizontal", "TD"),
        ("flex-horizontal", "AD"),
        ("flex-horizontal", "PM"),
    ]


def test_emg_changes_are_changes_of_medians():
    ch = emg.emg_changes(emg_table(NORMAL_SPHERICAL))
    for (a, b), (_, row) in zip(PAIRS, ch.iterrows(), strict=True):
        m1, m2 = np.median(NORMAL_SPHERICAL[:, a]), np.median(NORMAL_SPHERICAL[:, b])
        assert row["change_pct"] == pytest.approx(100 * (m2 - m1) / m1, **TOL)
        assert row["median_second"] == pytest.approx(m2, **TOL)
