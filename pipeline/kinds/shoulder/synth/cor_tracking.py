"""How the synthetic passive chain follows the GH centre (cohort spec ``[cor_tracking]``).

Without the table the robot's O_GH follows GH exactly (the generator's original model). With it,
a physically motivated model of the unlocked chain, per subject:

- static donning offset: the cuff and the P4 -> O_GH regulation r2 leave the robot CoR off the
  GH centre by a constant vector, drawn ``normal(0, donning_offset_sd_mm)`` per axis;
- friction deadband: the passive joints stick until the misalignment exceeds half a deadband
  width (a play operator per axis of frame O; width uniform in ``deadband_mm``);
- dynamic lag: the chain's inertia against the cuff's compliance makes a first-order lag of the
  deadband's output (time constant uniform in ``time_constant_s``), exact discretisation.

The locked chain stays frozen at the model's value at the first robot sample (``robot.py``).
Draws come from their own generator (``seeds.rng(..., "cor-tracking")``), so with the table
absent every other stream of a cohort is unchanged. Ground truth
(``ground_truth/cor_tracking.csv``) applies ``pipeline.stages.cor_tracking.track`` to this
noise-free CoR and the true GH on the robot clock over the analysed cycles.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import ProtocolError
from pipeline.synth.seeds import rng
from pipeline.synth.spec import CohortSpec

SECTION = "cor_tracking"


@dataclass(frozen=True)
class TrackingModel:
    """One subject's chain: donning offset (3,) m, deadband width m, time constant s."""

    offset_m: np.ndarray
    deadband_m: float
    time_constant_s: float


def _range(spec: CohortSpec, key: str) -> np.ndarray:
    """[low, high] of a uniform draw, 0 <= low <= high; ProtocolError naming file:key."""
    lo_hi = spec.vec(SECTION, key, n=2)
    if not 0 <= lo_hi[0] <= lo_hi[1]:
        raise ProtocolError(f"{spec.path}:{SECTION}.{key}: must be [low, high], 0 <= low <= high")
    return lo_hi


def draw_tracking(spec: CohortSpec, seed: int, subject_index: int) -> TrackingModel | None:
    """The subject's tracking model, or None when the spec has no ``[cor_tracking]`` table."""
    if spec.get(SECTION, default=None) is None:
        return None
    g = rng(seed, subject_index, "cor-tracking")
    sd = spec.vec(SECTION, "donning_offset_sd_mm", n=3) / 1000
    band = _range(spec, "deadband_mm") / 1000
    tau = _range(spec, "time_constant_s")
    return TrackingModel(
        offset_m=g.normal(0.0, 1.0, 3) * sd,
        deadband_m=float(g.uniform(*band)),
        time_constant_s=float(g.uniform(*tau)),
    )


def play(target: np.ndarray, width: float) -> np.ndarray:
    """(n, 3) play (backlash) operator of total ``width`` per column, starting on target[0]."""
    out = np.empty_like(target)
    out[0] = target[0]
    half = width / 2
    for k in range(1, len(target)):
        out[k] = np.clip(out[k - 1], target[k] - half, target[k] + half)
    return out


def first_order(t_s: np.ndarray, u: np.ndarray, tau_s: float) -> np.ndarray:
    """(n, 3) response of 1 / (tau s + 1) to ``u`` (n, 3), held between samples ``t_s`` (n,)."""
    y = np.empty_like(u)
    y[0] = u[0]
    a = 1.0 - np.exp(-np.diff(t_s) / tau_s) if tau_s > 0 else np.ones(len(t_s) - 1)
    for k in range(1, len(u)):
        y[k] = y[k - 1] + a[k - 1] * (u[k] - y[k - 1])
    return y


def chain_cor(model: TrackingModel | None, t_s: np.ndarray, gh_m: np.ndarray) -> np.ndarray:
    """(n, 3) robot O_GH in frame O, m, following the GH centre ``gh_m`` (n, 3) m at ``t_s``."""
    if model is None:
        return gh_m
    target = gh_m + model.offset_m
    return first_order(t_s, play(target, model.deadband_m), model.time_constant_s)
