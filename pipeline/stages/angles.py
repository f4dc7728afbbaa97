"""Limb angle theta_lb of the one-DOF shoulder tasks (Pan et al. 2023, eq. 10-12). Radians.

Without the robot, theta_lb comes from the UA sensor's rotation away from its zero pose q0:
``dtheta = 2 acos(|w(q0^-1 q)|)`` (|w| because q and -q are the same rotation), then
``pi/2 - dtheta`` for abd-frontal and flex-sagittal, ``dtheta`` for flex-horizontal.
With the robot, theta_lb comes from the encoders (eq. 12).
"""

from __future__ import annotations

import numpy as np

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError

TASKS = ("abd-frontal", "flex-sagittal", "flex-horizontal")


def _check_task(task: str) -> None:
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r}; expected one of {', '.join(TASKS)}")


def zero_pose(quaternion, valid=None, *, max_angle_dev_deg: float, stream: str = "UA"):
    """Robust zero pose q0 ``(4,)`` from the UA quaternions ``(n, 4)`` of the zero-pose hold.

    Start from the medoid sample (robust to a twitch), keep the samples within
    ``max_angle_dev_deg`` of their chordal L2 mean, and return the chordal L2 mean of those.
    Raises ``StageError("zero-pose-unstable")`` if fewer than half the valid samples remain.
    """
    q = np.asarray(quaternion, dtype=np.float64)
    ok = np.all(np.isfinite(q), axis=1)
    if valid is not None:
        ok &= np.asarray(valid, bool)
    q = q[ok]
    if len(q) < 3:
        raise StageError(
            "zero-pose-unstable", f"{stream}: {len(q)} valid samples in the zero-pose hold"
        )
    q = rot.quat_normalize(q)
    q0 = rot.quat_medoid(q)
    inlier = np.rad2deg(rot.relative_angle(q0, q)) <= max_angle_dev_deg
    if inlier.any():  # once more around the inliers' mean, which is closer than the medoid
        inlier = np.rad2deg(rot.relative_angle(rot.quat_average(q[inlier]), q)) <= max_angle_dev_deg
    if inlier.sum() < max(3, 0.5 * len(q)):
        raise StageError(
            "zero-pose-unstable",
            f"{stream}: only {inlier.sum()} of {len(q)} samples within {max_angle_dev_deg:g} deg "
            "of the mean zero pose; was the arm still?",
        )
    return rot.quat_average(q[inlier])


def delta_angle(quaternion, q0) -> np.ndarray:
    """Angle (rad, ``(n,)``, in [0, pi]) of ``q0^-1 q`` for every sample (eq. 11); NaN stays NaN."""
    q = np.asarray(quaternion, dtype=np.float64)
    bad = ~np.all(np.isfinite(q), axis=-1)
    q = np.where(bad[..., None], [1.0, 0, 0, 0], q)
    out = rot.relative_angle(q0, q)
    out[bad] = np.nan
    return out


def limb_angle_from_tracker(task: str, quaternion, q0) -> np.ndarray:
    """theta_lb (rad, ``(n,)``) from UA quaternions ``(n, 4)`` and the zero pose (eq. 10)."""
    _check_task(task)
    d = delta_angle(quaternion, q0)
    return d if task == "flex-horizontal" else np.pi / 2 - d


#: The keyword arguments of ``limb_angle_from_encoders``: the joint angles of eq. 12, in the
#: order of the protocol's ``devices.robot.limb_angle_joints``.
ENCODER_ANGLES = ("theta1", "theta2", "theta_p2", "theta_p3", "theta_p4")


def limb_angle_from_encoders(
    task: str, *, theta1=None, theta2=None, theta_p2=None, theta_p3=None, theta_p4=None
) -> np.ndarray:
    """theta_lb (rad, ``(n,)``) from the robot's joint angles (rad, ``(n,)`` each) (eq. 12).

    abd-frontal needs ``theta1`` (sA/A); flex-sagittal ``theta2`` (sF/E); flex-horizontal
    ``theta2`` and the passive ``theta_p2, theta_p3, theta_p4``.
    """
    _check_task(task)

    def need(name, value):
        if value is None:
            raise ValueError(f"task {task} needs {name}")
        return np.asarray(value, dtype=np.float64)

    if task == "abd-frontal":
        return np.pi / 2 - need("theta1", theta1)
    base = np.pi / 2 - need("theta2", theta2)
    if task == "flex-sagittal":
        return base
    return (
        base + need("theta_p2", theta_p2) + need("theta_p3", theta_p3) + need("theta_p4", theta_p4)
    )
