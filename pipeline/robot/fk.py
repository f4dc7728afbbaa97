"""Vectorised forward kinematics and geometric Jacobians of a ``DeviceModel``.

Every function takes a batch of configurations ``q``: ``(N, n_joints)`` float64 (rad for
revolute joints, m for prismatic ones, columns in ``model.joint_names`` order); a single
``(n_joints,)`` vector is treated as ``N = 1``. Transforms are ``(N, 4, 4)``, metres, and map
coordinates of the named frame into the base frame (frame O for the device models).
"""

from __future__ import annotations

import numpy as np

from pipeline.robot.model import DeviceModel, Row


def as_batch(model: DeviceModel, q) -> np.ndarray:
    """``q`` as a C-contiguous ``(N, n_joints)`` float64 array; raises ValueError on bad shape."""
    q = np.asarray(q, dtype=float)
    if q.ndim == 1:
        q = q[None, :]
    if q.ndim != 2 or q.shape[1] != model.n_joints:
        raise ValueError(
            f"{model.name}: q must have shape (N, {model.n_joints}) "
            f"[{', '.join(model.joint_names)}], got {q.shape}"
        )
    return np.ascontiguousarray(q)


def row_transform(row: Row, value: np.ndarray | None, n: int) -> np.ndarray:
    """(n, 4, 4) transform of one row; ``value`` = (n,) joint contribution (rad or m) or None.

    The joint contribution is added to theta for revolute joints and to d for prismatic ones;
    the caller passes it already multiplied by the row's scale, as ``(theta_add, d_add)``.
    """
    if row.convention == "fixed":
        return np.broadcast_to(np.array(row.matrix), (n, 4, 4)).copy()
    th_add, d_add = value if value is not None else (0.0, 0.0)
    theta = np.broadcast_to(row.theta + th_add, (n,))
    d = np.broadcast_to(row.d + d_add, (n,))
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(row.alpha), np.sin(row.alpha)
    t = np.zeros((n, 4, 4))
    t[:, 3, 3] = 1.0
    if row.convention == "modified":
        # Rx(alpha) Tx(a) Rz(theta) Tz(d)
        t[:, 0, 0], t[:, 0, 1], t[:, 0, 3] = ct, -st, row.a
        t[:, 1, 0], t[:, 1, 1], t[:, 1, 2], t[:, 1, 3] = st * ca, ct * ca, -sa, -sa * d
        t[:, 2, 0], t[:, 2, 1], t[:, 2, 2], t[:, 2, 3] = st * sa, ct * sa, ca, ca * d
    else:
        # Rz(theta) Tz(d) Tx(a) Rx(alpha)
        t[:, 0, 0], t[:, 0, 1], t[:, 0, 2], t[:, 0, 3] = ct, -st * ca, st * sa, row.a * ct
        t[:, 1, 0], t[:, 1, 1], t[:, 1, 2], t[:, 1, 3] = st, ct * ca, -ct * sa, row.a * st
        t[:, 2, 1], t[:, 2, 2], t[:, 2, 3] = sa, ca, d
    return t


def row_value(model: DeviceModel, row: Row, q: np.ndarray):
    """A row's joint contribution ``(theta_add, d_add)``, each (N,) or 0, or None (no joint)."""
    if row.joint is None or row.convention == "fixed":
        return None
    x = row.scale * q[:, model.joint_index(row.joint)]
    return (x, 0.0) if model.joint(row.joint).is_revolute else (0.0, x)


def _n_rows(model: DeviceModel, upto: str | None) -> int:
    return len(model.rows) if upto is None else model.frame_index(upto)


def forward_kinematics(model: DeviceModel, q, *, upto: str | None = None) -> np.ndarray:
    """(N, 4, 4) pose of frame ``upto`` (default: the last frame) in the base frame, m.

    ``upto`` is any frame name of the chain, e.g. ``"O_GH"`` for NESM-γ's GH point; the base
    frame name gives identity transforms.
    """
    q = as_batch(model, q)
    n = q.shape[0]
    t = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
    for row in model.rows[: _n_rows(model, upto)]:
        t = t @ row_transform(row, row_value(model, row, q), n)
    return t


def frame_poses(model: DeviceModel, q, *, upto: str | None = None) -> list[np.ndarray]:
    """Poses of every frame from the base up to ``upto``: a list of (N, 4, 4), base first."""
    q = as_batch(model, q)
    n = q.shape[0]
    out = [np.broadcast_to(np.eye(4), (n, 4, 4)).copy()]
    for row in model.rows[: _n_rows(model, upto)]:
        out.append(out[-1] @ row_transform(row, row_value(model, row, q), n))
    return out


def jacobian(model: DeviceModel, q, *, upto: str | None = None) -> np.ndarray:
    """(N, 6, n_joints) geometric Jacobian of frame ``upto``'s origin, in the base frame.

    See ``fk_and_jacobian`` for both from one pass along the chain.
    """
    return fk_and_jacobian(model, q, upto=upto)[1]


def fk_and_jacobian(model: DeviceModel, q, *, upto: str | None = None):
    """((N, 4, 4) pose, (N, 6, n_joints) geometric Jacobian) of frame ``upto``, base frame.

    Rows 0-2: linear velocity (m/s per rad/s or per m/s); rows 3-5: angular velocity. A joint
    that drives several rows (coupling) gets the scale-weighted sum of their columns; joints
    that do not act before ``upto`` get zero columns.
    """
    q = as_batch(model, q)
    n = q.shape[0]
    poses = frame_poses(model, q, upto=upto)
    p_end = poses[-1][:, :3, 3]
    jac = np.zeros((n, 6, model.n_joints))
    for k, row in enumerate(model.rows[: len(poses) - 1]):
        if row.joint is None or row.convention == "fixed":
            continue
        # modified DH: the joint moves along/about z of the row's own frame; standard DH: along
        # z of the previous frame. Any point on the axis serves as its origin.
        axis_pose = poses[k + 1] if row.convention == "modified" else poses[k]
        z = axis_pose[:, :3, 2]
        j = model.joint_index(row.joint)
        if model.joints[j].is_revolute:
            jac[:, :3, j] += row.scale * np.cross(z, p_end - axis_pose[:, :3, 3])
            jac[:, 3:, j] += row.scale * z
        else:
            jac[:, :3, j] += row.scale * z
    return poses[-1], jac
