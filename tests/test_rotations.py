"""Rotation helpers against hand-derived values, scipy's Rotation and a real IMU export."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.core import rotations as rot

SHARED = Path(__file__).resolve().parents[2] / "shared"
XIO = SHARED / "real-data" / "orientation"

S = np.sqrt(0.5)


def _random_quats(n, seed=0):
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def test_hamilton_units():
    i, j, k = np.eye(4)[1], np.eye(4)[2], np.eye(4)[3]
    np.testing.assert_allclose(rot.quat_multiply(i, j), k)
    np.testing.assert_allclose(rot.quat_multiply(j, k), i)
    np.testing.assert_allclose(rot.quat_multiply(k, i), j)
    np.testing.assert_allclose(rot.quat_multiply(j, i), -k)
    np.testing.assert_allclose(rot.quat_multiply(i, i), [-1, 0, 0, 0])


def test_quarter_turn_about_z_matrix():
    q = np.array([S, 0, 0, S])  # +90 deg about z
    expected = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]], float)
    np.testing.assert_allclose(rot.quat_to_matrix(q), expected, atol=1e-15)
    np.testing.assert_allclose(rot.quat_rotate(q, [1, 0, 0]), [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(rot.quat_angle(q), np.pi / 2)
    np.testing.assert_allclose(rot.quat_angle(-q), np.pi / 2)  # sign ambiguity


def test_matrix_and_product_match_scipy():
    q = _random_quats(200, 1)
    p = _random_quats(200, 2)
    ref = Rotation.from_quat(q[:, [1, 2, 3, 0]])  # scipy is scalar-last
    np.testing.assert_allclose(rot.quat_to_matrix(q), ref.as_matrix(), atol=1e-12)
    prod = rot.quat_multiply(p, q)
    ref_prod = Rotation.from_quat(p[:, [1, 2, 3, 0]]) * ref
    np.testing.assert_allclose(rot.quat_to_matrix(prod), ref_prod.as_matrix(), atol=1e-12)
    inv = rot.quat_multiply(rot.quat_inverse(q), q)
    np.testing.assert_allclose(np.abs(inv[:, 0]), 1.0, atol=1e-12)


def test_matrix_to_quat_roundtrip_including_half_turns():
    q = _random_quats(100, 3)
    half_turns = np.array([[0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1], [0, S, S, 0], [1e-9, 0, S, S]])
    q = np.vstack([q, half_turns / np.linalg.norm(half_turns, axis=1, keepdims=True)])
    back = rot.matrix_to_quat(rot.quat_to_matrix(q))
    assert np.all(back[:, 0] >= 0)
    # same rotation: |<q, back>| == 1
    np.testing.assert_allclose(np.abs(np.sum(q * back, axis=1)), 1.0, atol=1e-9)
    # leading axes are kept
    assert rot.matrix_to_quat(np.tile(np.eye(3), (2, 5, 1, 1))).shape == (2, 5, 4)


def test_slerp_midpoint_and_short_arc():
    q0 = np.array([1.0, 0, 0, 0])
    q1 = np.array([0.0, 0, 0, 1])  # 180 deg about z
    mid = rot.quat_slerp(q0, q1, 0.5)
    np.testing.assert_allclose(mid, [S, 0, 0, S], atol=1e-12)
    # -q1 is the same rotation: slerp must take the short arc to the same midpoint (up to sign)
    q90 = np.array([S, 0, 0, S])
    mid = rot.quat_slerp(q0, -q90, np.array([0.5]))
    assert rot.relative_angle(mid, np.array([np.cos(np.pi / 8), 0, 0, np.sin(np.pi / 8)])) < 1e-9
    np.testing.assert_allclose(rot.quat_slerp(q0, q90, [0.0, 1.0]), [q0, q90], atol=1e-12)


def test_average_is_sign_insensitive_and_matches_scipy():
    rng = np.random.default_rng(4)
    centre = Rotation.from_rotvec([0.3, -0.2, 1.0])
    noise = Rotation.from_rotvec(rng.normal(scale=0.05, size=(50, 3)))
    samples = (centre * noise).as_quat()[:, [3, 0, 1, 2]]
    samples[::2] *= -1  # flip half of the signs
    mean = rot.quat_average(samples)
    ref = (centre * noise).mean().as_quat()[[3, 0, 1, 2]]
    ref = ref if ref[0] >= 0 else -ref
    np.testing.assert_allclose(mean, ref, atol=1e-9)


def test_pose_matrix_inverse_and_points():
    q = np.array([S, 0, 0, S])
    T = rot.pose_to_matrix([1.0, 2.0, 3.0], q)
    np.testing.assert_allclose(rot.transform_points(T, [1.0, 0, 0]), [1, 3, 3], atol=1e-15)
    Ti = rot.invert_transform(T)
    np.testing.assert_allclose(Ti @ T, np.eye(4), atol=1e-15)
    np.testing.assert_allclose(rot.transform_points(Ti, [1, 3, 3]), [1, 0, 0], atol=1e-15)
    Ts = rot.pose_to_matrix(np.zeros((7, 3)), _random_quats(7, 5))
    assert Ts.shape == (7, 4, 4)
    p, qq = rot.matrix_to_pose(Ts)
    assert p.shape == (7, 3) and qq.shape == (7, 4)


def _load_xio():
    if not XIO.is_dir():
        pytest.skip(f"real orientation data absent: {XIO}")
    quat = np.loadtxt(next(XIO.glob("xio-00033-quaternion.csv")), delimiter=",", skiprows=1)
    mat = np.loadtxt(next(XIO.glob("xio-00033-rotation-matrix.csv")), delimiter=",", skiprows=1)
    assert np.array_equal(quat[:, 0], mat[:, 0])  # same packets
    return quat[:, 1:], mat[:, 1:].reshape(-1, 3, 3)


def test_real_xio_quaternion_matches_matrix_after_conjugation():
    stored, matrices = _load_xio()
    R = rot.quat_to_matrix(rot.quat_conjugate(stored))
    err = np.max(np.abs(R - matrices))
    assert err < 1e-5, err  # the export has 7 significant digits
    # the stored quaternion itself gives the transpose
    np.testing.assert_allclose(rot.quat_to_matrix(stored), np.swapaxes(matrices, 1, 2), atol=1e-5)


def test_real_xio_relative_angle_consistent_with_matrices():
    stored, matrices = _load_xio()
    ang_q = rot.relative_angle(stored[0], stored)
    R_rel = np.einsum("ji,njk->nik", matrices[0], matrices)  # R0^T Ri
    cos = np.clip((np.trace(R_rel, axis1=1, axis2=2) - 1) / 2, -1, 1)
    ang_m = np.arccos(cos)
    assert np.ptp(ang_q) > np.deg2rad(30)  # the recording really moves
    # acos of the trace is ill-conditioned near 0 and pi; compare where it is well conditioned
    well = (ang_m > 0.05) & (ang_m < np.pi - 0.05)
    np.testing.assert_allclose(ang_q[well], ang_m[well], atol=1e-4)
    assert np.max(np.abs(ang_q - ang_m)) < 5e-3


def test_medoid_ignores_a_minority_of_outliers():
    rng = np.random.default_rng(6)
    good = Rotation.from_rotvec([0.4, 0.1, -0.3]) * Rotation.from_rotvec(
        rng.normal(0, 0.01, (30, 3))
    )
    bad = Rotation.from_rotvec(rng.normal(0, 2.0, (12, 3)))
    q = np.vstack([good.as_quat(), bad.as_quat()])[:, [3, 0, 1, 2]]
    med = rot.quat_medoid(q)
    assert rot.relative_angle(med, good.mean().as_quat()[[3, 0, 1, 2]]) < 0.05


def test_interp_over_many_intervals_equals_the_closed_form_slerp():
    q = _random_quats(6, 7)
    t = np.array([0.0, 0.1, 0.3, 0.35, 0.9, 1.0])
    at = np.array([0.05, 0.2, 0.31, 0.34, 0.5, 0.95, 1.0])
    got = rot.quat_interp(t, q, at)
    k = np.searchsorted(t, at, side="right").clip(1, len(t) - 1) - 1
    for i, (ki, ti) in enumerate(zip(k, at, strict=True)):
        f = (ti - t[ki]) / (t[ki + 1] - t[ki])
        a, b = q[ki], q[ki + 1] if q[ki] @ q[ki + 1] >= 0 else -q[ki + 1]  # the shorter arc
        th = np.arccos(np.clip(a @ b, -1.0, 1.0))
        want = (np.sin((1 - f) * th) * a + np.sin(f * th) * b) / np.sin(th)  # Shoemake 1985
        assert abs(abs(want @ got[i]) - 1) < 1e-12
    with pytest.raises(ValueError):
        rot.quat_interp(t, q, [1.5])


def test_small_angles_are_exact_where_acos_lost_them():
    # 2 acos(|w|) (the former formula) gives 0 for a 1e-9 rad turn: cos(5e-10) rounds to 1.
    for angle in (1e-9, 1e-6, 1e-3):
        q = np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])
        np.testing.assert_allclose(rot.quat_angle(q), angle, rtol=1e-15)
        np.testing.assert_allclose(rot.relative_angle(-q, q[None]), [0.0], atol=1e-15)


def test_real_xio_neighbour_angles_match_a_long_double_reference():
    stored, _ = _load_xio()
    q = rot.quat_normalize(stored)
    ql = q.astype(np.longdouble)  # the Hamilton product w, v of q[k]^-1 q[k+1], in long double
    a, b = ql[:-1], ql[1:]
    w = np.sum(a * b, axis=1)
    v = a[:, :1] * b[:, 1:] - b[:, :1] * a[:, 1:] - np.cross(a[:, 1:], b[:, 1:])
    ref = 2 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w))
    assert np.median(ref) < 0.02  # 128 Hz: small steps, where 2 acos(|w|) erred up to 4e-12 rad
    err = np.abs(rot.relative_angle(q[:-1], q[1:]) - ref.astype(np.float64))
    assert np.max(err) < 1e-15, np.max(err)


def test_nan_quaternion_is_refused_not_propagated():
    with pytest.raises(ValueError, match="finite"):
        rot.quat_to_matrix([np.nan, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError):
        rot.quat_normalize([0.0, 0.0, 0.0, 0.0])
