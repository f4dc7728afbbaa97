"""Sync stage on synthetic arrays with known clock offsets and drifts."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.errors import StageError
from pipeline.kinds import load_protocol
from pipeline.stages import sync

SYNC = load_protocol("nesm-gamma").sync  # the reference protocol's [sync] table
TRIGGER = dict(threshold=SYNC.trigger_threshold, pair_tolerance_s=SYNC.pair_tolerance_s)
ABRUPT = dict(
    grid_hz=SYNC.grid_hz,
    smooth_s=SYNC.smooth_s,
    window_s=SYNC.window_s,
    max_lag_s=SYNC.max_lag_s,
    delay_s=0.0,
    min_snr=SYNC.min_snr,
    ambiguity_ratio=SYNC.ambiguity_ratio,
    separation_s=SYNC.separation_s,
    min_correlation=SYNC.min_correlation,
)

# ------------------------------------------------------------------ trigger


def _emg_digital(edges_world, offset_s, drift_ppm, t0_emg, duration_s, fs=1000.0, width=0.05):
    """EMG digital input sampled on the EMG clock. World time = robot time (the reference).

    EMG clock: t_robot = t_emg + offset + drift*1e-6*(t_emg - t0_emg).
    """
    t_emg = t0_emg + np.arange(int(duration_s * fs)) / fs
    t_robot = t_emg + offset_s + drift_ppm * 1e-6 * (t_emg - t0_emg)
    level = np.zeros_like(t_emg)
    for e in edges_world:
        level[(t_robot >= e) & (t_robot < e + width)] = 1.0
    return t_emg, level


def test_rising_edges_midpoint():
    t = np.arange(10) * 0.001
    level = np.array([0, 0, 0, 1, 1, 0, 0, 1, 1, 1])
    np.testing.assert_allclose(
        sync.rising_edges(t, level, SYNC.trigger_threshold), [0.0025, 0.0065]
    )


def test_single_edge_offset_within_one_sample():
    rng = np.random.default_rng(0)
    for _ in range(5):
        offset = rng.uniform(-3, 3)
        edge = 12.0 + rng.uniform(0, 1)
        t, lvl = _emg_digital([edge], offset, 0.0, t0_emg=2.0 - offset, duration_s=30)
        res = sync.sync_trigger([edge], t, lvl, **TRIGGER)
        assert res.method == "trigger" and res.n_events == 1 and res.drift_ppm == 0.0
        assert abs(res.offset_s - offset) <= 0.0005 + 1e-12
        assert res.target_start_s == t[0]


def test_many_edges_fit_offset_and_drift():
    offset, drift = 1.2345, 80.0
    edges = 10.0 + np.arange(0, 50, 2.5) + np.random.default_rng(1).uniform(0, 0.3, 20)
    t, lvl = _emg_digital(edges, offset, drift, t0_emg=5.0, duration_s=70)
    res = sync.sync_trigger(edges, t, lvl, **TRIGGER)
    assert res.n_events == 20 and res.quality == 1.0
    assert abs(res.offset_s - offset) < 0.0005
    assert abs(res.drift_ppm - drift) < 15.0  # 0.5 ms quantisation over ~50 s
    # the mapping reproduces the robot time of every edge to within one sample
    mapped = sync.to_reference_time(res, sync.rising_edges(t, lvl, SYNC.trigger_threshold))
    assert np.max(np.abs(mapped - edges)) <= 0.001


def test_unequal_edge_counts_are_paired_by_offset():
    offset = -0.75
    edges = np.array([3.0, 4.1, 6.7, 9.2, 15.0])
    # the EMG recording starts after the first robot edge
    t, lvl = _emg_digital(edges, offset, 0.0, t0_emg=3.9 - offset, duration_s=20)
    res = sync.sync_trigger(edges, t, lvl, **TRIGGER)
    assert res.n_events == 4 and res.quality == pytest.approx(0.8)
    assert abs(res.offset_s - offset) <= 0.0005 + 1e-12


def test_trigger_missing_and_ambiguous():
    t = np.arange(1000) / 1000.0
    with pytest.raises(StageError) as err:
        sync.sync_trigger([0.5], t, np.zeros_like(t), **TRIGGER)
    assert err.value.code == "sync-event-missing"
    # periodic edges, one fewer on the EMG side: two pairings are equally good
    edges = np.arange(1.0, 6.0)
    tt, lvl = _emg_digital(edges[:4], 0.0, 0.0, t0_emg=0.0, duration_s=8)
    with pytest.raises(StageError) as err:
        sync.sync_trigger(edges, tt, lvl, **TRIGGER)
    assert err.value.code == "sync-event-ambiguous"


# ------------------------------------------------------------------ abrupt movement


def _pulse(t, t_event, rise=0.04, decay=0.12, amp=6.0):
    """Asymmetric speed pulse (rad/s): fast rise, slow decay; peak near t_event."""
    x = np.clip(t - t_event + rise, 0, None)
    return amp * (x / rise) ** 2 * np.exp(2 * (1 - x / rise)) * (x > 0) * np.exp(-x / decay)


def _scene(t_event_world, offset_s, phase_s, seed, with_rest=True):
    """Robot (reference, 100 Hz, clock = world) and tracker quaternions (target, 40 Hz).

    Tracker clock: t_world = t_tracker + offset_s. The UA rotates about a fixed axis with the
    pulse as its angular speed, then slow 24 bpm repetitions after the event.
    """
    rng = np.random.default_rng(seed)
    t_fine = np.arange(0, 20, 1e-4)
    speed = _pulse(t_fine, t_event_world)
    if with_rest:
        speed = speed + 0.8 * np.abs(np.sin(np.pi * np.clip(t_fine - 6, 0, None) / 2.5))
    angle = np.cumsum(speed) * 1e-4
    t_robot = np.arange(0, 20, 0.01)
    joints = np.interp(t_robot, t_fine, angle)[:, None] + rng.normal(0, 1e-3, (len(t_robot), 1))
    t_trk = np.arange(phase_s, 20 - 1, 0.025) - offset_s
    ang_trk = np.interp(t_trk + offset_s, t_fine, angle) + rng.normal(0, 2e-3, len(t_trk))
    axis = np.array([0.3, 0.5, 0.8]) / np.linalg.norm([0.3, 0.5, 0.8])
    q = np.column_stack([np.cos(ang_trk / 2), np.sin(ang_trk / 2)[:, None] * axis])
    return t_robot, joints, t_trk, q


def test_angular_speed_of_constant_rotation():
    t = np.arange(50) * 0.025
    ang = 2.0 * t  # 2 rad/s about x
    q = np.column_stack([np.cos(ang / 2), np.sin(ang / 2), 0 * t, 0 * t])
    valid = np.ones(50, bool)
    valid[10] = False
    w = sync.angular_speed(t, q, valid)
    assert np.isnan(w[10])
    np.testing.assert_allclose(w[np.arange(50) != 10], 2.0, rtol=1e-9)


def test_abrupt_movement_robot_vs_tracker_within_5ms():
    rng = np.random.default_rng(7)
    errors = []
    for k in range(6):
        offset = rng.uniform(-2, 2)
        t_r, joints, t_t, q = _scene(3.0 + rng.uniform(0, 0.5), offset, rng.uniform(0, 0.025), k)
        res = sync.sync_abrupt_movement(
            t_r,
            sync.joint_speed(t_r, joints),
            t_t,
            sync.angular_speed(t_t, q),
            search_s=(0.0, 5.0),
            **ABRUPT,
        )
        assert res.method == "abrupt-movement" and res.quality > 0.9
        errors.append(res.offset_s - offset)
    errors = np.abs(errors)
    assert np.max(errors) <= 0.005, errors
    assert np.median(errors) <= 0.003, errors


def test_abrupt_movement_emg_burst_with_delay():
    # EMG envelope (1 kHz, reference) bursts delay_s before the movement it causes.
    delay, offset = 0.06, 0.8
    t_event = 3.2
    t_emg = np.arange(0, 10, 0.001)
    env = _pulse(t_emg, t_event - delay, rise=0.03, decay=0.1, amp=1e-3)
    env = env + np.random.default_rng(3).normal(0, 2e-6, len(t_emg))
    t_fine = np.arange(0, 12, 1e-4)
    angle = np.cumsum(_pulse(t_fine, t_event, rise=0.03, decay=0.1)) * 1e-4
    t_trk = np.arange(0.011, 9.0, 0.025) - offset
    ang = np.interp(t_trk + offset, t_fine, angle)
    q = np.column_stack([np.cos(ang / 2), 0 * ang, np.sin(ang / 2), 0 * ang])
    res = sync.sync_abrupt_movement(
        t_emg,
        env,
        t_trk,
        sync.angular_speed(t_trk, q),
        search_s=(0, 6),
        **{**ABRUPT, "delay_s": delay},
    )
    assert abs(res.offset_s - offset) <= 0.005


def test_abrupt_movement_missing_event():
    t_r, joints, t_t, q = _scene(3.0, 0.3, 0.01, 0, with_rest=False)
    quiet = q.copy()
    quiet[:] = [1.0, 0, 0, 0]
    speed_t = sync.angular_speed(t_t, quiet) + np.random.default_rng(0).normal(0, 0.01, len(t_t))
    with pytest.raises(StageError) as err:
        sync.sync_abrupt_movement(
            t_r, sync.joint_speed(t_r, joints), t_t, speed_t, search_s=(0.0, 5.0), **ABRUPT
        )
    assert err.value.code == "sync-event-missing"
    assert "robust SDs" in str(err.value)


def test_abrupt_movement_ambiguous_event():
    t = np.arange(0, 10, 0.01)
    two = _pulse(t, 2.0) + _pulse(t, 3.5, amp=5.8)
    one = _pulse(t, 2.0)
    with pytest.raises(StageError) as err:
        sync.sync_abrupt_movement(t, one, t, two, search_s=(0.0, 5.0), **ABRUPT)
    assert err.value.code == "sync-event-ambiguous"
    assert "ratio 0.97" in str(err.value)


def test_window_correlations_equal_one_window_at_a_time():
    """Bit for bit the loop over the lags they replaced (1-s window at 1 kHz, 250 lags each
    way, a flat stretch included for the zero-SD rows)."""
    rng = np.random.default_rng(4)
    n_w, n_l = 1000, 250
    a = rng.standard_normal(2 * n_w + 1)
    y = rng.standard_normal(2 * (n_w + n_l) + 1) * 30.0 + 7.0
    y[: 2 * n_w + 1] = 2.5  # the window at the largest lag is flat
    c = n_w + n_l
    expected = []
    for lag in range(-n_l, n_l + 1):
        b = y[c - n_w - lag : c + n_w + 1 - lag]
        sd = b.std()
        expected.append(np.mean(a * (b - b.mean())) / sd if sd > 0 else 0.0)
    got = sync._window_correlations(a, y)
    assert got[-1] == 0.0 and np.array_equal(got, np.array(expected))
