"""The device analysis behind ``exocompat kinematics``: tables and the data for the figures.

Pure: takes a model and sampling settings, returns a frozen ``DeviceAnalysis``; writing is the
command's job.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.robot.fk import jacobian
from pipeline.robot.manipulability import (
    axes_determinant,
    find_singularities,
    select,
    singular_value_product,
)
from pipeline.robot.model import DeviceModel
from pipeline.robot.rom import coverage_pct
from pipeline.robot.workspace import (
    THEORETICAL_REGIONS,
    IEMap,
    Workspace,
    anatomical_rom,
    area_from_cells,
    area_from_rectangles,
    humerus_directions,
    ie_map,
    monte_carlo_workspace,
    sphere_angles,
    theoretical_area,
    yaw_pitch_roll,
)

THEORETICAL_RADIUS_M = 0.295  # Bodo et al. Table IV
ROM_COLUMNS = ["device", "movement", "human_deg", "device_deg", "coverage_pct"]
AREA_COLUMNS = ["device", "region", "area_m2", "method"]
MANIP_COLUMNS = ["device", "measure", "min", "median", "max"]


@dataclass(frozen=True)
class DeviceAnalysis:
    """Everything the tables and figures of one device need (angles rad, lengths m)."""

    model: DeviceModel
    workspace: Workspace
    sphere: tuple[np.ndarray, np.ndarray] | None  # (theta, phi) of the samples
    ie: IEMap | None
    rom: pd.DataFrame
    areas: pd.DataFrame
    manipulability: pd.DataFrame
    singular_fraction: float
    singular_examples: np.ndarray  # (k, n_joints) a few singular configurations
    gimbal_lock_fraction: float | None


def _stats(device: str, measure: str, w: np.ndarray) -> dict:
    return dict(
        device=device,
        measure=measure,
        min=float(np.min(w)),
        median=float(np.median(w)),
        max=float(np.max(w)),
    )


def rom_table(model: DeviceModel, derived: dict[str, float] | None) -> pd.DataFrame:
    """Coverage rows: published device values, model-derived values, other devices' values."""
    human = {h.movement: h.human_deg for h in model.human_rom}
    rows = []
    for h in model.human_rom:
        if h.device_deg is not None:
            rows.append((model.name, h.movement, h.human_deg, h.device_deg))
    for mov, deg in (derived or {}).items():
        if mov in human:
            rows.append((f"{model.name} (model)", mov, human[mov], deg))
    for dev, mov, deg, _src in model.reference_rom:
        if mov in human:
            rows.append((dev, mov, human[mov], deg))
    table = pd.DataFrame(rows, columns=ROM_COLUMNS[:4])
    table["coverage_pct"] = coverage_pct(table["human_deg"], table["device_deg"])
    return table


def analyse(
    model: DeviceModel,
    *,
    samples: int,
    seed: int,
    yaw_edges_deg=None,
    pitch_edges_deg=None,
) -> DeviceAnalysis:
    """Monte Carlo workspace, areas, I/E map, ROM coverage, manipulability of ``model``."""
    ws = monte_carlo_workspace(model, samples, seed=seed)
    has_sphere = model.setting("centre_frame") is not None
    areas = [
        dict(
            device=model.name,
            region=region,
            method=f"theoretical R={THEORETICAL_RADIUS_M} m",
            area_m2=theoretical_area(flex, abd, THEORETICAL_RADIUS_M),
        )
        for region, (flex, abd) in THEORETICAL_REGIONS.items()
    ]
    sphere = ie = derived = None
    if has_sphere:
        h = humerus_directions(model, ws.q)
        theta, phi = sphere_angles(h)
        sphere = (theta, phi)
        radius = float(model.setting("radius_m", THEORETICAL_RADIUS_M))
        areas += [
            dict(
                device=model.name,
                region="reachable",
                method=f"cells R={radius} m",
                area_m2=area_from_cells(theta, phi, radius),
            ),
            dict(
                device=model.name,
                region="reachable",
                method=f"rectangles R={radius} m",
                area_m2=area_from_rectangles(theta, phi, radius),
            ),
        ]
        derived = anatomical_rom(model, ws.q)
        if model.setting("roll_frame"):
            ie = ie_map(
                yaw_pitch_roll(model, ws.q),
                yaw_edges_deg=yaw_edges_deg
                or model.setting("ie_yaw_edges_deg", list(range(-45, 136, 15))),
                pitch_edges_deg=pitch_edges_deg
                or model.setting("ie_pitch_edges_deg", list(range(-75, 76, 15))),
            )
    part = model.setting("manipulability", "translational")
    cols = [model.joint_index(j) for j in model.setting("workspace_joints", model.joint_names)]
    manip = [
        _stats(model.name, f"yoshikawa_{part}", ws.manipulability),
        _stats(model.name, f"yoshikawa_{part}_normalised", ws.manipulability_normalised),
    ]
    sub = select(jacobian(model, ws.q, upto=model.setting("end_frame")), part, cols)
    manip.append(_stats(model.name, f"sv_product_{part}", singular_value_product(sub)))
    sing = find_singularities(sub, ws.q, rtol=1e-3)
    lock = None
    wrist = model.setting("wrist_joints")
    if wrist:
        det = np.abs(axes_determinant(model, ws.q, tuple(wrist)))
        manip.append(_stats(model.name, "wrist_axes_abs_det", det))
        lock = float(np.mean(det < np.sin(np.radians(1.0))))
    return DeviceAnalysis(
        model=model,
        workspace=ws,
        sphere=sphere,
        ie=ie,
        rom=rom_table(model, derived),
        areas=pd.DataFrame(areas, columns=AREA_COLUMNS),
        manipulability=pd.DataFrame(manip, columns=MANIP_COLUMNS),
        singular_fraction=float(np.mean(sing.mask)),
        singular_examples=sing.q[:5],
        gimbal_lock_fraction=lock,
    )
