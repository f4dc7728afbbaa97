"""Signal-quality checks of EMG channels; each returns a list of qc records (dicts).

A record is ``{"stage": "emg", "severity": "info"|"warning"|"error", "code", "message",
"muscle"}``; the study runner adds subject, task and condition and writes it to qc.csv. An
``error`` record on a channel means that muscle is excluded for that trial only.

Checks: detached electrode (near-zero RMS of the filtered signal), saturation (runs at the ADC
limit in the raw signal), mains contamination before and after the notch (Welch power near the
mains frequency over power in the EMG band), dropped blocks (the reader's gap list), and task peaks
far above MVC (the normalisation may be unreliable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.fft import rfft, rfftfreq
from scipy.signal import get_window

from pipeline.config.keys import about
from pipeline.stages.emg_segments import as_gap_array, true_runs

SEVERITIES = ("info", "warning", "error")


@dataclass(frozen=True)
class EmgQcSettings:
    """Thresholds of the EMG checks (protocol ``[emg_qc]``; no defaults in code). Each field's
    meaning and unit are in its metadata (docs/protocol.md)."""

    min_rms_v: float = field(
        metadata=about("band-passed RMS below this: detached or dead electrode", "V")
    )
    saturation_level: float = field(
        metadata=about("|x| at or above this fraction of adc_limit_v counts as clipped")
    )
    saturation_min_run: int = field(
        metadata=about("consecutive clipped samples that make a run", "", 1, 10_000)
    )
    saturation_error_fraction: float = field(
        metadata=about("more samples in runs than this fraction: channel unusable")
    )
    mains_half_width_hz: float = field(
        metadata=about("half width of the band around the mains frequency", "Hz")
    )
    mains_ratio_limit: float = field(
        metadata=about("mains-band / EMG-band power above this is reported")
    )
    welch_segment_s: float = field(metadata=about("Welch segment length (1 s: 1 Hz bins)", "s"))
    dropped_error_fraction: float = field(
        metadata=about("more of the trial lost in gaps than this fraction: EMG unusable")
    )
    peak_warn_pct: float = field(metadata=about("task peak above this gets a warning", "% MVC"))


def qc_record(severity: str, code: str, message: str, muscle: str | None) -> dict:
    """Build one qc record of the EMG stage (``muscle`` None or "" for a whole-trial record)."""
    if severity not in SEVERITIES:
        raise ValueError(f"qc severity must be one of {SEVERITIES}: {severity!r}")
    return {
        "stage": "emg",
        "severity": severity,
        "code": code,
        "message": message,
        "muscle": muscle or "",
    }


def is_usable(records) -> bool:
    """True when none of the records is an ``error``."""
    return not any(r["severity"] == "error" for r in records)


def check_detached(
    raw: np.ndarray, filtered: np.ndarray, valid: np.ndarray, muscle: str, min_rms_v: float
) -> list:
    """Flat or near-zero channel: RMS of the band-passed signal over valid samples < ``min_rms_v``.

    Args:
        raw: ``(n,)`` recorded signal, V ("flat" when it is constant).
        filtered: ``(n,)`` band-passed (and notched) signal, V.
        valid: ``(n,) bool`` usable samples.
    """
    valid = np.asarray(valid, dtype=bool) & np.isfinite(filtered)
    x = np.asarray(filtered, dtype=float)[valid]
    if x.size == 0:
        return [qc_record("error", "emg-no-data", "no valid samples in this channel", muscle)]
    rms = float(np.sqrt(np.mean(x * x)))
    if rms < min_rms_v:
        kind = "flat" if np.ptp(np.asarray(raw)[valid]) == 0 else "near-zero"
        return [
            qc_record(
                "error",
                "emg-detached",
                f"{kind} signal: RMS {rms:.3g} V < {min_rms_v:.3g} V (electrode detached?)",
                muscle,
            )
        ]
    return []


def saturated_fraction(
    raw: np.ndarray, valid: np.ndarray, limit_v: float, level: float, min_run: int
) -> tuple[float, int]:
    """Fraction of valid samples in runs of ``|raw| >= level*limit_v`` at least ``min_run`` long.

    Returns:
        (fraction, number of runs).
    """
    raw = np.asarray(raw, dtype=float)
    valid = np.asarray(valid, dtype=bool)
    clipped = (np.abs(raw) >= level * limit_v) & valid
    runs = true_runs(clipped)
    runs = runs[(runs[:, 1] - runs[:, 0]) >= min_run]
    n_valid = int(valid.sum())
    if n_valid == 0:
        return 0.0, 0
    return float((runs[:, 1] - runs[:, 0]).sum()) / n_valid, len(runs)


def check_saturation(
    raw: np.ndarray,
    valid: np.ndarray,
    muscle: str,
    limit_v: float,
    settings: EmgQcSettings,
) -> list:
    """Runs at the ADC limit (raw signal, V): a warning, or an error above the error fraction."""
    frac, n_runs = saturated_fraction(
        raw, valid, limit_v, settings.saturation_level, settings.saturation_min_run
    )
    if n_runs == 0:
        return []
    severity = "error" if frac > settings.saturation_error_fraction else "warning"
    return [
        qc_record(
            severity,
            "emg-saturation",
            f"{n_runs} runs at the ADC limit ±{limit_v:g} V, {100 * frac:.2f} % of samples",
            muscle,
        )
    ]


@lru_cache(maxsize=8)
def _hann(nper: int) -> np.ndarray:
    """scipy.signal.welch's window of ``nper`` samples: the periodic Hann window, read-only."""
    w = get_window("hann", nper)
    w.flags.writeable = False
    return w


#: Bytes of segments transformed at a time: a block and its spectrum stay in the CPU's cache
#: (the whole minute at once, 1 MB each, took 2.5 times as long).
WELCH_BLOCK_BYTES = 1 << 18


def welch_density(x: np.ndarray, rate_hz: float, nper: int) -> np.ndarray:
    """``scipy.signal.welch(x, fs=rate_hz, nperseg=nper)[1]``: the same estimate, V²/Hz.

    Hann window, 50 % overlap, each segment's mean removed, one-sided density, mean over the
    segments; the bins are ``numpy.fft.rfftfreq(nper, 1 / rate_hz)``. welch reaches its FFTs
    through its general short-time-FFT machinery (7 ms for a minute at 1 kHz here); the
    segments as one strided view, transformed a cache-sized block at a time by one batched
    real FFT, are the same arithmetic in a tenth to a fifth of that. ``x``: ``(n,)`` float64,
    ``n >= nper``.
    """
    win = _hann(nper)
    segments = sliding_window_view(x, nper)[:: nper - nper // 2]
    rows = max(1, WELCH_BLOCK_BYTES // (8 * nper))
    squares = np.zeros(2 * (nper // 2 + 1))  # re², im² per bin, summed over the segments
    for i in range(0, len(segments), rows):
        block = segments[i : i + rows]
        detrended = block - block.mean(axis=1, keepdims=True)
        detrended *= win
        parts = rfft(detrended, axis=1, overwrite_x=True).view(np.float64)  # re, im, ...
        squares += np.einsum("ij,ij->j", parts, parts)
    psd = squares[0::2] + squares[1::2]
    psd *= 1.0 / (len(segments) * rate_hz * float(win @ win))
    psd[1 : None if nper % 2 else -1] *= 2.0  # one-sided: all but DC (and Nyquist, n even)
    return psd


def band_power_ratio(
    x: np.ndarray,
    valid: np.ndarray,
    rate_hz: float,
    mains_hz: float,
    half_width_hz: float,
    band_hz,
    segment_s: float,
) -> float:
    """Welch power in ``mains_hz ± half_width_hz`` over power in ``band_hz``, valid runs only.

    Each contiguous run of valid samples at least one Welch segment long is analysed separately
    (no segment spans a gap); the spectra are averaged weighted by run length. NaN if no run is
    long enough.

    Args:
        x: ``(n,)`` signal, V. valid: ``(n,) bool``. rate_hz: Hz. band_hz: (low, high), Hz.
        segment_s: Welch segment length, s (Hann window, 50 % overlap; ``welch_density``).
    """
    x = np.asarray(x, dtype=float)
    nper = int(round(segment_s * rate_hz))
    psd_sum, weight = None, 0
    usable = np.asarray(valid, dtype=bool) & np.isfinite(x)
    for a, b in [(0, x.size)] if usable.all() else true_runs(usable):
        if b - a < nper:
            continue
        p = welch_density(x[a:b], rate_hz, nper)
        psd_sum = p * (b - a) if psd_sum is None else psd_sum + p * (b - a)
        weight += b - a
    if psd_sum is None:
        return float("nan")
    psd = psd_sum / weight
    f = rfftfreq(nper, 1.0 / rate_hz)
    in_mains = np.abs(f - mains_hz) <= half_width_hz
    in_band = (f >= band_hz[0]) & (f <= band_hz[1])
    total = psd[in_band].sum()
    return float(psd[in_mains].sum() / total) if total > 0 else float("nan")


def check_mains(
    raw: np.ndarray,
    filtered: np.ndarray,
    valid: np.ndarray,
    rate_hz: float,
    muscle: str,
    mains_hz: float,
    band_hz,
    settings: EmgQcSettings,
) -> list:
    """Mains contamination before the notch (``info``) and left after it (``warning``).

    ``raw`` is the recorded signal, ``filtered`` the band-passed and notched one (both ``(n,)``, V).
    """
    args = (valid, rate_hz, mains_hz, settings.mains_half_width_hz, band_hz)
    before = band_power_ratio(raw, *args, settings.welch_segment_s)
    after = band_power_ratio(filtered, *args, settings.welch_segment_s)
    limit = settings.mains_ratio_limit
    out = []
    if before > limit:
        out.append(
            qc_record(
                "info",
                "emg-mains",
                f"{mains_hz:g} Hz band holds {100 * before:.1f} % of the EMG-band power "
                f"before the notch ({100 * after:.1f} % after)",
                muscle,
            )
        )
    if after > limit:
        out.append(
            qc_record(
                "warning",
                "emg-mains-residual",
                f"{mains_hz:g} Hz band still holds {100 * after:.1f} % of the EMG-band power "
                "after the notch (mains frequency off nominal?)",
                muscle,
            )
        )
    return out


def check_gaps(gaps, duration_s: float, settings: EmgQcSettings) -> list:
    """Dropped blocks of a trial from the reader's gap list.

    Args:
        gaps: reader ``Gap`` objects (with ``missing_blocks``) or ``(k, 2)`` [t_start_s,
            t_end_s] intervals, s.
        duration_s: length of the trial, s.

    A warning names the gaps, the blocks missing and the time they span (``t_end_s -
    t_start_s``, which for the reader's convention includes one sample period per gap); above
    ``dropped_error_fraction`` of ``duration_s`` it is an error (the trial's EMG is unusable).
    Whole-trial record: muscle "".
    """
    gaps = list(gaps) if gaps is not None else []
    g = as_gap_array(gaps)
    if len(g) == 0:
        return []
    blocks = sum(getattr(x, "missing_blocks", 0) for x in gaps)
    lost = float(np.clip(g[:, 1] - g[:, 0], 0.0, None).sum())
    frac = lost / duration_s if duration_s > 0 else 1.0
    severity = "error" if frac > settings.dropped_error_fraction else "warning"
    what = f"{len(g)} gap(s), {blocks} block(s) missing," if blocks else f"{len(g)} gap(s)"
    return [
        qc_record(
            severity,
            "emg-dropped-blocks",
            f"{what} spanning {lost:.3f} s ({100 * frac:.1f} % of the trial)",
            None,
        )
    ]


def check_peak_vs_mvc(peak_pct: float, muscle: str, settings: EmgQcSettings) -> list:
    """Warn when a task peak (% MVC) exceeds ``peak_warn_pct``: the MVC may be too low."""
    if np.isfinite(peak_pct) and peak_pct > settings.peak_warn_pct:
        return [
            qc_record(
                "warning",
                "emg-peak-above-mvc",
                f"task peak {peak_pct:.0f} % MVC > {settings.peak_warn_pct:g} %: "
                "MVC normalisation may be unreliable",
                muscle,
            )
        ]
    return []


def channel_qc(
    raw: np.ndarray,
    filtered: np.ndarray,
    valid: np.ndarray,
    rate_hz: float,
    muscle: str,
    adc_limit_v: float,
    mains_hz: float,
    band_hz,
    settings: EmgQcSettings,
) -> list:
    """All per-channel checks (detached, saturation, mains) of one muscle in one trial."""
    out = check_detached(raw, filtered, valid, muscle, settings.min_rms_v)
    out += check_saturation(raw, valid, muscle, adc_limit_v, settings)
    if not any(r["code"] in ("emg-detached", "emg-no-data") for r in out):
        out += check_mains(raw, filtered, valid, rate_hz, muscle, mains_hz, band_hz, settings)
    return out
