"""Contiguous stretches of an EMG stream: where filters may run without crossing a dropped block.

A dropped block shows up in one or more of these ways, and all are handled:
- the reader's gap list (``pipeline.recording.types.Gap``: ``t_start_s`` is the last sample
  received before the gap, ``t_end_s`` the first after it), or ``(k, 2)`` arrays of the same
  meaning: the gap is the open interval (t_start_s, t_end_s); samples strictly inside it (a
  filled block) are not usable, and a segment always ends at ``t_start_s``;
- a jump of the time stamps (samples simply absent): consecutive samples more than 1.5 sample
  periods apart start a new segment;
- the reader's per-sample ``valid`` flag (False = flagged missing by the device), and samples with
  a non-finite value in any channel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import StageError


@dataclass(frozen=True)
class Segments:
    """Contiguous runs of usable samples.

    Attributes:
        bounds: ``(m, 2) int64`` start (inclusive) and stop (exclusive) sample indices, ascending.
        present: ``(n,) bool``, True where a sample exists (not inside a gap, all channels finite).
        at_gap: ``(m, 2) bool``; column 0 True where the segment's start follows a gap (or
            missing samples), column 1 True where its end precedes one. Boundaries at the
            recording's own first and last samples are False.
    """

    bounds: np.ndarray
    present: np.ndarray
    at_gap: np.ndarray


def true_runs(mask: np.ndarray) -> np.ndarray:
    """``(k, 2) int64`` [start, stop) indices of the runs of True in a ``(n,) bool`` array.

    The changes of value alternate start, stop, start ...; a run at either end adds its edge.
    (Differences of an int64 copy padded with zeros, the former way, cost 0.2-1 ms a minute at
    1 kHz; this is one comparison of the bools.)
    """
    mask = np.asarray(mask, dtype=bool)
    edges = np.flatnonzero(mask[1:] != mask[:-1]) + 1
    if mask.size and mask[0]:
        edges = np.concatenate(([0], edges))
    if mask.size and mask[-1]:
        edges = np.concatenate((edges, [mask.size]))
    return edges.astype(np.int64).reshape(-1, 2)


def as_gap_array(gaps) -> np.ndarray:
    """Gap intervals as ``(k, 2) float64`` [t_start_s, t_end_s] seconds.

    Accepts None, an empty sequence, a ``(k, 2)`` array-like, or objects with ``t_start_s`` and
    ``t_end_s`` attributes (the reader's ``Gap``).
    """
    if gaps is None:
        return np.zeros((0, 2))
    gaps = [(g.t_start_s, g.t_end_s) if hasattr(g, "t_start_s") else g for g in gaps]
    arr = np.asarray(gaps, dtype=float)
    if arr.size == 0:
        return np.zeros((0, 2))
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise StageError(
            "emg-gaps-shape", f"gap list must be (k, 2) [t_start_s, t_end_s], got {arr.shape}"
        )
    return arr


def find_segments(
    time_s: np.ndarray, data: np.ndarray, rate_hz: float, gaps=None, sample_valid=None
) -> Segments:
    """Split a stream into contiguous runs of usable samples.

    Args:
        time_s: ``(n,) float64`` device time of each sample, s, increasing.
        data: ``(n,)`` or ``(n, c)`` samples (any unit); non-finite values mark missing samples.
        rate_hz: nominal sampling rate, Hz.
        gaps: dropped blocks (reader ``Gap`` objects or ``(k, 2)`` [t_start_s, t_end_s]), or None.
        sample_valid: ``(n,) bool`` per-sample flag of the reader (False = missing), or None.

    Returns:
        ``Segments``; a gap at the very start or end simply shortens the usable range.
    """
    time_s = np.asarray(time_s, dtype=float)
    n = time_s.shape[0]
    if data.shape[0] != n:
        raise StageError("emg-shape", f"EMG has {data.shape[0]} samples but {n} time stamps")
    present = np.isfinite(data) if data.ndim == 1 else np.isfinite(data).all(axis=1)
    present &= np.isfinite(time_s)
    if sample_valid is not None:
        present &= np.asarray(sample_valid, dtype=bool)
    # jump[i]: samples i - 1 and i are not contiguous. A jump of the clock breaks contiguity
    # even if the gap list does not mention it.
    jump = np.zeros(n, dtype=bool)
    if n > 1:
        jump[1:] = np.diff(time_s) > 1.5 / rate_hz
    for t0, t1 in as_gap_array(gaps):
        lo = np.searchsorted(time_s, t0, side="right")  # first sample after t_start_s
        hi = np.searchsorted(time_s, t1, side="left")  # first sample at or after t_end_s
        present[lo:hi] = False
        if 0 < lo < n:
            jump[lo] = True
    # Segment starts: present samples whose predecessor is absent or separated by a jump.
    prev_present = np.concatenate(([False], present[:-1]))
    starts = np.flatnonzero(present & (~prev_present | jump))
    next_present = np.concatenate((present[1:], [False]))
    next_jump = np.concatenate((jump[1:], [False]))
    stops = np.flatnonzero(present & (~next_present | next_jump)) + 1
    bounds = np.stack([starts, stops], axis=1).astype(np.int64)
    after_gap = np.stack([bounds[:, 0] > 0, bounds[:, 1] < n], axis=1)
    return Segments(bounds=bounds, present=present, at_gap=after_gap)
