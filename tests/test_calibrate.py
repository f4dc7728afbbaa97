"""Tracker calibration against a known S->O transform."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError
from pipeline.kinds import load_protocol
from pipeline.stages import calibrate as cal

MIN_INLIERS = load_protocol("nesm-gamma").calibration.min_inlier_fraction

# Known geometry: T_S_O (field generator in the robot frame) and T_B_O (from "CAD").
R_SO = Rotation.from_euler("zyx", [30, -10, 5], degrees=True)
T_S_O = np.eye(4)
T_S_O[:3, :3] = R_SO.as_matrix()
T_S_O[:3, 3] = [0.40, -0.25, 0.10]
T_B_O = np.eye(4)
T_B_O[:3, :3] = Rotation.from_euler("x", 90, degrees=True).as_matrix()
T_B_O[:3, 3] = [0.12, 0.30, -0.05]
T_B_S = np.linalg.inv(T_S_O) @ T_B_O  # what the CAL sensor reads


def _cal_samples(n=200, seed=0, n_outliers=10):
    rng = np.random.default_rng(seed)
    p = T_B_S[:3, 3] + rng.normal(0, 0.0003, (n, 3))
    r_true = Rotation.from_matrix(T_B_S[:3, :3])
    r = r_true * Rotation.from_rotvec(rng.normal(0, np.deg2rad(0.1), (n, 3)))
    q = r.as_quat()[:, [3, 0, 1, 2]]
    q[1::3] *= -1  # signs as a tracker may report them
    idx = rng.choice(n, n_outliers, replace=False)
    p[idx] += 0.02  # 2 cm glitches
    q[idx[:5]] = Rotation.from_rotvec([0.5, 0, 0]).as_quat()[[3, 0, 1, 2]]
    valid = np.ones(n, bool)
    valid[:3] = False
    p[:3] = 0.0  # garbage under the missing flag
    return p, q, valid


def test_static_average_rejects_outliers():
    p, q, valid = _cal_samples()
    st = cal.average_static_pose(
        p,
        q,
        valid,
        max_position_dev_m=0.003,
        max_angle_dev_deg=2.0,
        min_inlier_fraction=MIN_INLIERS,
    )
    assert st.n_rejected >= 10 and st.n_used + st.n_rejected == 197
    assert np.linalg.norm(st.position_m - T_B_S[:3, 3]) < 1e-4
    assert rot.relative_angle(st.quaternion, rot.matrix_to_quat(T_B_S[:3, :3])) < np.deg2rad(0.05)
    assert 0.1 < st.angle_spread_deg < 0.3  # sqrt(3) * 0.1 deg expected
    assert 0.3e-3 < st.position_spread_m < 0.7e-3  # sqrt(3) * 0.3 mm expected


def test_calibration_maps_tracker_poses_to_frame_o():
    p, q, valid = _cal_samples(seed=1)
    st = cal.average_static_pose(
        p,
        q,
        valid,
        max_position_dev_m=0.003,
        max_angle_dev_deg=2.0,
        min_inlier_fraction=MIN_INLIERS,
    )
    c = cal.calibrate_tracker(st, T_B_O)
    np.testing.assert_allclose(c.T_S_O, T_S_O, atol=2e-3)
    # a sensor at a known O pose, as the tracker would see it in S
    rng = np.random.default_rng(2)
    r_o = Rotation.from_rotvec(rng.normal(size=(5, 3)))
    p_o = rng.uniform(-0.3, 0.3, (5, 3))
    p_s = (R_SO.inv().apply(p_o - T_S_O[:3, 3])).copy()
    q_s = (R_SO.inv() * r_o).as_quat()[:, [3, 0, 1, 2]]
    p_s[2] = np.nan  # dropout
    got_p, got_q = cal.poses_to_frame_o(T_S_O, p_s, q_s)
    ok = np.arange(5) != 2
    np.testing.assert_allclose(got_p[ok], p_o[ok], atol=1e-12)
    want_q = r_o.as_quat()[:, [3, 0, 1, 2]]
    dots = np.abs(np.sum(got_q[ok] * want_q[ok], axis=1))
    np.testing.assert_allclose(dots, 1.0, atol=1e-12)
    assert np.all(np.isnan(got_p[2])) and np.all(np.isnan(got_q[2]))
    # same through 4x4 matrices (eq. 6)
    T_s = rot.pose_to_matrix(p_s[ok], q_s[ok])
    T_o = cal.transforms_to_frame_o(T_S_O, T_s)
    np.testing.assert_allclose(T_o[:, :3, 3], p_o[ok], atol=1e-12)


def test_calibration_quantities():
    st = cal.StaticPose(
        position_m=np.array([0.1, -0.2, 0.3]),
        quaternion=np.array([np.cos(np.pi / 8), 0, np.sin(np.pi / 8), 0]),  # 45 deg about y
        n_used=10,
        n_rejected=0,
        position_spread_m=0.0,
        angle_spread_deg=0.0,
    )
    qty = cal.calibrate_tracker(st, np.eye(4)).quantities()
    assert qty["calib_position_x"] == (pytest.approx(100.0), "mm")
    assert qty["calib_position_z"] == (pytest.approx(300.0), "mm")
    assert qty["calib_rotation_deg"] == (pytest.approx(45.0), "deg")


def test_moving_sensor_is_rejected():
    rng = np.random.default_rng(3)
    p = np.cumsum(rng.normal(0, 0.002, (100, 3)), axis=0)  # random walk: not static
    q = np.tile([1.0, 0, 0, 0], (100, 1))
    with pytest.raises(StageError) as err:
        cal.average_static_pose(
            p, q, max_position_dev_m=0.003, max_angle_dev_deg=2.0, min_inlier_fraction=MIN_INLIERS
        )
    assert err.value.code == "calib-static-unstable"
    with pytest.raises(StageError) as err:
        cal.average_static_pose(
            p,
            q,
            np.zeros(100, bool),
            max_position_dev_m=0.003,
            max_angle_dev_deg=2.0,
            min_inlier_fraction=MIN_INLIERS,
        )
    assert err.value.code == "calib-static-unstable"
