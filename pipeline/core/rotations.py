"""Quaternions, rotation matrices and homogeneous transforms on ``scipy.spatial.transform``.

Conventions (docs/developing.md): quaternions are ``(w, x, y, z)``, Hamilton product, unit norm,
an active rotation taking vectors from the sensor frame to the reference frame, so that
``quat_to_matrix(q) @ v_sensor == v_reference``. A pose is a position (m) plus such a quaternion;
``pose_to_matrix`` gives the 4x4 homogeneous transform ``T`` with ``T @ [p_sensor, 1]``.

scipy's ``Rotation`` and ``Slerp`` do the work; they store quaternions scalar-last, so every
quaternion crosses the boundary with ``scalar_first=True``. The helpers keep the pipeline's
names and its ``(..., 4)`` arrays. What stays in numpy is what scipy does not do (the medoid)
or does many times slower on the pipeline's arrays (the Hamilton product, the conjugate and
the 4x4 transforms; figures in bench/rotations.py).

Arrays may have leading axes: ``q`` is ``(..., 4)``, ``R`` is ``(..., 3, 3)``, ``T`` is
``(..., 4, 4)``, broadcasting as each function says. Nothing here is specific to one device.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation, Slerp


def _rotation(q) -> Rotation:
    """scipy rotation(s) of (w, x, y, z) quaternion(s) ``(..., 4)``, normalised by scipy.

    A zero or non-finite quaternion raises ValueError: the stages mask their dropouts before
    calling (scipy would call a NaN one "zero norm").
    """
    q = np.asarray(q, dtype=np.float64)
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternions must be finite (NaN or infinity found)")
    return Rotation.from_quat(q, scalar_first=True)


def _quat(r: Rotation, canonical: bool = False) -> np.ndarray:
    """(w, x, y, z) quaternion(s) ``(..., 4)`` of scipy rotation(s); ``canonical``: ``w >= 0``."""
    return r.as_quat(canonical=canonical, scalar_first=True)


def quat_normalize(q) -> np.ndarray:
    """Unit quaternion(s) ``(..., 4)``, sign kept; a zero or NaN quaternion raises ValueError."""
    return _quat(_rotation(q))


def quat_conjugate(q) -> np.ndarray:
    """Conjugate ``(w, -x, -y, -z)`` of quaternion(s) ``(..., 4)``: the inverse rotation of a
    unit quaternion (a sign flip; scipy's ``inv`` would first normalise, at 10x the cost)."""
    return np.asarray(q, dtype=np.float64) * np.array([1.0, -1.0, -1.0, -1.0])


def quat_inverse(q) -> np.ndarray:
    """Inverse rotation of quaternion(s) ``(..., 4)`` as unit quaternion(s) (normalised first)."""
    return _quat(_rotation(q).inv())


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product ``p * q`` (apply ``q`` first, then ``p``); broadcasts over leading axes.

    Written out rather than ``Rotation.__mul__``: scipy 1.17's composition takes 3-5 ms on the
    ``(2400, 4)`` arrays of one tracker trial, this 0.2 ms (bench/rotations.py).
    """
    p = np.asarray(p, dtype=np.float64)
    q = np.asarray(q, dtype=np.float64)
    pw, px, py, pz = np.moveaxis(p, -1, 0)
    qw, qx, qy, qz = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ],
        axis=-1,
    )


def quat_to_matrix(q) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` of quaternion(s) ``(..., 4)`` (normalised first)."""
    return _rotation(q).as_matrix()


def matrix_to_quat(R) -> np.ndarray:
    """Unit quaternion(s) ``(..., 4)`` with ``w >= 0`` of rotation matrices ``(..., 3, 3)``.

    scipy's method picks the largest component first, so it is stable near 180 degrees. The
    matrices are taken as rotations (``assume_valid``, as this module always did): scipy's
    orthogonalisation would cost 30x the time, and the stages pass only products of rotations
    and the protocol's ``T_B_O``, which the loader checks orthonormal within 1e-6.
    """
    r = Rotation.from_matrix(np.asarray(R, dtype=np.float64), assume_valid=True)
    return _quat(r, canonical=True)


def quat_rotate(q, v) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by quaternions ``q (..., 4)`` (broadcasting)."""
    return _rotation(q).apply(np.asarray(v, dtype=np.float64))


def quat_angle(q) -> np.ndarray:
    """Rotation angle (rad, in [0, pi]) of quaternion(s) ``(..., 4)``; ``q`` and ``-q`` (the
    same rotation) give the same angle. scipy takes ``2 atan2(|xyz|, |w|)``, accurate near 0."""
    return _rotation(q).magnitude()


def relative_angle(q0, q) -> np.ndarray:
    """Angle (rad) of the rotation ``q0^-1 q`` taking pose ``q0`` to pose ``q`` (broadcasting)."""
    return quat_angle(quat_multiply(quat_conjugate(q0), q))


def quat_slerp(q0, q1, t) -> np.ndarray:
    """Spherical linear interpolation from ``q0`` (t=0) to ``q1`` (t=1) along the short arc.

    ``q0, q1`` are ``(4,)``; ``t`` is a number (gives ``(4,)``) or ``(k,)`` (gives ``(k, 4)``).
    The result lies on ``q0``'s side: at ``t=0`` it is ``q0`` itself, sign included.
    """
    return quat_interp([0.0, 1.0], np.stack([q0, q1]), t)


def quat_interp(time_s, q, at_s) -> np.ndarray:
    """Orientations at times ``at_s`` (a number or ``(k,)``, s) by slerp between the samples
    ``q (n, 4)`` at strictly increasing times ``time_s (n,)`` (s), ``n >= 2``: each time takes
    the short arc between the two samples around it (scipy's ``Slerp``). A time outside
    ``[time_s[0], time_s[-1]]`` raises ValueError. Gives ``(4,)`` or ``(k, 4)``.

    One call for many intervals: scipy's per-call overhead (about 0.5 ms) is paid once per
    stream rather than once per gap.
    """
    keys = Slerp(np.asarray(time_s, dtype=np.float64), _rotation(q))
    return _quat(keys(np.asarray(at_s, dtype=np.float64)))


def quat_average(q, weights=None) -> np.ndarray:
    """Chordal L2 mean of unit quaternions ``(n, 4)`` -> ``(4,)`` with ``w >= 0``.

    scipy's ``Rotation.mean``: the eigenvector of ``sum_i w_i q_i q_i^T`` with the largest
    eigenvalue (Markley et al. 2007), insensitive to the sign of each ``q_i``. ``weights`` is
    ``(n,)`` non-negative or None.
    """
    r = _rotation(np.atleast_2d(q))
    if len(r) == 0:
        raise ValueError("cannot average zero quaternions")
    return _quat(r.mean(weights=weights), canonical=True)


def pose_to_matrix(position, quaternion) -> np.ndarray:
    """Transforms ``(..., 4, 4)`` from positions ``(..., 3)`` and quaternions ``(..., 4)``."""
    p = np.asarray(position, dtype=np.float64)
    R = quat_to_matrix(quaternion)
    shape = np.broadcast_shapes(p.shape[:-1], R.shape[:-2])
    T = np.zeros(shape + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = p
    T[..., 3, 3] = 1.0
    return T


def matrix_to_pose(T) -> tuple[np.ndarray, np.ndarray]:
    """Positions ``(..., 3)`` and quaternions ``(..., 4)`` (``w >= 0``) of transforms
    ``(..., 4, 4)``."""
    T = np.asarray(T, dtype=np.float64)
    return T[..., :3, 3].copy(), matrix_to_quat(T[..., :3, :3])


# The transforms' algebra stays in numpy: scipy's RigidTransform checks and orthogonalises each
# matrix it is given, 0.4-0.6 ms for one 4x4 against 0.02 ms here (bench/rotations.py).


def invert_transform(T) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``: ``[R^T, -R^T p; 0, 1]``."""
    T = np.asarray(T, dtype=np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    inv = np.zeros_like(T)
    inv[..., :3, :3] = Rt
    inv[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    inv[..., 3, 3] = 1.0
    return inv


def transform_points(T, points) -> np.ndarray:
    """Apply transforms ``(..., 4, 4)`` to points ``(..., 3)`` (broadcasting) -> ``(..., 3)``."""
    T = np.asarray(T, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return np.einsum("...ij,...j->...i", T[..., :3, :3], p) + T[..., :3, 3]


def quat_medoid(q, max_samples: int = 200) -> np.ndarray:
    """The sample of ``q (n, 4)`` with the smallest median angle to the others -> ``(4,)``.

    A robust starting point for averaging when some samples are outliers (up to about half);
    scipy has no medoid. At most ``max_samples`` evenly spaced samples are compared (cost is
    quadratic).
    """
    q = quat_normalize(np.atleast_2d(q))
    if q.shape[0] == 0:
        raise ValueError("cannot take the medoid of zero quaternions")
    sub = q[np.unique(np.linspace(0, len(q) - 1, min(len(q), max_samples)).astype(int))]
    dots = np.clip(np.abs(sub @ sub.T), 0.0, 1.0)  # |cos(angle / 2)|
    best = sub[int(np.argmax(np.median(dots, axis=1)))]
    return best if best[0] >= 0 else -best
