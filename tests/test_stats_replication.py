"""Paper replication table: the reference file parses, and rows compare like with like."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.core.errors import ProtocolError
from pipeline.kinds.shoulder.statistics import emg, kinematic, replication

REFERENCE = (
    Path(__file__).resolve().parents[1]
    / "pipeline/kinds/shoulder/protocols/reference/nesm-gamma-2023.toml"
)


def test_reference_file_holds_the_papers_comparisons():
    claims, alpha = replication.load_reference(REFERENCE)
    assert alpha == 0.05
    ids = [c.id for c in claims]
    assert len(ids) == len(set(ids)) == 25
    by_id = {c.id: c for c in claims}
    # spot checks against Pan et al. 2023, section IV
    k2 = by_id["K2"]
    assert (k2.task, k2.metric, k2.axis, k2.change_pct, k2.change, k2.p) == (
        "abd-frontal",
        "gh_rmse",
        "z",
        193.3,
        13.1,
        0.0078,
    )
    e9 = by_id["E9"]
    assert (e9.task, e9.muscle, e9.pair, e9.change_pct, e9.p) == (
        "flex-horizontal",
        "PD",
        "baseline-locked",
        105.1,
        0.0025,
    )
    assert not by_id["E6"].significant(alpha)  # p = 0.0502, called significant in the text
    assert by_id["K4"].significant(alpha) and by_id["K4"].p_relation == "<"
    assert all(c.source for c in claims)
    # internal consistency of the kinematic numbers: change / change_pct = median_unlocked
    for c in claims:
        if np.isfinite(c.median_locked):
            implied = c.change / (c.change_pct / 100) + c.change
            assert abs(implied - c.median_locked) / c.median_locked < 0.02, c.id


def _kin(unlocked, locked, task, metric, axis, unit):
    return pd.DataFrame(
        [
            dict(
                subject=f"s{i}",
                task=task,
                condition=c,
                metric=metric,
                axis=axis,
                value=v,
                unit=unit,
            )
            for i, (u, l) in enumerate(zip(unlocked, locked, strict=True))
            for c, v in (("unlocked", u), ("locked", l))
        ]
    )


def _emg(values, task, muscle):
    return pd.DataFrame(
        [
            dict(subject=f"s{i}", task=task, condition=c, muscle=muscle, peak_pct_mvc=v)
            for i, row in enumerate(values)
            for c, v in zip(("baseline", "unlocked", "locked"), row, strict=True)
        ]
    )


@pytest.fixture
def cohort():
    mu = 13.1 / 1.933
    unlocked = mu * np.array([0.7, 0.8, 0.9, 0.95, 1.05, 1.1, 1.2, 1.3])
    kin = _kin(unlocked, unlocked * 2.933, "abd-frontal", "gh_rmse", "z", "mm")
    base = np.array([20.0, 22.0, 25.0, 27.0, 30.0, 31.0, 35.0, 40.0])
    jitter = np.array([1.0, -1.0, 0.5, -0.5, 0.8, -0.8, 0.3, -0.3])
    e = _emg(np.c_[base, base + jitter, base * 1.456 + jitter], "abd-frontal", "TD")
    flat = _emg(np.c_[base, base + jitter, base - jitter], "flex-sagittal", "TD")
    peaks = pd.concat([e, flat], ignore_index=True)
    s_kin, _ = kinematic.compare_kinematics(kin, alpha=0.05, normality="differences")
    s_emg, _ = emg.compare_emg(peaks, alpha=0.05, adjust="bonf", normality="conditions")
    return kin, peaks, s_kin, s_emg


def _claims(*entries):
    data = {"reference": {"alpha": 0.05}, "comparison": list(entries)}
    return replication.parse_reference(data, "test.toml")[0]


K2 = dict(
    id="K2",
    source="IV-A",
    table="kinematics",
    task="abd-frontal",
    metric="gh_rmse",
    axis="z",
    pair="unlocked-locked",
    direction="increase",
    change_pct=193.3,
    change=13.1,
    median_locked=19.8,
    unit="mm",
    p=0.0078,
    p_relation="=",
)
E4 = dict(
    id="E4",
    source="IV-B",
    table="emg",
    task="abd-frontal",
    muscle="TD",
    pair="baseline-locked",
    direction="increase",
    change_pct=45.6,
    p=0.0207,
    p_relation="=",
)
E7 = dict(
    id="E7-TD",
    source="IV-B",
    table="emg",
    task="flex-sagittal",
    muscle="TD",
    pair="omnibus",
    direction="",
    p=0.05,
    p_relation=">=",
)


def test_rows_compare_pipeline_with_paper(cohort):
    kin, peaks, s_kin, s_emg = cohort
    rows = replication.build_replication(
        _claims(K2, E4, E7),
        alpha=0.05,
        kinematics=kin,
        emg_peaks=peaks,
        stats_kinematics=s_kin,
        stats_emg=s_emg,
        truth_kinematics=kin,
        truth_emg_peaks=peaks,
        value_rtol=0.01,
    )
    assert list(rows.columns) == list(replication.COLUMNS)
    assert list(zip(rows.comparison_id, rows.quantity, strict=True)) == [
        ("K2", "change_pct"),
        ("K2", "change"),
        ("K2", "median_locked"),
        ("E4", "change_pct"),
        ("E7-TD", "p"),
    ]
    k = rows.set_index(["comparison_id", "quantity"])
    assert k.loc[("K2", "change_pct"), "pipeline_value"] == pytest.approx(193.3, rel=1e-9)
    assert k.loc[("K2", "change"), "pipeline_value"] == pytest.approx(13.1, rel=1e-9)
    assert k.loc[("K2", "median_locked"), "pipeline_value"] == pytest.approx(2.933 * 13.1 / 1.933)
    assert k.loc[("K2", "change"), "unit"] == "mm"
    # every difference positive, n = 8: p = 2/256 by either test
    assert k.loc[("K2", "change"), "pipeline_p"] == pytest.approx(s_kin.iloc[0]["p"], rel=1e-12)
    b = np.array([20.0, 22, 25, 27, 30, 31, 35, 40])
    l_ = b * 1.456 + np.array([1.0, -1.0, 0.5, -0.5, 0.8, -0.8, 0.3, -0.3])
    expected = 100 * (np.median(l_) - np.median(b)) / np.median(b)
    assert k.loc[("E4", "change_pct"), "pipeline_value"] == pytest.approx(expected, rel=1e-9)
    post = s_emg[(s_emg.task == "abd-frontal") & (s_emg.comparison == "baseline-locked")]
    assert k.loc[("E4", "change_pct"), "pipeline_p"] == post.iloc[0]["p_adj"]  # adjusted p
    omni = s_emg[(s_emg.task == "flex-sagittal") & (s_emg.comparison == "omnibus")]
    assert k.loc[("E7-TD", "p"), "pipeline_p"] == omni.iloc[0]["p"]
    assert k.loc[("E7-TD", "p"), "pipeline_direction"] == ""
    assert math.isnan(k.loc[("E7-TD", "p"), "paper_value"])
    assert abs(expected / 45.6 - 1) < 0.01  # within value_rtol of the paper's 45.6 %
    assert rows.agree.tolist() == [True, True, True, True, True]
    assert np.allclose(rows.truth_value[:4], rows.pipeline_value[:4])


def test_disagreement_and_missing_comparisons(cohort):
    kin, peaks, s_kin, s_emg = cohort
    flipped = dict(K2, id="K2-flipped", direction="decrease")
    missing = dict(K2, id="K-missing", task="flex-horizontal")
    rows = replication.build_replication(
        _claims(flipped, missing),
        alpha=0.05,
        kinematics=kin,
        emg_peaks=peaks,
        stats_kinematics=s_kin,
        stats_emg=s_emg,
    )
    assert not rows.agree.any()
    miss = rows[rows.comparison_id == "K-missing"]
    assert (miss.pipeline_n == 0).all() and miss.pipeline_p.isna().all()
    assert rows.truth_value.isna().all()  # no ground truth given


@pytest.mark.parametrize(
    "change, message",
    [
        (dict(pair="baseline-locked"), "pair"),
        (dict(direction="up"), "direction"),
        (dict(p_relation="~"), "p_relation"),
        (dict(p=0.2, p_relation="<"), "bound above alpha"),
        (dict(metric=""), "metric"),
    ],
)
def test_bad_reference_entries_name_file_and_key(change, message):
    with pytest.raises(ProtocolError) as err:
        _claims(dict(K2, **change))
    assert "test.toml:comparison[0]" in str(err.value) and message in str(err.value)
