"""Kinematic metrics of one subject and task, as tidy kinematics.csv rows (docs/results-tables.md).

The shoulder kind's (its conditions, GH and trunk curves), not a generic stage.

* ``limb_angle_rmse`` (deg): RMSE over the 101 normalised points between a condition's mean
  theta_lb cycle and the baseline's.
* ``gh_rmse`` / ``trunk_rmse`` (mm, axis x/y/z): the same for each axis of ΔP_GH and ΔP_Trk
  (mean trajectories offset by their first point).
* ``limb_angle_rom`` (deg): max - min of the mean theta_lb cycle. The mean cycle is what the
  other metrics compare, and its range is not inflated by one unusually wide repetition.

Inputs are in the pipeline's internal units (rad, m); rows carry deg and mm.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.kinds.shoulder.tables import COLUMNS

KINEMATICS_COLUMNS = COLUMNS["kinematics.csv"]
AXES = ("x", "y", "z")
HIL_CONDITIONS = ("unlocked", "locked")


@dataclass(frozen=True)
class KinematicRow:
    """One row of kinematics.csv."""

    subject: str
    task: str
    condition: str
    metric: str
    axis: str
    value: float
    unit: str

    def as_dict(self) -> dict:
        return {c: getattr(self, c) for c in KINEMATICS_COLUMNS}


@dataclass(frozen=True)
class MeanTrajectories:
    """Mean cycles of one trial.

    theta_rad: ``(n_points,)`` mean theta_lb (rad).
    delta_gh_m, delta_trunk_m: ``(n_points, 3)`` ΔP_GH and ΔP_Trk in O (m).
    """

    theta_rad: np.ndarray
    delta_gh_m: np.ndarray
    delta_trunk_m: np.ndarray


def rmse(a, b) -> np.ndarray:
    """RMSE along axis 0 of two trajectories of the same shape ``(n,)`` or ``(n, k)``.

    Raises ValueError on a shape mismatch or a non-finite value (an upstream bug: excluded
    cycles never reach a mean trajectory).
    """
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"trajectory shapes differ: {a.shape} vs {b.shape}")
    if not (np.all(np.isfinite(a)) and np.all(np.isfinite(b))):
        raise ValueError("trajectory contains NaN or inf")
    return np.sqrt(np.mean((a - b) ** 2, axis=0))


def rom(mean_cycle) -> float:
    """Range of motion: max - min of a mean cycle ``(n,)`` (same unit as the input)."""
    m = np.asarray(mean_cycle, dtype=np.float64)
    if not np.all(np.isfinite(m)):
        raise ValueError("mean cycle contains NaN or inf")
    return float(m.max() - m.min())


def kinematic_rows(
    subject: str,
    task: str,
    condition: str,
    trial: MeanTrajectories,
    baseline: MeanTrajectories | None,
) -> list[KinematicRow]:
    """kinematics.csv rows of one trial: ROM always; RMSEs vs baseline for HIL conditions.

    ``baseline`` is required when ``condition`` is ``unlocked`` or ``locked`` and ignored for
    ``baseline``.
    """
    rows = [
        KinematicRow(
            subject, task, condition, "limb_angle_rom", "", np.rad2deg(rom(trial.theta_rad)), "deg"
        )
    ]
    if condition not in HIL_CONDITIONS:
        return rows
    if baseline is None:
        raise ValueError(f"condition {condition} needs the baseline's mean trajectories")
    theta = float(np.rad2deg(rmse(trial.theta_rad, baseline.theta_rad)))
    rows.insert(0, KinematicRow(subject, task, condition, "limb_angle_rmse", "", theta, "deg"))
    for metric, mine, base in (
        ("gh_rmse", trial.delta_gh_m, baseline.delta_gh_m),
        ("trunk_rmse", trial.delta_trunk_m, baseline.delta_trunk_m),
    ):
        per_axis = rmse(mine, base) * 1e3
        rows[-1:-1] = [
            KinematicRow(subject, task, condition, metric, ax, float(v), "mm")
            for ax, v in zip(AXES, per_axis, strict=True)
        ]
    return rows


def rows_to_frame(rows):
    """pandas DataFrame with the kinematics.csv columns, in order."""
    import pandas as pd

    return pd.DataFrame([r.as_dict() for r in rows], columns=list(KINEMATICS_COLUMNS))
