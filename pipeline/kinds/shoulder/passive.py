"""NESM-γ passive chain: GH point from P1-P4 and its closed-form inverse (Pan et al. 2023, eq. 5, II-E).

The shoulder kind's, not the robot library's: it names the NESM-γ frames (P2-P4, O_GH) and
passive joints, and reads them from any ``DeviceModel`` (``pipeline.robot``) that has them.

The passive chain is a vertical slider P1 followed by three parallel vertical revolute joints
P2-P4 (a planar RRR arm) and a fixed offset P4 -> O_GH (horizontal length l4 = r2, height 261 mm).
In frame O (x lateral, y anterior, z up) the horizontal GH position is

    (x, y)_GH = c_P2 + l2 u(h2) + l3 u(h2 + θp3) + l4 u(h2 + θp3 + θp4),   h2 = β0 + θp2,

with u(h) = (cos h, sin h), c_P2 the P2 axis and β0 the heading of link P2-P3 at θp2 = 0
(β0 = 90° for Table I, which is eq. 5 with its angle θp2 measured from +x instead of +y).
The sA/A axis points from P4 to O_GH; its azimuth ψ = β0 + θp2 + θp3 + θp4 is what the closed
chain P5-R1-P6 of section II-E fixes from the trunk orientation (ψ = 90° + trunk yaw). Given
O_GH and ψ, P4 is known and P2-P3 is a two-link problem with two branches (``elbow = ±1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.robot.fk import forward_kinematics
from pipeline.robot.model import DeviceModel

PASSIVE_JOINTS = ("p1", "theta_p2", "theta_p3", "theta_p4")
_FRAMES = ("P2", "P3", "P4", "O_GH")


@dataclass(frozen=True)
class PlanarChain:
    """Geometry of the horizontal passive chain, m and rad, frame O."""

    c_p2: tuple[float, float]  # P2 axis, horizontal position
    beta0: float  # heading of link P2-P3 at theta_p2 = 0
    l2: float
    l3: float
    l4: float
    offset3: float  # constant theta of rows P3, P4 (0 for Table I)
    offset4: float
    z0: float  # O_GH height at p1 = 0


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def planar_chain(model: DeviceModel) -> PlanarChain:
    """Extract the passive-chain geometry from the model (rows P2, P3, P4, O_GH)."""
    rows = {r.frame: r for r in model.rows}
    missing = [f for f in _FRAMES if f not in rows] + [
        j for j in PASSIVE_JOINTS if j not in model.joint_names
    ]
    if missing:
        raise ValueError(f"{model.name}: not a NESM-type passive chain (missing {missing})")
    if any(abs(rows[f].alpha) > 1e-12 for f in _FRAMES) or any(
        rows[f].convention != "modified" for f in _FRAMES
    ):
        raise ValueError(f"{model.name}: passive rows P2..O_GH must be planar modified-DH rows")
    zero = np.zeros(model.n_joints)
    t2 = forward_kinematics(model, zero, upto="P2")[0]
    gh = forward_kinematics(model, zero, upto="O_GH")[0]
    return PlanarChain(
        c_p2=(float(t2[0, 3]), float(t2[1, 3])),
        beta0=float(np.arctan2(t2[1, 0], t2[0, 0])),
        l2=rows["P3"].a,
        l3=rows["P4"].a,
        l4=rows["O_GH"].a,
        offset3=rows["P3"].theta,
        offset4=rows["P4"].theta,
        z0=float(gh[2, 3]),
    )


def gh_point(model: DeviceModel, passive: np.ndarray) -> np.ndarray:
    """(N, 3) O_GH position in frame O, m, from ``passive`` = (N, 4) [p1 m, θp2, θp3, θp4 rad]."""
    passive = np.atleast_2d(np.asarray(passive, dtype=float))
    q = np.zeros((passive.shape[0], model.n_joints))
    for k, name in enumerate(PASSIVE_JOINTS):
        q[:, model.joint_index(name)] = passive[:, k]
    return forward_kinematics(model, q, upto="O_GH")[:, :3, 3]


def sa_axis_azimuth(model: DeviceModel, passive: np.ndarray) -> np.ndarray:
    """(N,) azimuth of the sA/A axis (P4 -> O_GH) in frame O, rad from +x towards +y."""
    passive = np.atleast_2d(np.asarray(passive, dtype=float))
    c = planar_chain(model)
    return _wrap(c.beta0 + c.offset3 + c.offset4 + passive[:, 1:4].sum(axis=1))


def passive_inverse(
    model: DeviceModel, gh: np.ndarray, axis_azimuth=np.pi / 2, *, elbow: int = 1
) -> np.ndarray:
    """Passive joints placing O_GH at ``gh`` with the sA/A axis at ``axis_azimuth``.

    ``gh``: (N, 3) desired O_GH in frame O, m. ``axis_azimuth``: scalar or (N,) rad, from +x
    towards +y (π/2 = anterior, the zero configuration; add the trunk yaw to follow a rotated
    trunk). ``elbow``: +1 or -1 selects the branch by the sign of θp3. Returns (N, 4)
    [p1 m, θp2, θp3, θp4 rad], angles wrapped to [-π, π); rows that cannot be reached (P4 out of
    the annulus |l2 - l3| .. l2 + l3 around P2) are NaN.
    """
    if elbow not in (1, -1):
        raise ValueError("elbow must be +1 or -1")
    gh = np.atleast_2d(np.asarray(gh, dtype=float))
    c = planar_chain(model)
    psi = np.broadcast_to(np.asarray(axis_azimuth, dtype=float), (gh.shape[0],))
    # P4 lies l4 behind O_GH along the sA/A axis
    vx = gh[:, 0] - c.l4 * np.cos(psi) - c.c_p2[0]
    vy = gh[:, 1] - c.l4 * np.sin(psi) - c.c_p2[1]
    r2 = vx**2 + vy**2
    cos3 = (r2 - c.l2**2 - c.l3**2) / (2.0 * c.l2 * c.l3)
    ok = np.abs(cos3) <= 1.0 + 1e-12
    rel3 = elbow * np.arccos(np.clip(cos3, -1.0, 1.0))  # heading of link 3 relative to link 2
    h2 = np.arctan2(vy, vx) - np.arctan2(c.l3 * np.sin(rel3), c.l2 + c.l3 * np.cos(rel3))
    th2 = _wrap(h2 - c.beta0)
    th3 = _wrap(rel3 - c.offset3)
    th4 = _wrap(psi - h2 - rel3 - c.offset4)
    out = np.stack([gh[:, 2] - c.z0, th2, th3, th4], axis=1)
    out[~ok] = np.nan
    return out
