"""MVC trials: contraction detection (2, 3, 4 contractions) and the MVC value."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import butter, sosfiltfilt

from pipeline.core.errors import StageError
from pipeline.kinds import load_protocol
from pipeline.stages.emg_filters import emg_envelope
from pipeline.stages.emg_mvc import detect_contractions, mvc_from_trial

REFERENCE = load_protocol("nesm-gamma")

FS = 1000.0
EMG = REFERENCE.emg  # the reference protocol's [emg] table
DETECT = REFERENCE.mvc.contraction_settings()


def mvc_trial(amplitudes_v, contraction_s=5.0, rest_s=5.0, seed=0):
    """Raw MVC trial: rest, then (contraction, rest) per amplitude; returns t, x, true intervals."""
    rng = np.random.default_rng(seed)
    n_blocks = len(amplitudes_v)
    duration = rest_s + n_blocks * (contraction_s + rest_s)
    n = int(duration * FS)
    t = np.arange(n) / FS
    sos = butter(4, [30.0, 200.0], btype="band", output="sos", fs=FS)
    carrier = sosfiltfilt(sos, rng.standard_normal(n))
    carrier /= carrier.std()
    gain = np.full(n, 5e-6)  # rest noise, V RMS
    intervals = []
    for k, amp in enumerate(amplitudes_v):
        t0 = rest_s + k * (contraction_s + rest_s)
        on = (t >= t0) & (t < t0 + contraction_s)
        # fatigue-like slow wobble inside the contraction
        gain[on] = amp * (1.0 + 0.1 * np.sin(2 * np.pi * 0.7 * (t[on] - t0)))
        intervals.append((t0, t0 + contraction_s))
    x = gain * carrier + 2e-5 * np.sin(2 * np.pi * 50 * t)
    return t, x, np.array(intervals)


@pytest.mark.parametrize("count", [2, 3, 4])
def test_detects_each_contraction(count):
    amps = [4e-4, 5e-4, 3.5e-4, 4.5e-4][:count]
    t, x, truth = mvc_trial(amps, seed=count)
    env = emg_envelope(t, x, FS, EMG)
    res = mvc_from_trial(t, env.envelope[:, 0], env.valid, FS, "MD", DETECT)
    assert res.intervals_s.shape == (count, 2)
    # boundaries within the envelope's half window (+ a margin) of the truth
    assert np.max(np.abs(res.intervals_s - truth)) < 0.15
    # MVC: global maximum of the envelope over the true contraction intervals (hand computed)
    inside = np.zeros(len(t), dtype=bool)
    for t0, t1 in truth:
        inside |= (t >= t0) & (t < t1)
    assert res.mvc_v == pytest.approx(np.max(env.envelope[inside, 0]), rel=1e-12)
    # the strongest contraction holds the maximum
    strongest = truth[int(np.argmax(amps))]
    in_strongest = (t >= strongest[0]) & (t < strongest[1])
    assert res.mvc_v == np.max(env.envelope[in_strongest, 0])
    codes = [r["code"] for r in res.qc]
    if count == 3:
        assert codes == []
    else:
        assert codes == ["mvc-contraction-count"]
        assert res.qc[0]["severity"] == "warning" and res.qc[0]["muscle"] == "MD"
        assert f"{count} contractions found, 3 expected" in res.qc[0]["message"]


def test_short_contraction_gets_duration_info_and_blip_is_ignored():
    t, x, _ = mvc_trial([4e-4, 4e-4, 4e-4], seed=7)
    # shorten the 3rd contraction to 2 s by silencing its end; add a 0.3 s spike burst at rest
    third = (t >= 27.0) & (t < 30.0)
    x[third] *= 5e-6 / 4e-4
    blip = (t >= 32.0) & (t < 32.3)
    x[blip] *= 50.0
    env = emg_envelope(t, x, FS, EMG)
    res = mvc_from_trial(t, env.envelope[:, 0], env.valid, FS, "TD", DETECT)
    assert len(res.intervals_s) == 3  # the blip is shorter than min_duration_s
    assert [r["code"] for r in res.qc] == ["mvc-contraction-duration"]
    assert "contraction 3 lasts 2.0" in res.qc[0]["message"]


def test_hysteresis_keeps_one_contraction_through_a_dip():
    # synthetic envelope: rest 1, contraction 10 with a dip to 3 (between off and on thresholds)
    env = np.ones(20000)
    env[5000:10000] = 10.0
    env[7000:7400] = 3.0  # off = 1 + 0.15*9 = 2.35 < 3 < on = 3.7
    valid = np.ones_like(env, dtype=bool)
    idx, rest, active = detect_contractions(env, valid, FS, DETECT)
    assert rest == 1.0 and active == 10.0
    np.testing.assert_array_equal(idx, [[5000, 10000]])


def test_contraction_never_spans_a_gap():
    env = np.ones(20000)
    env[5000:12000] = 10.0
    valid = np.ones_like(env, dtype=bool)
    valid[8000:8200] = False  # gap inside: two detections, not merged across it
    idx, _, _ = detect_contractions(env, valid, FS, DETECT)
    np.testing.assert_array_equal(idx, [[5000, 8000], [8200, 12000]])


def test_no_contraction_raises_stage_error():
    # a trial of rest noise only (the subject never contracted): envelope contrast is small
    t, x, _ = mvc_trial([], rest_s=20.0, seed=9)
    env = emg_envelope(t, x, FS, EMG)
    with pytest.raises(StageError) as info:
        mvc_from_trial(t, env.envelope[:, 0], env.valid, FS, "PM", DETECT)
    assert info.value.code == "mvc-no-contraction"
    assert "PM" in str(info.value)
    flat = np.ones(10000)
    with pytest.raises(StageError):
        mvc_from_trial(np.arange(10000) / FS, flat, np.ones(10000, bool), FS, "PM", DETECT)
    with pytest.raises(StageError) as info:
        mvc_from_trial(np.arange(10) / FS, np.ones(10), np.zeros(10, bool), FS, "PM", DETECT)
    assert info.value.code == "mvc-no-data"
