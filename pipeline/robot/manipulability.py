"""Manipulability measures and singularity / gimbal-lock detection on batches of Jacobians.

Jacobians are ``(N, 6, n)`` geometric Jacobians from ``pipeline.robot.fk.jacobian``
(rows vx vy vz wx wy wz). ``part`` selects rows: ``translational`` (0-2), ``rotational`` (3-5)
or ``full``; ``columns`` selects joints (e.g. only the actuated ones).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.robot.fk import frame_poses
from pipeline.robot.model import DeviceModel

PARTS = {"translational": slice(0, 3), "rotational": slice(3, 6), "full": slice(0, 6)}


def select(jac: np.ndarray, part: str = "full", columns=None) -> np.ndarray:
    """(N, m, k) sub-Jacobian: rows of ``part``, joint columns ``columns`` (indices or None)."""
    if part not in PARTS:
        raise ValueError(f"part must be one of {sorted(PARTS)}, got {part!r}")
    sub = jac[:, PARTS[part], :]
    return sub if columns is None else sub[:, :, list(columns)]


def yoshikawa(jac: np.ndarray) -> np.ndarray:
    """(N,) Yoshikawa manipulability sqrt(det(J J^T)) of (N, m, k) Jacobians (0 if m > k)."""
    det = np.linalg.det(jac @ np.swapaxes(jac, 1, 2))
    return np.sqrt(np.clip(det, 0.0, None))


def singular_value_product(jac: np.ndarray) -> np.ndarray:
    """(N,) product of the min(m, k) singular values (Bodo et al. eq. 1); = yoshikawa if m <= k."""
    return np.prod(np.linalg.svd(jac, compute_uv=False), axis=1)


def normalise_to_max(w: np.ndarray) -> np.ndarray:
    """``w / max(w)`` (Pan et al. 2023: w in [0, 1]); all-zero input stays zero."""
    top = np.max(w) if w.size else 0.0
    return w / top if top > 0 else np.zeros_like(w)


@dataclass(frozen=True)
class Singularities:
    """Rank-deficient configurations of a batch: ``mask`` (N,), ``rank`` (N,), ``q`` (M, n)."""

    mask: np.ndarray
    rank: np.ndarray
    q: np.ndarray
    condition: np.ndarray  # (N,) sigma_min / sigma_max


def find_singularities(jac: np.ndarray, q: np.ndarray, *, rtol: float = 1e-6) -> Singularities:
    """Configurations where the (N, m, k) Jacobian loses rank: sigma_min < rtol * sigma_max."""
    s = np.linalg.svd(jac, compute_uv=False)
    top = np.maximum(s[:, :1], np.finfo(float).tiny)
    rank = np.sum(s > rtol * top, axis=1)
    full = min(jac.shape[1], jac.shape[2])
    mask = rank < full
    return Singularities(mask, rank, np.asarray(q)[mask], s[:, -1] / top[:, 0])


def axes_determinant(model: DeviceModel, q, joints: tuple[str, str, str]) -> np.ndarray:
    """(N,) det[z_a z_b z_c] of three revolute joint axes in the base frame.

    For a spherical wrist this is the product of the singular values of its rotational
    Jacobian: |det| = 1 for orthogonal axes, 0 at gimbal lock (two axes collinear or all three
    coplanar).
    """
    poses = frame_poses(model, q)
    axes = []
    for name in joints:
        ks = [k for k, r in enumerate(model.rows) if r.joint == name]
        if not ks or not model.joint(name).is_revolute:
            raise ValueError(f"{model.name}: {name!r} is not a revolute joint of the chain")
        k = ks[0]
        pose = poses[k + 1] if model.rows[k].convention == "modified" else poses[k]
        axes.append(pose[:, :3, 2])
    return np.linalg.det(np.stack(axes, axis=2))


def gimbal_lock(
    model: DeviceModel, q, joints: tuple[str, str, str], *, tol_deg: float = 1.0
) -> np.ndarray:
    """(N,) bool: the three wrist axes are within ``tol_deg`` of a degenerate (locked) set."""
    return np.abs(axes_determinant(model, q, joints)) < np.sin(np.radians(tol_deg))
