"""Ground truth for waveform statistics: condition differences confined to a window of the cycle.

A cohort spec may list ``[[spm_windows]]`` entries; each adds, in every trial of one task and
condition, a displacement (ΔP_GH or ΔP_Trk axis, mm) or an activation (one muscle, fraction of
MVC activation) that is zero outside a window of the cycle and ``amplitude`` inside it::

    [[spm_windows]]
    task = "abd-frontal"
    quantity = "delta_gh"   # delta_gh, delta_trunk (axis x/y/z) or emg (muscle)
    axis = "z"
    condition = "locked"    # the condition that gets the difference
    reference = "unlocked"  # the condition it is compared with (the truth row's comparison)
    amplitude = 8.0         # mm for delta_*, fraction of MVC activation for emg
    start_pct = 35.0        # window, % of the cycle: the half-amplitude points
    end_pct = 65.0
    edge_pct = 6.0          # width of each half-cosine edge, centred on start_pct / end_pct

The cycle phase is that of the true cycles (turning points at the zero-pose end). No random
draw is made: a cohort without the key is generated exactly as before. ``spm_windows.csv``
(ground truth) lists each window with the comparison it creates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import ProtocolError
from pipeline.synth.spec import CohortSpec

QUANTITIES = ("delta_gh", "delta_trunk", "emg")
AXES = ("x", "y", "z")
CONDITION_ORDER = ("baseline", "unlocked", "locked")
COLUMNS = (
    "task",
    "quantity",
    "axis",
    "muscle",
    "comparison",
    "condition",
    "start_pct",
    "end_pct",
    "edge_pct",
    "amplitude",
    "unit",
)


@dataclass(frozen=True)
class Window:
    """One windowed condition difference (module docstring); amplitude in m or activation."""

    task: str
    quantity: str
    axis: str
    muscle: str
    condition: str
    reference: str
    amplitude: float
    start_pct: float
    end_pct: float
    edge_pct: float

    @property
    def comparison(self) -> str:
        """The pair name of pipeline.stats.spm: ``<first>-<second>`` in condition order."""
        a, b = sorted((self.condition, self.reference), key=CONDITION_ORDER.index)
        return f"{a}-{b}"

    def weight(self, phase_pct: np.ndarray) -> np.ndarray:
        """(n,) 0..1 window profile at cycle phases (%, NaN outside the cycles -> 0)."""
        half = self.edge_pct / 2.0
        up = np.clip((phase_pct - (self.start_pct - half)) / self.edge_pct, 0.0, 1.0)
        down = np.clip(((self.end_pct + half) - phase_pct) / self.edge_pct, 0.0, 1.0)
        w = (1.0 - np.cos(np.pi * np.minimum(up, down))) / 2.0
        return np.nan_to_num(w, nan=0.0)


def _text(spec: CohortSpec, i: int, entry: dict, key: str, allowed) -> str:
    v = entry.get(key, "")
    if v not in allowed:
        raise ProtocolError(
            f"{spec.path}:spm_windows[{i}].{key}: must be one of {allowed}, got {v!r}"
        )
    return v


def _number(spec: CohortSpec, i: int, entry: dict, key: str, lo: float, hi: float) -> float:
    v = entry.get(key)
    if isinstance(v, bool) or not isinstance(v, int | float) or not lo <= v <= hi:
        raise ProtocolError(
            f"{spec.path}:spm_windows[{i}].{key}: must be a number in [{lo}, {hi}], got {v!r}"
        )
    return float(v)


def load_windows(spec: CohortSpec, tasks, conditions, muscles) -> tuple[Window, ...]:
    """The spec's ``[[spm_windows]]`` (empty when absent); ``ProtocolError`` naming file:key."""
    entries = spec.get("spm_windows", default=[])
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise ProtocolError(f"{spec.path}:spm_windows: must be an array of tables [[spm_windows]]")
    out = []
    for i, e in enumerate(entries):
        quantity = _text(spec, i, e, "quantity", QUANTITIES)
        emg = quantity == "emg"
        start = _number(spec, i, e, "start_pct", 0.0, 100.0)
        end = _number(spec, i, e, "end_pct", start, 100.0)
        edge = _number(spec, i, e, "edge_pct", 1e-6, 100.0)
        if start - edge / 2 < 0 or end + edge / 2 > 100:
            raise ProtocolError(
                f"{spec.path}:spm_windows[{i}]: the edges must lie within the cycle"
            )
        condition = _text(spec, i, e, "condition", tuple(conditions))
        reference = _text(spec, i, e, "reference", tuple(c for c in conditions if c != condition))
        amplitude = _number(spec, i, e, "amplitude", -1e3, 1e3)
        out.append(
            Window(
                task=_text(spec, i, e, "task", tuple(tasks)),
                quantity=quantity,
                axis="" if emg else _text(spec, i, e, "axis", AXES),
                muscle=_text(spec, i, e, "muscle", tuple(muscles)) if emg else "",
                condition=condition,
                reference=reference,
                amplitude=amplitude if emg else amplitude / 1000.0,
                start_pct=start,
                end_pct=end,
                edge_pct=edge,
            )
        )
    return tuple(out)


def cycle_phase_pct(t: np.ndarray, cycle_starts: np.ndarray) -> np.ndarray:
    """(n,) phase (%) of times ``t`` in the cycles bounded by ``cycle_starts`` (R+1,); NaN
    outside them."""
    t = np.asarray(t, float)
    k = np.searchsorted(cycle_starts, t, side="right") - 1
    inside = (k >= 0) & (k < len(cycle_starts) - 1)
    kk = np.clip(k, 0, len(cycle_starts) - 2)
    phase = 100.0 * (t - cycle_starts[kk]) / (cycle_starts[kk + 1] - cycle_starts[kk])
    return np.where(inside, phase, np.nan)


def displacement(windows, target: str, t: np.ndarray, cycle_starts: np.ndarray) -> np.ndarray:
    """(n, 3) windowed displacement (m) of ``target`` (``delta_gh`` or ``delta_trunk``)."""
    out = np.zeros((np.size(t), 3))
    mine = [w for w in windows if w.quantity == target]
    if mine:
        phase = cycle_phase_pct(t, cycle_starts)
        for w in mine:
            out[:, AXES.index(w.axis)] += w.amplitude * w.weight(phase)
    return out


def activation(windows, muscles, t: np.ndarray, cycle_starts: np.ndarray) -> np.ndarray:
    """(n_muscles, n) windowed activation added to the muscles' (fraction of MVC activation)."""
    out = np.zeros((len(muscles), np.size(t)))
    mine = [w for w in windows if w.quantity == "emg"]
    if mine:
        phase = cycle_phase_pct(t, cycle_starts)
        for w in mine:
            out[list(muscles).index(w.muscle)] += w.amplitude * w.weight(phase)
    return out


def truth_rows(windows) -> list[dict]:
    """spm_windows.csv rows: each window with its comparison (EMG windows also as omnibus)."""
    rows = []
    for w in windows:
        unit, amp = (
            ("activation", w.amplitude) if w.quantity == "emg" else ("mm", w.amplitude * 1e3)
        )
        comparisons = [w.comparison, "omnibus"] if w.quantity == "emg" else [w.comparison]
        for c in comparisons:
            rows.append(
                {
                    "task": w.task,
                    "quantity": w.quantity,
                    "axis": w.axis,
                    "muscle": w.muscle,
                    "comparison": c,
                    "condition": w.condition,
                    "start_pct": w.start_pct,
                    "end_pct": w.end_pct,
                    "edge_pct": w.edge_pct,
                    "amplitude": amp,
                    "unit": unit,
                }
            )
    return rows
