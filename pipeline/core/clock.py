"""Clock mapping: one device's times onto a reference device's clock (the sync.csv convention).

``t_reference = t_target + offset_s + drift_ppm * 1e-6 * (t_target - target_start_s)``: the two
clocks differ by ``offset_s`` at the target time ``target_start_s`` and drift apart by
``drift_ppm``. The sync stage (``pipeline.stages.sync``) estimates the mapping; recordings
(``Stream.to_reference_clock``) and the analyses apply it through this one formula.
"""

from __future__ import annotations

import numpy as np


def to_reference_time_s(
    t_target_s, offset_s: float, drift_ppm: float, target_start_s: float
) -> np.ndarray:
    """Target device times (s, any shape) as reference device times (s, same shape, float64)."""
    t = np.asarray(t_target_s, dtype=np.float64)
    return t + offset_s + drift_ppm * 1e-6 * (t - target_start_s)
