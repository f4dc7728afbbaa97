"""Device clocks of a synthetic trial and regular sample times that the recording writer stores
compactly.

The true clock of a trial is the robot's clock (it exists even in trials where the robot is not
recorded). Every other device samples regularly on its own clock, which relates to the
true clock by the sync convention of docs/results-tables.md::

    t_true = t_dev + offset_s + drift_ppm * 1e-6 * (t_dev - t0_dev)

where ``t0_dev`` is the device time of the stream's first sample.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.recording.writer import DEFAULT_BLOCK_S


@dataclass(frozen=True)
class DeviceClock:
    """Affine relation between one device's clock and the true (robot) clock, s."""

    t0_dev: float
    offset_s: float
    drift_ppm: float

    def to_true(self, t_dev):
        t_dev = np.asarray(t_dev, dtype=float)
        return t_dev + self.offset_s + self.drift_ppm * 1e-6 * (t_dev - self.t0_dev)

    def from_true(self, t_true):
        t_true = np.asarray(t_true, dtype=float)
        return self.t0_dev + (t_true - self.t0_dev - self.offset_s) / (1.0 + self.drift_ppm * 1e-6)


ROBOT_CLOCK = DeviceClock(0.0, 0.0, 0.0)


def relation(reference: DeviceClock, target: DeviceClock) -> tuple[float, float]:
    """(offset_s, drift_ppm) with t_reference = t_target + offset_s at the target's first sample."""
    t0 = target.t0_dev
    offset = float(reference.from_true(target.to_true(t0))) - t0
    ratio = (1.0 + target.drift_ppm * 1e-6) / (1.0 + reference.drift_ppm * 1e-6)
    return offset, (ratio - 1.0) * 1e6


def regular_times(t0_s: float, rate_hz: float, n: int, block_s: float = DEFAULT_BLOCK_S):
    """``(n,) float64`` device times t0 + i / rate, computed block by block the way the writer
    rebuilds them (block start + j * period), so no per-sample time has to be stored."""
    period = 1.0 / rate_hz
    block = max(1, round(block_s * rate_hz))
    i = np.arange(n)
    starts = t0_s + (i[::block] * period)
    return np.repeat(starts, block)[:n] + (i % block).astype(np.float64) * period
