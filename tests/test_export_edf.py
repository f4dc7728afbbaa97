"""The EDF writer on its own: exact samples, outward physical limits, record layout; MNE reads it.

Small hand-made signals, so these run in the fast suite (the study exports are in
tests/test_export.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from pipeline.export.bids import edf_problem
from pipeline.export.edf import _number, edf_bytes, record_layout, to_digital
from pipeline.recording.types import Gap, Stream


def test_limits_round_outward_in_eight_characters():
    for x in (0.0051234567891, -0.0051234567891, 1.23456789e-6, -98765.4321, 123456789.0):
        lo, hi = float(_number(x, -1)), float(_number(x, +1))
        assert lo <= x <= hi and len(_number(x, -1)) <= 8 and len(_number(x, +1)) <= 8
    assert _number(0.005, -1) == _number(0.005, +1) == "0.005"  # exact values stay


def test_record_layout_tiles_the_samples_exactly():
    assert record_layout(57400, 1000.0) == (328, "0.328")  # 820 / 0.82 is not 1000.0 exactly
    assert record_layout(2000, 2000.0) == (2000, "1")
    for n, rate in ((57401, 1000.0), (69597, 1000.0), (158836, 256.0), (4096, 2048.0)):
        per, text = record_layout(n, rate)
        assert n % per == 0 and per / float(text) == rate  # as MNE computes the rate
    assert record_layout(7, 2148.1481) is None  # no exact 8-character duration
    assert record_layout(12345, 2048.0) is None  # k / 2048 needs > 8 characters unless 32 | k


def test_edf_holds_every_sample_and_never_clips():
    x = np.array([-1.0, 0.0, 1.0, 2.0])
    np.testing.assert_array_equal(to_digital(x[:3], -1.0, 1.0), [-32768, 0, 32767])
    with pytest.raises(ValueError, match="outside its physical range"):
        to_digital(x, -1.0, 1.0)
    out = edf_bytes([{"label": "A", "unit": "V", "data": x, "range": (-1.0, 1.0)}], 2.0, "r")
    assert len(out) == 512 + 4 * 2  # header, then exactly the 4 samples: no padded record
    assert out[236:244] == b"2       " and out[244:252] == b"1       "
    assert out[256 + 104 : 256 + 120] == b"-1      2       "  # widened to hold the sample 2.0


def test_mne_reads_the_samples_back_within_half_a_step():
    mne = pytest.importorskip("mne")
    rng = np.random.default_rng(3)
    x = rng.normal(0, 1e-3, 2001)  # a prime-ish count: no 1-s records
    x[17] = 0.0123456789  # above the stated range: the range widens, the sample is kept
    sig = [{"label": "EMG1", "unit": "V", "data": x, "range": (-5e-3, 5e-3)}]
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "x.edf"
        path.write_bytes(edf_bytes(sig, 1000.0, "t"))
        raw = mne.io.read_raw_edf(path, preload=True, verbose="error")
        got = raw.get_data()[0]
    step = (float(_number(x.max(), 1)) - float(_number(-5e-3, -1))) / 65535
    assert got.size == x.size and raw.info["sfreq"] == 1000.0
    assert np.max(np.abs(got - x)) <= step / 2 * (1 + 1e-9)


def _stream(t, **kw) -> Stream:
    n = len(t)
    base = Stream(
        "/emg/raw", "emg", np.asarray(t, float), np.zeros((n, 1), np.float32), ("TD",), ("V",),
        1000.0, np.ones(n, bool), (),
    )  # fmt: skip
    return replace(base, **kw)


def test_what_cannot_go_into_an_edf_exactly():
    t = np.arange(1000) / 1000.0
    assert edf_problem(_stream(t)) == ""
    assert edf_problem(_stream(t + 0.0004)) == ""  # a constant offset is no irregularity
    drift = np.arange(1000) / 999.0  # an imported clock 0.1 % slow: 1 sample off by the end
    assert "not regular at the nominal 1000 Hz" in edf_problem(_stream(drift))
    gap = _stream(t, gaps=(Gap(3, 2, 0.1, 0.15),))
    assert "2 lost block(s)" in edf_problem(gap)
    flagged = _stream(t, valid=np.r_[False, np.ones(999, bool)])
    assert "1 sample(s) flagged missing" in edf_problem(flagged)
