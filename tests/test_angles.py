"""Limb angle (eq. 10-12) against hand-derived rotations and a real orientation recording."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError
from pipeline.stages import angles

XIO = Path(__file__).resolve().parents[2] / "shared" / "real-data" / "orientation"


def _about(axis, deg):
    a = np.deg2rad(np.asarray(deg, float))[:, None] / 2
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.column_stack([np.cos(a[:, 0]), np.sin(a) * axis])


def test_tracker_limb_angle_hand_values():
    q0 = _about([0.2, 0.9, 0.1], [37.0])[0]  # arbitrary zero pose
    deg = np.array([0.0, 10.0, 45.0, 90.0, 120.0])
    q = rot.quat_multiply(q0, _about([1, 0, 0], deg))  # rotations away from q0
    q[2] *= -1  # the sign of a quaternion must not matter
    q[4] = np.nan
    d = np.rad2deg(angles.delta_angle(q, q0))
    np.testing.assert_allclose(d[:4], deg[:4], atol=1e-9)
    assert np.isnan(d[4])
    abd = np.rad2deg(angles.limb_angle_from_tracker("abd-frontal", q, q0))
    np.testing.assert_allclose(abd[:4], 90.0 - deg[:4], atol=1e-9)
    sag = np.rad2deg(angles.limb_angle_from_tracker("flex-sagittal", q, q0))
    np.testing.assert_allclose(sag[:4], 90.0 - deg[:4], atol=1e-9)
    hor = np.rad2deg(angles.limb_angle_from_tracker("flex-horizontal", q, q0))
    np.testing.assert_allclose(hor[:4], deg[:4], atol=1e-9)


def test_delta_angle_clips_rounding():
    q0 = np.array([1.0, 0, 0, 0])
    q = np.array([[1.0 + 1e-12, 0, 0, 0]])  # |w| > 1 by rounding
    assert angles.delta_angle(q, q0)[0] == pytest.approx(0.0, abs=1e-6)


def test_encoder_limb_angle():
    t1 = np.deg2rad([0.0, 30.0, 90.0])
    t2 = np.deg2rad([10.0, 20.0, 40.0])
    p2, p3, p4 = np.deg2rad([1.0, 2.0, 3.0]), np.deg2rad([0.5, 0, -1]), np.deg2rad([2.0, 2, 2])
    np.testing.assert_allclose(
        np.rad2deg(angles.limb_angle_from_encoders("abd-frontal", theta1=t1)), [90, 60, 0]
    )
    np.testing.assert_allclose(
        np.rad2deg(angles.limb_angle_from_encoders("flex-sagittal", theta2=t2)), [80, 70, 50]
    )
    hor = angles.limb_angle_from_encoders(
        "flex-horizontal", theta2=t2, theta_p2=p2, theta_p3=p3, theta_p4=p4
    )
    np.testing.assert_allclose(np.rad2deg(hor), [83.5, 74.0, 54.0])
    with pytest.raises(ValueError, match="theta_p3"):
        angles.limb_angle_from_encoders("flex-horizontal", theta2=t2, theta_p2=p2, theta_p4=p4)
    with pytest.raises(ValueError, match="unknown task"):
        angles.limb_angle_from_encoders("cor", theta1=t1)


def test_zero_pose_is_robust():
    rng = np.random.default_rng(0)
    q_true = Rotation.from_rotvec([0.1, 1.2, -0.4])
    r = q_true * Rotation.from_rotvec(rng.normal(0, np.deg2rad(0.3), (80, 3)))
    q = r.as_quat()[:, [3, 0, 1, 2]]
    q[:6] = Rotation.from_rotvec([2.0, 0, 0]).as_quat()[[3, 0, 1, 2]]  # the arm twitched
    valid = np.ones(80, bool)
    valid[10:15] = False
    q0 = angles.zero_pose(q, valid, max_angle_dev_deg=3.0)
    want = q_true.as_quat()[[3, 0, 1, 2]]
    assert rot.relative_angle(q0, want) < np.deg2rad(0.2)
    with pytest.raises(StageError) as err:
        angles.zero_pose(q, np.zeros(80, bool), max_angle_dev_deg=3.0)
    assert err.value.code == "zero-pose-unstable"
    moving = Rotation.from_rotvec(np.outer(np.linspace(0, 1.5, 50), [0, 0, 1]))
    with pytest.raises(StageError) as err:
        angles.zero_pose(moving.as_quat()[:, [3, 0, 1, 2]], max_angle_dev_deg=3.0)
    assert err.value.code == "zero-pose-unstable"


def test_real_recording_relative_angle_quaternion_vs_matrix():
    if not XIO.is_dir():
        pytest.skip(f"real orientation data absent: {XIO}")
    stored = np.loadtxt(XIO / "xio-00033-quaternion.csv", delimiter=",", skiprows=1)[:, 1:]
    mats = np.loadtxt(XIO / "xio-00033-rotation-matrix.csv", delimiter=",", skiprows=1)[:, 1:]
    mats = mats.reshape(-1, 3, 3)
    # the stored quaternion is the conjugate of the matrix's rotation
    q = rot.quat_conjugate(stored)
    q0 = angles.zero_pose(q[:64], max_angle_dev_deg=20.0)
    d_q = angles.delta_angle(q, q0)
    # the same relative angle from matrices: R0 = mean pose as a matrix, angle of R0^T R
    R0 = rot.quat_to_matrix(q0)
    R_rel = np.einsum("ji,njk->nik", R0, mats)
    cos = (np.trace(R_rel, axis1=1, axis2=2) - 1) / 2
    d_m = np.arccos(np.clip(cos, -1, 1))
    well = (d_m > 0.05) & (d_m < np.pi - 0.05)
    assert well.sum() > 1000
    np.testing.assert_allclose(d_q[well], d_m[well], atol=1e-4)
    # the conjugate convention gives the same relative angle (conjugation-invariant)
    d_stored = angles.delta_angle(stored, rot.quat_conjugate(q0))
    np.testing.assert_allclose(d_stored, d_q, atol=1e-9)
