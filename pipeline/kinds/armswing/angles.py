"""Swing angle of an IMU about a known axis, relative to its orientation at rest.

An IMU that turns about a fixed axis h (reference frame) has orientations q(t) = R(h, α(t)) q0.
Then q0⁻¹ q(t) is a rotation by α(t) about the same axis seen in the sensor frame, a = R0ᵀ h:
the signed angle is ``2 atan2(v·a, w)`` for q0⁻¹ q = (w, v). Sensor noise that tilts the axis
slightly only adds second-order error.
"""

from __future__ import annotations

import numpy as np

from pipeline.core.rotations import quat_average, quat_inverse, quat_multiply, quat_normalize


def rest_orientation(q: np.ndarray) -> np.ndarray:
    """Mean orientation (4,) of the samples ``q`` (n, 4) of a still sensor (chordal mean)."""
    return quat_average(q)


def swing_angle(q: np.ndarray, q_rest: np.ndarray, axis_sensor) -> np.ndarray:
    """Signed rotation angle (n,) rad of each ``q`` (n, 4) from ``q_rest`` (4,) about the unit
    ``axis_sensor`` (3,) of the sensor frame, right-hand rule, unwrapped over time."""
    rel = quat_multiply(quat_inverse(q_rest), quat_normalize(q))
    axis = np.asarray(axis_sensor, dtype=float)
    axis = axis / np.linalg.norm(axis)
    # q and -q are the same rotation: take w >= 0, so each angle lies in [-π, π], then unwrap
    # (a swing beyond ±180° stays continuous).
    rel = np.where(rel[:, :1] < 0, -rel, rel)
    angle = 2.0 * np.arctan2(rel[:, 1:] @ axis, rel[:, 0])
    return np.unwrap(angle, period=2 * np.pi)
