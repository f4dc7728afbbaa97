"""Monte Carlo workspace, flexion-abduction region on the sphere and the I/E-rotation map.

Anatomical angles use the model's trunk axes (``[analysis] trunk_axes``: rows = lateral,
anterior, up in the base frame) and the humerus direction h from ``centre_frame`` to
``sphere_frame`` (default ``end_frame``):

* sphere coordinates of Bodo et al. eq. 2: Φ = polar angle of h from straight down (0 = arm at
  rest, 90° = horizontal), θ = azimuth of h about the vertical from lateral towards anterior
  (0 = frontal plane, 90° = sagittal plane, negative = behind the frontal plane). The area
  element is R² sin Φ dΦ dθ, so a rectangle [θ1, θ2] x [Φ1, Φ2] has area
  R² (θ2 - θ1)(cos Φ1 - cos Φ2);
* yaw / pitch / roll (Bodo et al. Fig. 3 and 6): yaw = horizontal rotation of h from anterior
  towards lateral, pitch = elevation of h above the horizontal, roll = rotation about h
  (positive about +h: external rotation of a right arm) of the ``roll_frame``'s ``roll_axis``
  relative to ``roll_reference`` carried along by yaw and pitch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.robot.fk import fk_and_jacobian, forward_kinematics, frame_poses
from pipeline.robot.manipulability import normalise_to_max, select, yoshikawa
from pipeline.robot.model import DeviceModel

# Bodo et al. Table IV: theoretical regions (max flexion, max abduction), deg
THEORETICAL_REGIONS = {"GH": (90.0, 90.0), "GH+SC": (161.5, 151.5)}


def sample_configurations(
    model: DeviceModel, n: int, *, seed: int, joints=None, fixed: dict | None = None
) -> np.ndarray:
    """(n, n_joints) configurations uniform in the ranges of ``joints`` (default all).

    Other joints are held at ``fixed`` (default 0, clipped into their range). A lower limit that
    depends on another joint is applied by sampling uniformly between the dependent limit and
    the upper limit.
    """
    rng = np.random.default_rng(seed)
    names = model.joint_names if joints is None else tuple(joints)
    fixed = fixed or {}
    q = np.zeros((n, model.n_joints))
    for j, joint in enumerate(model.joints):
        if joint.name not in names:
            q[:, j] = np.clip(fixed.get(joint.name, 0.0), joint.lower, joint.upper)
    u = rng.uniform(size=(n, model.n_joints))
    for j, joint in enumerate(model.joints):
        if joint.name in names and not joint.lower_depends_on:
            q[:, j] = joint.lower + u[:, j] * (joint.upper - joint.lower)
    lo = model.lower_limits(q)  # dependent limits now see their driver's sampled value
    for j, joint in enumerate(model.joints):
        if joint.name in names and joint.lower_depends_on:
            q[:, j] = lo[:, j] + u[:, j] * (joint.upper - lo[:, j])
    return q


def trunk_axes(model: DeviceModel) -> np.ndarray:
    """(3, 3) rows = lateral, anterior, up unit vectors in the base frame (identity default)."""
    return np.array(model.setting("trunk_axes", np.eye(3).tolist()), dtype=float)


def humerus_directions(model: DeviceModel, q) -> np.ndarray:
    """(N, 3) unit vector centre_frame -> sphere_frame in trunk axes (x lat, y ant, z up)."""
    centre = model.setting("centre_frame")
    end = model.setting("sphere_frame", model.setting("end_frame"))
    if centre is None or end is None:
        raise ValueError(f"{model.name}: [analysis] needs centre_frame and end/sphere_frame")
    poses = frame_poses(model, q, upto=end)
    v = poses[-1][:, :3, 3] - poses[model.frame_index(centre)][:, :3, 3]
    v = v @ trunk_axes(model).T
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def sphere_angles(h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(θ, Φ) rad of unit directions (N, 3): azimuth in (-π, π] and polar angle from -z."""
    theta = np.arctan2(h[:, 1], h[:, 0])
    phi = np.arccos(np.clip(-h[:, 2], -1.0, 1.0))
    return theta, phi


def rectangle_area(theta_min, theta_max, phi_min, phi_max, radius_m: float):
    """Seed 003 eq. 2 in closed form: R² (θmax - θmin)(cos Φmin - cos Φmax), m², angles rad."""
    return radius_m**2 * (np.asarray(theta_max) - theta_min) * (np.cos(phi_min) - np.cos(phi_max))


def theoretical_area(flexion_max_deg: float, abduction_max_deg: float, radius_m: float) -> float:
    """Area of the region 0 <= θ <= flexion_max, 0 <= Φ <= abduction_max (Bodo et al. Table IV)."""
    return float(
        rectangle_area(
            0.0, np.radians(flexion_max_deg), 0.0, np.radians(abduction_max_deg), radius_m
        )
    )


def area_from_cells(theta, phi, radius_m: float, *, n_theta: int = 72, n_z: int = 36) -> float:
    """Area (m²) of the union of equal-area sphere cells hit by the samples.

    Cells: ``n_theta`` azimuth bins x ``n_z`` bins of cos Φ, each 4πR² / (n_theta n_z).
    """
    it = np.clip(((theta + np.pi) / (2 * np.pi) * n_theta).astype(int), 0, n_theta - 1)
    iz = np.clip(((1.0 - np.cos(phi)) / 2.0 * n_z).astype(int), 0, n_z - 1)
    hit = np.unique(it * n_z + iz).size
    return float(hit * 4.0 * np.pi * radius_m**2 / (n_theta * n_z))


def area_from_rectangles(theta, phi, radius_m: float, *, strip_deg: float = 5.0) -> float:
    """Seed 003 eq. 5: split θ into strips; each strip spans its samples' [Φmin, Φmax]; m²."""
    width = np.radians(strip_deg)
    idx = np.floor((theta + np.pi) / width).astype(int)
    total = 0.0
    for k in np.unique(idx):
        p = phi[idx == k]
        total += float(rectangle_area(0.0, width, p.min(), p.max(), radius_m))
    return total


@dataclass(frozen=True)
class Workspace:
    """Monte Carlo workspace: q (N, n), points (N, 3) m in base frame, w (N,) raw and normalised."""

    q: np.ndarray
    points: np.ndarray
    manipulability: np.ndarray
    manipulability_normalised: np.ndarray


def monte_carlo_workspace(model: DeviceModel, n: int, *, seed: int, chunk: int = 50_000):
    """Sample ``[analysis] workspace_joints``; end-frame points and manipulability.

    Manipulability: ``[analysis] manipulability`` part (translational / rotational / full) of the
    Jacobian restricted to the sampled joints, Yoshikawa sqrt(det(J J^T)) (= product of
    singular values when J is square or wide), normalised to its maximum (Pan et al. 2023).
    """
    joints = model.setting("workspace_joints", list(model.joint_names))
    cols = [model.joint_index(j) for j in joints]
    part = model.setting("manipulability", "translational")
    end = model.setting("end_frame", model.end_frame)
    q = sample_configurations(model, n, seed=seed, joints=joints)
    pts = np.empty((n, 3))
    w = np.empty(n)
    for s in range(0, n, chunk):
        qs = q[s : s + chunk]
        pose, jac = fk_and_jacobian(model, qs, upto=end)
        pts[s : s + chunk] = pose[:, :3, 3]
        w[s : s + chunk] = yoshikawa(select(jac, part, cols))
    return Workspace(q, pts, w, normalise_to_max(w))


def yaw_pitch_roll(model: DeviceModel, q) -> np.ndarray:
    """(N, 3) yaw, pitch, roll in rad of the humerus (see module docstring)."""
    h = humerus_directions(model, q)
    frame = model.setting("roll_frame")
    axis = "xyz".index(model.setting("roll_axis", "z"))
    ref = np.array(model.setting("roll_reference", [0.0, 0.0, -1.0]), dtype=float)
    p = forward_kinematics(model, q, upto=frame)[:, :3, axis] @ trunk_axes(model).T
    p = p - np.sum(p * h, axis=1, keepdims=True) * h
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    yaw = np.arctan2(h[:, 0], h[:, 1])
    pitch = np.arctan2(h[:, 2], np.hypot(h[:, 0], h[:, 1]))
    # carry the neutral reference (arm forward) by Rz(-yaw) Rx(pitch)
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    rx = np.stack(
        [ref[0] * np.ones_like(cp), cp * ref[1] - sp * ref[2], sp * ref[1] + cp * ref[2]], axis=1
    )
    pref = np.stack(
        [cy * rx[:, 0] + sy * rx[:, 1], -sy * rx[:, 0] + cy * rx[:, 1], rx[:, 2]], axis=1
    )
    roll = np.arctan2(np.sum(h * np.cross(pref, p), axis=1), np.sum(pref * p, axis=1))
    return np.stack([yaw, pitch, roll], axis=1)


@dataclass(frozen=True)
class IEMap:
    """Roll range per yaw-pitch cell, deg: centres, roll min/max (n_yaw, n_pitch), NaN if empty."""

    yaw_deg: np.ndarray
    pitch_deg: np.ndarray
    roll_min_deg: np.ndarray
    roll_max_deg: np.ndarray
    count: np.ndarray


def ie_map(ypr: np.ndarray, *, yaw_edges_deg, pitch_edges_deg) -> IEMap:
    """Internal/external-rotation range over a yaw-pitch grid (Bodo et al. Fig. 6)."""
    yd, pd, rd = np.degrees(ypr).T
    ye, pe = np.asarray(yaw_edges_deg, float), np.asarray(pitch_edges_deg, float)
    iy, ip = np.digitize(yd, ye) - 1, np.digitize(pd, pe) - 1
    ny, npch = len(ye) - 1, len(pe) - 1
    lo, hi = np.full((ny, npch), np.nan), np.full((ny, npch), np.nan)
    cnt = np.zeros((ny, npch), int)
    ok = (iy >= 0) & (iy < ny) & (ip >= 0) & (ip < npch)
    for a, b, r in zip(iy[ok], ip[ok], rd[ok], strict=True):
        cnt[a, b] += 1
        lo[a, b] = r if np.isnan(lo[a, b]) else min(lo[a, b], r)
        hi[a, b] = r if np.isnan(hi[a, b]) else max(hi[a, b], r)
    return IEMap((ye[:-1] + ye[1:]) / 2, (pe[:-1] + pe[1:]) / 2, lo, hi, cnt)


def anatomical_rom(model: DeviceModel, q, *, plane_tol_deg: float = 10.0) -> dict[str, float]:
    """Maximum angle per movement direction reached by the samples, deg (signs as Bloom et al.).

    Flexion/extension: samples within ``plane_tol_deg`` of the sagittal plane, angle of h from
    straight down towards anterior (in [-120, 240) so flexion beyond 180 stays positive).
    Abduction/adduction: same in the frontal plane, towards lateral. Rotation: roll extremes
    with the arm within ``plane_tol_deg`` of straight forward.
    """
    h = humerus_directions(model, q)
    tol = np.sin(np.radians(plane_tol_deg))
    out: dict[str, float] = {}

    def unwrap(a):
        return np.where(a < -120.0, a + 360.0, a)

    sag = np.abs(h[:, 0]) <= tol
    if sag.any():
        a = unwrap(np.degrees(np.arctan2(h[sag, 1], -h[sag, 2])))
        out["flexion"], out["extension"] = float(a.max()), float(a.min())
    fro = np.abs(h[:, 1]) <= tol
    if fro.any():
        a = unwrap(np.degrees(np.arctan2(h[fro, 0], -h[fro, 2])))
        out["abduction"], out["adduction"] = float(a.max()), float(a.min())
    if model.setting("roll_frame"):
        ypr = yaw_pitch_roll(model, q)
        fwd = (np.abs(ypr[:, 0]) <= np.radians(plane_tol_deg)) & (
            np.abs(ypr[:, 1]) <= np.radians(plane_tol_deg)
        )
        if fwd.any():
            r = np.degrees(ypr[fwd, 2])
            out["external rotation"], out["internal rotation"] = float(r.max()), float(r.min())
    return out
