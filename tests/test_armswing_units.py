"""Arm-swing stages on hand-built arrays: angles, cross-correlation, derivatives, torque, cycles."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.core.errors import StageError
from pipeline.kinds.armswing.angles import rest_orientation, swing_angle
from pipeline.kinds.armswing.cycles import steady_cycles, upward_crossings
from pipeline.kinds.armswing.dynamics import ArmPlant, MotorProfile, simulate
from pipeline.kinds.armswing.pendulum import derivatives, pendulum_torque
from pipeline.stages.xcorr import cross_correlation, parabolic_vertex

RATE = 60.0


def test_parabolic_vertex_hand_values():
    # y = 2 - 3 (x - 0.3)^2 sampled at -1, 0, 1
    f = lambda x: 2 - 3 * (x - 0.3) ** 2  # noqa: E731
    delta, peak = parabolic_vertex(f(-1), f(0), f(1))
    assert delta == pytest.approx(0.3)
    assert peak == pytest.approx(2.0)
    assert parabolic_vertex(1.0, 1.0, 1.0) == (0.0, 1.0)


def test_cross_correlation_sub_sample_lag_and_sign():
    t = np.arange(0, 40, 1 / RATE)
    f, delay = 0.9, 0.0237  # 1.42 samples
    x = np.sin(2 * np.pi * f * t)
    y = -0.7 * np.sin(2 * np.pi * f * (t - delay)) + 0.3  # opposite sense, offset: r ~ -1
    n_lag = 12
    res = cross_correlation(x, y, 60, 60 + 1800, n_lag, 1 / RATE)
    assert res.lag_s == pytest.approx(delay, abs=2e-4)  # y follows x: lag > 0
    assert res.r == pytest.approx(-1.0, abs=1e-3)
    # sampled curve against numpy's Pearson r at a few integer lags
    for lag in (-5, 0, 1, 7):
        ref = np.corrcoef(x[60:1860], y[60 + lag : 1860 + lag])[0, 1]
        assert res.r_curve[lag + n_lag] == pytest.approx(ref, abs=1e-12)
    lead = cross_correlation(x, np.sin(2 * np.pi * f * (t + delay)), 60, 1860, n_lag, 1 / RATE)
    assert lead.lag_s == pytest.approx(-delay, abs=2e-4) and lead.r > 0.999


def test_swing_angle_matches_scipy_rotation():
    rng = np.random.default_rng(4)
    mount = Rotation.random(random_state=5)
    axis_s = np.array([0.0, 0.6, 0.8])
    axis_ref = mount.apply(axis_s)
    alpha = np.radians(np.concatenate([np.zeros(30), 40 * np.sin(np.linspace(0, 6, 300))]))
    rots = Rotation.from_rotvec(axis_ref[None, :] * alpha[:, None]) * mount
    q = rots.as_quat(scalar_first=True)
    q[rng.random(len(q)) < 0.5] *= -1  # q and -q are the same orientation
    got = swing_angle(q, rest_orientation(q[:30]), axis_s)
    np.testing.assert_allclose(got, alpha, atol=1e-9)
    flipped = swing_angle(q, rest_orientation(q[:30]), -axis_s)
    np.testing.assert_allclose(flipped, -alpha, atol=1e-9)


@pytest.mark.parametrize(("method", "tol"), [("butterworth", 0.005), ("savgol", 0.01)])
def test_second_derivative_of_a_sine(method, tol):
    t = np.arange(0, 20, 1 / RATE)
    w = 2 * np.pi * 1.1
    theta = 0.6 * np.sin(w * t)
    smooth, vel, acc = derivatives(
        theta, RATE, method=method, cutoff_hz=4.0, order=4, window=29, polyorder=5
    )
    mid = slice(120, -120)  # away from the edges
    peak = 0.6 * w**2
    assert np.max(np.abs(acc[mid] + 0.6 * w**2 * np.sin(w * t[mid]))) < tol * peak
    assert np.max(np.abs(vel[mid] - 0.6 * w * np.cos(w * t[mid]))) < tol * 0.6 * w
    assert np.max(np.abs(smooth[mid] - theta[mid])) < 1e-3


def test_pendulum_torque_hand_value():
    # I = 0.5, m = 2, l = 0.3: tau = 0.5 * (-4) + 2 * 9.81 * 0.3 * sin(30 deg) = -2 + 2.943
    tau = pendulum_torque(np.array([np.pi / 6]), np.array([-4.0]), 0.5, 2.0, 0.3)
    assert tau[0] == pytest.approx(0.943)


def test_steady_cycles_takes_the_last_full_ones():
    motor = MotorProfile(np.radians(25), 1.0, 1.0, 2, 5, 11.0)
    t = np.arange(0, 11, 1 / RATE)
    phi, _ = motor.angle(t)
    # the sine starts at 0 from rest (no crossing there): crossings at 2, 3, ... 10 s
    np.testing.assert_allclose(upward_crossings(t, phi), np.arange(2.0, 11.0), atol=1e-3)
    b = steady_cycles(t, phi, np.radians(25), 0.95, 4)
    # full amplitude from t_on + 2 s = 3 s to 8 s: the last four full cycles start at 4 s
    np.testing.assert_allclose(b, [4.0, 5.0, 6.0, 7.0, 8.0], atol=1e-3)
    with pytest.raises(StageError) as exc:
        steady_cycles(t, phi, np.radians(25), 0.95, 6)
    assert exc.value.code == "too-few-cycles"


@pytest.mark.slow
def test_dynamics_quasi_static_and_resonance():
    """Slow drive: the arm settles at the static balance k(Gφ − θ) = m g l sin θ (hand-solved);
    the amplitude ratio at 1.1 Hz follows the linearised transfer function."""
    plant = ArmPlant(1.95, 0.35, 0.6, 38.55, 0.0, 0.632, 0.93)
    mgl = plant.gravity_nm
    motor = MotorProfile(np.radians(25), 0.02, 0.0, 5, 2, 200.0)
    sim = simulate(plant, motor, 50.0, rtol=1e-9, atol=1e-11)
    i = int(np.argmax(sim.motor_rad))
    theta, phi = sim.arm_rad[i], sim.motor_rad[i]
    assert plant.cable_stiffness_nm_per_rad * (plant.ratio * phi - theta) == pytest.approx(
        mgl * np.sin(theta), rel=2e-3
    )
    f = 1.1
    w = 2 * np.pi * f
    fast = MotorProfile(np.radians(1.0), f, 0.0, 2, 30, 32 / f)  # small: linear regime
    sim = simulate(plant, fast, 1000.0, rtol=1e-10, atol=1e-12)
    k, c = plant.cable_stiffness_nm_per_rad, plant.joint_damping_nms_per_rad
    h = plant.ratio * k / (k + mgl - plant.inertia_kgm2 * w**2 + 1j * c * w)
    last = sim.t_s >= fast.t_full_end_s - 5 / f
    ratio = np.ptp(sim.arm_rad[last & (sim.t_s < fast.t_full_end_s)]) / (2 * np.radians(1.0))
    assert ratio == pytest.approx(abs(h), rel=2e-3)
