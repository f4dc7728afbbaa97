"""Units as sources state them, and their factors to the recording's units.

One table for every reader of foreign units, importers (``pipeline.importers``) and live devices
(``pipeline.acquisition``) alike, so that a live recording and an import of the same stream
scale it the same way. It imports nothing from the project: any layer may use it.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: Voltage units a source may state for EMG, and the factor to V (the XDF meta-data
#: convention spells them out: "microvolts").
VOLT_SCALE = {
    "V": 1.0,
    "mV": 1e-3,
    "µV": 1e-6,  # micro sign
    "μV": 1e-6,  # Greek mu
    "uV": 1e-6,
    "volt": 1.0,
    "volts": 1.0,
    "millivolt": 1e-3,
    "millivolts": 1e-3,
    "microvolt": 1e-6,
    "microvolts": 1e-6,
}
#: Length units of positions, and the factor to m.
LENGTH_TO_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
_VOLT_SCALE_ANY_CASE = {u.lower(): f for u, f in VOLT_SCALE.items()}


def volt_factor(unit: str, *, any_case: bool = False) -> float | None:
    """Factor from ``unit`` to V, or None when it is not a voltage of ``VOLT_SCALE``.

    ``any_case``: compare without case and surrounding blanks (C3D files write ``mv``, ``VOLT``).
    """
    if any_case:
        return _VOLT_SCALE_ANY_CASE.get(unit.strip().lower())
    return VOLT_SCALE.get(unit)


def not_volts(units: Sequence[str]) -> list[int]:
    """Indices of the units that are not a voltage of ``VOLT_SCALE`` ("" counts as not one)."""
    return [j for j, u in enumerate(units) if u not in VOLT_SCALE]


def volt_factors(units: Sequence[str]) -> np.ndarray:
    """(n,) float64 factor to V of each unit; ValueError naming the first that is not a
    voltage (check with ``not_volts`` first to word the error for the source)."""
    bad = not_volts(units)
    if bad:
        raise ValueError(f"unit {units[bad[0]] or 'not given'!r} is not V, mV or µV")
    return np.array([VOLT_SCALE[u] for u in units], dtype=np.float64)
