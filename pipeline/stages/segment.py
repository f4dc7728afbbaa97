"""Cycle segmentation on the limb angle, time normalisation and across-cycle statistics.

One repetition (there and back) is one cycle; a cycle runs from one rest extreme of theta_lb
to the next (``boundary="min"`` when the rest pose is the smallest angle). The movement peaks
are found with a prominence relative to the angle's range and a minimal distance derived from
the metronome period, the expected number of repetitions must be found exactly, and the last
``n_keep`` cycles are kept (Pan et al. 2023 III-E-2: the last 10 of 12).

The seed paces the tasks with a metronome at 24 bpm. This module takes the repetition period
as an argument; the protocol derives it (``beats_per_repetition * 60 / bpm``). Peak detection
only needs the period to within a factor of about two, since the minimal peak distance is half
of it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import find_peaks

from pipeline.core.errors import StageError


@dataclass(frozen=True)
class Segmentation:
    """Cycle boundaries of one trial (device times of the segmented stream, s).

    boundaries_s: ``(n_keep + 1,)`` boundaries of the kept (last) cycles.
    all_boundaries_s: ``(n_expected + 1,)`` boundaries of every repetition found.
    peak_times_s: ``(n_expected,)`` times of the movement peaks (the far extreme).
    """

    boundaries_s: np.ndarray
    all_boundaries_s: np.ndarray
    peak_times_s: np.ndarray

    @property
    def n_cycles(self) -> int:
        return len(self.boundaries_s) - 1


@dataclass(frozen=True)
class CycleStats:
    """Mean and SD (ddof=1; NaN with a single cycle) across the cycles used.

    mean, sd: ``(n_points,)`` or ``(n_points, k)``; n_used, n_excluded: cycle counts.
    """

    mean: np.ndarray
    sd: np.ndarray
    n_used: int
    n_excluded: int


def repetition_period_s(bpm: float, beats_per_repetition: float) -> float:
    """Repetition period (s) from the metronome rate (beats/min) and beats per repetition."""
    return beats_per_repetition * 60.0 / bpm


def segment_repetitions(
    time_s,
    angle,
    *,
    period_s: float,
    n_expected: int,
    n_keep: int,
    boundary: str,
    prominence_fraction: float,
    start_s: float | None = None,
    stream: str = "limb angle",
) -> Segmentation:
    """Find the repetitions of a limb-angle profile and the boundaries of the last ``n_keep``.

    time_s: ``(n,)`` s, uniformly sampled; angle: ``(n,)`` (any unit; NaN gaps are bridged
        linearly for detection only).
    period_s: expected repetition period (s); peaks closer than half of it are merged.
    n_expected: repetitions the protocol asks for; n_keep: how many of the last to keep.
    boundary: ``"min"`` if cycles start and end at the smallest angle, ``"max"`` otherwise.
    prominence_fraction: a movement peak must have a prominence of at least this fraction of
        the angle's 2nd-98th percentile range.
    start_s: ignore samples before this time (e.g. the sync movement), or None.

    Raises ``StageError("repetition-count")`` if not exactly ``n_expected`` peaks are found.
    """
    if boundary not in ("min", "max"):
        raise ValueError(f"boundary must be 'min' or 'max', got {boundary!r}")
    if not 0 < n_keep <= n_expected:
        raise ValueError(f"n_keep={n_keep} must be in 1..n_expected={n_expected}")
    t = np.asarray(time_s, dtype=np.float64)
    x = np.asarray(angle, dtype=np.float64)
    sel = np.ones(len(t), bool) if start_s is None else t >= start_s
    t, x = t[sel], x[sel]
    ok = np.isfinite(x)
    if ok.sum() < 3:
        raise StageError("repetition-count", f"{stream}: no usable samples to segment")
    x = np.interp(t, t[ok], x[ok])
    y = x if boundary == "min" else -x  # movement peaks are maxima of y
    dt = float(np.median(np.diff(t)))
    rng = float(np.percentile(y, 98) - np.percentile(y, 2))
    distance = max(1, int(0.5 * period_s / dt))
    peaks, _ = find_peaks(y, prominence=prominence_fraction * rng, distance=distance)
    if len(peaks) != n_expected:
        raise StageError(
            "repetition-count",
            f"{stream}: found {len(peaks)} repetitions, expected {n_expected} (peaks at least "
            f"{0.5 * period_s:.2f} s apart with prominence >= {prominence_fraction:g} x range "
            f"{rng:.3g})",
        )
    spacing = float(np.median(np.diff(peaks))) if len(peaks) > 1 else period_s / dt
    reach = max(1, int(0.75 * spacing))
    # noise SD from the second differences, which a smooth movement hardly contributes to
    d2 = np.diff(y, 2)
    noise = 1.4826 * float(np.median(np.abs(d2 - np.median(d2)))) / np.sqrt(6)
    tol = min(0.05 * rng, max(4.0 * noise, 0.005 * rng))
    idx = [_edge_boundary(y, max(0, peaks[0] - reach), peaks[0] + 1, tol, from_end=True)]
    inner = [a + int(np.argmin(y[a : b + 1])) for a, b in zip(peaks[:-1], peaks[1:], strict=True)]
    idx.append(_edge_boundary(y, peaks[-1], min(len(y), peaks[-1] + reach + 1), tol, False))
    half = max(2, int(0.05 * spacing))  # 0.25 s either side at 5 s per repetition
    bounds = np.concatenate(
        [
            [_rest_vertex(t, y, idx[0], peaks[0], noise, rng)],
            [_valley_vertex(t, y, i, half) for i in inner],
            [_rest_vertex(t, y, idx[1], peaks[-1], noise, rng)],
        ]
    )
    return Segmentation(
        boundaries_s=bounds[-(n_keep + 1) :],
        all_boundaries_s=bounds,
        peak_times_s=t[peaks],
    )


def _valley_vertex(t, y, i: int, half: int) -> float:
    """Time (s) of a turning point: the minimum of a cubic fitted to ``y`` within ``half``
    samples of its lowest sample ``i``.

    The lowest sample of a noisy, rounded valley wanders by several samples; a least-squares
    polynomial over the valley's bottom locates it to a fraction of a sample. A cubic rather
    than a parabola, because the way in and the way out of a turning point need not be
    symmetric (each repetition has its own pace). The minimum is kept within the fitted window
    (else the lowest sample is used).
    """
    lo, hi = max(0, i - half), min(len(y), i + half + 1)
    tt = t[lo:hi] - t[i]
    if tt.size < 5:
        return float(t[i])
    c3, c2, c1, _ = np.polyfit(tt, y[lo:hi], 3)
    roots = np.roots([3 * c3, 2 * c2, c1])
    roots = roots[np.isreal(roots)].real
    minima = roots[(6 * c3 * roots + 2 * c2 > 0) & (roots >= tt[0]) & (roots <= tt[-1])]
    if minima.size == 0:
        return float(t[i])
    return float(t[i] + minima[np.argmin(np.abs(minima))])


def _rest_vertex(t, y, i: int, peak: int, noise: float, rng: float) -> float:
    """Time (s) at which the movement reaches (or leaves) the rest before the first / after the
    last repetition; ``i`` is the sample found by ``_edge_boundary``, ``peak`` the nearest peak.

    Near a turning point the angle is quadratic in time, y - c = a (t - t0)^2, with c the rest
    level, so sqrt(y - c) is linear in t and vanishes at t0. Fitting that line to the approach
    (samples between 4 noise SDs and 15 % of the range above the rest) locates t0 without the
    noise-limited search along the flat rest. Falls back to ``t[i]`` with too few samples or
    when the approach is not a clean quadratic (R^2 of the line < 0.98, e.g. tremor).
    """
    after = i > peak  # the rest follows the last repetition
    rest = y[i : i + 20] if after else y[max(0, i - 19) : i + 1]
    c = float(np.median(rest))
    lo, hi = (peak, i + 1) if after else (i, peak + 1)
    tt, yy = t[lo:hi], y[lo:hi] - c
    use = (yy > 4.0 * noise) & (yy < 0.15 * rng)
    if use.sum() < 4:
        return float(t[i])
    x, r = tt[use], np.sqrt(yy[use])
    slope, intercept = np.polyfit(x, r, 1)
    fitted = slope * x + intercept
    r2 = 1.0 - float(np.sum((r - fitted) ** 2)) / max(float(np.sum((r - r.mean()) ** 2)), 1e-300)
    if slope == 0 or (slope < 0) != after or r2 < 0.98:  # not a clean quadratic approach
        return float(t[i])
    t0 = -intercept / slope
    # keep the estimate near the searched sample: a fit that wanders is not trusted
    return float(t0) if abs(t0 - t[i]) <= 0.5 * abs(t[peak] - t[i]) else float(t[i])


def _edge_boundary(y, lo: int, hi: int, tol: float, from_end: bool) -> int:
    """Index of the first/last cycle's outer boundary in ``y[lo:hi]``.

    The subject rests before the first and after the last repetition, so the lowest sample of
    a plateau is a matter of noise. Take instead the local minimum nearest the movement peak
    (the end of the descent) among those within ``tol`` (about four noise SDs) of the window's
    lowest value.
    """
    seg = y[lo:hi]
    left = np.r_[True, seg[1:] <= seg[:-1]]
    right = np.r_[seg[:-1] <= seg[1:], True]
    cand = np.flatnonzero(left & right & (seg <= seg.min() + tol))
    return lo + int(cand[-1] if from_end else cand[0])


def time_normalise(time_s, signal, boundaries_s, n_points: int) -> np.ndarray:
    """Resample each cycle ``[b_i, b_i+1]`` of ``signal`` at ``n_points`` evenly spaced times.

    time_s: ``(n,)`` s; signal: ``(n,)`` or ``(n, k)``; boundaries_s: ``(n_cycles + 1,)`` s in the
    same clock. Returns ``(n_cycles, n_points)`` or ``(n_cycles, n_points, k)``; linear
    interpolation, NaN near missing samples.
    """
    t = np.asarray(time_s, dtype=np.float64)
    s = np.asarray(signal, dtype=np.float64)
    b = np.asarray(boundaries_s, dtype=np.float64)
    if b[0] < t[0] or b[-1] > t[-1]:
        raise ValueError(
            f"cycle boundaries {b[0]:.3f}-{b[-1]:.3f} s exceed the signal {t[0]:.3f}-{t[-1]:.3f} s"
        )
    frac = np.linspace(0.0, 1.0, n_points)
    at = b[:-1, None] + frac[None, :] * np.diff(b)[:, None]  # (n_cycles, n_points)
    if s.ndim == 1:
        return np.interp(at, t, s)
    return np.stack([np.interp(at, t, s[:, j]) for j in range(s.shape[1])], axis=-1)


def cycle_stats(cycles, keep=None, *, what: str = "signal") -> CycleStats:
    """Mean and SD across cycles ``(n_cycles, n_points[, k])``.

    keep: ``(n_cycles,)`` bool of cycles allowed (e.g. not touching a long dropout) or None.
    Cycles with any non-finite value are excluded as well, so NaN never reaches the mean.
    Raises ``StageError("no-valid-cycles")`` if none is left.
    """
    c = np.asarray(cycles, dtype=np.float64)
    use = np.all(np.isfinite(c.reshape(len(c), -1)), axis=1)
    if keep is not None:
        use &= np.asarray(keep, bool)
    n = int(use.sum())
    if n == 0:
        raise StageError("no-valid-cycles", f"{what}: none of {len(c)} cycles is complete")
    mean = c[use].mean(axis=0)
    sd = c[use].std(axis=0, ddof=1) if n > 1 else np.full_like(mean, np.nan)
    return CycleStats(mean=mean, sd=sd, n_used=n, n_excluded=len(c) - n)


def delta_trajectory(mean) -> np.ndarray:
    """Trajectory variation: the mean trajectory minus its first point (``ΔP``), same shape."""
    m = np.asarray(mean, dtype=np.float64)
    return m - m[0]
