"""Forward model of the bench: a motor drives a passive arm (a damped pendulum) through a cable.

The motor shaft follows its commanded angle φ(t) exactly (a position-controlled servo). The
cable and pulleys are an elastic transmission of ratio G (arm angle per motor angle at rest),
stiffness k and damping c_c; the arm joint has viscous damping c_j. With θ the arm angle from
hanging (rad, the arm's flexion sense):

    I θ̈ = k (G φ − θ) + c_c (G φ̇ − θ̇) − c_j θ̇ − m g l sin θ

Lag and amplitude growth with frequency come from this model (resonance of the arm on the
cable's stiffness), not from a formula. Pure functions: no file I/O, no random numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

G_M_S2 = 9.81


@dataclass(frozen=True)
class ArmPlant:
    """The passive arm and its transmission (SI units: kg, m, kg·m², N·m/rad, N·m·s/rad)."""

    mass_kg: float
    com_distance_m: float
    inertia_kgm2: float  # about the shoulder axis
    cable_stiffness_nm_per_rad: float
    cable_damping_nms_per_rad: float
    ratio: float  # arm angle per motor angle through the pulleys (quasi-static, no gravity)
    joint_damping_nms_per_rad: float

    @property
    def gravity_nm(self) -> float:
        """m g l, N·m: the gravity torque at 90° from hanging."""
        return self.mass_kg * G_M_S2 * self.com_distance_m


@dataclass(frozen=True)
class MotorProfile:
    """Commanded motor angle: rest, a raised-cosine ramp up, full cycles, a ramp down, rest.

    Times in s from the start of the simulation; the sine starts at ``t_on_s``.
    """

    amplitude_rad: float
    frequency_hz: float
    t_on_s: float
    ramp_cycles: int
    full_cycles: int  # cycles at full amplitude (settling + analysed)
    duration_s: float

    @property
    def period_s(self) -> float:
        return 1.0 / self.frequency_hz

    @property
    def t_full_start_s(self) -> float:
        return self.t_on_s + self.ramp_cycles * self.period_s

    @property
    def t_full_end_s(self) -> float:
        return self.t_full_start_s + self.full_cycles * self.period_s

    @property
    def t_off_s(self) -> float:
        return self.t_full_end_s + self.ramp_cycles * self.period_s

    def _envelope(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Envelope e(t) in [0, 1] and its derivative de/dt (1/s); C1-smooth."""
        ramp = self.ramp_cycles * self.period_s
        e = np.zeros_like(t)
        de = np.zeros_like(t)
        up = (t >= self.t_on_s) & (t < self.t_full_start_s)
        x = (t[up] - self.t_on_s) / ramp
        e[up] = 0.5 - 0.5 * np.cos(np.pi * x)
        de[up] = 0.5 * np.pi / ramp * np.sin(np.pi * x)
        e[(t >= self.t_full_start_s) & (t <= self.t_full_end_s)] = 1.0
        down = (t > self.t_full_end_s) & (t < self.t_off_s)
        x = (t[down] - self.t_full_end_s) / ramp
        e[down] = 0.5 + 0.5 * np.cos(np.pi * x)
        de[down] = -0.5 * np.pi / ramp * np.sin(np.pi * x)
        return e, de

    def angle(self, t) -> tuple[np.ndarray, np.ndarray]:
        """φ(t) (rad) and φ̇(t) (rad/s) at times ``t`` (s), any shape."""
        t = np.asarray(t, dtype=float)
        flat = np.atleast_1d(t).ravel()
        e, de = self._envelope(flat)
        w = 2 * np.pi * self.frequency_hz
        s = np.sin(w * (flat - self.t_on_s))
        c = np.cos(w * (flat - self.t_on_s))
        phi = self.amplitude_rad * e * s
        dphi = self.amplitude_rad * (de * s + e * w * c)
        return phi.reshape(t.shape), dphi.reshape(t.shape)


def arm_acceleration(plant: ArmPlant, theta, dtheta, phi, dphi) -> np.ndarray:
    """θ̈ (rad/s²) of the equation of motion above, elementwise."""
    p = plant
    torque = (
        p.cable_stiffness_nm_per_rad * (p.ratio * phi - theta)
        + p.cable_damping_nms_per_rad * (p.ratio * dphi - dtheta)
        - p.joint_damping_nms_per_rad * dtheta
        - p.gravity_nm * np.sin(theta)
    )
    return torque / p.inertia_kgm2


@dataclass(frozen=True)
class Simulation:
    """Dense, noise-free result on a regular grid of ``rate_hz``.

    t_s, motor_rad, arm_rad, arm_acc_rad_s2: (n,) float64.
    """

    t_s: np.ndarray
    motor_rad: np.ndarray
    arm_rad: np.ndarray
    arm_vel_rad_s: np.ndarray
    arm_acc_rad_s2: np.ndarray
    sol: object  # scipy OdeSolution (dense output) for evaluation at any time


def simulate(
    plant: ArmPlant, motor: MotorProfile, rate_hz: float, *, rtol: float, atol: float
) -> Simulation:
    """Integrate the arm from rest (θ = θ̇ = 0) over ``motor.duration_s`` with DOP853.

    The dense output is evaluated on a regular grid of ``rate_hz`` and kept for other times.
    """

    def rhs(t, y):
        phi, dphi = motor.angle(t)
        return [y[1], float(arm_acceleration(plant, y[0], y[1], phi, dphi))]

    # The envelope is C1-smooth; a step bound keeps the solver from skipping the ramp's start.
    sol = solve_ivp(
        rhs,
        (0.0, motor.duration_s),
        [0.0, 0.0],
        method="DOP853",
        rtol=rtol,
        atol=atol,
        dense_output=True,
        max_step=motor.period_s / 8,
    )
    if not sol.success:  # pragma: no cover - the model is smooth and well-posed
        raise RuntimeError(f"arm simulation failed: {sol.message}")
    n = int(np.floor(motor.duration_s * rate_hz)) + 1
    t = np.arange(n) / rate_hz
    y = sol.sol(t)
    phi, dphi = motor.angle(t)
    acc = arm_acceleration(plant, y[0], y[1], phi, dphi)
    return Simulation(t, phi, y[0], y[1], acc, sol.sol)
