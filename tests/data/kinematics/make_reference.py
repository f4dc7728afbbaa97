"""Build FK / Jacobian reference vectors for every device model with roboticstoolbox-python.

Independent of ``pipeline.robot``: it parses the TOML itself and builds an rtb ``Robot``
from elementary transforms (ETS). A joint that drives several rows (NESM-γ's θ3/2 + θ3/2)
becomes one rtb joint per row; its Jacobian column is the scale-weighted sum of those columns.

Run in the throwaway venv (not the project venv):

    python3 -m venv /tmp/rtb && /tmp/rtb/bin/pip install roboticstoolbox-python
    /tmp/rtb/bin/python tests/data/kinematics/make_reference.py

Writes ``<model>.npz`` beside this script with ``q`` (N, n), ``T`` (N, 4, 4) and ``J`` (N, 6, n)
of the end frame, and for NESM-γ also ``T_O_GH``/``J_O_GH`` of frame O_GH.
Configurations are uniform in [-pi, pi] (revolute) / [-0.2, 0.2] m (prismatic), beyond the
joint ranges on purpose.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path

import numpy as np
import roboticstoolbox as rtb
from roboticstoolbox import ET

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
#: Every device model shipped, by file name: the robot package's generic ones and those beside
#: each kind's protocols (as tests/test_kinematics.py finds them); test-only models live here.
DEVICES = {
    p.name: p
    for p in [
        *(ROOT / "pipeline" / "robot" / "devices").glob("*.toml"),
        *(ROOT / "pipeline" / "kinds").glob("*/protocols/devices/*.toml"),
        *HERE.glob("*.toml"),
    ]
}
MODELS = ("nesm-gamma", "armswing-mdpl", "float-eulerian", "spherical-float", "standard-dh-test")
N_CONFIGS = 25
SEED = 20240909


def _value(row, key, params):
    v = row[key]
    v = params[v] if isinstance(v, str) else v
    return math.radians(v) if key.endswith("_deg") else float(v)


def build(doc: dict, upto: str | None):
    """rtb Robot of the chain up to frame ``upto``; (model joint, scale) of each rtb joint."""
    params = doc.get("parameters", {})
    kinds = {j["name"]: j["type"] for j in doc["joints"]}
    names = [j["name"] for j in doc["joints"]]
    default = doc["device"]["convention"]
    ets = ET.SE3(np.eye(4))
    drive = []  # (model joint index, scale) for each rtb joint, in chain order
    for row in doc["rows"]:
        if "transform" in row:
            ets = ets * ET.SE3(np.array(row["transform"], dtype=float))
        else:
            a, alpha = _value(row, "a_m", params), _value(row, "alpha_deg", params)
            d, theta = _value(row, "d_m", params), _value(row, "theta_deg", params)
            joint = row.get("joint")
            rz = [ET.Rz(theta)]
            tz = [ET.tz(d)]
            if joint is not None:
                drive.append((names.index(joint), float(row.get("scale", 1.0))))
                if kinds[joint] == "revolute":
                    rz.append(ET.Rz())
                else:
                    tz.append(ET.tz())
            middle = rz + tz
            if row.get("convention", default) == "modified":
                parts = [ET.Rx(alpha), ET.tx(a)] + middle
            else:
                parts = middle + [ET.tx(a), ET.Rx(alpha)]
            for p in parts:
                ets = ets * p
        if upto is not None and row["frame"] == upto:
            break
    return rtb.Robot(ets), drive


def reference(doc: dict, q: np.ndarray, upto: str | None):
    robot, drive = build(doc, upto)
    n = len(doc["joints"])
    T = np.zeros((len(q), 4, 4))
    J = np.zeros((len(q), 6, n))
    for i, qi in enumerate(q):
        qr = np.array([s * qi[j] for j, s in drive])
        T[i] = robot.fkine(qr).A
        jr = robot.jacob0(qr)
        for k, (j, s) in enumerate(drive):
            J[i, :, j] += s * jr[:, k]
    return T, J


def main() -> None:
    rng = np.random.default_rng(SEED)
    for name in MODELS:
        path = DEVICES.get(f"{name}.toml")
        if path is None:
            raise SystemExit(f"{name}.toml: no such device model (looked in {sorted(DEVICES)})")
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
        kinds = [j["type"] for j in doc["joints"]]
        half = np.array([math.pi if k == "revolute" else 0.2 for k in kinds])
        q = rng.uniform(-half, half, size=(N_CONFIGS, len(kinds)))
        out = {"q": q}
        out["T"], out["J"] = reference(doc, q, None)
        if name == "nesm-gamma":
            out["T_O_GH"], out["J_O_GH"] = reference(doc, q, "O_GH")
        np.savez(HERE / f"{name}.npz", **out)
        print(f"{name}: {len(q)} configurations -> {name}.npz")


if __name__ == "__main__":
    main()
