"""Time-normalised cycles (epochs) of a signal, with the boundaries they were cut at.

A public view of the segmentation stage's output (``pipeline.stages.segment``): each cycle
``[b_i, b_i+1]`` resampled at ``n_points`` evenly spaced times, as in Pan et al. (IEEE TNSRE
2023) where every repetition is expressed in 0-100 % of its duration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from pipeline.recording.types import Stream
from pipeline.stages.segment import CycleStats, Segmentation, cycle_stats, time_normalise


@dataclass(frozen=True)
class Cycles:
    """Epochs of one signal cut at cycle boundaries.

    boundaries_s: ``(n_cycles + 1,)`` boundaries (s, the clock of the cut signal).
    epochs: ``(n_cycles, n_points, n_channels)`` values at 0..100 % of each cycle.
    channels: ``n_channels`` names, in the column order of ``epochs``.
    keep: ``(n_cycles,)`` bool, False for cycles excluded (e.g. touching a tracker dropout).
    """

    boundaries_s: np.ndarray
    epochs: np.ndarray
    channels: tuple[str, ...]
    keep: np.ndarray

    @classmethod
    def from_signal(
        cls, time_s, signal, boundaries_s, *, n_points: int, channels=None, keep=None
    ) -> Cycles:
        """Cut ``signal`` ``(n,)`` or ``(n, k)`` sampled at ``time_s`` ``(n,)`` (s) at
        ``boundaries_s`` (s, same clock) into ``n_points`` per cycle (the protocol's
        ``movement.cycle_points``). ``channels`` defaults to ``"0"``, ``"1"``, ..."""
        sig = np.asarray(signal, dtype=np.float64)
        sig = sig[:, None] if sig.ndim == 1 else sig
        b = np.asarray(boundaries_s, dtype=np.float64)
        names = tuple(channels) if channels is not None else tuple(map(str, range(sig.shape[1])))
        if len(names) != sig.shape[1]:
            raise ValueError(f"{len(names)} channel names for {sig.shape[1]} signal columns")
        mask = np.ones(len(b) - 1, bool) if keep is None else np.asarray(keep, bool)
        return cls(b, time_normalise(time_s, sig, b, n_points), names, mask)

    @classmethod
    def from_segmentation(cls, segmentation: Segmentation, time_s, signal, **kwargs) -> Cycles:
        """The kept cycles of ``segment_repetitions``' result, cut from ``signal``."""
        return cls.from_signal(time_s, signal, segmentation.boundaries_s, **kwargs)

    @classmethod
    def from_stream(cls, stream: Stream, boundaries_s, **kwargs) -> Cycles:
        """Every channel of ``stream`` cut at ``boundaries_s`` (s, the stream's clock)."""
        return cls.from_signal(
            stream.time_s, stream.data, boundaries_s, channels=stream.channels, **kwargs
        )

    @property
    def n_cycles(self) -> int:
        return int(self.epochs.shape[0])

    @property
    def n_points(self) -> int:
        return int(self.epochs.shape[1])

    def stats(self) -> CycleStats:
        """Mean and SD ``(n_points, n_channels)`` over the kept, complete cycles."""
        return cycle_stats(self.epochs, self.keep)

    def to_dataframe(self) -> pd.DataFrame:
        """Long table: cycle (1-based), point, percent (0-100 %), t_start_s, t_end_s, excluded,
        then one column per channel."""
        n, p = self.n_cycles, self.n_points
        frame = pd.DataFrame(
            {
                "cycle": np.repeat(np.arange(1, n + 1), p),
                "point": np.tile(np.arange(p), n),
                "percent": np.tile(np.linspace(0.0, 100.0, p), n),
                "t_start_s": np.repeat(self.boundaries_s[:-1], p),
                "t_end_s": np.repeat(self.boundaries_s[1:], p),
                "excluded": np.repeat(~self.keep, p),
            }
        )
        values = pd.DataFrame(self.epochs.reshape(n * p, -1), columns=list(self.channels))
        return pd.concat([frame, values], axis=1)
