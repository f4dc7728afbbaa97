"""A URDF of a device model: one link per frame of the DH/mDH chain, named as the frame.

Every row of the model becomes a URDF joint from the previous frame's link to the row's own.
A modified-DH row ``Rx(alpha) Tx(a) Rz(theta0 + s q) Tz(d0)`` splits into the constant
``origin = Rx(alpha) Tx(a) Rz(theta0) Tz(d0)`` and the motion ``Rz(s q)`` (``Tz(s q)`` for a
prismatic joint), since a rotation about z and a translation along z commute. A standard-DH row
``Rz(theta0 + s q) Tz(d0) Tx(a) Rx(alpha)`` moves before its constant part, so it becomes a
moving joint into an extra link ``<frame>_joint`` and a fixed joint into ``<frame>``. A fixed
row is a fixed joint.

A model joint that drives exactly one row with scale 1 is that row's URDF joint, named as the
model joint. A scaled or shared joint (NESM-γ's sI/E drives Jv and J3 by θ3/2 each) gets an
input joint of its own name, into an empty link ``<joint>_input`` on the base, and each of its
rows mimics it with ``multiplier = scale``. The URDF's actuated joints are therefore exactly
the model's joints, in the model's units (rad, m). Link frames equal the model's frames, so a
viewer that places the links by frame ids (Foxglove's URDF layer) draws the same robot.

Each link carries a thin cylinder from its origin to every child link's origin and a small
sphere at its origin, so the URDF draws without meshes.
"""

from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

import numpy as np

from pipeline.robot.fk import as_batch, row_transform, row_value
from pipeline.robot.model import DeviceModel, Row

#: Radius of the link cylinders and of the joint spheres, m (drawing only).
LINK_RADIUS_M = 0.008
JOINT_RADIUS_M = 0.015
#: Largest error allowed between a joint origin's matrix and its xyz + rpy text (self-check).
_ORIGIN_TOL = 1e-12
#: Effort and velocity of every joint's <limit> (URDF requires them; no dynamics here).
_EFFORT, _VELOCITY = 1.0, 1.0


def rpy_from_matrix(r: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (rad) of a (3, 3) rotation: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

    At pitch = ±90 deg (gimbal lock) yaw is set to 0 and roll carries the whole rotation about x.
    """
    pitch = math.atan2(-r[2, 0], math.hypot(r[0, 0], r[1, 0]))
    if math.hypot(r[0, 0], r[1, 0]) > 1e-9:
        return math.atan2(r[2, 1], r[2, 2]), pitch, math.atan2(r[1, 0], r[0, 0])
    sign = 1.0 if r[2, 0] < 0 else -1.0  # -sin(pitch)
    return math.atan2(sign * r[0, 1], r[1, 1]), sign * math.pi / 2, 0.0


def matrix_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) ``Rz(yaw) Ry(pitch) Rx(roll)``, the URDF convention."""
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def _origin(t: np.ndarray, where: str) -> str:
    """``<origin xyz rpy/>`` of a (4, 4) transform, each number as its shortest repr."""
    rpy = rpy_from_matrix(t[:3, :3])
    err = float(np.abs(matrix_from_rpy(*rpy) - t[:3, :3]).max())
    if err > _ORIGIN_TOL:  # never write an origin that is not the model's transform
        raise ValueError(f"{where}: rpy of the joint origin is off by {err:.3g}")
    xyz = " ".join(repr(float(v)) for v in t[:3, 3])
    return f'<origin xyz="{xyz}" rpy="{" ".join(repr(float(v)) for v in rpy)}"/>'


def _constant_part(row: Row) -> np.ndarray:
    """(4, 4) transform of a row at joint value 0 (its theta and d offsets included)."""
    return row_transform(row, None, 1)[0]


def _segment_visual(p: np.ndarray) -> str:
    """A cylinder from the link origin to point ``p`` (3,), m, in the link frame."""
    length = float(np.linalg.norm(p))
    if length < 1e-9:
        return ""
    z = p / length
    # rotation taking z to the segment: about the axis z x p by the angle between them
    axis = np.cross([0.0, 0.0, 1.0], z)
    s, c = float(np.linalg.norm(axis)), float(z[2])
    if s < 1e-12:
        r = np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / s
        kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        r = np.eye(3) + s * kx + (1 - c) * kx @ kx
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, p / 2
    return (
        f"<visual>{_origin(t, 'visual')}<geometry>"
        f'<cylinder radius="{LINK_RADIUS_M}" length="{length!r}"/></geometry></visual>'
    )


def _limit(model: DeviceModel, joint: str, scale: float) -> str:
    j = model.joint(joint)
    lo, hi = sorted((scale * j.lower, scale * j.upper))
    return f'<limit lower="{lo!r}" upper="{hi!r}" effort="{_EFFORT}" velocity="{_VELOCITY}"/>'


def input_joints(model: DeviceModel) -> tuple[str, ...]:
    """Model joints that get an input joint (scaled or driving several rows), model order."""
    coupled = {j for _, j, _ in model.couplings}
    return tuple(n for n in model.joint_names if n in coupled)


def input_link(joint: str) -> str:
    """Name of the empty link an input joint moves."""
    return f"{joint}_input"


def urdf_xml(model: DeviceModel) -> str:
    """The URDF text of ``model`` (a robot named as the model)."""
    inputs = set(input_joints(model))
    links = [model.base_frame]
    children: dict[str, list[np.ndarray]] = {model.base_frame: []}
    joints: list[tuple[str, str]] = []
    parent = model.base_frame
    for k, row in enumerate(model.rows):
        const = _constant_part(row)
        where = f"{model.name} rows[{k}] ({row.frame})"
        moving = row.joint is not None and row.convention != "fixed"
        if not moving:
            joints.append(_joint(row.frame, "fixed", parent, row.frame, _origin(const, where)))
        else:
            kind = "revolute" if model.joint(row.joint).is_revolute else "prismatic"
            name = row.frame if row.joint in inputs else row.joint
            mimic = (
                f'<mimic joint="{row.joint}" multiplier="{row.scale!r}" offset="0.0"/>'
                if row.joint in inputs
                else ""
            )
            extra = _limit(model, row.joint, row.scale) + '<axis xyz="0 0 1"/>' + mimic
            if row.convention == "modified":
                joints.append(_joint(name, kind, parent, row.frame, _origin(const, where), extra))
            else:  # standard DH: the motion first, into <frame>_joint, then the constant part
                mid = f"{row.frame}_joint"
                links.append(mid)
                children[mid] = []
                joints.append(_joint(name, kind, parent, mid, _origin(np.eye(4), where), extra))
                origin = _origin(const, where)
                joints.append(_joint(f"{row.frame}_fixed", "fixed", mid, row.frame, origin))
                parent = mid
        children[parent].append(const[:3, 3])
        links.append(row.frame)
        children[row.frame] = []
        parent = row.frame
    for joint in model.joint_names:
        if joint in inputs:
            kind = "revolute" if model.joint(joint).is_revolute else "prismatic"
            extra = _limit(model, joint, 1.0) + '<axis xyz="0 0 1"/>'
            origin = _origin(np.eye(4), joint)
            joints.append(_joint(joint, kind, model.base_frame, input_link(joint), origin, extra))
            links.append(input_link(joint))
            children[input_link(joint)] = []
    names = [name for name, _ in joints]
    if len(set(names)) != len(names) or len(set(links)) != len(links):
        raise ValueError(f"{model.name}: URDF joint or link names collide: {names}, {links}")
    empty = {input_link(j) for j in inputs}
    body = [f"<robot name={quoteattr(model.name)}>"]
    for link in links:
        visuals = "".join(_segment_visual(p) for p in children[link])
        if link not in empty:
            visuals += f'<visual><geometry><sphere radius="{JOINT_RADIUS_M}"/></geometry></visual>'
        body.append(f"  <link name={quoteattr(link)}>{visuals}</link>")
    body += [f"  {xml}" for _, xml in joints]
    body.append("</robot>")
    return '<?xml version="1.0"?>\n' + "\n".join(body) + "\n"


def _joint(
    name: str, kind: str, parent: str, child: str, origin: str, extra: str = ""
) -> tuple[str, str]:
    """(name, ``<joint>`` element) of one URDF joint."""
    return name, (
        f"<joint name={quoteattr(name)} type={quoteattr(kind)}>{origin}"
        f"<parent link={quoteattr(parent)}/><child link={quoteattr(child)}/>{extra}</joint>"
    )


def _motion(model: DeviceModel, joint: str, x: np.ndarray) -> np.ndarray:
    """(N, 4, 4) motion of a URDF joint about / along z by ``x`` (N,), rad or m."""
    t = np.broadcast_to(np.eye(4), (len(x), 4, 4)).copy()
    if model.joint(joint).is_revolute:
        c, s = np.cos(x), np.sin(x)
        t[:, 0, 0], t[:, 0, 1], t[:, 1, 0], t[:, 1, 1] = c, -s, s, c
    else:
        t[:, 2, 3] = x
    return t


def link_transforms(model: DeviceModel, q) -> list[tuple[str, str, np.ndarray]]:
    """(parent link, child link, (N, 4, 4) pose of the child in the parent) of every URDF joint.

    ``q``: (N, n_joints) rad / m in model order. Modified-DH and fixed rows use the model's own
    row transforms (``fk.row_transform``), so composing them gives ``forward_kinematics``; the
    extra links of standard-DH rows and of input joints are included, so that a viewer placing
    URDF links by these frames finds every link.
    """
    q = as_batch(model, q)
    n = q.shape[0]
    out = []
    parent = model.base_frame
    for row in model.rows:
        moving = row.joint is not None and row.convention != "fixed"
        if moving and row.convention == "standard":
            mid = f"{row.frame}_joint"
            x = row.scale * q[:, model.joint_index(row.joint)]
            out.append((parent, mid, _motion(model, row.joint, x)))
            out.append((mid, row.frame, row_transform(row, None, n)))
        else:
            out.append((parent, row.frame, row_transform(row, row_value(model, row, q), n)))
        parent = row.frame
    for joint in input_joints(model):
        x = q[:, model.joint_index(joint)]
        out.append((model.base_frame, input_link(joint), _motion(model, joint, x)))
    return out
