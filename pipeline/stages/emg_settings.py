"""Settings of the EMG chain (protocol table ``[emg]``) and their checks against a stream's rate.

The field names match the keys of the protocol's ``[emg]`` table; their values come only from the
protocol file (``pipeline/kinds/shoulder/protocols/nesm-gamma.toml`` has the reference study's, Pan et al. IEEE TNSRE 2023
III-E-3). The protocol loader builds this dataclass; no field has a default in code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from pipeline.config.keys import about
from pipeline.core.errors import ProtocolError


class EmgSettingsError(ProtocolError, ValueError):
    """An ``[emg]`` setting is impossible for a stream's sampling rate (or impossible at all).

    It is a ``ProtocolError`` (the CLI shows it without a traceback) and a ``ValueError`` (the
    convention of scipy-style functions for bad arguments). ``key`` names the ``[emg]`` setting
    and ``rule`` says what is wrong with it, so the protocol loader can report ``file:emg.key``.
    """

    def __init__(self, message: str, key: str = "", rule: str = ""):
        super().__init__(message)
        self.key = key
        self.rule = rule or message


@dataclass(frozen=True)
class EmgSettings:
    """Parameters of the EMG chain: band-pass, notch, rectification, envelope, cycle peaks.

    Each field's meaning and unit are in its metadata (docs/protocol.md). The band edges are the
    single-pass -3 dB points; after forward-backward filtering they are -6 dB points. A band-pass
    of design order N has a 2N-order transfer function (N second-order sections); filtering
    forward and backward squares the magnitude response, so the effective order is 4N (N = 2 in
    the reference study: 4th order per pass, 8th overall). Q = 30 gives a 1.67 Hz single-pass
    -3 dB notch bandwidth at 50 Hz (the paper gives no Q). The envelope window is converted to an
    odd number of samples (``pipeline.stages.emg_filters.envelope_window_samples``). Samples
    near a gap are excluded because forward-backward filters and the moving average are not
    settled there.
    """

    bandpass_hz: tuple[float, float] = field(
        metadata=about("Butterworth band-pass (low, high), zero-lag", "Hz")
    )
    bandpass_order: int = field(
        metadata=about("design order per pass (forward-backward doubles it)", "", 1, 8)
    )
    notch_hz: float = field(metadata=about("mains notch, second order, zero-lag", "Hz"))
    notch_q: float = field(metadata=about("quality factor of the notch: notch_hz / bandwidth"))
    notch_harmonics: int = field(
        metadata=about("extra notches at 2, 3, ... x notch_hz (0: fundamental only)", "", 0, 20)
    )
    envelope_window_s: float = field(metadata=about("centred moving-average window", "s"))
    peak_top_fraction: float = field(
        metadata=about("cycle peak = mean of this top fraction of its % MVC values")
    )
    edge_exclusion_s: float = field(
        metadata=about("samples this close to a dropped block are not used", "s")
    )


def _fail(key: str, value, rule: str, rate_hz: float | None = None) -> EmgSettingsError:
    at = f" for an EMG stream sampled at {rate_hz:g} Hz" if rate_hz is not None else ""
    return EmgSettingsError(f"[emg] {key} = {value!r}: {rule}{at}", key=key, rule=f"{rule}{at}")


def check_rate(rate_hz: float) -> None:
    """Refuse a sampling rate that is not a finite positive number (Hz)."""
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise EmgSettingsError(f"EMG sampling rate {rate_hz!r} Hz must be finite and positive")


def check_bandpass(bandpass_hz, order: int, rate_hz: float) -> tuple[float, float]:
    """Check band edges (Hz) and design order against the rate; return (low_hz, high_hz)."""
    check_rate(rate_hz)
    try:
        low, high = (float(f) for f in bandpass_hz)
    except (TypeError, ValueError):
        rule = "must be two frequencies [low, high] in Hz"
        raise _fail("bandpass_hz", bandpass_hz, rule) from None
    nyquist = rate_hz / 2.0
    if not (math.isfinite(low) and low > 0):
        raise _fail("bandpass_hz", bandpass_hz, "the low edge must be a positive frequency")
    if not low < high:
        raise _fail("bandpass_hz", bandpass_hz, "the low edge must be below the high edge")
    if not high < nyquist:
        raise _fail(
            "bandpass_hz",
            bandpass_hz,
            f"the high edge must be below the Nyquist frequency {nyquist:g} Hz",
            rate_hz,
        )
    if isinstance(order, bool) or not isinstance(order, int) or order < 1:
        raise _fail("bandpass_order", order, "must be a positive integer")
    return low, high


def check_notch(notch_hz: float, q: float, harmonics: int, rate_hz: float) -> tuple[float, ...]:
    """Check the notch settings against the rate; return the notch frequencies (Hz), ascending."""
    check_rate(rate_hz)
    if not (math.isfinite(notch_hz) and notch_hz > 0):
        raise _fail("notch_hz", notch_hz, "must be a positive frequency in Hz")
    if not (math.isfinite(q) and q > 0):
        raise _fail("notch_q", q, "must be a positive quality factor")
    if isinstance(harmonics, bool) or not isinstance(harmonics, int) or harmonics < 0:
        raise _fail("notch_harmonics", harmonics, "must be an integer >= 0")
    freqs = tuple(notch_hz * k for k in range(1, harmonics + 2))
    nyquist = rate_hz / 2.0
    if freqs[-1] >= nyquist:
        key = "notch_hz" if harmonics == 0 else "notch_harmonics"
        value = notch_hz if harmonics == 0 else harmonics
        raise _fail(
            key,
            value,
            f"notch at {freqs[-1]:g} Hz must be below the Nyquist frequency {nyquist:g} Hz",
            rate_hz,
        )
    return freqs


def check_window(window_s: float, rate_hz: float) -> None:
    """Refuse a moving-average window shorter than one sample period (s)."""
    check_rate(rate_hz)
    if not (math.isfinite(window_s) and window_s * rate_hz >= 1.0):
        raise _fail(
            "envelope_window_s",
            window_s,
            f"must span at least one sample ({1.0 / rate_hz:g} s)",
            rate_hz,
        )


def check_settings(settings: EmgSettings, rate_hz: float) -> None:
    """Raise ``EmgSettingsError`` naming the first setting that makes no sense at ``rate_hz``."""
    check_bandpass(settings.bandpass_hz, settings.bandpass_order, rate_hz)
    check_notch(settings.notch_hz, settings.notch_q, settings.notch_harmonics, rate_hz)
    check_window(settings.envelope_window_s, rate_hz)
    if not 0.0 < settings.peak_top_fraction <= 1.0:
        raise _fail("peak_top_fraction", settings.peak_top_fraction, "must be in (0, 1]")
    if not (math.isfinite(settings.edge_exclusion_s) and settings.edge_exclusion_s >= 0):
        raise _fail("edge_exclusion_s", settings.edge_exclusion_s, "must be >= 0 s")
