"""NDI Aurora model: sensor poses in the field-generator frame S, noise, dropouts.

Sensor frames at time t (frame O): SC (trunk) at the trunk point, rotated by the trunk yaw; AM
(acromion) rigid with the GH centre, so P_GH^AM is constant (Pan et al. 2023 III-C-4); UA rigid on the
humerus at ``ua_in_arm``; CAL (calib trial) at B with orientation T_B^O. Every pose is mapped to S
by (T_S^O)^-1, then perturbed: position N(0, σ_p) per axis, orientation by a random rotation
vector with per-axis SD σ_o / sqrt(3) (RMS angle σ_o). Dropouts: missing samples (NaN values,
valid = False) in short runs.
"""

from __future__ import annotations

import numpy as np

from pipeline.core.rotations import matrix_to_quat
from pipeline.kinds.shoulder.synth.subject import Subject
from pipeline.synth.geometry import small_rotation


def sensor_poses_o(subject: Subject, state: dict) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Noise-free (R (n, 3, 3), p (n, 3)) of SC, AM and UA in frame O from a motion ``state``."""
    yaw = state["yaw"]
    c, s = np.cos(yaw), np.sin(yaw)
    R_yaw = np.zeros(yaw.shape + (3, 3))
    R_yaw[:, 0, 0], R_yaw[:, 0, 1], R_yaw[:, 1, 0], R_yaw[:, 1, 1] = c, -s, s, c
    R_yaw[:, 2, 2] = 1.0
    R_sc = R_yaw @ subject.mount_sc
    R_am = state["scap"] @ subject.mount_am
    p_am = state["gh"] - R_am @ subject.p_gh_am
    R_ua = state["arm"] @ subject.mount_ua
    p_ua = state["gh"] + state["arm"] @ subject.ua_in_arm
    return {"SC": (R_sc, state["trunk"]), "AM": (R_am, p_am), "UA": (R_ua, p_ua)}


def to_s(subject: Subject, R_o: np.ndarray, p_o: np.ndarray):
    """Map a pose from frame O to the field-generator frame S."""
    R_so = subject.T_S_O[:3, :3]
    t_so = subject.T_S_O[:3, 3]
    return R_so.T @ R_o, (p_o - t_so) @ R_so


def measure(
    R_s: np.ndarray,
    p_s: np.ndarray,
    g: np.random.Generator,
    *,
    position_noise_m: float,
    orientation_noise_deg: float,
    error_mm: float,
    dropout_rate: float,
    dropout_max: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Noisy samples ``(n, 8)`` [x, y, z m, qw, qx, qy, qz, error mm] and ``valid`` (n,) bool."""
    n = p_s.shape[0]
    pos = p_s + g.normal(0.0, position_noise_m, (n, 3))
    sd = np.radians(orientation_noise_deg) / np.sqrt(3.0)
    R = small_rotation(g.normal(0.0, sd, (n, 3))) @ R_s
    q = matrix_to_quat(R)
    q = np.where(q[:, :1] < 0, -q, q)
    err = error_mm * (1.0 + 0.3 * np.abs(g.normal(0.0, 1.0, n)))
    data = np.concatenate([pos, q, err[:, None]], axis=1)
    valid = np.ones(n, dtype=bool)
    starts = np.flatnonzero(g.random(n) < dropout_rate)
    lengths = g.integers(1, dropout_max + 1, starts.size)
    for a, k in zip(starts, lengths, strict=True):
        valid[a : a + k] = False
    data[~valid] = np.nan
    return data, valid
