"""Clock synchronisation between device streams (docs/method.md and docs/results-tables.md).

A ``SyncResult`` says ``t_reference = t_target + offset_s`` at the target time ``target_start_s``
(the target stream's first sample), the two clocks drifting apart by ``drift_ppm``:

    t_reference = t_target + offset_s + drift_ppm * 1e-6 * (t_target - target_start_s)

Three methods:

* ``sync_trigger``: the robot's digital-output edges (robot clock) against the rising edges the
  EMG system saw on its digital input (EMG clock). Exact to one EMG sample; with two or more
  edges, offset and drift come from a least-squares line.
* ``sync_abrupt_movement``: one sharp event seen by two devices, e.g. the peak of the tracker's
  upper-arm angular speed against the robot's joint speed or the EMG envelope burst. Both signals
  are resampled onto a fine common grid, smoothed by the same zero-phase kernel (so a 1 kHz and a
  40 Hz signal have comparable bandwidth and the correlation peak is not biased towards the
  sharper one), and cross-correlated; the lag is refined by a parabola through the peak.
* ``sync_common_clock``: streams already on one clock (an XDF import: LabRecorder put every
  stream on the recording host's LSL clock). Offset 0; the quality comes from the residuals of
  the clock-offset measurements that mapping was fitted to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks

from pipeline.core import rotations as rot
from pipeline.core.clock import to_reference_time_s
from pipeline.core.errors import StageError
from pipeline.stages.xcorr import parabolic_vertex


@dataclass(frozen=True)
class SyncResult:
    """Clock mapping of one target stream onto a reference stream.

    offset_s: t_reference - t_target at ``target_start_s`` (s).
    drift_ppm: rate difference of the clocks (1e-6 s per s of target time).
    quality: dimensionless in [0, 1]; trigger: fraction of edges paired; abrupt movement: peak
        normalised cross-correlation; common clock: 1 - clock residual / target sample interval.
    method: ``"trigger"``, ``"abrupt-movement"`` or ``"common-clock"``.
    target_start_s: target device time at which ``offset_s`` holds (its first sample).
    residual_s: RMS residual of the edge fit (trigger), of the clock-offset fits (common clock)
        or 0 (abrupt movement) (s).
    n_events: edges paired (trigger) or 1 (abrupt movement).
    peak_ratio: main over second correlation peak (abrupt movement; inf if no second peak).
    """

    offset_s: float
    drift_ppm: float
    quality: float
    method: str
    target_start_s: float = 0.0
    residual_s: float = 0.0
    n_events: int = 1
    peak_ratio: float = float("inf")


def to_reference_time(result: SyncResult, t_target) -> np.ndarray:
    """Map target device times (s, any shape) to reference device times (s)."""
    return to_reference_time_s(t_target, result.offset_s, result.drift_ppm, result.target_start_s)


# --------------------------------------------------------------------------------------------
# Trigger


def rising_edges(time_s, level, threshold: float) -> np.ndarray:
    """Times (s) of the rising edges of a sampled 0/1 stream ``level (n,)``: a sample at or above
    ``threshold`` is high.

    The true edge lies between the last low and the first high sample; the midpoint of the two
    sample times is returned, so the error is at most half a sample interval.
    """
    t = np.asarray(time_s, dtype=np.float64)
    high = np.asarray(level, dtype=np.float64) >= threshold
    idx = np.flatnonzero(~high[:-1] & high[1:]) + 1
    return 0.5 * (t[idx - 1] + t[idx])


def _pair_edges(ref: np.ndarray, tgt: np.ndarray, tol_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i_ref, i_tgt) of the edge sequences related by one common offset.

    Equal counts pair in order. Otherwise every difference ``ref[i] - tgt[j]`` is a candidate
    offset; the one pairing most edges (then the smallest spread) wins, and a tie between two
    different offsets means the pairing is ambiguous (e.g. a perfectly periodic trigger).
    """
    if len(ref) == len(tgt):
        d = ref - tgt
        # in-order pairing holds if the offsets lie on one line (offset + drift) within tol
        fit = np.polyval(np.polyfit(tgt, d, 1), tgt) if len(d) >= 2 else d
        if np.max(np.abs(d - fit)) <= tol_s:
            return np.arange(len(ref)), np.arange(len(tgt))
    best: list[tuple[int, float, float, np.ndarray, np.ndarray]] = []
    for cand in np.unique(np.round((ref[:, None] - tgt[None, :]).ravel(), 9)):
        diff = np.abs(ref[:, None] - tgt[None, :] - cand)
        i_r, i_t = np.nonzero(diff <= tol_s)
        if len(np.unique(i_r)) != len(i_r) or len(np.unique(i_t)) != len(i_t):
            continue
        spread = float(np.std(ref[i_r] - tgt[i_t]))
        best.append((len(i_r), spread, float(cand), i_r, i_t))
    best.sort(key=lambda b: (-b[0], b[1]))
    if len(best) > 1 and best[1][0] == best[0][0] and abs(best[1][2] - best[0][2]) > tol_s:
        raise StageError(
            "sync-event-ambiguous",
            f"trigger edges pair equally well ({best[0][0]} edges) at offsets "
            f"{best[0][2]:.6f} s and {best[1][2]:.6f} s; {len(ref)} robot edges, "
            f"{len(tgt)} EMG edges",
        )
    return best[0][3], best[0][4]


def sync_trigger(
    reference_edges_s,
    target_time_s,
    target_level,
    *,
    threshold: float,
    pair_tolerance_s: float,
    fit_drift: bool = True,
) -> SyncResult:
    """Offset (and drift) of the EMG clock (target) against the robot clock (reference).

    reference_edges_s: ``(k,)`` device times (s, robot clock) of the robot's rising trigger edges.
    target_time_s, target_level: ``(n,)`` EMG digital-input sample times (s) and 0/1 levels.
    threshold: level at or above which a digital-input sample is high.
    pair_tolerance_s: how far an edge pair may stray from a common offset (s); covers one sample
        plus the drift accumulated over the trial.
    fit_drift: fit ``drift_ppm`` when at least two edges pair (else 0).

    Raises ``StageError("sync-event-missing")`` if either side has no edge,
    ``StageError("sync-event-ambiguous")`` if the edges pair equally well at two offsets.
    """
    ref = np.sort(np.asarray(reference_edges_s, dtype=np.float64))
    t = np.asarray(target_time_s, dtype=np.float64)
    tgt = rising_edges(t, target_level, threshold)
    if len(ref) == 0 or len(tgt) == 0:
        raise StageError(
            "sync-event-missing",
            f"trigger sync needs edges on both sides: {len(ref)} robot trigger edges, "
            f"{len(tgt)} rising edges in the EMG digital input",
        )
    i_r, i_t = _pair_edges(ref, tgt, pair_tolerance_s)
    r, e = ref[i_r], tgt[i_t]
    t0 = float(t[0])
    if fit_drift and len(r) >= 2 and np.ptp(e) > 0:
        # r - e = offset + slope * (e - t0): linear least squares
        A = np.column_stack([np.ones_like(e), e - t0])
        (offset, slope), *_ = np.linalg.lstsq(A, r - e, rcond=None)
    else:
        offset, slope = float(np.mean(r - e)), 0.0
    resid = (r - e) - (offset + slope * (e - t0))
    return SyncResult(
        offset_s=float(offset),
        drift_ppm=float(slope * 1e6),
        quality=len(r) / max(len(ref), len(tgt)),
        method="trigger",
        target_start_s=t0,
        residual_s=float(np.sqrt(np.mean(resid**2))),
        n_events=len(r),
    )


# --------------------------------------------------------------------------------------------
# Event signals


def angular_speed(time_s, quaternion, valid=None) -> np.ndarray:
    """Angular speed (rad/s, ``(n,)``) of an orientation stream ``quaternion (n, 4)``.

    Central difference of the rotation between the neighbours, ``angle(q[k-1]^-1 q[k+1]) /
    (t[k+1] - t[k-1])``, one-sided at the ends; it is centred on each sample, so it adds no lag.
    Samples with ``valid`` False are NaN and are skipped by their neighbours' differences.
    """
    t = np.asarray(time_s, dtype=np.float64)
    q = np.asarray(quaternion, dtype=np.float64)
    ok = np.ones(len(t), bool) if valid is None else np.asarray(valid, bool).copy()
    ok &= np.all(np.isfinite(q), axis=1)
    out = np.full(len(t), np.nan)
    idx = np.flatnonzero(ok)
    if len(idx) < 2:
        return out
    tv, qv = t[idx], q[idx]
    lo = np.r_[0, np.arange(len(idx) - 2), len(idx) - 2]
    hi = np.r_[1, np.arange(2, len(idx)), len(idx) - 1]
    out[idx] = rot.relative_angle(qv[lo], qv[hi]) / (tv[hi] - tv[lo])
    return out


def joint_speed(time_s, joints) -> np.ndarray:
    """Euclidean norm (rad/s, ``(n,)``) of the time derivatives of joint angles ``(n, j)`` (rad)."""
    t = np.asarray(time_s, dtype=np.float64)
    j = np.asarray(joints, dtype=np.float64).reshape(len(t), -1)
    return np.linalg.norm(np.gradient(j, t, axis=0), axis=1)


# --------------------------------------------------------------------------------------------
# Abrupt movement


@dataclass(frozen=True)
class _Event:
    time_s: float
    height: float
    snr: float
    second_ratio: float


def _resample(t, x, grid, smooth_s, grid_hz):
    ok = np.isfinite(x)
    y = np.interp(grid, t[ok], x[ok])
    return gaussian_filter1d(y, smooth_s * grid_hz, mode="nearest") if smooth_s > 0 else y


def _find_event(name, t, x, search_s, grid_hz, smooth_s, min_snr, ambiguity_ratio, separation_s):
    t = np.asarray(t, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    lo, hi = t[0] + search_s[0], t[0] + search_s[1]
    sel = (t >= lo) & (t <= hi) & np.isfinite(x)
    if sel.sum() < 3:
        raise StageError(
            "sync-event-missing",
            f"{name}: {sel.sum()} usable samples in the search window "
            f"[{search_s[0]:g}, {search_s[1]:g}] s from the stream start",
        )
    grid = np.arange(t[sel][0], t[sel][-1], 1.0 / grid_hz)
    y = _resample(t[sel], x[sel], grid, smooth_s, grid_hz)
    base = float(np.median(y))
    noise = 1.4826 * float(np.median(np.abs(y - base)))
    peaks, _ = find_peaks(y, distance=max(1, int(separation_s * grid_hz)))
    if len(peaks) == 0:
        raise StageError("sync-event-missing", f"{name}: no peak in the search window")
    heights = y[peaks] - base
    order = np.argsort(heights)[::-1]
    main = peaks[order[0]]
    height = float(heights[order[0]])
    snr = height / noise if noise > 0 else (np.inf if height > 0 else 0.0)
    if snr < min_snr:
        raise StageError(
            "sync-event-missing",
            f"{name}: highest peak in the search window is {snr:.1f} robust SDs above the "
            f"median, need {min_snr:g}",
        )
    second = float(heights[order[1]]) / height if len(peaks) > 1 else 0.0
    if second >= ambiguity_ratio:
        raise StageError(
            "sync-event-ambiguous",
            f"{name}: two peaks of similar height at {grid[main] - t[0]:.3f} s and "
            f"{grid[peaks[order[1]]] - t[0]:.3f} s from the stream start "
            f"(ratio {second:.2f}, limit {ambiguity_ratio:g})",
        )
    return _Event(float(grid[main]), height, float(snr), second)


#: Lags correlated at a time: 32 windows of a 1-s window at 1 kHz (512 kB) stay in the cache.
_LAG_ROWS = 32


def _window_correlations(a: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``mean(a * (b - mean(b))) / std(b)`` (0 where ``std(b)`` is 0) of every window ``b`` of
    ``y`` as long as ``a``, the last window first: ``(len(y) - len(a) + 1,)``.

    Row by row, the means, SDs and products reduce along the contiguous axis, the same
    pairwise sums as one window at a time (bit for bit), without a Python loop over the lags
    (a 1-s window, 501 lags: 15 -> 4 ms).
    """
    windows = sliding_window_view(y, len(a))[::-1]
    out = np.empty(len(windows))
    for i in range(0, len(windows), _LAG_ROWS):
        b = windows[i : i + _LAG_ROWS]
        sd = b.std(axis=1)
        products = (a * (b - b.mean(axis=1, keepdims=True))).mean(axis=1)
        out[i : i + _LAG_ROWS] = np.where(sd > 0, products / np.where(sd > 0, sd, 1.0), 0.0)
    return out


def sync_abrupt_movement(
    reference_time_s,
    reference_signal,
    target_time_s,
    target_signal,
    *,
    search_s: tuple[float, float],
    grid_hz: float,
    smooth_s: float,
    window_s: float,
    max_lag_s: float,
    delay_s: float,
    min_snr: float,
    ambiguity_ratio: float,
    separation_s: float,
    min_correlation: float,
) -> SyncResult:
    """Offset of a target clock from one abrupt event seen in two event signals.

    reference_time_s, reference_signal: ``(n,)`` reference device times (s) and an event signal
        (robot joint speed rad/s at 100 Hz, or an EMG envelope at 1 kHz); NaN = missing.
    target_time_s, target_signal: ``(m,)`` target times (s) and event signal (tracker UA angular
        speed, rad/s, 40 Hz); NaN = missing.
    search_s: (start, end) of the window searched for the event, seconds from each stream's
        first sample.
    grid_hz: rate of the common grid; smooth_s: SD (s) of the Gaussian applied to both signals
        on that grid (about one sample interval of the slower stream).
    window_s: half-width (s) of the correlated segment around the reference event.
    max_lag_s: half-range (s) of lags searched around the coarse (peak-to-peak) offset.
    delay_s: how long the reference signal leads the movement it marks (s), e.g. the
        electromechanical delay when the reference is an EMG envelope; 0 for robot joint speed.
    min_snr: the event peak must stand this many robust SDs (1.4826 MAD) above the median.
    ambiguity_ratio: a second peak at least this fraction of the main one (signal heights above
        the median, or cross-correlation peaks) makes the event ambiguous.
    separation_s: minimal distance between two distinct peaks (s).
    min_correlation: smallest acceptable peak normalised correlation.

    Raises ``StageError("sync-event-missing")`` when no peak passes ``min_snr`` in a window,
    ``StageError("sync-event-ambiguous")`` when two peaks are of similar height or the two
    signals do not correlate well.
    """
    t_r = np.asarray(reference_time_s, dtype=np.float64)
    x_r = np.asarray(reference_signal, dtype=np.float64)
    t_t = np.asarray(target_time_s, dtype=np.float64)
    x_t = np.asarray(target_signal, dtype=np.float64)
    args = (search_s, grid_hz, smooth_s, min_snr, ambiguity_ratio, separation_s)
    ev_r = _find_event("reference", t_r, x_r, *args)
    ev_t = _find_event("target", t_t, x_t, *args)
    coarse = ev_r.time_s - ev_t.time_s

    # Both signals on one grid in reference time; target shifted by the coarse offset.
    step = 1.0 / grid_hz
    n_w = int(round(window_s * grid_hz))
    n_l = int(round(max_lag_s * grid_hz))
    k = np.arange(-(n_w + n_l), n_w + n_l + 1)
    grid = ev_r.time_s + k * step
    y_r = _resample(t_r, x_r, grid, smooth_s, grid_hz)
    y_t = _resample(t_t + coarse, x_t, grid, smooth_s, grid_hz)
    c = n_w + n_l
    a = y_r[c - n_w : c + n_w + 1]
    a = (a - a.mean()) / (a.std() or 1.0)
    lags = np.arange(-n_l, n_l + 1)
    corr = _window_correlations(a, y_t[c - n_w - n_l : c + n_w + n_l + 1])
    i_max = int(np.argmax(corr))
    rho = float(corr[i_max])
    frac = parabolic_vertex(*corr[i_max - 1 : i_max + 2])[0] if 0 < i_max < len(lags) - 1 else 0.0
    lag_s = (lags[i_max] + frac) * step

    others, _ = find_peaks(corr, distance=max(1, int(separation_s * grid_hz)))
    others = others[np.abs(others - i_max) >= separation_s * grid_hz]
    second = float(corr[others].max()) if len(others) else 0.0
    peak_ratio = rho / second if second > 0 else float("inf")
    if rho < min_correlation or (second > 0 and second >= ambiguity_ratio * rho):
        raise StageError(
            "sync-event-ambiguous",
            f"event signals correlate at {rho:.2f} (need {min_correlation:g}); second "
            f"correlation peak {second:.2f} (limit {ambiguity_ratio:g} of the main one)",
        )
    if i_max in (0, len(lags) - 1):
        raise StageError(
            "sync-event-ambiguous",
            f"correlation peaks at the edge of the lag range (+-{max_lag_s:g} s) around the "
            f"peak-to-peak offset {coarse:.3f} s",
        )
    # target event at t_t maps to reference time (reference event + delay)
    offset = coarse + lag_s + delay_s
    return SyncResult(
        offset_s=float(offset),
        drift_ppm=0.0,
        quality=max(0.0, min(1.0, rho)),
        method="abrupt-movement",
        target_start_s=float(t_t[0]),
        residual_s=0.0,
        n_events=1,
        peak_ratio=peak_ratio,
    )


# --------------------------------------------------------------------------------------------
# Common clock


def sync_common_clock(
    reference_residual_s: float, target_residual_s: float, target_time_s, target_rate_hz: float
) -> SyncResult:
    """Mapping of two streams recorded on one clock: offset 0, no drift.

    reference_residual_s, target_residual_s: RMS residual (s) of each stream's clock-offset
        measurements about the mapping that put it on the common clock (an XDF import records
        them as ``clock_offset_residual_s`` of each device).
    target_time_s: ``(n,)`` target sample times (s); target_rate_hz: its nominal rate (Hz).

    The residuals add in quadrature; quality is 1 minus their sum in target sample intervals
    (1: exact; 0: off by a sample or more).
    """
    residual = float(np.hypot(reference_residual_s, target_residual_s))
    t = np.asarray(target_time_s, dtype=np.float64)
    return SyncResult(
        offset_s=0.0,
        drift_ppm=0.0,
        quality=max(0.0, 1.0 - residual * float(target_rate_hz)),
        method="common-clock",
        target_start_s=float(t[0]) if t.size else 0.0,
        residual_s=residual,
        n_events=0,
    )
