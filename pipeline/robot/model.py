"""Device kinematic models as data: load and validate ``pipeline/robot/devices/*.toml`` and the kinds' ``protocols/devices/``.

A model is a serial chain of rows. A *DH row* holds a, alpha, d, theta in either the standard
convention ``T = Rz(theta) Tz(d) Tx(a) Rx(alpha)`` or the modified (Craig) convention
``T = Rx(alpha) Tx(a) Rz(theta) Tz(d)``; a *fixed row* holds a constant 4x4 homogeneous matrix.
A row may be driven by one joint: ``scale * q[joint]`` is added to theta (revolute joint) or to d
(prismatic joint). Two rows driven by the same joint with ``scale = 0.5`` express a coupling such
as NESM-γ's virtual joint Jv = θ3/2.

In the TOML, lengths are metres (``*_m``) and angles degrees (``*_deg``); a DH value may also be
the name of an entry of ``[parameters]`` (e.g. ``a_m = "r2_m"``). In memory everything is metres
and radians.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from functools import cache
from pathlib import Path

import numpy as np

from pipeline.core.errors import ProtocolError

CONVENTIONS = ("standard", "modified")
JOINT_TYPES = ("revolute", "prismatic")
DH_KEYS = ("a_m", "alpha_deg", "d_m", "theta_deg")
_HOMOGENEOUS_TOL = 1e-6


@dataclass(frozen=True)
class Joint:
    """One actuated or passive joint variable (a column of ``q``).

    ``lower``/``upper`` in rad (revolute) or m (prismatic). ``lower_table`` optionally makes the
    lower limit depend on another joint: ``((q_other, lower), ...)`` interpolated linearly in
    ``q_other`` (same units), clamped at the ends; ``lower`` is then the table's minimum.
    """

    name: str
    type: str
    lower: float
    upper: float
    label: str = ""
    lower_depends_on: str | None = None
    lower_table: tuple[tuple[float, float], ...] = ()

    @property
    def is_revolute(self) -> bool:
        return self.type == "revolute"


@dataclass(frozen=True)
class Row:
    """One link of the chain, defining frame ``frame`` relative to the previous one.

    DH rows: ``a``, ``d`` in m, ``alpha``, ``theta`` in rad (constant parts), ``convention``.
    Fixed rows: ``matrix`` (4x4 tuple) and ``convention == "fixed"``.
    ``joint`` names the driving joint (or None) and ``scale`` its multiplier.
    """

    frame: str
    convention: str
    a: float = 0.0
    alpha: float = 0.0
    d: float = 0.0
    theta: float = 0.0
    joint: str | None = None
    scale: float = 1.0
    matrix: tuple[tuple[float, ...], ...] | None = None


@dataclass(frozen=True)
class HumanRange:
    """Reference range of one movement: human limit and (optionally) a published device value.

    Angles in degrees with the sign convention of the source (e.g. extension negative).
    """

    movement: str
    human_deg: float
    device_deg: float | None = None
    source: str = ""


@dataclass(frozen=True)
class DeviceModel:
    """A validated serial kinematic model. Immutable; ``with_parameters`` builds a variant."""

    name: str
    title: str
    source: str
    base_frame: str
    joints: tuple[Joint, ...]
    rows: tuple[Row, ...]
    parameters: tuple[tuple[str, float], ...] = ()
    human_rom: tuple[HumanRange, ...] = ()
    reference_rom: tuple[tuple[str, str, float, str], ...] = ()  # (device, movement, deg, source)
    analysis: tuple[tuple[str, object], ...] = ()
    path: str = ""
    # raw row tables, kept so that parameters can be re-resolved
    _raw_rows: tuple = field(default=(), repr=False, compare=False)

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def frames(self) -> tuple[str, ...]:
        """Frame names in chain order, base first."""
        return (self.base_frame,) + tuple(r.frame for r in self.rows)

    @property
    def end_frame(self) -> str:
        return self.rows[-1].frame

    @property
    def lower(self) -> np.ndarray:
        """(n_joints,) lower limits, rad or m."""
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        """(n_joints,) upper limits, rad or m."""
        return np.array([j.upper for j in self.joints])

    @property
    def couplings(self) -> tuple[tuple[str, str, float], ...]:
        """(frame, joint, scale) for every row whose joint is scaled or drives several rows."""
        counts: dict[str, int] = {}
        for r in self.rows:
            if r.joint:
                counts[r.joint] = counts.get(r.joint, 0) + 1
        return tuple(
            (r.frame, r.joint, r.scale)
            for r in self.rows
            if r.joint and (r.scale != 1.0 or counts[r.joint] > 1)
        )

    def parameter(self, name: str) -> float:
        return dict(self.parameters)[name]

    def setting(self, key: str, default=None):
        """A value of the model's ``[analysis]`` table."""
        return dict(self.analysis).get(key, default)

    def joint_index(self, name: str) -> int:
        try:
            return self.joint_names.index(name)
        except ValueError:
            raise KeyError(f"{self.name}: no joint named {name!r}") from None

    def joint(self, name: str) -> Joint:
        return self.joints[self.joint_index(name)]

    def frame_index(self, name: str) -> int:
        """0 for the base frame, k for the frame of row k-1."""
        try:
            return self.frames.index(name)
        except ValueError:
            raise KeyError(f"{self.name}: no frame named {name!r}; frames: {self.frames}") from None

    def with_parameters(self, **values: float) -> DeviceModel:
        """The same model with some ``[parameters]`` replaced (e.g. ``r2_m=0.12``), m / deg."""
        params = dict(self.parameters)
        unknown = set(values) - set(params)
        if unknown:
            raise KeyError(f"{self.name}: unknown parameters {sorted(unknown)}")
        params.update({k: float(v) for k, v in values.items()})
        where = self.path or self.name
        rows = tuple(
            _parse_row(raw, i, params, self._convention_default(), where, self.joints)
            for i, raw in enumerate(self._raw_rows)
        )
        return replace(self, rows=rows, parameters=tuple(params.items()))

    def _convention_default(self) -> str:
        return dict(self.analysis).get("_convention", "modified")

    def lower_limits(self, q: np.ndarray) -> np.ndarray:
        """(N, n_joints) lower limits for configurations ``q`` (joint-dependent limits applied)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        lo = np.broadcast_to(self.lower, q.shape).copy()
        for i, j in enumerate(self.joints):
            if j.lower_depends_on:
                x, y = np.array(j.lower_table).T
                lo[:, i] = np.interp(q[:, self.joint_index(j.lower_depends_on)], x, y)
        return lo

    def within_limits(self, q: np.ndarray, tol: float = 1e-12) -> np.ndarray:
        """(N,) bool: every joint of the configuration inside its (possibly dependent) range."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        return np.all((q >= self.lower_limits(q) - tol) & (q <= self.upper + tol), axis=1)


# ------------------------------------------------------------------------------------------
# loading and validation


def _fail(where: str, key: str, rule: str) -> ProtocolError:
    return ProtocolError(f"{where}:{key}: {rule}")


def _number(value, where: str, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _fail(where, key, f"must be a finite number, got {value!r}")
    return float(value)


def _value(raw: dict, key: str, params: dict, where: str, full_key: str) -> float:
    """A DH column: a number or the name of a parameter; converted to m / rad."""
    value = raw[key]
    if isinstance(value, str):
        if value not in params:
            raise _fail(where, full_key, f"unknown parameter {value!r} (known: {sorted(params)})")
        if value.endswith("_deg") != key.endswith("_deg"):
            raise _fail(where, full_key, f"parameter {value!r} has the wrong unit for {key}")
        value = params[value]
    value = _number(value, where, full_key)
    return math.radians(value) if key.endswith("_deg") else value


def check_homogeneous(matrix, where: str, key: str) -> np.ndarray:
    """Validate a 4x4 rigid homogeneous transform; return it as a float array.

    Rules: shape 4x4, bottom row exactly (0, 0, 0, 1) within 1e-6, rotation block orthonormal
    with determinant +1 within 1e-6.
    """
    try:
        m = np.array(matrix, dtype=float)
    except (TypeError, ValueError):
        raise _fail(where, key, "must be a 4x4 array of numbers") from None
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise _fail(where, key, f"must be a 4x4 array of finite numbers, got shape {m.shape}")
    if not np.allclose(m[3], [0.0, 0.0, 0.0, 1.0], atol=_HOMOGENEOUS_TOL, rtol=0.0):
        raise _fail(
            where,
            key,
            f"not a homogeneous transform: bottom row is {m[3].tolist()}, must be [0, 0, 0, 1]",
        )
    r = m[:3, :3]
    if not np.allclose(r.T @ r, np.eye(3), atol=_HOMOGENEOUS_TOL, rtol=0.0):
        raise _fail(where, key, "rotation block is not orthonormal (R^T R != I)")
    if np.linalg.det(r) < 0:
        raise _fail(where, key, "rotation block has determinant -1 (a reflection)")
    return m


def _parse_joint(raw: dict, i: int, where: str) -> Joint:
    key = f"joints[{i}]"
    if not isinstance(raw, dict):
        raise _fail(where, key, "must be a table")
    for col in ("name", "type"):
        if col not in raw:
            raise _fail(where, f"{key}.{col}", "missing column")
    name, jtype = raw["name"], raw["type"]
    if jtype not in JOINT_TYPES:
        raise _fail(where, f"{key}.type", f"must be one of {JOINT_TYPES}, got {jtype!r}")
    rkey = "range_deg" if jtype == "revolute" else "range_m"
    if rkey not in raw:
        raise _fail(where, f"{key}.{rkey}", f"missing column (a {jtype} joint needs {rkey})")
    rng = raw[rkey]
    if not isinstance(rng, list) or len(rng) != 2:
        raise _fail(where, f"{key}.{rkey}", "must be [min, max]")
    lo, hi = (_number(v, where, f"{key}.{rkey}") for v in rng)
    if lo > hi:
        raise _fail(where, f"{key}.{rkey}", f"min > max ({lo} > {hi})")
    to_si = math.radians if jtype == "revolute" else float
    dep, table = raw.get("lower_depends_on"), ()
    if dep is not None:
        tkey = "lower_table_deg" if jtype == "revolute" else "lower_table_m"
        pts = raw.get(tkey)
        if not isinstance(pts, list) or len(pts) < 2:
            raise _fail(where, f"{key}.{tkey}", "missing or shorter than 2 [q_other, lower] pairs")
        table = []
        for k, pt in enumerate(pts):
            if not isinstance(pt, list) or len(pt) != 2:
                raise _fail(where, f"{key}.{tkey}[{k}]", "must be [q_other, lower]")
            table.append(tuple(_number(v, where, f"{key}.{tkey}[{k}]") for v in pt))
        xs = [p[0] for p in table]
        if any(b <= a for a, b in zip(xs, xs[1:], strict=False)):
            raise _fail(where, f"{key}.{tkey}", "q_other values must increase strictly")
        if any(p[1] > hi for p in table):
            raise _fail(where, f"{key}.{tkey}", "a dependent lower limit exceeds the upper limit")
        # the table's abscissa is in the other joint's units; both revolute here -> radians
        table = tuple((math.radians(x), to_si(y)) for x, y in table)
        lo = min(p[1] for p in table)
        return Joint(str(name), jtype, lo, to_si(hi), str(raw.get("label", "")), str(dep), table)
    return Joint(str(name), jtype, to_si(lo), to_si(hi), str(raw.get("label", "")))


def _parse_row(
    raw: dict, i: int, params: dict, convention: str, where: str, joints: tuple[Joint, ...]
) -> Row:
    key = f"rows[{i}]"
    if not isinstance(raw, dict):
        raise _fail(where, key, "must be a table")
    if "frame" not in raw:
        raise _fail(where, f"{key}.frame", "missing column")
    frame = str(raw["frame"])
    names = {j.name: j for j in joints}
    joint = raw.get("joint")
    scale = _number(raw.get("scale", 1.0), where, f"{key}.scale")
    if joint is not None and joint not in names:
        raise _fail(where, f"{key}.joint", f"unknown joint {joint!r} (known: {sorted(names)})")
    if "transform" in raw:
        if joint is not None:
            raise _fail(where, f"{key}.joint", "a fixed transform row cannot be driven by a joint")
        extra = [k for k in DH_KEYS if k in raw]
        if extra:
            raise _fail(where, f"{key}", f"has both transform and DH columns {extra}")
        m = check_homogeneous(raw["transform"], where, f"{key}.transform")
        return Row(frame, "fixed", matrix=tuple(tuple(r) for r in m.tolist()))
    conv = raw.get("convention", convention)
    if conv not in CONVENTIONS:
        raise _fail(where, f"{key}.convention", f"must be one of {CONVENTIONS}, got {conv!r}")
    missing = [k for k in DH_KEYS if k not in raw]
    if missing:
        raise _fail(where, f"{key}", f"missing columns {missing} (a DH row needs {DH_KEYS})")
    vals = {k: _value(raw, k, params, where, f"{key}.{k}") for k in DH_KEYS}
    return Row(
        frame,
        conv,
        a=vals["a_m"],
        alpha=vals["alpha_deg"],
        d=vals["d_m"],
        theta=vals["theta_deg"],
        joint=None if joint is None else str(joint),
        scale=scale,
    )


def _parse_human(raw, i: int, where: str) -> HumanRange:
    key = f"human_rom[{i}]"
    for col in ("movement", "human_deg"):
        if col not in raw:
            raise _fail(where, f"{key}.{col}", "missing column")
    dev = raw.get("device_deg")
    return HumanRange(
        str(raw["movement"]),
        _number(raw["human_deg"], where, f"{key}.human_deg"),
        None if dev is None else _number(dev, where, f"{key}.device_deg"),
        str(raw.get("source", "")),
    )


def parse_device_model(doc: dict, where: str = "<model>") -> DeviceModel:
    """Validate a parsed TOML document (``where`` names it in errors) and build the model."""
    dev = doc.get("device")
    if not isinstance(dev, dict):
        raise _fail(where, "device", "missing table")
    for col in ("name", "convention"):
        if col not in dev:
            raise _fail(where, f"device.{col}", "missing key")
    convention = dev["convention"]
    if convention not in CONVENTIONS:
        raise _fail(where, "device.convention", f"must be one of {CONVENTIONS}")
    params = {}
    for k, v in doc.get("parameters", {}).items():
        if not (k.endswith("_m") or k.endswith("_deg")):
            raise _fail(where, f"parameters.{k}", "name must end with its unit, _m or _deg")
        params[k] = _number(v, where, f"parameters.{k}")
    raw_joints = doc.get("joints")
    if not isinstance(raw_joints, list) or not raw_joints:
        raise _fail(where, "joints", "missing or empty array of tables")
    joints = tuple(_parse_joint(r, i, where) for i, r in enumerate(raw_joints))
    names = [j.name for j in joints]
    dup = {n for n in names if names.count(n) > 1}
    if dup:
        raise _fail(where, "joints", f"duplicate joint names {sorted(dup)}")
    for i, j in enumerate(joints):
        if j.lower_depends_on and j.lower_depends_on not in names:
            raise _fail(
                where, f"joints[{i}].lower_depends_on", f"unknown joint {j.lower_depends_on}"
            )
    raw_rows = doc.get("rows")
    if not isinstance(raw_rows, list) or not raw_rows:
        raise _fail(where, "rows", "missing or empty array of tables")
    rows = tuple(
        _parse_row(r, i, params, convention, where, joints) for i, r in enumerate(raw_rows)
    )
    base = str(dev.get("base_frame", "O"))
    frames = [base] + [r.frame for r in rows]
    dup = {f for f in frames if frames.count(f) > 1}
    if dup:
        raise _fail(where, "rows", f"duplicate frame names {sorted(dup)}")
    driven = {r.joint for r in rows if r.joint}
    for i, j in enumerate(joints):
        if j.name not in driven:
            raise _fail(where, f"joints[{i}]", f"joint {j.name!r} drives no row")
    human = tuple(_parse_human(r, i, where) for i, r in enumerate(doc.get("human_rom", [])))
    reference = []
    for i, raw in enumerate(doc.get("reference_rom", [])):
        if "device" not in raw:
            raise _fail(where, f"reference_rom[{i}].device", "missing column")
        for mov, deg in raw.items():
            if mov not in ("device", "source"):
                deg = _number(deg, where, f"reference_rom[{i}].{mov}")
                reference.append((str(raw["device"]), mov, deg, str(raw.get("source", ""))))
    analysis = dict(doc.get("analysis", {}))
    if "trunk_axes" in analysis:
        check_homogeneous(
            np.block(
                [
                    [np.array(analysis["trunk_axes"], dtype=float), np.zeros((3, 1))],
                    [np.zeros((1, 3)), np.ones((1, 1))],
                ]
            ),
            where,
            "analysis.trunk_axes",
        )
    for key in ("end_frame", "centre_frame", "sphere_frame", "roll_frame"):
        if key in analysis and analysis[key] not in frames:
            raise _fail(where, f"analysis.{key}", f"unknown frame {analysis[key]!r}")
    for k, name in enumerate(analysis.get("workspace_joints", [])):
        if name not in names:
            raise _fail(where, f"analysis.workspace_joints[{k}]", f"unknown joint {name!r}")
    analysis["_convention"] = convention
    return DeviceModel(
        name=str(dev["name"]),
        title=str(dev.get("title", dev["name"])),
        source=str(dev.get("source", "")),
        base_frame=base,
        joints=joints,
        rows=rows,
        parameters=tuple(params.items()),
        human_rom=human,
        reference_rom=tuple(reference),
        analysis=tuple(analysis.items()),
        path=where,
        _raw_rows=tuple(raw_rows),
    )


def load_device_model(path: str | Path, **parameters: float) -> DeviceModel:
    """Read and validate a device model TOML; keyword ``parameters`` override ``[parameters]``.

    Raises ``ProtocolError`` naming ``file:key`` and the broken rule.
    """
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ProtocolError(f"{path}: device model file not found") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{path}: not valid TOML ({exc})") from None
    except OSError as exc:
        raise ProtocolError(f"{path}: cannot read ({exc.strerror or exc})") from None
    model = parse_device_model(doc, str(path))
    return model.with_parameters(**parameters) if parameters else model


@cache
def cached_device_model(path: str) -> DeviceModel:
    """``load_device_model(path)`` read once per process (the model of every trial's robot)."""
    return load_device_model(Path(path))
