"""Segmentation on synthetic limb-angle profiles with known repetition boundaries."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.errors import StageError
from pipeline.kinds import load_protocol
from pipeline.stages import segment as seg

MOVEMENT = load_protocol("nesm-gamma").movement  # the reference protocol's [movement] table

FS = 40.0
PERIOD = seg.repetition_period_s(24.0, 1.0)  # one repetition per beat: 2.5 s


def segment(t, angle, **kwargs):
    """``segment_repetitions`` with 12 repetitions of PERIOD, the last 10 kept, minima as
    boundaries and the reference protocol's prominence fraction, unless ``kwargs`` say otherwise."""
    args = dict(period_s=PERIOD, n_expected=12, n_keep=10, boundary="min")
    args["prominence_fraction"] = MOVEMENT.prominence_fraction
    return seg.segment_repetitions(t, angle, **{**args, **kwargs})


def _profile(n_reps=12, rest_s=3.0, noise_deg=0.0, seed=0, dwell_s=0.0, rom_deg=90.0):
    """theta_lb (deg) at 40 Hz: rest, n_reps of 0 -> rom -> 0 with jittered periods, rest."""
    rng = np.random.default_rng(seed)
    periods = PERIOD * (1 + rng.uniform(-0.08, 0.08, n_reps))
    starts = rest_s + np.r_[0, np.cumsum(periods + dwell_s)]
    t = np.arange(0, starts[-1] + rest_s, 1 / FS)
    ang = np.zeros_like(t)
    for a, T in zip(starts[:-1], periods, strict=True):
        m = (t >= a) & (t < a + T)
        ang[m] = rom_deg / 2 * (1 - np.cos(2 * np.pi * (t[m] - a) / T))
    ang += rng.normal(0, noise_deg, len(t))
    ends = starts[:-1] + periods
    bounds = np.r_[starts[:-1], ends[-1]]  # start of every repetition and end of the last
    return t, ang, bounds


def test_repetition_period():
    assert seg.repetition_period_s(24, 1) == pytest.approx(2.5)
    assert seg.repetition_period_s(24, 2) == pytest.approx(5.0)


@pytest.mark.parametrize("noise_deg, dwell_s, tol_s", [(0.0, 0.0, 1 / FS), (0.3, 0.4, 0.1)])
def test_boundaries_match_truth(noise_deg, dwell_s, tol_s):
    t, ang, truth = _profile(noise_deg=noise_deg, dwell_s=dwell_s)
    s = segment(t, ang)
    assert s.n_cycles == 10 and len(s.all_boundaries_s) == 13
    if dwell_s == 0:
        np.testing.assert_allclose(s.all_boundaries_s, truth, atol=tol_s)
    else:
        # with a dwell between repetitions any instant of the dwell is a valid boundary; the
        # outer boundaries must be at the end/start of the movement, not inside the rest
        assert abs(s.all_boundaries_s[0] - truth[0]) < tol_s
        assert abs(s.all_boundaries_s[-1] - truth[-1]) < tol_s
        gaps_ok = (s.all_boundaries_s[1:-1] > truth[1:-1] - PERIOD * 0.1 - dwell_s - tol_s) & (
            s.all_boundaries_s[1:-1] < truth[1:-1] + tol_s
        )
        assert gaps_ok.all()
    np.testing.assert_array_equal(s.boundaries_s, s.all_boundaries_s[2:])
    assert np.all(np.diff(s.peak_times_s) > 0.5 * PERIOD)


def test_boundary_max_for_inverted_profiles():
    t, ang, truth = _profile()
    s = segment(t, 90.0 - ang, boundary="max")
    np.testing.assert_allclose(s.all_boundaries_s, truth, atol=1 / FS)


def test_two_beats_per_repetition_still_found():
    # if the metronome paces half-repetitions the period is 5 s; segmenting with 2.5 s works
    t, ang, truth = _profile()
    t2 = t * 2  # the same profile, twice as slow
    s = segment(t2, ang)
    np.testing.assert_allclose(s.all_boundaries_s, 2 * truth, atol=2 / FS)


def test_wrong_repetition_count():
    t, ang, _ = _profile(n_reps=11)
    with pytest.raises(StageError) as err:
        segment(t, ang)
    assert err.value.code == "repetition-count"
    assert "found 11 repetitions, expected 12" in str(err.value)
    t, ang, _ = _profile(n_reps=13)
    with pytest.raises(StageError, match="found 13"):
        segment(t, ang)


def test_small_wiggles_and_sync_spike_are_not_repetitions():
    t, ang, truth = _profile(noise_deg=0.5, seed=3)
    ang[(t > 1.0) & (t < 1.2)] += 60.0  # the abrupt sync movement, before start_s
    ang += 3 * np.sin(2 * np.pi * 3.1 * t)  # tremor-like wiggle, low prominence
    with pytest.raises(StageError, match="found 13"):
        segment(t, ang, start_s=None)
    s = segment(t, ang, start_s=2.0)
    assert abs(s.all_boundaries_s[-1] - truth[-1]) < 0.15


def test_time_normalise_and_stats_by_hand():
    t = np.linspace(0, 4, 401)
    x = t**2
    xy = np.column_stack([t, -t])
    b = np.array([0.0, 1.0, 3.0])
    c = seg.time_normalise(t, x, b, n_points=3)
    np.testing.assert_allclose(c, [[0, 0.25, 1.0], [1.0, 4.0, 9.0]], atol=1e-12)
    c3 = seg.time_normalise(t, xy, b, n_points=101)
    assert c3.shape == (2, 101, 2)
    np.testing.assert_allclose(c3[1, 50], [2.0, -2.0])
    st = seg.cycle_stats(c)
    np.testing.assert_allclose(st.mean, [0.5, 2.125, 5.0])
    np.testing.assert_allclose(st.sd, np.std(c, axis=0, ddof=1))
    np.testing.assert_allclose(seg.delta_trajectory(st.mean), [0.0, 1.625, 4.5])
    np.testing.assert_allclose(seg.delta_trajectory(c3[1])[0], [0.0, 0.0])
    with pytest.raises(ValueError, match="exceed"):
        seg.time_normalise(t, x, [0.0, 5.0], MOVEMENT.cycle_points)


def test_nan_cycles_never_reach_the_mean():
    c = np.array([[1.0, 2.0], [3.0, np.nan], [5.0, 6.0], [7.0, 8.0]])
    st = seg.cycle_stats(c, keep=[True, True, True, False])
    np.testing.assert_allclose(st.mean, [3.0, 4.0])
    assert st.n_used == 2 and st.n_excluded == 2
    single = seg.cycle_stats(c[:1])
    assert np.all(np.isnan(single.sd))
    with pytest.raises(StageError) as err:
        seg.cycle_stats(c[1:2])
    assert err.value.code == "no-valid-cycles"


@pytest.mark.parametrize("seed", range(8))
def test_noisy_turning_points_located_to_a_fraction_of_the_sampling(seed):
    """0.2 deg of tracker noise at 40 Hz: every boundary within 40 ms (1.6 samples) of the truth.

    The lowest noisy sample of a rounded turning point wanders by about 100 ms; the cubic
    (interior) and square-root (rest) fits are what bring the boundaries inside this bound.
    """
    t, ang, truth = _profile(noise_deg=0.2, seed=seed)
    s = segment(t, ang)
    assert np.abs(s.all_boundaries_s - truth).max() < 0.040
