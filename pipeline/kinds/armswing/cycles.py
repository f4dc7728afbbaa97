"""Steady cycles of the motor angle: the last N full-amplitude cycles of a trial.

Cycles start at the motor's upward zero crossings (linear interpolation between samples). A
cycle is "full" when half its range reaches a fraction of the commanded amplitude; ramp-up and
ramp-down cycles fall short. The arm has settled by the last full cycles, so those are analysed.
"""

from __future__ import annotations

import numpy as np

from pipeline.core.errors import StageError


def upward_crossings(t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Times (s) where x (n,) crosses zero upwards, interpolated linearly; t (n,) s."""
    i = np.flatnonzero((x[:-1] < 0) & (x[1:] >= 0))
    frac = -x[i] / (x[i + 1] - x[i])
    return t[i] + frac * (t[i + 1] - t[i])


def steady_cycles(
    t: np.ndarray, motor: np.ndarray, amplitude: float, fraction: float, n_cycles: int
) -> np.ndarray:
    """Boundaries (n_cycles + 1,) s of the last ``n_cycles`` consecutive full cycles.

    t, motor: (n,) s and angle (any unit, zero at rest); amplitude in the same unit.
    Raises StageError ``too-few-cycles`` when there are fewer.
    """
    b = upward_crossings(t, motor)
    full = []
    for t0, t1 in zip(b[:-1], b[1:], strict=True):
        seg = motor[(t >= t0) & (t <= t1)]
        full.append(seg.size > 2 and 0.5 * (seg.max() - seg.min()) >= fraction * amplitude)
    full = np.asarray(full, dtype=bool)
    # last run of consecutive full cycles
    end = len(full)
    while end > 0 and not full[end - 1]:
        end -= 1
    start = end
    while start > 0 and full[start - 1]:
        start -= 1
    if end - start < n_cycles:
        raise StageError(
            "too-few-cycles",
            f"found {end - start} consecutive full motor cycles, the protocol needs {n_cycles}",
        )
    return b[end - n_cycles : end + 1]
