"""Ground truth from the noise-free model (the definitions ``ground_truth/README.md`` states).

Kinematics: for each analysed cycle (the last ``analysed_repetitions`` of the true cycles), the
noise-free limb angle, P_GH and P_Trk are evaluated at ``cycle_points`` equally spaced true times
from the cycle's start to its end (inclusive), then averaged over cycles. ΔP = mean trajectory
minus its first point. RMSE (per axis for ΔP, on θ_lb itself for the limb angle) is taken over the
points between a HIL condition's mean and the baseline's. ROM = max - min of the mean θ_lb cycle.

EMG: the protocol's chain (``pipeline.stages.emg_filters.emg_envelope``) on the clean EMG; MVC =
maximum of the envelope over the tested muscle's contraction windows; a trial's peak = mean over
analysed cycles of the top-fraction mean of the % MVC samples with t0 <= t <= t1 (boundaries
mapped to the EMG clock), as ``pipeline.stages.emg_cycles`` defines it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.stages.emg_cycles import normalise_to_mvc, top_fraction_mean
from pipeline.stages.emg_filters import emg_envelope
from pipeline.stages.emg_settings import EmgSettings


@dataclass(frozen=True)
class MeanCycle:
    """Mean time-normalised trajectories of one trial: θ_lb (P,) deg, P_GH and P_Trk (P, 3) mm."""

    theta_deg: np.ndarray
    gh_mm: np.ndarray
    trunk_mm: np.ndarray

    @property
    def d_gh(self) -> np.ndarray:
        return self.gh_mm - self.gh_mm[0]

    @property
    def d_trunk(self) -> np.ndarray:
        return self.trunk_mm - self.trunk_mm[0]


def analysed_cycles(cycles: np.ndarray, analysed: int) -> np.ndarray:
    """The last ``analysed`` rows of ``(R, 2)`` cycle boundaries."""
    return cycles[-analysed:]


def mean_cycle(motion, cycles: np.ndarray, points: int) -> MeanCycle:
    """Average the noise-free state over cycles ``(m, 2)`` [t0, t1] (true clock, s)."""
    u = np.linspace(0.0, 1.0, points)
    t = (cycles[:, :1] + (cycles[:, 1:] - cycles[:, :1]) * u[None, :]).ravel()
    st = motion.state(t)
    m = cycles.shape[0]
    theta = st["theta_deg"].reshape(m, points).mean(axis=0)
    gh = st["gh"].reshape(m, points, 3).mean(axis=0) * 1000
    trunk = st["trunk"].reshape(m, points, 3).mean(axis=0) * 1000
    return MeanCycle(theta, gh, trunk)


def rmse(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Root mean square difference over the first axis (per column for 2-D input)."""
    return np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2, axis=0))


def kinematic_rows(subject: str, task: str, means: dict[str, MeanCycle]) -> list[dict]:
    """kinematics.csv rows of one subject and task from the conditions' mean cycles."""
    rows = []
    for cond, mc in means.items():
        rom = float(mc.theta_deg.max() - mc.theta_deg.min())
        rows.append(_row(subject, task, cond, "limb_angle_rom", "", rom, "deg"))
    base = means.get("baseline")
    if base is None:
        return rows
    for cond, mc in means.items():
        if cond == "baseline":
            continue
        rows.append(
            _row(
                subject,
                task,
                cond,
                "limb_angle_rmse",
                "",
                rmse(mc.theta_deg, base.theta_deg),
                "deg",
            )
        )
        for metric, a, b in (
            ("gh_rmse", mc.d_gh, base.d_gh),
            ("trunk_rmse", mc.d_trunk, base.d_trunk),
        ):
            for axis, v in zip("xyz", rmse(a, b), strict=True):
                rows.append(_row(subject, task, cond, metric, axis, v, "mm"))
    return rows


def _row(subject, task, condition, metric, axis, value, unit) -> dict:
    return {
        "subject": subject,
        "task": task,
        "condition": condition,
        "metric": metric,
        "axis": axis,
        "value": float(value),
        "unit": unit,
    }


def envelope(time_s: np.ndarray, clean: np.ndarray, rate_hz: float, settings: EmgSettings):
    """``(n, c)`` envelope (V) of clean EMG ``(n, c)`` through the protocol's chain."""
    return emg_envelope(time_s, clean, rate_hz, settings).envelope


def mvc_value(time_s: np.ndarray, env: np.ndarray, windows) -> float:
    """Maximum of a 1-D envelope (V) over contraction windows [(t_on, t_off), ...], device clock."""
    mask = np.zeros(time_s.shape, dtype=bool)
    for a, b in windows:
        mask |= (time_s >= a) & (time_s <= b)
    return float(np.max(env[mask]))


def trial_peak(time_s: np.ndarray, env: np.ndarray, mvc_v: float, cycles_dev, fraction: float):
    """Mean over cycles (EMG-clock boundaries ``(m, 2)``) of the top-fraction mean, % MVC."""
    pct = normalise_to_mvc(env, mvc_v)
    peaks = []
    for t0, t1 in cycles_dev:
        sel = (time_s >= t0) & (time_s <= t1)
        peaks.append(top_fraction_mean(pct[sel], fraction))
    return float(np.mean(peaks))
