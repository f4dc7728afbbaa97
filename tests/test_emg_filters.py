"""EMG chain: filter responses, equality with a plain scipy reference, gaps and settings checks."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d
from scipy.signal import butter, filtfilt, freqz, iirnotch, sosfiltfilt, sosfreqz

from pipeline.core.errors import ProtocolError
from pipeline.kinds import load_protocol
from pipeline.stages.emg_filters import (
    bandpass_sos,
    emg_envelope,
    envelope_window_samples,
    notch_coefficients,
)
from pipeline.stages.emg_settings import EmgSettings, EmgSettingsError

REFERENCE = load_protocol("nesm-gamma")

SETTINGS = REFERENCE.emg  # the reference protocol's [emg] table


def reference_chain(x, fs, window, low=20.0, high=450.0, notch=(50.0,), q=30.0):
    """The chain written directly with scipy, one channel at a time (independent of the package)."""
    sos = butter(2, [low, high], btype="band", output="sos", fs=fs)
    out = np.empty(x.shape)
    for ch in range(x.shape[1]):
        y = sosfiltfilt(sos, x[:, ch].astype(np.float64))
        for f0 in notch:
            b, a = iirnotch(f0, q, fs=fs)
            y = filtfilt(b, a, y)
        out[:, ch] = uniform_filter1d(np.abs(y), size=window, mode="reflect")
    return out


def realistic_emg(fs, duration_s, n_ch=5, seed=0):
    """Band-limited noise modulated by bursts, plus mains, DC offset and a motion artefact, V."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * fs)
    t = np.arange(n) / fs
    sos = butter(4, [30.0, 200.0], btype="band", output="sos", fs=fs)
    carrier = sosfiltfilt(sos, rng.standard_normal((n, n_ch)), axis=0)
    activation = 0.05 + 0.95 * np.clip(np.sin(2 * np.pi * 0.2 * t), 0, None) ** 2
    x = 2e-4 * carrier * activation[:, None]
    x += 3e-5 * np.sin(2 * np.pi * 50.0 * t + 0.3)[:, None]  # mains
    x += 1e-3  # electrode offset
    x += 5e-4 * np.exp(-(((t - duration_s / 2) / 0.05) ** 2))[:, None]  # motion artefact
    return t, x.astype(np.float32)


def test_bandpass_single_pass_minus_3db_points():
    for fs in (1000.0, 2000.0):
        sos = bandpass_sos((20.0, 450.0), 2, fs)
        assert sos.shape == (2, 6)
        f, h = sosfreqz(sos, worN=np.arange(1.0, 0.5 * fs, 0.01), fs=fs)
        db = 20 * np.log10(np.abs(h))
        inside = np.flatnonzero(db >= -3.0103)  # -3 dB = half power
        f_low, f_high = f[inside[0]], f[inside[-1]]
        assert abs(f_low - 20.0) <= 2.0, f_low
        assert abs(f_high - 450.0) <= 2.0, f_high
        # passband gain is unity in the middle
        assert abs(db[np.argmin(np.abs(f - 100.0))]) < 0.05


def test_forward_backward_halves_amplitude_at_cutoffs():
    # Zero-phase filtering squares |H|: the -3 dB single-pass points become -6 dB (gain 0.5).
    fs = 1000.0
    sos = bandpass_sos((20.0, 450.0), 2, fs)
    t = np.arange(int(20 * fs)) / fs
    for f0 in (20.0, 450.0):
        x = np.sin(2 * np.pi * f0 * t)
        y = sosfiltfilt(sos, x)
        mid = slice(len(t) // 4, 3 * len(t) // 4)
        gain = np.sqrt(2 * np.mean(y[mid] ** 2))
        assert gain == pytest.approx(0.5, abs=0.01)


def test_notch_attenuation_and_bandwidth():
    fs = 1000.0
    ((b, a),) = notch_coefficients(50.0, 30.0, 0, fs)
    _, h50 = freqz(b, a, worN=[50.0], fs=fs)
    assert 20 * np.log10(abs(h50[0]) + 1e-300) <= -30.0
    # -3 dB bandwidth is f0 / Q = 1.667 Hz (single pass)
    _, h = freqz(b, a, worN=[50.0 - 50.0 / 60.0, 50.0 + 50.0 / 60.0], fs=fs)
    assert np.allclose(np.abs(h), 1 / np.sqrt(2), atol=0.01)
    # harmonics, each notched
    notches = notch_coefficients(50.0, 30.0, 3, 2000.0)
    assert len(notches) == 4
    for k, (bk, ak) in enumerate(notches, start=1):
        _, hk = freqz(bk, ak, worN=[50.0 * k], fs=2000.0)
        assert 20 * np.log10(abs(hk[0]) + 1e-300) <= -30.0


def test_envelope_window_is_odd_and_centred():
    assert envelope_window_samples(0.1, 1000.0) == 101
    assert envelope_window_samples(0.1, 2000.0) == 201
    assert envelope_window_samples(0.1, 1926.0) == 193  # 192.6 -> nearest odd
    assert envelope_window_samples(0.1, 995.0) == 99  # 99.5 -> 99
    assert envelope_window_samples(0.001, 1000.0) == 1
    # centred: an impulse spreads symmetrically (no half-sample shift)
    w = envelope_window_samples(0.1, 1000.0)
    x = np.zeros(401)
    x[200] = 1.0
    y = uniform_filter1d(x, size=w, mode="reflect")
    nz = np.flatnonzero(y)
    assert nz[0] == 150 and nz[-1] == 250


@pytest.mark.parametrize("fs", [1000.0, 2000.0])
def test_chain_equals_scipy_reference_on_random_signal(fs):
    rng = np.random.default_rng(1)
    n = int(5 * fs)
    x = (1e-4 * rng.standard_normal((n, 5))).astype(np.float32)
    t = np.arange(n) / fs
    out = emg_envelope(t, x, fs, SETTINGS)
    ref = reference_chain(x, fs, window=101 if fs == 1000.0 else 201)
    assert out.envelope.shape == (n, 5)
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9 * np.max(np.abs(ref))
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9
    assert out.valid.all()
    assert out.window_samples == (101 if fs == 1000.0 else 201)


def test_chain_equals_scipy_reference_on_realistic_signal_with_harmonics():
    fs = 1000.0
    t, x = realistic_emg(fs, 8.0)
    out = emg_envelope(t, x, fs, SETTINGS)
    ref = reference_chain(x, fs, window=101)
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9 * np.max(np.abs(ref))
    # with harmonics 100, 150 Hz
    s3 = EmgSettings(**{**SETTINGS.__dict__, "notch_harmonics": 2})
    out3 = emg_envelope(t, x, fs, s3)
    ref3 = reference_chain(x, fs, window=101, notch=(50.0, 100.0, 150.0))
    assert np.max(np.abs(out3.envelope - ref3)) <= 1e-9 * np.max(np.abs(ref3))
    # the chain removes the offset and the mains: the rest envelope is far below the offset
    assert np.nanmin(out.envelope) < 1e-4


def test_one_dimensional_input():
    fs = 1000.0
    t, x = realistic_emg(fs, 3.0, n_ch=1)
    out = emg_envelope(t, x[:, 0], fs, SETTINGS)
    assert out.envelope.shape == (len(t), 1)
    ref = reference_chain(x, fs, window=101)
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9 * np.max(np.abs(ref))


def test_gap_splits_filtering_and_masks_edges():
    fs = 1000.0
    t, x = realistic_emg(fs, 6.0, n_ch=2, seed=3)
    x = x.astype(np.float64)
    # samples 2000..2019 (20 ms) lost: NaN-filled, listed as a gap
    x[2000:2020] = np.nan
    gaps = [[t[2000], t[2019]]]
    out = emg_envelope(t, x, fs, SETTINGS, gaps=gaps)
    assert np.isnan(out.envelope[2000:2020]).all()
    np.testing.assert_array_equal(out.segments.bounds, [[0, 2000], [2020, len(t)]])
    ref_a = reference_chain(x[:2000], fs, 101)
    ref_b = reference_chain(x[2020:], fs, 101)
    assert np.max(np.abs(out.envelope[:2000] - ref_a)) <= 1e-9 * np.max(ref_a)
    assert np.max(np.abs(out.envelope[2020:] - ref_b)) <= 1e-9 * np.max(ref_b)
    # 100 ms either side of the gap invalid; the recording's own ends stay valid
    assert not out.valid[1900:2120].any()
    assert out.valid[:1900].all() and out.valid[2120:].all()
    # nothing leaks across the gap: change the second part, the first is unchanged
    x2 = x.copy()
    x2[2020:] *= 10
    out2 = emg_envelope(t, x2, fs, SETTINGS, gaps=gaps)
    np.testing.assert_array_equal(out2.envelope[:2000], out.envelope[:2000])


def test_time_jump_without_gap_list_breaks_segment():
    fs = 1000.0
    t, x = realistic_emg(fs, 4.0, n_ch=1, seed=4)
    keep = np.r_[0:1500, 1520 : len(t)]  # 20 samples absent, stamps jump
    out = emg_envelope(t[keep], x[keep], fs, SETTINGS)
    np.testing.assert_array_equal(out.segments.bounds, [[0, 1500], [1500, len(keep)]])
    ref_a = reference_chain(x[:1500], fs, 101)
    assert np.max(np.abs(out.envelope[:1500] - ref_a)) <= 1e-9 * np.max(ref_a)
    assert not out.valid[1400:1600].any()


def test_reader_gap_objects_and_valid_flag():
    # Reader convention: the dropped samples are absent; a Gap gives the last sample before and
    # the first after. Here the clock is also continuous across the cut (no jump to detect),
    # so only the gap list can tell the filters to stop.
    fs = 1000.0
    t, x = realistic_emg(fs, 4.0, n_ch=2, seed=6)
    keep = np.r_[0:1500, 1520 : len(t)]
    t_cut = np.arange(len(keep)) / fs  # stamps re-spaced: no jump
    gap = SimpleNamespace(t_start_s=t_cut[1499], t_end_s=t_cut[1500], missing_blocks=1)
    out = emg_envelope(t_cut, x[keep], fs, SETTINGS, gaps=(gap,))
    np.testing.assert_array_equal(out.segments.bounds, [[0, 1500], [1500, len(keep)]])
    ref_b = reference_chain(x[1520:], fs, 101)
    assert np.max(np.abs(out.envelope[1500:] - ref_b)) <= 1e-9 * np.max(ref_b)
    # the per-sample valid flag removes samples like a gap does
    flag = np.ones(len(t), dtype=bool)
    flag[1000:1020] = False
    out = emg_envelope(t, x, fs, SETTINGS, sample_valid=flag)
    np.testing.assert_array_equal(out.segments.bounds, [[0, 1000], [1020, len(t)]])
    assert not out.valid[900:1120].any() and out.valid[:900].all()


def test_too_short_segment_is_invalid():
    fs = 1000.0
    t, x = realistic_emg(fs, 2.0, n_ch=1, seed=5)
    x = x.astype(np.float64)
    x[1000:1010] = np.nan
    x[1020:1030] = np.nan  # leaves a 10-sample island
    out = emg_envelope(t, x, fs, SETTINGS, gaps=[[t[1000], t[1009]], [t[1020], t[1029]]])
    assert np.isnan(out.envelope[1010:1020]).all()
    assert not out.valid[1010:1020].any()


@pytest.mark.parametrize(
    ("changes", "fs", "key"),
    [
        ({"bandpass_hz": (20.0, 450.0)}, 800.0, "bandpass_hz"),  # 450 >= Nyquist 400
        ({"bandpass_hz": (450.0, 20.0)}, 1000.0, "bandpass_hz"),
        ({"bandpass_hz": (100.0, 100.0)}, 1000.0, "bandpass_hz"),
        ({"bandpass_order": 0}, 1000.0, "bandpass_order"),
        ({"envelope_window_s": 0.0005}, 1000.0, "envelope_window_s"),
        ({"notch_harmonics": 9}, 1000.0, "notch_harmonics"),  # 500 Hz = Nyquist
        ({"notch_q": 0.0}, 1000.0, "notch_q"),
        ({"peak_top_fraction": 0.0}, 1000.0, "peak_top_fraction"),
    ],
)
def test_refuses_settings_impossible_for_rate(changes, fs, key):
    bad = EmgSettings(**{**SETTINGS.__dict__, **changes})
    t = np.arange(2000) / fs
    x = np.zeros((2000, 1))
    with pytest.raises(EmgSettingsError) as info:
        emg_envelope(t, x, fs, bad)
    assert key in str(info.value)
    assert isinstance(info.value, ProtocolError) and isinstance(info.value, ValueError)
    if key in ("bandpass_hz", "envelope_window_s", "notch_harmonics") and fs == 800.0:
        assert "800 Hz" in str(info.value)


def test_nyquist_message_names_rate():
    with pytest.raises(ValueError, match=r"bandpass_hz.*Nyquist frequency 400 Hz.*800 Hz"):
        bandpass_sos((20.0, 450.0), 2, 800.0)
    with pytest.raises(ValueError, match=r"envelope_window_s.*1000 Hz"):
        envelope_window_samples(0.0005, 1000.0)
