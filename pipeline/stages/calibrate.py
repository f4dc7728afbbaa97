"""Tracker calibration: field-generator frame S to robot frame O (Pan et al. 2023, eq. 6-7).

In the ``calib`` trial the CAL sensor sits on the calibration link's end B, so its averaged
static pose is ``T_B^S``; ``T_B^O`` comes from the CAD (protocol). Any tracker pose then maps to
O by ``T^O = T_B^O (T_B^S)^-1 T^S``; the constant product ``T_S^O = T_B^O (T_B^S)^-1`` is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError


@dataclass(frozen=True)
class StaticPose:
    """Robust average of a static sensor's poses.

    position_m: ``(3,)`` median position (m) of the inliers.
    quaternion: ``(4,)`` chordal L2 mean (w >= 0) of the inliers.
    n_used, n_rejected: inlier and outlier sample counts (invalid samples are not counted).
    position_spread_m: RMS distance of the inliers from the median (m).
    angle_spread_deg: RMS angle of the inliers from the mean orientation (deg).
    """

    position_m: np.ndarray
    quaternion: np.ndarray
    n_used: int
    n_rejected: int
    position_spread_m: float
    angle_spread_deg: float

    @property
    def matrix(self) -> np.ndarray:
        """Homogeneous transform ``(4, 4)`` of the averaged pose."""
        return rot.pose_to_matrix(self.position_m, self.quaternion)


def average_static_pose(
    position,
    quaternion,
    valid=None,
    *,
    max_position_dev_m: float,
    max_angle_dev_deg: float,
    min_inlier_fraction: float,
    stream: str = "CAL",
) -> StaticPose:
    """Robust mean pose of a sensor held still.

    position: ``(n, 3)`` m; quaternion: ``(n, 4)`` (w, x, y, z); valid: ``(n,)`` bool or None.
    A sample is an outlier if it lies farther than ``max_position_dev_m`` from the median position
    or ``max_angle_dev_deg`` from the medoid orientation; the pose is recomputed on inliers.
    Raises ``StageError("calib-static-unstable")`` if fewer than ``min_inlier_fraction`` of the
    valid samples (or fewer than 3) remain.
    """
    p = np.asarray(position, dtype=np.float64)
    q = np.asarray(quaternion, dtype=np.float64)
    ok = np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1)
    if valid is not None:
        ok &= np.asarray(valid, bool)
    n_valid = int(ok.sum())
    if n_valid < 3:
        raise StageError(
            "calib-static-unstable", f"{stream}: {n_valid} valid samples in the static window"
        )
    p, q = p[ok], rot.quat_normalize(q[ok])
    centre = np.median(p, axis=0)
    near = np.linalg.norm(p - centre, axis=1) <= max_position_dev_m
    start_q = rot.quat_medoid(q[near] if near.any() else q)
    inlier = near & (np.rad2deg(rot.relative_angle(start_q, q)) <= max_angle_dev_deg)
    n_in = int(inlier.sum())
    if n_in < max(3, min_inlier_fraction * n_valid):
        raise StageError(
            "calib-static-unstable",
            f"{stream}: only {n_in} of {n_valid} samples within {max_position_dev_m * 1e3:g} mm "
            f"and {max_angle_dev_deg:g} deg of the average pose; was the sensor moving?",
        )
    centre = np.median(p[inlier], axis=0)
    mean_q = rot.quat_average(q[inlier])
    dev_p = np.linalg.norm(p[inlier] - centre, axis=1)
    dev_a = rot.relative_angle(mean_q, q[inlier])
    return StaticPose(
        position_m=centre,
        quaternion=mean_q,
        n_used=n_in,
        n_rejected=n_valid - n_in,
        position_spread_m=float(np.sqrt(np.mean(dev_p**2))),
        angle_spread_deg=float(np.rad2deg(np.sqrt(np.mean(dev_a**2)))),
    )


@dataclass(frozen=True)
class TrackerCalibration:
    """Calibration of the tracker frame S into the robot frame O.

    T_B_S: ``(4, 4)`` pose of the link end B in S (m), from the CAL sensor.
    T_B_O: ``(4, 4)`` pose of B in O (m), from the protocol.
    T_S_O: ``(4, 4)`` = ``T_B_O @ inv(T_B_S)``, maps S coordinates to O.
    static: the averaged CAL pose it came from.
    """

    T_B_S: np.ndarray
    T_B_O: np.ndarray
    T_S_O: np.ndarray
    static: StaticPose

    def quantities(self) -> dict[str, tuple[float, str]]:
        """calibration.csv quantities of T_B^S: name -> (value, unit) (docs/results-tables.md)."""
        x, y, z = self.T_B_S[:3, 3] * 1e3
        angle = float(np.rad2deg(rot.quat_angle(rot.matrix_to_quat(self.T_B_S[:3, :3]))))
        return {
            "calib_position_x": (float(x), "mm"),
            "calib_position_y": (float(y), "mm"),
            "calib_position_z": (float(z), "mm"),
            "calib_rotation_deg": (angle, "deg"),
        }


def calibrate_tracker(static: StaticPose, T_B_O) -> TrackerCalibration:
    """Calibration from the averaged CAL pose (``T_B^S``) and the protocol's ``T_B^O`` (4x4, m)."""
    T_B_O = np.asarray(T_B_O, dtype=np.float64)
    if T_B_O.shape != (4, 4):
        raise ValueError(f"T_B_O must be (4, 4), got {T_B_O.shape}")
    T_B_S = static.matrix
    return TrackerCalibration(
        T_B_S=T_B_S, T_B_O=T_B_O, T_S_O=T_B_O @ rot.invert_transform(T_B_S), static=static
    )


def poses_to_frame_o(T_S_O, position, quaternion) -> tuple[np.ndarray, np.ndarray]:
    """Tracker poses in S -> poses in O: ``T^O = T_S^O T^S`` for every sample.

    position: ``(n, 3)`` m; quaternion: ``(n, 4)``. Returns ``(n, 3)`` m and ``(n, 4)`` (w >= 0).
    NaN samples (dropouts) stay NaN.
    """
    T_S_O = np.asarray(T_S_O, dtype=np.float64)
    p = np.asarray(position, dtype=np.float64)
    q = np.asarray(quaternion, dtype=np.float64)
    bad = ~(np.all(np.isfinite(p), axis=-1) & np.all(np.isfinite(q), axis=-1))
    q_safe = np.where(bad[..., None], [1.0, 0, 0, 0], q)
    p_o = rot.transform_points(T_S_O, p)
    q_o = rot.quat_multiply(rot.matrix_to_quat(T_S_O[:3, :3]), q_safe)
    q_o = np.where(q_o[..., :1] < 0, -q_o, q_o)
    p_o[bad] = np.nan
    q_o[bad] = np.nan
    return p_o, q_o


def transforms_to_frame_o(T_S_O, T_S) -> np.ndarray:
    """Homogeneous tracker poses ``(n, 4, 4)`` in S -> in O (``T_S_O @ T_S``)."""
    return np.asarray(T_S_O, dtype=np.float64) @ np.asarray(T_S, dtype=np.float64)
