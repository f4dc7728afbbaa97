"""Glenohumeral centre of rotation from the ``cor`` sweep (Pan et al. 2023, eq. 8-9).

The UA sensor, expressed in the AM frame (``(T_AM^S)^-1 p_UA^S``), moves on a sphere around
the GH centre while the extended arm sweeps an eighth of a sphere. The centre and radius come
from the algebraic least-squares fit of eq. 9 (linear in the centre and in ``r^2 - |c|^2``),
optionally refined by minimising the geometric distances. The sweep must span enough of the
sphere in two directions, otherwise the centre is not determined (a single arc fixes only a
circle, whose axis leaves the centre free).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError


@dataclass(frozen=True)
class SphereFit:
    """Sphere through a point cloud.

    center_m: ``(3,)`` centre (m, frame of the points); radius_m: radius (m).
    residual_rms_m: RMS of ``|p - c| - r`` (m).
    span_deg: angular extent of the points seen from the centre along the major and minor
        principal directions (deg), ``(major, minor)``.
    n_points: points used; refined: whether the geometric refinement ran.
    """

    center_m: np.ndarray
    radius_m: float
    residual_rms_m: float
    span_deg: tuple[float, float]
    n_points: int
    refined: bool


def ua_in_am(am_position, am_quaternion, ua_position) -> np.ndarray:
    """UA sensor positions in the AM frame: ``(T_AM^S)^-1 p_UA^S`` (eq. 8).

    am_position ``(n, 3)`` m, am_quaternion ``(n, 4)``, ua_position ``(n, 3)`` m, all in S.
    Returns ``(n, 3)`` m; NaN where any input is NaN.
    """
    d = np.asarray(ua_position, dtype=np.float64) - np.asarray(am_position, dtype=np.float64)
    q = np.asarray(am_quaternion, dtype=np.float64)
    bad = ~np.all(np.isfinite(q), axis=-1)
    q = np.where(bad[..., None], [1.0, 0, 0, 0], q)
    out = rot.quat_rotate(rot.quat_conjugate(rot.quat_normalize(q)), d)
    out[bad] = np.nan
    return out


def gh_trajectory(T_S_O, am_position, am_quaternion, gh_in_am_m) -> np.ndarray:
    """P_GH(t) in O: ``T_S^O T_AM^S(t) P_GH^AM`` (eq. 7). Inputs in S (m); returns ``(n, 3)`` m."""
    q = np.asarray(am_quaternion, dtype=np.float64)
    bad = ~np.all(np.isfinite(q), axis=-1)
    q = np.where(bad[..., None], [1.0, 0, 0, 0], q)
    p_s = np.asarray(am_position, dtype=np.float64) + rot.quat_rotate(q, gh_in_am_m)
    out = rot.transform_points(T_S_O, p_s)
    out[bad] = np.nan
    return out


def fit_sphere_algebraic(points) -> tuple[np.ndarray, float]:
    """Least squares of eq. 9: ``|p|^2 = 2 p.c + (r^2 - |c|^2)``; points ``(n, 3)`` -> (c, r).

    The points are centred on their mean first to keep the normal equations well conditioned.
    """
    p = np.asarray(points, dtype=np.float64)
    mu = p.mean(axis=0)
    x = p - mu
    A = np.column_stack([2 * x, np.ones(len(x))])
    b = np.sum(x * x, axis=1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c = sol[:3]
    r2 = sol[3] + c @ c
    return c + mu, float(np.sqrt(max(r2, 0.0)))


def angular_span_deg(points, center) -> tuple[float, float]:
    """Angular extent (deg) ``(major, minor)`` of a sweep ``points (n, 3)`` seen from ``center``.

    Directions are mapped to the plane tangent to their mean direction (azimuthal equidistant
    map, angles preserved radially); the extents are max - min along the two principal axes.
    The minor extent is capped by twice the cap angle ``acos(1 - depth / r)`` implied by the
    depth of the points off their best-fit plane, which is zero for any single arc.
    """
    u = np.asarray(points, dtype=np.float64) - np.asarray(center, dtype=np.float64)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    m = u.mean(axis=0)
    m /= np.linalg.norm(m)
    ang = np.arccos(np.clip(u @ m, -1.0, 1.0))
    tang = u - np.outer(u @ m, m)
    norm = np.linalg.norm(tang, axis=1, keepdims=True)
    xy = np.where(norm > 0, tang / np.where(norm > 0, norm, 1.0), 0.0) * ang[:, None]
    xy -= xy.mean(axis=0)
    _, _, vt = np.linalg.svd(xy, full_matrices=False)
    proj = xy @ vt[:2].T
    ext = np.rad2deg(np.ptp(proj, axis=0))
    # Points on any single circle (a great or a small one: one arc of the sweep) are planar and
    # leave the centre free along the circle's axis, yet seen from a wrong centre they may look
    # two-dimensional. Bound the minor extent by twice the cap angle their depth implies.
    p = np.asarray(points, dtype=np.float64)
    x = p - p.mean(axis=0)
    normal = np.linalg.svd(x, full_matrices=False)[2][-1]
    radius = np.mean(np.linalg.norm(p - np.asarray(center, dtype=np.float64), axis=1))
    depth = np.ptp(x @ normal)
    cap_deg = np.rad2deg(np.arccos(np.clip(1.0 - depth / radius, -1.0, 1.0)))
    return float(ext[0]), float(min(ext[1], 2.0 * cap_deg))


def fit_sphere(
    points,
    *,
    min_span_deg: float,
    min_minor_span_deg: float,
    refine: bool,
) -> SphereFit:
    """Centre and radius of the sphere through ``points (n, 3)`` (m), NaN rows ignored.

    min_span_deg, min_minor_span_deg: the smallest acceptable angular extent of the sweep along
    its major and minor principal directions. Raises ``StageError("cor-span-too-small")`` when
    the sweep is too short or too flat (or has fewer than 10 points).
    """
    p = np.asarray(points, dtype=np.float64)
    p = p[np.all(np.isfinite(p), axis=1)]
    if len(p) < 10:
        raise StageError("cor-span-too-small", f"CoR sweep has {len(p)} valid points, need 10")
    c, r = fit_sphere_algebraic(p)
    if refine:

        def resid(x):
            return np.linalg.norm(p - x[:3], axis=1) - x[3]

        sol = least_squares(resid, np.r_[c, r], method="lm")
        c, r = sol.x[:3], float(abs(sol.x[3]))
    major, minor = angular_span_deg(p, c)
    if major < min_span_deg or minor < min_minor_span_deg:
        raise StageError(
            "cor-span-too-small",
            f"CoR sweep spans {major:.1f} x {minor:.1f} deg around the fitted centre, need "
            f"{min_span_deg:g} x {min_minor_span_deg:g} deg (sweep both vertically and "
            f"horizontally with the elbow extended)",
        )
    rms = float(np.sqrt(np.mean((np.linalg.norm(p - c, axis=1) - r) ** 2)))
    return SphereFit(
        center_m=np.asarray(c, dtype=np.float64),
        radius_m=float(r),
        residual_rms_m=rms,
        span_deg=(major, minor),
        n_points=len(p),
        refined=refine,
    )
