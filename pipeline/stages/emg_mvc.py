"""MVC trials: find the contractions in a muscle's envelope and take its maximum over them.

Seed 000, III-C-2: three 5 s maximal contractions per muscle; the MVC is the global maximum of the
envelope (processed like the task trials) over the three. Detection is a two-threshold
(hysteresis) detector between the envelope's rest level and its contraction level:

- rest level R = ``rest_percentile`` of the valid envelope, contraction level C =
  ``active_percentile`` of it;
- a contraction starts where the envelope rises to R + ``on_fraction`` (C - R) and ends where it
  falls below R + ``off_fraction`` (C - R) (``off_fraction < on_fraction``, so noise around one
  threshold does not chop a contraction into pieces);
- contractions separated by less than ``merge_gap_s`` are joined, then those shorter than
  ``min_duration_s`` are dropped;
- if C is not above ``min_contrast`` times R, there is no contraction at all.
Invalid samples (gaps, filter edges) count as below threshold: a contraction never spans a gap.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.core.errors import StageError
from pipeline.stages.emg_qc import qc_record
from pipeline.stages.emg_segments import true_runs


@dataclass(frozen=True)
class ContractionSettings:
    """Parameters of the contraction detector (protocol ``[mvc]``; no defaults in code).

    Attributes:
        expected_count: contractions the protocol asks for (``[mvc] contractions``).
        expected_duration_s: length of each contraction, s (``[mvc] contraction_s``).
        rest_percentile: percentile of the envelope taken as the rest level (0-100).
        active_percentile: percentile taken as the contraction level (0-100).
        on_fraction: start threshold, fraction of the way from rest to contraction level.
        off_fraction: end threshold (hysteresis), below ``on_fraction``.
        min_duration_s: shorter detections are discarded, s.
        merge_gap_s: detections closer than this are one contraction, s.
        duration_tolerance: a contraction whose length differs from ``expected_duration_s`` by more
            than this fraction gets an ``info`` record.
        min_contrast: the contraction level must be at least this multiple of the rest level,
            otherwise the trial holds no contraction (noise alone has a small contrast).
    """

    expected_count: int
    expected_duration_s: float
    rest_percentile: float
    active_percentile: float
    on_fraction: float
    off_fraction: float
    min_duration_s: float
    merge_gap_s: float
    duration_tolerance: float
    min_contrast: float


@dataclass(frozen=True)
class MvcResult:
    """One muscle's MVC trial.

    Attributes:
        mvc_v: global maximum of the envelope over the detected contractions, V.
        intervals_s: ``(k, 2) float64`` [start, end] time of each contraction, s (device clock).
        indices: ``(k, 2) int64`` [start, stop) sample indices of each contraction.
        rest_v: rest level of the envelope, V; ``active_v``: contraction level, V.
        qc: qc records (dicts) of this trial.
    """

    mvc_v: float
    intervals_s: np.ndarray
    indices: np.ndarray
    rest_v: float
    active_v: float
    qc: tuple[dict, ...] = field(default=())


def hysteresis_runs(x: np.ndarray, on: float, off: float, usable: np.ndarray) -> np.ndarray:
    """Runs where ``x`` rose above ``on`` and has not yet fallen below ``off``.

    A run is a maximal stretch of ``x >= off`` (and usable) that contains at least one sample
    ``>= on``. Returns ``(k, 2) int64`` [start, stop) indices.
    """
    above_off = (x >= off) & usable
    runs = true_runs(above_off)
    if len(runs) == 0:
        return runs.astype(np.int64).reshape(0, 2)
    above_on = np.concatenate(([0], np.cumsum((x >= on) & usable)))
    keep = above_on[runs[:, 1]] - above_on[runs[:, 0]] > 0
    return runs[keep].astype(np.int64)


def detect_contractions(
    envelope: np.ndarray,
    valid: np.ndarray,
    rate_hz: float,
    settings: ContractionSettings,
) -> tuple[np.ndarray, float, float]:
    """Find contractions in one channel's envelope.

    Args:
        envelope: ``(n,) float64`` envelope of the muscle, V.
        valid: ``(n,) bool`` usable samples.
        rate_hz: sampling rate, Hz (converts the duration settings to samples).
        settings: detector parameters.

    Returns:
        (indices, rest_v, active_v): ``(k, 2) int64`` [start, stop) sample indices, the rest and
        contraction levels, V.

    Raises:
        StageError: ``mvc-no-data`` when no valid sample exists.
    """
    envelope = np.asarray(envelope, dtype=float)
    usable = np.asarray(valid, dtype=bool) & np.isfinite(envelope)
    if not usable.any():
        raise StageError("mvc-no-data", "MVC trial has no valid EMG samples")
    rest, active = np.percentile(
        envelope[usable], [settings.rest_percentile, settings.active_percentile]
    )
    if not active > settings.min_contrast * rest:
        return np.zeros((0, 2), dtype=np.int64), float(rest), float(active)
    span = active - rest
    on = rest + settings.on_fraction * span
    off = rest + settings.off_fraction * span
    runs = hysteresis_runs(envelope, on, off, usable)
    if len(runs) > 1:
        # Join detections separated by a short dip (the gap must be usable: never across a gap).
        merged = [runs[0].copy()]
        max_gap = settings.merge_gap_s * rate_hz
        for start, stop in runs[1:]:
            last = merged[-1]
            if start - last[1] <= max_gap and usable[last[1] : start].all():
                last[1] = stop
            else:
                merged.append(np.array([start, stop]))
        runs = np.asarray(merged, dtype=np.int64)
    long_enough = (runs[:, 1] - runs[:, 0]) >= settings.min_duration_s * rate_hz
    return runs[long_enough].reshape(-1, 2), float(rest), float(active)


def mvc_from_trial(
    time_s: np.ndarray,
    envelope: np.ndarray,
    valid: np.ndarray,
    rate_hz: float,
    muscle: str,
    settings: ContractionSettings,
) -> MvcResult:
    """Detect the contractions of an MVC trial and return the muscle's MVC.

    MVC = maximum of the envelope over the samples of all detected contractions. A count other than
    ``settings.expected_count`` gives a ``warning`` record (the MVC is still the maximum over what
    was found); a contraction far from the expected duration gives an ``info`` record.

    Raises:
        StageError: ``mvc-no-contraction`` when nothing is detected (the muscle has no MVC).
    """
    time_s = np.asarray(time_s, dtype=float)
    envelope = np.asarray(envelope, dtype=float)
    idx, rest, active = detect_contractions(envelope, valid, rate_hz, settings)
    if len(idx) == 0:
        raise StageError(
            "mvc-no-contraction",
            f"{muscle}: no contraction found in the MVC trial (rest {rest:.3g} V, "
            f"contraction level {active:.3g} V)",
        )
    qc = []
    if len(idx) != settings.expected_count:
        qc.append(
            qc_record(
                "warning",
                "mvc-contraction-count",
                f"{len(idx)} contractions found, {settings.expected_count} expected; "
                "MVC taken over those found",
                muscle,
            )
        )
    durations = (idx[:, 1] - idx[:, 0]) / rate_hz
    off = np.abs(durations - settings.expected_duration_s) > (
        settings.duration_tolerance * settings.expected_duration_s
    )
    for k in np.flatnonzero(off):
        qc.append(
            qc_record(
                "info",
                "mvc-contraction-duration",
                f"contraction {k + 1} lasts {durations[k]:.2f} s, "
                f"{settings.expected_duration_s:g} s expected",
                muscle,
            )
        )
    mvc = max(float(np.max(envelope[a:b])) for a, b in idx)
    intervals = np.stack([time_s[idx[:, 0]], time_s[idx[:, 1] - 1]], axis=1)
    return MvcResult(
        mvc_v=mvc, intervals_s=intervals, indices=idx, rest_v=rest, active_v=active, qc=tuple(qc)
    )
