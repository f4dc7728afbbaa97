"""Kinematic comparisons (unlocked vs locked) against independent scipy computations.

Every statistic and p is recomputed here with scipy.stats (or by brute-force enumeration) on the
same paired values and compared to 1e-8. Differences are d = locked - unlocked.
"""

from __future__ import annotations

import itertools

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from pipeline.core.errors import StageError
from pipeline.kinds.shoulder.statistics import kinematic
from pipeline.stats._pingouin import wilcoxon_method

TOL = dict(rel=1e-8, abs=1e-12)

# d = locked - unlocked: roughly normal (Shapiro-Wilk p well above 0.05)
UNLOCKED_N8 = np.array([4.1, 5.3, 3.8, 6.0, 4.7, 5.5, 4.4, 5.0])
LOCKED_N8 = UNLOCKED_N8 + np.array([1.2, 0.4, 1.9, 0.8, 1.5, 0.2, 1.1, 2.4])
# d strongly skewed (one huge difference): Shapiro-Wilk rejects normality
SKEW_D = np.array([0.3, 0.5, 0.2, 0.4, 0.6, 0.35, 0.45, 9.0])
# ties among |d| and zero differences
TIES_D = np.array([0.0, 1.0, 1.0, -1.0, 2.0, 2.0, 0.0, 15.0])


def kin_table(unlocked, locked, task="abd-frontal", metric="gh_rmse", axis="z", unit="mm"):
    rows = []
    for i, (u, l) in enumerate(zip(unlocked, locked, strict=True)):
        for cond, v in (("unlocked", u), ("locked", l)):
            rows.append(
                dict(
                    subject=f"sub-{i + 1:02d}",
                    task=task,
                    condition=cond,
                    metric=metric,
                    axis=axis,
                    value=float(v),
                    unit=unit,
                )
            )
    return pd.DataFrame(rows)


def brute_force_signed_rank_p(d: np.ndarray) -> float:
    """Two-sided p of the Wilcoxon signed-rank test by enumerating every sign pattern.

    Zeros are dropped (Wilcoxon's rule); midranks of |d| for ties; statistic R+; p is twice the
    smaller tail, capped at 1.
    """
    d = d[d != 0]
    ranks = stats.rankdata(np.abs(d))
    observed = ranks[d > 0].sum()
    null = np.array(
        [
            sum(r for r, s in zip(ranks, signs, strict=True) if s)
            for signs in itertools.product([False, True], repeat=d.size)
        ]
    )
    p = 2 * min((null >= observed).mean(), (null <= observed).mean())
    return min(1.0, float(p))


def rank_biserial_ref(d: np.ndarray) -> float:
    d = d[d != 0]
    ranks = stats.rankdata(np.abs(d))
    return (ranks[d > 0].sum() - ranks[d < 0].sum()) / ranks.sum()


def only_row(table):
    stats_, qc = kinematic.compare_kinematics(table, alpha=0.05, normality="differences")
    assert len(stats_) == 1
    return stats_.iloc[0], qc


def test_columns_are_the_contract():
    stats_, _ = kinematic.compare_kinematics(
        kin_table(UNLOCKED_N8, LOCKED_N8), alpha=0.05, normality="differences"
    )
    assert list(stats_.columns) == [
        "task",
        "metric",
        "axis",
        "n",
        "normality_p",
        "test",
        "statistic",
        "p",
        "effect_size",
        "effect_size_name",
        "median_unlocked",
        "median_locked",
        "change_pct",
    ]


def test_normal_branch_n8_paired_t():
    row, qc = only_row(kin_table(UNLOCKED_N8, LOCKED_N8))
    d = LOCKED_N8 - UNLOCKED_N8
    sw = stats.shapiro(d).pvalue
    assert sw > 0.05
    ref = stats.ttest_rel(LOCKED_N8, UNLOCKED_N8)
    assert row["test"] == "paired-t"
    assert row["n"] == 8
    assert row["normality_p"] == pytest.approx(sw, **TOL)
    assert row["statistic"] == pytest.approx(ref.statistic, **TOL)
    assert row["p"] == pytest.approx(ref.pvalue, **TOL)
    assert row["effect_size_name"] == "cohen_dz"
    assert row["effect_size"] == pytest.approx(d.mean() / d.std(ddof=1), **TOL)
    assert row["effect_size"] > 0  # locked larger -> positive
    mu, ml = np.median(UNLOCKED_N8), np.median(LOCKED_N8)
    assert row["median_unlocked"] == pytest.approx(mu, **TOL)
    assert row["median_locked"] == pytest.approx(ml, **TOL)
    assert row["change_pct"] == pytest.approx(100 * (ml - mu) / mu, **TOL)
    assert qc == []


def test_normality_mode_decides_the_branch():
    """statistics.kinematic_normality: normal differences of two skewed conditions (one subject
    far above the others in both) are a paired t under "differences", a Wilcoxon under
    "conditions"; normality_p is the smaller per-condition Shapiro-Wilk p."""
    unlocked = np.array([1.0, 1.2, 0.9, 1.1, 1.0, 1.3, 0.95, 20.0])
    locked = unlocked + (LOCKED_N8 - UNLOCKED_N8)
    table = kin_table(unlocked, locked)
    by_diff, _ = kinematic.compare_kinematics(table, alpha=0.05, normality="differences")
    by_cond, _ = kinematic.compare_kinematics(table, alpha=0.05, normality="conditions")
    sw = min(stats.shapiro(unlocked).pvalue, stats.shapiro(locked).pvalue)
    assert sw < 0.05 < stats.shapiro(locked - unlocked).pvalue
    assert by_diff.iloc[0]["test"] == "paired-t"
    assert by_cond.iloc[0]["test"] == "wilcoxon"
    assert by_cond.iloc[0]["normality_p"] == pytest.approx(sw, **TOL)
    with pytest.raises(ValueError, match="normality must be one of"):
        kinematic.compare_kinematics(table, alpha=0.05, normality="residuals")


def test_sign_follows_locked_minus_unlocked():
    row, _ = only_row(kin_table(LOCKED_N8, UNLOCKED_N8))  # swapped: locked smaller
    assert row["statistic"] < 0 and row["effect_size"] < 0 and row["change_pct"] < 0


def test_non_normal_branch_n8_wilcoxon_exact():
    unlocked = np.linspace(5, 8, 8)
    locked = unlocked + SKEW_D
    row, _ = only_row(kin_table(unlocked, locked))
    d = locked - unlocked
    sw = stats.shapiro(d).pvalue
    assert sw < 0.05
    ref = stats.wilcoxon(locked, unlocked, zero_method="wilcox", method="exact")
    assert row["test"] == "wilcoxon"
    assert row["normality_p"] == pytest.approx(sw, **TOL)
    assert row["statistic"] == pytest.approx(ref.statistic, **TOL)
    assert row["p"] == pytest.approx(ref.pvalue, **TOL)
    assert row["p"] == pytest.approx(brute_force_signed_rank_p(d), **TOL)
    assert row["p"] == pytest.approx(2 / 256, **TOL)  # all 8 differences positive
    assert row["effect_size_name"] == "rank_biserial"
    assert row["effect_size"] == pytest.approx(1.0, **TOL)


def test_wilcoxon_ties_and_zeros_use_exact_permutation():
    unlocked = np.full(8, 10.0) + np.arange(8)
    locked = unlocked + TIES_D
    d = locked - unlocked
    assert stats.shapiro(d).pvalue < 0.05
    assert wilcoxon_method(d) == "permutation"
    row, _ = only_row(kin_table(unlocked, locked))
    assert row["test"] == "wilcoxon"
    nz = d[d != 0]
    ranks = stats.rankdata(np.abs(nz))
    assert row["statistic"] == pytest.approx(min(ranks[nz > 0].sum(), ranks[nz < 0].sum()), **TOL)
    assert row["p"] == pytest.approx(brute_force_signed_rank_p(d), **TOL)
    ref = stats.wilcoxon(
        locked, unlocked, zero_method="wilcox", method=stats.PermutationMethod(n_resamples=9999)
    )
    assert row["p"] == pytest.approx(ref.pvalue, **TOL)
    assert row["effect_size"] == pytest.approx(rank_biserial_ref(d), **TOL)


def test_wilcoxon_large_tied_sample_uses_normal_approximation():
    unlocked = np.arange(16, dtype=float)
    d = np.array([1, 1, 2, 2, 3, -1, 4, 4, 5, 0.5, 7, 40, 2, 3, -3, 60], dtype=float)
    assert stats.shapiro(d).pvalue < 0.05
    assert wilcoxon_method(d) == "asymptotic"
    row, _ = only_row(kin_table(unlocked, unlocked + d))
    ref = stats.wilcoxon(
        unlocked + d, unlocked, zero_method="wilcox", correction=True, method="asymptotic"
    )
    assert row["statistic"] == pytest.approx(ref.statistic, **TOL)
    assert row["p"] == pytest.approx(ref.pvalue, **TOL)


def test_n3_both_branches():
    # normal: three differences of unequal spacing, SW does not reject
    u = np.array([5.0, 6.0, 7.0])
    l_norm = u + np.array([1.0, 2.0, 2.5])
    row, _ = only_row(kin_table(u, l_norm))
    assert stats.shapiro(l_norm - u).pvalue >= 0.05
    ref = stats.ttest_rel(l_norm, u)
    assert (row["test"], row["n"]) == ("paired-t", 3)
    assert row["p"] == pytest.approx(ref.pvalue, **TOL)
    # non-normal: two nearly equal differences and a far one
    l_skew = u + np.array([1.0, 1.001, 5.0])
    row, _ = only_row(kin_table(u, l_skew))
    assert stats.shapiro(l_skew - u).pvalue < 0.05
    assert (row["test"], row["n"]) == ("wilcoxon", 3)
    assert row["p"] == pytest.approx(0.25, **TOL)  # exact: 2 * (1/8)


def test_missing_subject_is_dropped_with_qc():
    table = kin_table(UNLOCKED_N8, LOCKED_N8)
    # sub-03 lacks its locked trial; sub-05's locked value is NaN (empty CSV cell)
    table = table[~((table.subject == "sub-03") & (table.condition == "locked"))].copy()
    table.loc[(table.subject == "sub-05") & (table.condition == "locked"), "value"] = np.nan
    row, qc = only_row(table)
    keep = [i for i in range(8) if i not in (2, 4)]
    ref = stats.ttest_rel(LOCKED_N8[keep], UNLOCKED_N8[keep])
    assert row["n"] == 6
    assert row["p"] == pytest.approx(ref.pvalue, **TOL)
    assert row["median_locked"] == pytest.approx(np.median(LOCKED_N8[keep]), **TOL)
    dropped = [(q["subject"], q["condition"], q["code"], q["severity"], q["stage"]) for q in qc]
    assert dropped == [
        ("sub-03", "locked", "stats-subject-dropped", "warning", "stats"),
        ("sub-05", "locked", "stats-subject-dropped", "warning", "stats"),
    ]
    assert set(qc[0]) == {"subject", "task", "condition", "stage", "severity", "code", "message"}


def test_fewer_than_three_subjects_no_test_and_qc():
    stats_, qc = kinematic.compare_kinematics(
        kin_table([1.0, 2.0], [2.0, 3.5]), alpha=0.05, normality="differences"
    )
    assert stats_.empty and list(stats_.columns) == list(kinematic.COLUMNS)
    assert [q["code"] for q in qc] == ["stats-too-few-subjects"]


def test_duplicate_rows_raise():
    table = kin_table(UNLOCKED_N8, LOCKED_N8)
    table = pd.concat([table, table.iloc[[3]]], ignore_index=True)
    with pytest.raises(StageError) as err:
        kinematic.compare_kinematics(table, alpha=0.05, normality="differences")
    assert err.value.code == "stats-duplicate-rows"
    assert "never averaged" in str(err.value)


def test_axis_nan_and_empty_string_are_the_same_and_output_is_deterministic():
    a = kin_table(UNLOCKED_N8, LOCKED_N8, metric="limb_angle_rmse", axis="", unit="deg")
    b = a.copy()
    b["axis"] = np.nan
    gh = kin_table(UNLOCKED_N8[::-1], LOCKED_N8, task="flex-sagittal", axis="y")
    rom = kin_table(UNLOCKED_N8 + 80, LOCKED_N8 + 78, metric="limb_angle_rom", axis="", unit="deg")
    rom_base = rom[rom.condition == "unlocked"].assign(condition="baseline", value=90.0)
    full_a = pd.concat([gh, a, rom, rom_base], ignore_index=True)
    full_b = pd.concat([rom_base, b, gh, rom], ignore_index=True).sample(frac=1, random_state=3)
    sa, _ = kinematic.compare_kinematics(full_a, alpha=0.05, normality="differences")
    sb, _ = kinematic.compare_kinematics(full_b, alpha=0.05, normality="differences")
    assert sa.to_csv(index=False) == sb.to_csv(index=False)
    assert list(zip(sa.task, sa.metric, sa.axis, strict=True)) == [
        ("abd-frontal", "limb_angle_rmse", ""),
        ("abd-frontal", "limb_angle_rom", ""),
        ("flex-sagittal", "gh_rmse", "y"),
    ]


def test_descriptives_and_changes():
    rom = kin_table(UNLOCKED_N8 + 80, LOCKED_N8 + 78, metric="limb_angle_rom", axis="", unit="deg")
    base = rom[rom.condition == "unlocked"].assign(condition="baseline")
    base.loc[base.index[0], "value"] = np.nan
    table = pd.concat([rom, base], ignore_index=True)
    desc = kinematic.describe_kinematics(table)
    assert list(desc.condition) == ["baseline", "unlocked", "locked"]
    b = desc.iloc[0]
    vals = UNLOCKED_N8[1:] + 80
    assert b["n"] == 7
    assert b["median"] == pytest.approx(np.median(vals), **TOL)
    assert b["q1"] == pytest.approx(np.percentile(vals, 25), **TOL)
    assert b["q3"] == pytest.approx(np.percentile(vals, 75), **TOL)
    assert b["sd"] == pytest.approx(np.std(vals, ddof=1), **TOL)
    ch = kinematic.kinematic_changes(table).iloc[0]
    mu, ml = np.median(UNLOCKED_N8 + 80), np.median(LOCKED_N8 + 78)
    assert ch["change"] == pytest.approx(ml - mu, **TOL)
    assert ch["change_pct"] == pytest.approx(100 * (ml - mu) / mu, **TOL)
    assert ch["unit"] == "deg"


def test_degenerate_differences():
    u = np.array([1.0, 2.0, 3.0, 4.0, 5.0])
    # every difference equal (non-zero): normality untestable -> Wilcoxon, exact p = 2 / 2**5
    row, qc = only_row(kin_table(u, u + 0.5))
    assert np.isnan(row["normality_p"]) and row["test"] == "wilcoxon"
    assert row["p"] == pytest.approx(2 / 32, **TOL)
    assert row["effect_size"] == pytest.approx(1.0, **TOL) and qc == []
    # every difference zero: no test possible, a qc warning
    row, qc = only_row(kin_table(u, u))
    assert row["test"] == "wilcoxon" and np.isnan(row["p"])
    assert [q["code"] for q in qc] == ["stats-degenerate"]


def test_unknown_condition_and_missing_column_raise():
    table = kin_table(UNLOCKED_N8, LOCKED_N8)
    table.loc[0, "condition"] = "HIL-locked"
    with pytest.raises(StageError, match="unknown condition"):
        kinematic.compare_kinematics(table, alpha=0.05, normality="differences")
    with pytest.raises(StageError, match="lacks column"):
        kinematic.compare_kinematics(
            table.drop(columns="unit"), alpha=0.05, normality="differences"
        )
