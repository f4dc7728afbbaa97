"""Tracker dropouts: fill the short ones, report the long ones so their cycles are excluded.

A dropout is a run of samples whose ``valid`` flag is False (or whose values are not finite, or
whose quaternion is zero).
Runs of at most ``max_gap_samples`` between two valid samples are filled: positions linearly,
orientations by slerp, both in time. Longer runs, and runs touching either end of the stream
(nothing to interpolate towards), stay NaN and are returned as time intervals; every cycle that
overlaps one is excluded, so NaN never reaches a mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError


@dataclass(frozen=True)
class GapFill:
    """A tracker stream after filling.

    position: ``(n, 3)`` m; quaternion: ``(n, 4)``; NaN inside long gaps.
    valid: ``(n,)`` True where the sample is usable (measured or filled).
    filled: ``(n,)`` True where the sample was interpolated.
    n_filled_gaps, n_filled_samples: short gaps filled and their samples.
    long_gaps_s: ``(k, 2)`` device times (s) of the first and last missing sample of each
        unfilled gap.
    """

    position: np.ndarray
    quaternion: np.ndarray
    valid: np.ndarray
    filled: np.ndarray
    n_filled_gaps: int
    n_filled_samples: int
    long_gaps_s: np.ndarray


def find_runs(missing) -> np.ndarray:
    """``(k, 2)`` half-open index ranges ``[start, stop)`` of the True runs of ``missing (n,)``."""
    m = np.asarray(missing, bool).astype(np.int8)
    d = np.diff(np.r_[0, m, 0])
    return np.column_stack([np.flatnonzero(d == 1), np.flatnonzero(d == -1)])


def fill_gaps(time_s, position, quaternion, valid, *, max_gap_samples: int) -> GapFill:
    """Fill tracker dropouts of at most ``max_gap_samples`` samples.

    time_s ``(n,)`` s; position ``(n, 3)`` m; quaternion ``(n, 4)``; valid ``(n,)`` bool (False =
    flagged missing by the tracker). Values under a False flag are ignored.
    """
    t = np.asarray(time_s, dtype=np.float64)
    p = np.array(position, dtype=np.float64)
    q = np.array(quaternion, dtype=np.float64)
    ok = np.asarray(valid, bool) & np.all(np.isfinite(p), axis=1) & np.all(np.isfinite(q), axis=1)
    ok &= np.linalg.norm(np.where(np.isfinite(q), q, 0.0), axis=1) > 1e-9  # zero: no orientation
    p[~ok] = np.nan
    q[~ok] = np.nan
    filled = np.zeros(len(t), bool)
    long_gaps = []
    ends: list[int] = []  # the valid samples around each short gap, for one slerp of all
    for start, stop in find_runs(~ok):
        inside = 0 < start and stop < len(t)
        if inside and stop - start <= max_gap_samples:
            a, b = start - 1, stop
            frac = (t[start:stop] - t[a]) / (t[b] - t[a])
            p[start:stop] = p[a] + frac[:, None] * (p[b] - p[a])
            filled[start:stop] = True
            ends += [a, b]
        else:
            long_gaps.append((t[start], t[stop - 1]))
    n_gaps = len(ends) // 2
    if n_gaps:
        keys = np.unique(ends)  # between two keys that end gaps, slerp fills that gap's samples
        q[filled] = rot.quat_interp(t[keys], q[keys], t[filled])
    return GapFill(
        position=p,
        quaternion=q,
        valid=ok | filled,
        filled=filled,
        n_filled_gaps=n_gaps,
        n_filled_samples=int(filled.sum()),
        long_gaps_s=np.array(long_gaps, dtype=np.float64).reshape(-1, 2),
    )


@dataclass(frozen=True)
class LinearFill:
    """Samples of a scalar-per-channel stream (robot encoders) after filling.

    values: ``(n, c)``, NaN inside long gaps; n_filled_gaps, n_filled_samples: short gaps
    filled and their samples; long_gaps_s: ``(k, 2)`` device times (s) of the first and last
    missing sample of each unfilled gap.
    """

    values: np.ndarray
    n_filled_gaps: int
    n_filled_samples: int
    long_gaps_s: np.ndarray


def fill_linear(time_s, values, valid, *, max_gap_samples: int) -> LinearFill:
    """Fill dropouts of at most ``max_gap_samples`` linearly in time, as ``fill_gaps`` does.

    time_s ``(n,)`` s; values ``(n, c)``; valid ``(n,)`` bool. A sample is missing when flagged
    or when any of its values is not finite.
    """
    t = np.asarray(time_s, dtype=np.float64)
    v = np.array(values, dtype=np.float64)
    ok = np.asarray(valid, bool) & np.all(np.isfinite(v), axis=1)
    v[~ok] = np.nan
    n_gaps, n_filled, long_gaps = 0, 0, []
    for start, stop in find_runs(~ok):
        if 0 < start and stop < len(t) and stop - start <= max_gap_samples:
            a, b = start - 1, stop
            frac = (t[start:stop] - t[a]) / (t[b] - t[a])
            v[start:stop] = v[a] + frac[:, None] * (v[b] - v[a])
            n_gaps += 1
            n_filled += stop - start
        else:
            long_gaps.append((t[start], t[stop - 1]))
    return LinearFill(v, n_gaps, n_filled, np.array(long_gaps, dtype=np.float64).reshape(-1, 2))


def cycles_touching_gaps(boundaries_s, gaps_s) -> np.ndarray:
    """``(n_cycles,)`` bool: True where cycle ``[b_i, b_i+1]`` overlaps a gap ``[start, end]``.

    boundaries_s: ``(n_cycles + 1,)`` cycle boundary times (s); gaps_s: ``(k, 2)`` times (s) in
    the same clock.
    """
    b = np.asarray(boundaries_s, dtype=np.float64)
    g = np.asarray(gaps_s, dtype=np.float64).reshape(-1, 2)
    lo, hi = b[:-1, None], b[1:, None]
    return np.any((g[None, :, 0] <= hi) & (g[None, :, 1] >= lo), axis=1)


def keep_cycles(boundaries_s, gaps_s, *, min_cycles: int, stream: str = "tracker") -> np.ndarray:
    """Cycles ``(n_cycles,)`` bool to keep: those untouched by a long dropout.

    Raises ``StageError("tracker-dropout")`` if fewer than ``min_cycles`` remain.
    """
    touched = cycles_touching_gaps(boundaries_s, gaps_s)
    keep = ~touched
    if keep.sum() < min_cycles:
        spans = ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in np.asarray(gaps_s).reshape(-1, 2))
        raise StageError(
            "tracker-dropout",
            f"{stream}: {touched.sum()} of {len(keep)} cycles overlap dropouts too long to "
            f"fill ({spans}); {keep.sum()} left, need {min_cycles}",
        )
    return keep
