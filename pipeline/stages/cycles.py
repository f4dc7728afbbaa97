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
        ``movement.cycle_points``). ``channels`` defaults to ``"0"``, ``"1"``, ...

        ValueError naming the argument for boundaries that are not finite and strictly
        increasing, ``n_points`` below 2, or shapes that do not match."""
        t = np.asarray(time_s, dtype=np.float64)
        sig = np.asarray(signal, dtype=np.float64)
        sig = sig[:, None] if sig.ndim == 1 else sig
        if t.ndim != 1 or sig.ndim != 2 or len(sig) != len(t):
            raise ValueError(
                f"signal {sig.shape} must be (n,) or (n, k) for time_s of shape (n,), got "
                f"time_s {t.shape}"
            )
        b = _boundaries(boundaries_s)
        if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer):
            raise TypeError(f"n_points must be an int, not {type(n_points).__name__}")
        if n_points < 2:
            raise ValueError(f"n_points must be at least 2 (0 and 100 %), got {n_points}")
        names = tuple(channels) if channels is not None else tuple(map(str, range(sig.shape[1])))
        if len(names) != sig.shape[1]:
            raise ValueError(f"{len(names)} channel names for {sig.shape[1]} signal columns")
        mask = np.ones(len(b) - 1, bool) if keep is None else np.asarray(keep, bool)
        if mask.shape != (len(b) - 1,):
            raise ValueError(
                f"keep has shape {mask.shape}, expected ({len(b) - 1},): one per cycle"
            )
        return cls(b, time_normalise(t, sig, b, int(n_points)), names, mask)

    @classmethod
    def from_segmentation(cls, segmentation: Segmentation, time_s, signal, **kwargs) -> Cycles:
        """The kept cycles of ``segment_repetitions``' result, cut from ``signal``."""
        return cls.from_signal(time_s, signal, segmentation.boundaries_s, **kwargs)

    @classmethod
    def from_stream(cls, stream: Stream, boundaries_s, **kwargs) -> Cycles:
        """Every channel of ``stream`` cut at ``boundaries_s`` (s, the stream's clock)."""
        if not isinstance(stream, Stream):
            raise TypeError(f"stream must be a Stream, not {type(stream).__name__}")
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


def _boundaries(boundaries_s) -> np.ndarray:
    """``boundaries_s`` as ``(n_cycles + 1,)`` float64; ValueError naming it unless it is
    1-D, finite, strictly increasing and holds at least one cycle."""
    b = np.asarray(boundaries_s, dtype=np.float64)
    if b.ndim != 1 or len(b) < 2:
        raise ValueError(f"boundaries_s must be 1-D with at least 2 values, got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        raise ValueError(f"boundaries_s holds {int(np.sum(~np.isfinite(b)))} non-finite values")
    if np.any(np.diff(b) <= 0):
        i = int(np.argmax(np.diff(b) <= 0))
        raise ValueError(
            f"boundaries_s must be strictly increasing: {float(b[i])} s then {float(b[i + 1])} s"
        )
    return b
