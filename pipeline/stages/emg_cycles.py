"""MVC normalisation, cycle cutting, time normalisation and per-cycle peaks of an EMG envelope.

Seed 000, III-E-3: envelope / MVC (% MVC); mean and SD profiles over the analysed cycles; per
cycle, the peak is the mean of the top 5 % of normalised values; the subject's peak is the mean of
the cycle peaks. Cycle boundaries come from the kinematics as times on the EMG clock (after sync).

Conventions:
- time normalisation: a cycle [t0, t1] is resampled at t0 + j (t1 - t0) / (P - 1), j = 0..P-1, by
  linear interpolation between the envelope's samples (the sample just before t0 and just after
  t1 are used, so the ends are interpolated, not extrapolated);
- top fraction: the peak uses the k = ceil(fraction * n) largest of the cycle's n samples with
  t0 <= t <= t1 (at least 1); the original samples are used, not the resampled points;
- SD across cycles uses ddof = 1 (NaN for a single cycle);
- a cycle that reaches outside the recording or contains an invalid sample (gap, filter edge) is
  excluded with an ``error`` record (qc.csv: error = the trial or cycle was excluded); the
  muscle's other cycles are still analysed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pipeline.core.errors import StageError
from pipeline.stages.emg_qc import qc_record


@dataclass(frozen=True)
class CycleProfiles:
    """One muscle's cycles in one trial, in % MVC.

    Attributes:
        profiles: ``(m, P) float64`` time-normalised cycles that were kept, % MVC.
        peaks: ``(m,) float64`` peak of each kept cycle, % MVC.
        kept: ``(m,) int64`` index of each kept cycle in the boundary list.
        mean: ``(P,) float64`` mean profile across kept cycles (NaN if none), % MVC.
        sd: ``(P,) float64`` SD across kept cycles, ddof = 1 (NaN if fewer than two), % MVC.
        peak: mean of ``peaks`` (the subject's peak for this trial; NaN if none), % MVC.
        qc: records of excluded cycles.
    """

    profiles: np.ndarray
    peaks: np.ndarray
    kept: np.ndarray
    mean: np.ndarray
    sd: np.ndarray
    peak: float
    qc: tuple[dict, ...] = field(default=())


def normalise_to_mvc(envelope: np.ndarray, mvc_v: float) -> np.ndarray:
    """Envelope (V) as % of the muscle's MVC (V): ``envelope / mvc_v * 100``.

    Raises:
        StageError: ``mvc-invalid`` if ``mvc_v`` is not a finite positive voltage.
    """
    if not (np.isfinite(mvc_v) and mvc_v > 0):
        raise StageError(
            "mvc-invalid", f"MVC must be a finite positive voltage, got {float(mvc_v)!r} V"
        )
    return np.asarray(envelope, dtype=float) / mvc_v * 100.0


def top_count(n: int, fraction: float) -> int:
    """Number of values averaged for the peak: ceil(fraction * n), at least 1, at most n.

    A 1e-9 guard keeps float noise (0.05 * 300 = 15.000000000000002) from adding one.
    """
    return min(n, max(1, math.ceil(fraction * n - 1e-9)))


def top_fraction_mean(values: np.ndarray, fraction: float) -> float:
    """Mean of the ``top_count(len(values), fraction)`` largest values (``(n,)`` any unit)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return float("nan")
    k = top_count(v.size, fraction)
    return float(np.mean(np.partition(v, v.size - k)[v.size - k :]))


def time_normalise(
    time_s: np.ndarray, values: np.ndarray, t0: float, t1: float, points: int
) -> np.ndarray:
    """Resample ``values`` at ``points`` equally spaced times from ``t0`` to ``t1`` (both included).

    Args:
        time_s: ``(n,)`` increasing sample times, s, covering [t0, t1].
        values: ``(n,)`` samples.

    Returns:
        ``(points,) float64`` linearly interpolated values.
    """
    grid = t0 + (t1 - t0) * np.linspace(0.0, 1.0, points)
    return np.interp(grid, time_s, values)


def cycle_profiles(
    time_s: np.ndarray,
    pct_mvc: np.ndarray,
    valid: np.ndarray,
    boundaries,
    muscle: str,
    points: int,
    top_fraction: float,
) -> CycleProfiles:
    """Cut a % MVC signal into cycles, time-normalise them and compute their peaks.

    Args:
        time_s: ``(n,) float64`` EMG device time, s.
        pct_mvc: ``(n,) float64`` normalised envelope of one muscle, % MVC.
        valid: ``(n,) bool`` usable samples (from ``EmgEnvelope.valid``).
        boundaries: ``(m, 2)`` [t_start_s, t_end_s] of each cycle on the EMG clock, s.
        muscle: muscle name for qc records.
        points: samples per time-normalised cycle (101).
        top_fraction: fraction of the largest values averaged for a cycle's peak (0.05).

    Returns:
        ``CycleProfiles`` (empty arrays and NaN summaries if no cycle is usable).
    """
    time_s = np.asarray(time_s, dtype=float)
    pct_mvc = np.asarray(pct_mvc, dtype=float)
    usable = np.asarray(valid, dtype=bool) & np.isfinite(pct_mvc)
    bounds = np.asarray(boundaries, dtype=float).reshape(-1, 2)
    n = time_s.size
    profiles, peaks, kept, qc = [], [], [], []
    for k, (t0, t1) in enumerate(bounds):
        if not (np.isfinite(t0) and np.isfinite(t1) and t1 > t0):
            reason = f"bad boundaries [{t0}, {t1}] s"
        elif n == 0 or t0 < time_s[0] or t1 > time_s[-1]:
            reason = f"[{t0:.3f}, {t1:.3f}] s reaches outside the EMG recording"
        else:
            # Samples used for interpolation: one before t0 to one after t1 (when they exist).
            lo = max(int(np.searchsorted(time_s, t0, side="right")) - 1, 0)
            hi = min(int(np.searchsorted(time_s, t1, side="left")) + 1, n)
            if not usable[lo:hi].all():
                reason = f"[{t0:.3f}, {t1:.3f}] s touches a gap or invalid EMG samples"
            else:
                reason = None
        if reason is not None:
            qc.append(
                qc_record(
                    "error", "emg-cycle-excluded", f"cycle {k + 1} excluded: {reason}", muscle
                )
            )
            continue
        t, v = time_s[lo:hi], pct_mvc[lo:hi]
        profiles.append(time_normalise(t, v, t0, t1, points))
        inside = (t >= t0) & (t <= t1)
        peaks.append(top_fraction_mean(v[inside], top_fraction))
        kept.append(k)
    prof = np.asarray(profiles, dtype=float).reshape(-1, points)
    pk = np.asarray(peaks, dtype=float)
    m = len(prof)
    mean = prof.mean(axis=0) if m else np.full(points, np.nan)
    sd = prof.std(axis=0, ddof=1) if m > 1 else np.full(points, np.nan)
    return CycleProfiles(
        profiles=prof,
        peaks=pk,
        kept=np.asarray(kept, dtype=np.int64),
        mean=mean,
        sd=sd,
        peak=float(pk.mean()) if m else float("nan"),
        qc=tuple(qc),
    )
