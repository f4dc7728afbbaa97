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
from scipy.signal import get_window, welch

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
def _hann(nper: int, dtype=np.float64) -> np.ndarray:
    """scipy.signal.welch's window of ``nper`` samples: the periodic Hann window, read-only."""
    w = get_window("hann", nper).astype(dtype)
    w.flags.writeable = False
    return w


def _long_runs(x: np.ndarray, valid: np.ndarray, nper: int) -> list:
    """``[start, stop)`` pairs of the runs of valid, finite samples at least ``nper`` long."""
    valid = np.asarray(valid, dtype=bool)
    if valid.all() and np.isfinite(x.sum()):  # no term is NaN or infinite (one pass, no mask)
        runs = [(0, x.size)]
    else:  # a sum that overflowed comes here too, and is decided by the mask
        runs = true_runs(valid & np.isfinite(x)).tolist()
    return [(a, b) for a, b in runs if b - a >= nper]


@lru_cache(maxsize=32)
def _band_masks(rate_hz: float, nper: int, mains_hz: float, half_width_hz: float, band_hz):
    """(in_mains, in_band): ``(nper // 2 + 1,) bool`` masks of the one-sided Welch bins,
    read-only (``band_hz`` a tuple)."""
    f = rfftfreq(nper, 1.0 / rate_hz)
    masks = np.abs(f - mains_hz) <= half_width_hz, (f >= band_hz[0]) & (f <= band_hz[1])
    for m in masks:
        m.flags.writeable = False
    return masks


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
    (no segment spans a gap) by ``scipy.signal.welch``; the spectra are averaged weighted by run
    length. NaN if no run is long enough. This is the reference the mains check falls back to
    (``mains_ratio``); ``fast_band_power_ratio`` is the same estimate at a twentieth of the cost.

    Args:
        x: ``(n,)`` signal, V. valid: ``(n,) bool``. rate_hz: Hz. band_hz: (low, high), Hz.
        segment_s: Welch segment length, s (Hann window, 50 % overlap).
    """
    x = np.asarray(x, dtype=float)
    nper = int(round(segment_s * rate_hz))
    psd_sum, weight = None, 0
    for a, b in _long_runs(x, valid, nper):
        p = welch(x[a:b], fs=rate_hz, nperseg=nper)[1]
        psd_sum = p * (b - a) if psd_sum is None else psd_sum + p * (b - a)
        weight += b - a
    if psd_sum is None:
        return float("nan")
    psd = psd_sum / weight
    in_mains, in_band = _band_masks(rate_hz, nper, mains_hz, half_width_hz, tuple(band_hz))
    total = psd[in_band].sum()
    return float(psd[in_mains].sum() / total) if total > 0 else float("nan")


#: Bytes of windowed segments transformed at a time. A block and its spectrum are reused from
#: the allocator's free lists and stay in the CPU's cache; a minute at 1 kHz in one piece
#: (1 MB in and out, fresh pages on every call) took up to four times as long.
WELCH_BLOCK_BYTES = 1 << 19


def welch_power(x: np.ndarray, runs, nper: int, detrend: bool, dtype=np.float64) -> np.ndarray:
    """Welch's averaged periodogram over ``runs``, per one-sided bin, up to a constant factor.

    Each run's segments (``nper`` samples, hop ``nper - nper // 2``: scipy.signal.welch's 50 %
    overlap) are windowed by the periodic Hann window and transformed, a block of
    ``WELCH_BLOCK_BYTES`` at a time, by one batched real FFT; the run's ``|X[k]|²`` summed over
    its segments is weighted by its length over its segment count, as ``band_power_ratio``
    weights the runs' densities. Left to the caller: the factor common to every bin
    (``1 / (rate_hz * sum(w²) * total length)``) and the one-sided doubling. ``detrend``
    removes each segment's mean first (welch's ``detrend="constant"``); without it only bins 0
    and 1 differ, as the Hann window's own spectrum is zero beyond bin 1 (``w = (1 - cos(2 pi n
    / nper)) / 2``), and a float32 ``x`` is windowed without a float64 copy. ``dtype``: the
    precision of the window, the FFT and the sums within a block; in float32 each run's mean is
    removed first (in float64, which again changes bins 0 and 1 only), so that an electrode
    offset does not widen the bound of ``fast_band_power_ratio``.

    Args:
        x: ``(n,)`` float signal. runs: ``[start, stop)`` index pairs, each ``>= nper`` long.
        nper: segment length, samples.

    Returns:
        ``(nper // 2 + 1,)`` float64.
    """
    win = _hann(nper, dtype)
    step = nper - nper // 2
    rows = max(1, WELCH_BLOCK_BYTES // (8 * nper))
    out = np.zeros(nper // 2 + 1)
    for a, b in runs:
        run = x[a:b]
        if dtype is np.float32:  # the run's mean off first, in float64: the FFT sees less power
            run = np.subtract(run, run.mean(dtype=np.float64), dtype=np.float64).astype(dtype)
        segments = sliding_window_view(run, nper)[::step]
        squares = np.zeros(2 * out.size)  # re², im² per bin, summed over the run's segments
        for i in range(0, len(segments), rows):
            block = segments[i : i + rows]
            if detrend:
                block = block - block.mean(axis=1, keepdims=True, dtype=np.float64)
            windowed = np.multiply(block, win, dtype=dtype, casting="same_kind")
            parts = rfft(windowed, axis=1, overwrite_x=True).view(dtype)  # re, im, ...
            squares += np.einsum("ij,ij->j", parts, parts)
        out += (squares[0::2] + squares[1::2]) * ((b - a) / len(segments))
    return out


#: Relative normwise rounding error of one windowed real FFT of ``nper`` samples is at most
#: ``FFT_ERROR_PER_STAGE * log2(nper) * eps`` (Higham, Accuracy and Stability of Numerical
#: Algorithms, SIAM 2002, section 24.1: about 6 per radix-2 stage; 20 leaves room for
#: pocketfft's mixed radices and the window's product).
FFT_ERROR_PER_STAGE = 20.0


def fast_band_power_ratio(
    x: np.ndarray,
    valid: np.ndarray,
    rate_hz: float,
    mains_hz: float,
    half_width_hz: float,
    band_hz,
    segment_s: float,
    dtype=np.float64,
) -> tuple[float, float]:
    """``band_power_ratio`` from ``welch_power`` (no segment means removed unless a band
    reaches bin 0 or 1), with a bound on how far it can lie from the exact ratio; ``dtype`` is
    ``welch_power``'s (float32: eps 1.2e-7 in the bound instead of 2.2e-16).

    The bound: with ``g`` the FFT's relative error (``FFT_ERROR_PER_STAGE``), ``T`` the power of
    all bins, ``B`` of the EMG band and ``M`` of the mains band (as the FFT saw them, an
    electrode offset included), ``|dB| <= 4 g sqrt(B T) + 2 g² T`` and the same for M (Cauchy-
    Schwarz over the bins and the segments), plus the sums' own rounding; then ``|d ratio| <=
    (|dM| + ratio |dB|) / (B - |dB|)``. An offset a thousand times the signal's RMS gives a
    bound near 1e-10 at 1 kHz.

    Returns:
        (ratio, bound on its error): (NaN, 0) where ``band_power_ratio`` is NaN for want of a run
        or of band bins; an infinite bound where the estimate cannot be trusted (no power in
        the band, or a bound as large as the band's power).
    """
    x = np.asarray(x)
    if x.dtype.kind != "f":
        x = x.astype(float)
    nper = int(round(segment_s * rate_hz))
    runs = _long_runs(x, valid, nper)
    in_mains, in_band = _band_masks(rate_hz, nper, mains_hz, half_width_hz, tuple(band_hz))
    if not runs or not in_band.any():
        return float("nan"), 0.0
    detrend = bool((in_mains | in_band)[:2].any())  # a band reaches bin 0 or 1
    power = welch_power(x, runs, nper, detrend, dtype)
    k = np.arange(power.size)
    power[(k > 0) & (2 * k != nper)] *= 2.0  # one-sided: all but DC (and Nyquist, nper even)
    total, band, mains = power.sum(), power[in_band].sum(), power[in_mains].sum()
    if not band > 0:  # welch's detrended segments may still hold some: let it decide
        return float("nan"), float("inf")
    eps = float(np.finfo(dtype).eps)
    g = (FFT_ERROR_PER_STAGE * np.log2(max(nper, 2)) + 2) * eps  # + the input's cast, window
    n_terms = sum((b - a) // (nper - nper // 2) + 1 for a, b in runs) + power.size
    sums = n_terms * eps  # relative rounding of the sums of squares
    d_band = 4 * g * np.sqrt(band * total) + 2 * g * g * total + sums * band
    d_mains = 4 * g * np.sqrt(mains * total) + 2 * g * g * total + sums * mains
    ratio = mains / band
    if d_band >= band / 2:
        return float(ratio), float("inf")
    return float(ratio), float((d_mains + ratio * d_band) / (band - d_band))


#: Decimals of the percentages the mains rows print.
PERCENT_DECIMALS = 1


def settled(ratio: float, error: float, limit: float, printed: bool = True) -> bool:
    """True when every value within ``4 * error`` of ``ratio`` (the estimate's bound, and thrice
    that for the reference's own rounding: welch transforms the same segments, their means
    removed) is on the same side of ``limit`` and, where the ratio is ``printed``, prints the
    same percentage to ``PERCENT_DECIMALS``; a NaN with a zero bound is settled."""
    if not np.isfinite(ratio):
        return error == 0
    if not np.isfinite(error):
        return False
    margin = 4 * error + 4 * np.finfo(float).eps * abs(ratio)
    if abs(ratio - limit) <= margin:
        return False
    if not printed:
        return True
    scale = 100 * 10**PERCENT_DECIMALS  # the printed digits' last place, as a ratio's units
    rounding_edge = abs((scale * ratio) % 1.0 - 0.5)
    return rounding_edge > scale * margin


def mains_ratio(
    x: np.ndarray, valid: np.ndarray, limit: float, *args, printed: bool, precisions
) -> float:
    """The mains ratio of ``band_power_ratio`` (``args``: rate_hz, mains_hz, half_width_hz,
    band_hz, segment_s) from ``fast_band_power_ratio`` in each of ``precisions`` in turn, the
    first whose bound settles it (``settled``: its side of ``limit``, and its printed percentage
    where it is ``printed`` or above the limit, which prints it); else from
    ``band_power_ratio``."""
    for dtype in precisions:
        ratio, error = fast_band_power_ratio(x, valid, *args, dtype=dtype)
        if settled(ratio, error, limit, printed or bool(ratio > limit)):
            return ratio
    return band_power_ratio(x, valid, *args)


#: Precisions tried for the raw and the filtered ratio. The float32 bound grows as
#: ``sqrt(ratio) + ratio``: after the notch (ratios near 0.003) it settles the printed digit of
#: about 96 % of ratios; before it (0.02 to 0.4) often not, and the float64 FFT then runs too.
RAW_PRECISIONS = (np.float64,)
FILTERED_PRECISIONS = (np.float32, np.float64)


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
    limit = settings.mains_ratio_limit
    args = (rate_hz, mains_hz, settings.mains_half_width_hz, band_hz, settings.welch_segment_s)
    before = mains_ratio(raw, valid, limit, *args, printed=False, precisions=RAW_PRECISIONS)
    after = mains_ratio(
        filtered, valid, limit, *args, printed=bool(before > limit), precisions=FILTERED_PRECISIONS
    )
    d = PERCENT_DECIMALS
    out = []
    if before > limit:
        out.append(
            qc_record(
                "info",
                "emg-mains",
                f"{mains_hz:g} Hz band holds {100 * before:.{d}f} % of the EMG-band power "
                f"before the notch ({100 * after:.{d}f} % after)",
                muscle,
            )
        )
    if after > limit:
        out.append(
            qc_record(
                "warning",
                "emg-mains-residual",
                f"{mains_hz:g} Hz band still holds {100 * after:.{d}f} % of the EMG-band power "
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
