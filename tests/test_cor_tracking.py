"""CoR tracking (issue 19): the stage on hand-derived signals, the generator's chain model, the
protocol settings, the statistics against scipy and the report's figure and table."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.stats import ttest_rel

from pipeline.core.errors import ProtocolError, StageError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.report.cor_tracking import (
    cor_tracking_figure,
    cor_tracking_view,
    methods_paragraph,
)
from pipeline.kinds.shoulder.report.results import described
from pipeline.kinds.shoulder.statistics.cor_tracking import compare_cor_tracking
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER as PAPER_WORDS
from pipeline.kinds.shoulder.synth import trials
from pipeline.kinds.shoulder.synth.cor_tracking import chain_cor, draw_tracking, first_order, play
from pipeline.kinds.shoulder.synth.subject import draw_subject
from pipeline.stages.cor_tracking import cor_on_samples, encoder_long_gaps, noise_variance, track
from pipeline.stages.xcorr import cross_correlation
from pipeline.stats.descriptives import group_descriptives
from pipeline.synth.spec import CohortSpec, load_cohort_spec

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
RATE = 40.0
PERIOD = 5.0
AMP = np.array([0.008, 0.004, 0.030])  # m, GH swing per axis


def _gh(t):
    """(n, 3) GH path, m: sinusoids of period PERIOD, a phase per axis."""
    phase = np.array([0.0, 0.7, 1.9])
    return AMP * np.sin(2 * np.pi * t[:, None] / PERIOD + phase)


def _setup(delay_s=0.037, offset=(0.004, -0.002, 0.001)):
    t = np.arange(0.0, 60.0, 1 / RATE)
    gh = _gh(t)
    cor = _gh(t - delay_s) + np.array(offset)
    cycles = np.column_stack([np.arange(5, 50, PERIOD), np.arange(10, 55, PERIOD)])
    return t, gh, cor, cycles


def _track(t, cor, gh, cycles, keep=None, **kw):
    args = {"max_lag_s": 0.5, "lag_min_sd_m": 0.001, "subtract_noise": False} | kw
    keep = np.ones(len(cycles), bool) if keep is None else keep
    return track(t, cor, gh, cycles, keep, **args)


# -- stage ---------------------------------------------------------------------------------------


def test_delayed_copy_gives_offset_lag_and_analytic_rms():
    delay = 0.037  # not a multiple of the 25 ms sample period: needs the sub-sample refinement
    t, gh, cor, cycles = _setup(delay)
    res = _track(t, cor, gh, cycles)
    np.testing.assert_allclose(res.static_xyz, [0.004, -0.002, 0.001], atol=1e-6)
    # A sin(wt - wd) - A sin(wt) has amplitude 2 A sin(wd / 2): RMS = that / sqrt(2)
    w = 2 * np.pi / PERIOD
    rms = 2 * AMP * np.sin(w * delay / 2) / np.sqrt(2)
    np.testing.assert_allclose(res.rms_xyz, rms, rtol=2e-3)
    assert res.rms_3d == pytest.approx(np.sqrt(np.sum(rms**2)), rel=2e-3)
    np.testing.assert_allclose(res.max_xyz, 2 * AMP * np.sin(w * delay / 2), rtol=5e-3)
    np.testing.assert_allclose(res.lag_xyz, delay, atol=5e-4)
    assert res.lag_3d == pytest.approx(delay, abs=5e-4)
    assert res.n_samples == 9 * PERIOD * RATE


def test_rows_units_and_3d_static_is_the_vector_length():
    t, gh, cor, cycles = _setup()
    rows = {(q, a): (v, u) for q, a, v, u in _track(t, cor, gh, cycles).rows()}
    assert rows["static_offset", "3d"][0] == pytest.approx(np.hypot(np.hypot(4, 2), 1), abs=1e-3)
    assert rows["static_offset", "x"] == pytest.approx((4.0, "mm"), abs=1e-3)
    assert rows["lag_s", "3d"][1] == "s"
    assert len(rows) == 16


def test_frozen_chain_has_no_lag_and_its_error_is_the_gh_motion():
    t, gh, _, cycles = _setup()
    cor = np.broadcast_to(gh[0] + 0.003, gh.shape)
    res = _track(t, cor, gh, cycles)
    assert np.all(np.isnan(res.lag_xyz)) and np.isnan(res.lag_3d)
    np.testing.assert_allclose(res.rms_xyz, AMP / np.sqrt(2), rtol=3e-3)
    assert [r for r in res.rows() if r[0] == "lag_s"] == []


def test_lag_min_sd_drops_axes_that_barely_move():
    t, gh, cor, cycles = _setup()
    res = _track(t, cor, gh, cycles, lag_min_sd_m=0.004)  # y swings 4 mm (SD 2.8 mm), x 5.7 mm
    assert np.isnan(res.lag_xyz[1]) and np.isfinite(res.lag_xyz[0])


def test_max_lag_bounds_the_search():
    t, gh, cor, cycles = _setup(delay_s=0.3)
    assert _track(t, cor, gh, cycles).lag_3d == pytest.approx(0.3, abs=1e-3)
    edge = _track(t, cor, gh, cycles, max_lag_s=0.2)  # the peak lies beyond the searched range
    assert np.isnan(edge.lag_3d) and np.all(np.isnan(edge.lag_xyz))


def test_noise_subtraction_recovers_the_noise_free_rms():
    t, gh, cor, cycles = _setup()
    clean = _track(t, cor, gh, cycles)
    g = np.random.default_rng(5)
    noisy_gh = gh + g.normal(0.0, 0.0005, gh.shape)
    raw = _track(t, cor, noisy_gh, cycles)
    fixed = _track(t, cor, noisy_gh, cycles, subtract_noise=True)
    np.testing.assert_allclose(raw.rms_xyz, np.hypot(clean.rms_xyz, 0.0005), rtol=0.05)
    np.testing.assert_allclose(fixed.rms_xyz, clean.rms_xyz, atol=5e-5)
    assert abs(raw.lag_3d - clean.lag_3d) < 0.005


def test_noise_variance_of_white_noise():
    e = np.random.default_rng(1).normal(0.0, 2.0, (20000, 2))
    np.testing.assert_allclose(noise_variance(e), 4.0, rtol=0.03)


def test_excluded_cycles_are_left_out():
    t, gh, cor, cycles = _setup()
    cor = cor.copy()
    cor[(t >= 12) & (t < 14)] += 0.05  # a disturbance inside cycle 2 only
    keep = np.ones(len(cycles), bool)
    keep[1] = False
    res = _track(t, cor, gh, cycles, keep)
    np.testing.assert_allclose(res.static_xyz, [0.004, -0.002, 0.001], atol=1e-6)
    assert res.n_samples == 8 * PERIOD * RATE


def test_errors_name_the_stream():
    t, gh, cor, cycles = _setup()
    with pytest.raises(StageError, match="trial.mcap: no cycle"):
        _track(t, cor, gh, cycles, np.zeros(len(cycles), bool), stream="trial.mcap")
    with pytest.raises(StageError, match="less than the searched lag"):
        _track(t, cor, gh, np.array([[0.1, 5.0]]), max_lag_s=0.5)
    bad = cor.copy()
    bad[300] = np.nan
    with pytest.raises(StageError, match="missing inside kept cycles"):
        _track(t, bad, gh, cycles)


def test_encoder_gaps_and_interpolation():
    t = np.arange(0.0, 10.0, 0.01)
    valid = np.ones(len(t), bool)
    valid[100:103] = False  # 3 samples: filled
    valid[500:520] = False  # 20 samples: a long gap
    keep = np.r_[0:800, 850:1000]  # a 0.5 s jump of the time stamps (lost blocks)
    gaps = encoder_long_gaps(t[keep], valid[keep], 100.0, 5)
    np.testing.assert_allclose(gaps, [[4.99, 5.20], [7.99, 8.50]])
    cor = np.column_stack([t, 2 * t, np.zeros_like(t)])
    cor[~valid] = np.nan
    at = cor_on_samples(t, cor, valid, np.array([1.015, 3.0, 20.0]))
    np.testing.assert_allclose(at[:2], [[1.015, 2.03, 0.0], [3.0, 6.0, 0.0]])
    assert np.all(np.isnan(at[2]))


def test_multichannel_xcorr_equals_single_channel_and_finds_a_common_delay():
    t = np.arange(0.0, 30.0, 0.01)
    x = np.sin(2 * np.pi * t / 4.0)
    y = np.sin(2 * np.pi * (t - 0.123) / 4.0)
    one = cross_correlation(x, y, 100, 2800, 50, 0.01)
    col = cross_correlation(x[:, None], y[:, None], 100, 2800, 50, 0.01)
    assert col.lag_s == pytest.approx(one.lag_s, abs=1e-12) and one.lag_s == pytest.approx(
        0.123, abs=1e-4
    )
    x2 = np.column_stack([x, 0.3 * np.cos(2 * np.pi * t / 4.0)])
    y2 = np.column_stack([y, 0.3 * np.cos(2 * np.pi * (t - 0.123) / 4.0)])
    assert cross_correlation(x2, y2, 100, 2800, 50, 0.01).lag_s == pytest.approx(0.123, abs=1e-3)


# -- generator -----------------------------------------------------------------------------------


def test_play_operator_hand_values():
    target = np.array([0.0, 0.4, 1.0, 1.2, 0.5, 0.0])[:, None] * np.ones(3)
    out = play(target, 1.0)  # half width 0.5
    np.testing.assert_allclose(out[:, 0], [0.0, 0.0, 0.5, 0.7, 0.7, 0.5])


def test_first_order_step_response():
    t = np.arange(0.0, 0.5, 0.001)
    y = first_order(t, np.ones((len(t), 3)) * (t[:, None] > 0), 0.04)
    np.testing.assert_allclose(y[:, 1], np.where(t > 0, 1 - np.exp(-t / 0.04), 0.0), atol=1e-12)


def test_spec_without_the_table_keeps_the_chain_on_gh():
    spec = load_cohort_spec(PAPER)
    bare = dataclasses.replace(
        spec, data={k: v for k, v in spec.data.items() if k != "cor_tracking"}
    )
    assert draw_tracking(bare, 1, 0) is None
    gh = np.random.default_rng(0).normal(size=(10, 3))
    assert chain_cor(None, np.arange(10.0), gh) is gh


@pytest.mark.parametrize(
    ("key", "value"),
    [("deadband_mm", [2.0, 1.0]), ("time_constant_s", [-0.1, 0.1]), ("donning_offset_sd_mm", [1])],
)
def test_bad_spec_values_name_the_key(key, value):
    spec = load_cohort_spec(PAPER)
    data = {**spec.data, "cor_tracking": {**spec.data["cor_tracking"], key: value}}
    with pytest.raises(ProtocolError, match=f"paper-cohort.toml:cor_tracking.{key}: must"):
        draw_tracking(dataclasses.replace(spec, data=data), 1, 0)


def test_tracking_model_draws_and_the_streams_it_leaves_alone():
    spec = load_cohort_spec(PAPER)
    m = draw_tracking(spec, 1, 0)
    assert 0.3e-3 <= m.deadband_m <= 2e-3 and 0.02 <= m.time_constant_s <= 0.06
    np.testing.assert_array_equal(m.offset_m, draw_tracking(spec, 1, 0).offset_m)
    assert not np.array_equal(m.offset_m, draw_tracking(spec, 1, 1).offset_m)
    p = load_protocol("nesm-gamma")
    bare = CohortSpec(spec.path, {k: v for k, v in spec.data.items() if k != "cor_tracking"}, "")
    with_it, without = (
        trials.task_trial(trials.Context(s, p, 1, draw_subject(s, p, 1, 0), ()), "abd-frontal", c)
        for s, c in ((spec, "unlocked"), (bare, "unlocked"))
    )
    for topic, st in without.streams.items():
        same = all(
            np.array_equal(st[k], with_it.streams[topic][k], equal_nan=True)
            for k in ("time_s", "data")
        )
        assert same == (topic != "/robot/joints"), topic
    names = p.devices.robot.joints
    a, b = with_it.streams["/robot/joints"]["data"], without.streams["/robot/joints"]["data"]
    changed = {n for i, n in enumerate(names) if not np.array_equal(a[:, i], b[:, i])}
    assert {"p1", "theta_p2", "theta_p3", "theta_p4"} <= changed <= {*changed}
    assert without.cor_tracking_rows and all(
        abs(r["value"]) < 1e-9 for r in without.cor_tracking_rows if r["quantity"] != "lag_s"
    )


# -- protocol ------------------------------------------------------------------------------------


def _variant(tmp_path, old: str, new: str):
    text = (ROOT / "pipeline/kinds/shoulder/protocols/nesm-gamma.toml").read_text()
    assert old in text
    f = tmp_path / "variant.toml"
    f.write_text(text.replace(old, new, 1))
    (tmp_path / "devices").mkdir(exist_ok=True)
    return load_protocol(f)


def test_protocol_settings():
    p = load_protocol("nesm-gamma")
    assert (p.cor_tracking.max_lag_s, p.cor_tracking.lag_min_sd_mm) == (0.5, 5.0)
    assert p.cor_tracking.subtract_noise is True


@pytest.mark.parametrize(
    ("old", "new", "rule"),
    [
        ("max_lag_s = 0.5 ", "max_lag_s = 2.5 ", "max_lag_s: must be below half a repetition"),
        ("max_lag_s = 0.5 ", "max_lag_s = 0.0 ", "max_lag_s: "),
        ("lag_min_sd_mm = 5.0", "lag_min_sd_mm = -1.0", "lag_min_sd_mm: "),
        ("subtract_noise = true", "subtract_noise = 1", "subtract_noise: "),
        ("subtract_noise = true", "", "subtract_noise: missing key"),
    ],
)
def test_protocol_rules_name_the_key(tmp_path, old, new, rule):
    with pytest.raises(ProtocolError, match=f"variant.toml:cor_tracking.{rule}"):
        _variant(tmp_path, old, new)


def test_methods_paragraph_reads_the_protocol():
    p = load_protocol("nesm-gamma")
    text = methods_paragraph(p)
    assert "±0.5 s" in text and "5 mm" in text and "white tracker noise" in text
    off = dataclasses.replace(
        p, cor_tracking=dataclasses.replace(p.cor_tracking, subtract_noise=False)
    )
    assert "white tracker noise" not in methods_paragraph(off)


# -- statistics and report -----------------------------------------------------------------------


def _cor_table():
    g = np.random.default_rng(3)
    rows = []
    for s in range(8):
        for cond, scale in (("unlocked", 1.0), ("locked", 4.0)):
            for q in ("static_offset", "dynamic_rms", "lag_s"):
                if q == "lag_s" and cond == "locked":
                    continue
                v = scale * (1 + 0.2 * g.normal()) if q != "lag_s" else 0.05
                rows.append((f"sub-{s + 1:02d}", "abd-frontal", cond, q, "3d", v, "mm"))
    return pd.DataFrame(
        rows, columns=["subject", "task", "condition", "quantity", "axis", "value", "unit"]
    )


def test_stats_follow_the_paired_rule_and_skip_the_lag():
    table = _cor_table()
    stats, qc = compare_cor_tracking(table, alpha=0.05, normality="differences")
    assert list(stats["quantity"]) == ["static_offset", "dynamic_rms"] or set(
        stats["quantity"]
    ) == {"static_offset", "dynamic_rms"}
    assert qc == []
    row = stats[stats["quantity"] == "dynamic_rms"].iloc[0]
    w = table[table["quantity"] == "dynamic_rms"].pivot(
        index="subject", columns="condition", values="value"
    )
    if row["test"] == "paired-t":
        ref = ttest_rel(w["locked"], w["unlocked"])
        assert row["p"] == pytest.approx(ref.pvalue, rel=1e-9)
    assert row["median_locked"] == pytest.approx(np.median(w["locked"]))
    conditions = ("baseline", "unlocked", "locked")
    none = pd.DataFrame(columns=["subject", "task", "condition"])
    desc = described(group_descriptives(none, none, table, vocabulary=PAPER_WORDS), "cor_tracking")
    view = cor_tracking_view(desc, stats, ("abd-frontal",), conditions, 0.05)
    assert view.columns[1] == "quantity" and "unlocked median [IQR]" in view.columns
    assert "baseline median [IQR]" not in view.columns
    lag = [r for r in view.rows if r[1] == "lag"]
    assert lag and lag[0][view.columns.index("test (unlocked vs locked)")] == "no test"
    assert lag[0][view.columns.index("unit")] == "ms" and lag[0][5].startswith("50.0")


def test_figure_draws_both_conditions_and_skips_without_data():
    pts = np.arange(5)
    rows = []
    for cond in ("unlocked", "locked"):
        for q in ("delta_gh", "delta_cor"):
            for k, axis in enumerate("xyz"):
                for p in pts:
                    rows.append(
                        ("sub-01", "abd-frontal", cond, q, axis, p, float(p * (k + 1)), 0.0, "mm")
                    )
    cols = ["subject", "task", "condition", "quantity", "axis", "point", "mean", "sd", "unit"]
    traj = pd.DataFrame(rows, columns=cols)
    fig = cor_tracking_figure(traj, "sub-01", ("abd-frontal", "flex-sagittal"))
    axes = fig.axes
    assert len(axes) == 4 and len(axes[0].lines) == 6  # 2 conditions x (GH, CoR, start marker)
    assert axes[2].texts and re.search("no data", axes[2].texts[0].get_text())
    assert (
        cor_tracking_figure(traj[traj["quantity"] != "delta_cor"], "sub-01", ("abd-frontal",))
        is None
    )
    assert cor_tracking_figure(traj, None, ("abd-frontal",)) is None
