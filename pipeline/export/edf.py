"""European Data Format (EDF, Kemp et al., Electroencephalogr. Clin. Neurophysiol. 1992) writer.

EDF stores each signal as 16-bit integers with a linear map from a digital to a physical range,
in data records of fixed duration; header fields are fixed-width ASCII. Only what a continuous
recording needs is written (no EDF+ annotations).

The file holds exactly the samples given: the record length is a divisor of the sample count,
so the last record is never padded, and the physical limits are rounded outward to their
8-character fields, so no sample is clipped.
"""

from __future__ import annotations

import math
from decimal import Decimal

import numpy as np

DIGITAL_MIN, DIGITAL_MAX = -32768, 32767
FIELD = 8  # width of EDF's numeric header fields (characters)


def _field(value, width: int) -> bytes:
    text = str(value)
    if len(text) > width:
        raise ValueError(f"EDF header field {text!r} is longer than {width} characters")
    return text.ljust(width).encode("ascii")


def _number(x: float, outward: int = 0) -> str:
    """``x`` in at most 8 characters: nearest (``outward`` 0), else rounded down (-1) or up (+1).

    The rounding away from the data keeps every sample inside the physical range written.
    """
    for digits in range(FIELD, 0, -1):
        text = f"{x:.{digits}g}"
        if len(text) > FIELD:
            continue
        value = Decimal(text)
        if outward and (float(value) - x) * outward < 0:
            step = Decimal(1).scaleb(value.adjusted() - digits + 1)
            text = f"{float(value + outward * step):.{digits}g}"
            if len(text) > FIELD or (float(text) - x) * outward < 0:
                continue
        return text
    raise ValueError(f"{x!r} does not fit an 8-character EDF field")


def record_layout(n_samples: int, rate_hz: float) -> tuple[int, str] | None:
    """(samples per record, record duration text) that tile ``n_samples`` exactly, or None.

    The largest divisor of ``n_samples`` that spans at most one second and whose duration
    (samples / rate, s) is written in 8 characters such that samples / duration gives the rate
    exactly in floating point (as MNE computes it); None when no divisor does (a rate such as
    2148.1481 Hz), so that the caller refuses the EDF file.
    """
    if n_samples < 1 or not math.isfinite(rate_hz) or rate_hz <= 0:
        return None
    small = [k for k in range(1, math.isqrt(n_samples) + 1) if n_samples % k == 0]
    divisors = sorted({*small, *(n_samples // k for k in small)}, reverse=True)
    for k in divisors:
        if k > max(1.0, rate_hz):
            continue
        try:
            text = _number(k / rate_hz)
        except ValueError:
            continue
        # Readers compute the rate as samples / duration: it must give the rate exactly.
        if k / float(text) == rate_hz:
            return k, text
    return None


def physical_range(x: np.ndarray, limit: tuple[float, float]) -> tuple[float, float]:
    """The physical range of a signal: ``limit`` widened to hold every finite sample of ``x``."""
    lo = min(limit[0], float(np.min(x))) if x.size else limit[0]
    hi = max(limit[1], float(np.max(x))) if x.size else limit[1]
    if hi <= lo:  # a constant signal: any non-empty range holds it
        lo, hi = lo - 1.0, hi + 1.0
    return lo, hi


def edf_bytes(signals: list[dict], rate_hz: float, recording_id: str) -> bytes:
    """The EDF file of ``signals``, all (n,) samples long and sampled at ``rate_hz`` (Hz).

    signals: dicts with ``label``, ``unit`` (physical dimension), ``data`` ((n,) float, the
    physical values, all finite) and ``range`` ((min, max), the physical range mapped to the 16
    bits; widened to hold every sample, then rounded outward to its 8-character field).
    ValueError when the signals differ in length or no record length tiles them exactly.
    """
    n = len(signals[0]["data"])
    if any(len(s["data"]) != n for s in signals):
        raise ValueError("EDF signals of one file must have the same number of samples")
    layout = record_layout(n, rate_hz)
    if layout is None:
        raise ValueError(f"no EDF record length holds {n} samples at {rate_hz} Hz exactly")
    per_record, duration = layout
    n_records = n // per_record
    ns = len(signals)
    limits = []
    for s in signals:
        lo, hi = physical_range(np.asarray(s["data"], dtype=np.float64), s["range"])
        limits.append((_number(lo, -1), _number(hi, +1)))
    header = b"".join(
        [
            _field("0", 8),
            _field("X X X X", 80),
            _field(f"Startdate X X X {recording_id}"[:80], 80),
            _field("01.01.85", 8),  # no recording date kept: EDF+'s anonymised start date
            _field("00.00.00", 8),
            _field(256 * (1 + ns), 8),
            _field("", 44),
            _field(n_records, 8),
            _field(duration, 8),
            _field(ns, 4),
        ]
    )
    header += b"".join(_field(s["label"], 16) for s in signals)
    header += b"".join(_field("", 80) for _ in signals)
    header += b"".join(_field(s["unit"], 8) for s in signals)
    header += b"".join(_field(lo, 8) for lo, _ in limits)
    header += b"".join(_field(hi, 8) for _, hi in limits)
    header += b"".join(_field(DIGITAL_MIN, 8) for _ in signals)
    header += b"".join(_field(DIGITAL_MAX, 8) for _ in signals)
    header += b"".join(_field("", 80) for _ in signals)
    header += b"".join(_field(per_record, 8) for _ in signals)
    header += b"".join(_field("", 32) for _ in signals)
    digital = np.empty((ns, n), dtype="<i2")
    for i, (s, (lo, hi)) in enumerate(zip(signals, limits, strict=True)):
        digital[i] = to_digital(np.asarray(s["data"]), float(lo), float(hi))
    # Record-major: record r holds per_record samples of signal 0, then of signal 1, ...
    records = digital.reshape(ns, n_records, per_record).transpose(1, 0, 2)
    return header + records.tobytes()


def to_digital(x: np.ndarray, phys_min: float, phys_max: float) -> np.ndarray:
    """Physical values to EDF's 16-bit integers over [phys_min, phys_max].

    ValueError when a value lies outside the range (the writer's ranges hold every sample).
    """
    x = np.asarray(x, dtype=np.float64)
    if x.size and not (np.min(x) >= phys_min and np.max(x) <= phys_max):
        raise ValueError(f"EDF sample outside its physical range [{phys_min}, {phys_max}]")
    scale = (DIGITAL_MAX - DIGITAL_MIN) / (phys_max - phys_min)
    d = np.rint((x - phys_min) * scale + DIGITAL_MIN)
    return d.astype("<i2")
