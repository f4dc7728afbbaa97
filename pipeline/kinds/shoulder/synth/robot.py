"""Robot encoders of a HIL trial, consistent with the NESM-γ chain (Pan et al. 2023 eq. 5, 12, II-E).

- unlocked: the passive chain follows the GH centre: P1 tracks its height, P2-P4 reach its
  horizontal position with the sA/A axis parallel to the trunk (axis azimuth = 90° + trunk yaw),
  by ``pipeline.kinds.shoulder.passive.passive_inverse``;
- locked: the passive joints keep the values they had at the trial's first robot sample.
Active joints are set so that eq. 12 returns the true limb angle: θ1 = π/2 - θ_lb (abd-frontal,
arm lateral: θ2 = π/2), θ2 = π/2 - θ_lb (flex-sagittal, θ1 = π/2), θ2 = π/2 - θ_lb + θp2 + θp3 +
θp4 (flex-horizontal, θ1 = 0). Every joint is then quantised to its encoder resolution.
"""

from __future__ import annotations

import numpy as np

from pipeline.kinds.shoulder.passive import passive_inverse
from pipeline.robot.model import DeviceModel


def passive_joints(model: DeviceModel, gh: np.ndarray, yaw: np.ndarray, locked: bool, elbow: int):
    """(n, 4) [p1 m, θp2, θp3, θp4 rad] placing the robot's O_GH on ``gh`` (n, 3) m."""
    q = passive_inverse(model, gh, np.pi / 2 + yaw, elbow=elbow)
    if not np.all(np.isfinite(q)):
        raise ValueError("GH centre out of the passive chain's reach: check [placement] gh_zero_m")
    if locked:
        q = np.broadcast_to(q[:1], q.shape).copy()
    return q


def active_joints(task: str, theta_lb_rad: np.ndarray, passive_sum: np.ndarray) -> np.ndarray:
    """(n, 4) [θ1, θ2, θ3, θ4] rad giving ``theta_lb_rad`` through eq. 12."""
    n = theta_lb_rad.shape[0]
    q = np.zeros((n, 4))
    if task == "abd-frontal":
        q[:, 0] = np.pi / 2 - theta_lb_rad
        q[:, 1] = np.pi / 2
    elif task == "flex-sagittal":
        q[:, 0] = np.pi / 2
        q[:, 1] = np.pi / 2 - theta_lb_rad
    else:
        q[:, 1] = np.pi / 2 - theta_lb_rad + passive_sum
    return q


def quantise(q: np.ndarray, units: tuple[str, ...], counts_per_rev: float, slider_res_m: float):
    """Round each column to its encoder step: 2π / counts (rad columns) or ``slider_res_m`` (m)."""
    step = np.array([2 * np.pi / counts_per_rev if u == "rad" else slider_res_m for u in units])
    return np.round(q / step) * step


def encoders(
    model: DeviceModel,
    task: str,
    locked: bool,
    theta_deg: np.ndarray,
    gh: np.ndarray,
    yaw: np.ndarray,
    p7_m: float,
    *,
    joints: tuple[str, ...],
    units: tuple[str, ...],
    counts_per_rev: float,
    slider_res_m: float,
    elbow: int,
) -> np.ndarray:
    """(n, len(joints)) encoder readings in the protocol's joint order (rad / m)."""
    passive = passive_joints(model, gh, yaw, locked, elbow)
    step_rad = 2 * np.pi / counts_per_rev
    # eq. 12 sums the passive angles as the encoders read them: quantise those first.
    passive_q = passive.copy()
    passive_q[:, 1:] = np.round(passive[:, 1:] / step_rad) * step_rad
    active = active_joints(task, np.radians(theta_deg), passive_q[:, 1:].sum(axis=1))
    values = {
        "theta1": active[:, 0],
        "theta2": active[:, 1],
        "theta3": active[:, 2],
        "theta4": active[:, 3],
        "p1": passive[:, 0],
        "theta_p2": passive_q[:, 1],
        "theta_p3": passive_q[:, 2],
        "theta_p4": passive_q[:, 3],
        "p7": np.full(theta_deg.shape, p7_m),
    }
    q = np.stack([values[j] for j in joints], axis=1)
    return quantise(q, units, counts_per_rev, slider_res_m)
