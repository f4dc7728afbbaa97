"""European Data Format (EDF, Kemp et al., Electroencephalogr. Clin. Neurophysiol. 1992) writer.

EDF stores each signal as 16-bit integers with a linear map from a digital to a physical range,
in data records of fixed duration; header fields are fixed-width ASCII. Only what a continuous
recording needs is written (no EDF+ annotations).
"""

from __future__ import annotations

import numpy as np

DIGITAL_MIN, DIGITAL_MAX = -32768, 32767
RECORD_S = 1.0  # duration of one data record (s)


def _field(value, width: int) -> bytes:
    text = str(value)
    if len(text) > width:
        raise ValueError(f"EDF header field {text!r} is longer than {width} characters")
    return text.ljust(width).encode("ascii")


def _number(x: float) -> str:
    """A number in at most 8 characters (EDF's width for physical limits)."""
    for digits in range(8, 0, -1):
        text = f"{x:.{digits}g}"
        if len(text) <= 8:
            return text
    raise ValueError(f"{x!r} does not fit an 8-character EDF field")


def edf_bytes(signals: list[dict], rate_hz: float, recording_id: str) -> bytes:
    """The EDF file of ``signals``, all sampled at ``rate_hz`` (Hz, an integer per record).

    signals: dicts with ``label``, ``unit`` (physical dimension), ``data`` ((n,) float, the
    physical values) and ``range`` ((min, max), the physical range mapped to the 16 bits;
    values outside are clipped).
    """
    per_record = round(rate_hz * RECORD_S)
    if abs(per_record - rate_hz * RECORD_S) > 1e-9:
        raise ValueError(f"EDF needs an integer number of samples per record, rate {rate_hz} Hz")
    n = max(len(s["data"]) for s in signals)
    n_records = max(1, -(-n // per_record))
    ns = len(signals)
    limits = [(_number(s["range"][0]), _number(s["range"][1])) for s in signals]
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
            _field(_number(RECORD_S), 8),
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
    digital = np.zeros((ns, n_records * per_record), dtype="<i2")
    for i, (s, (lo, hi)) in enumerate(zip(signals, limits, strict=True)):
        digital[i, : len(s["data"])] = to_digital(np.asarray(s["data"]), float(lo), float(hi))
    # Record-major: record r holds per_record samples of signal 0, then of signal 1, ...
    records = digital.reshape(ns, n_records, per_record).transpose(1, 0, 2)
    return header + records.tobytes()


def to_digital(x: np.ndarray, phys_min: float, phys_max: float) -> np.ndarray:
    """Physical values to EDF's 16-bit integers over [phys_min, phys_max] (clipped)."""
    scale = (DIGITAL_MAX - DIGITAL_MIN) / (phys_max - phys_min)
    d = np.rint((np.clip(x, phys_min, phys_max) - phys_min) * scale + DIGITAL_MIN)
    return d.astype("<i2")
