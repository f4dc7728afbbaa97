"""The EMG chain, QC and contraction detection on real recordings made by others.

Files live in ``../shared/real-data/emg/`` beside the repository (or ``$EXOCOMPAT_REAL_DATA``);
the tests skip, saying why, when the folder is absent. Their formats are parsed here, not in the
package (the package reads only exocompat recordings).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from scipy.ndimage import uniform_filter1d
from scipy.signal import butter, filtfilt, iirnotch, sosfiltfilt

from pipeline.kinds import load_protocol
from pipeline.stages import emg_qc
from pipeline.stages.emg_filters import emg_envelope
from pipeline.stages.emg_mvc import ContractionSettings, mvc_from_trial
from pipeline.stages.emg_qc import band_power_ratio, channel_qc, is_usable
from tests.test_emg_qc import welch_rows

REFERENCE = load_protocol("nesm-gamma")

REAL = Path(
    os.environ.get("EXOCOMPAT_REAL_DATA")
    or Path(__file__).resolve().parents[2] / "shared" / "real-data"
)
EMG_DIR = REAL / "emg"

SETTINGS = REFERENCE.emg  # the reference protocol's [emg] table
QC = REFERENCE.emg_qc  # its [emg_qc] table
DELSYS_RANGE_V = 0.011  # Trigno input range, ±11 mV


def _need(name: str) -> Path:
    path = EMG_DIR / name
    if not path.is_file():
        pytest.skip(f"real EMG file {path} not found (shared/real-data absent beside the repo)")
    return path


def load_pyomeca(path: Path):
    """Vicon/Delsys export: rows 1-2 device and rate, 3 groups, 4 names, 5 units, then data.

    Returns (rate_hz, names, (n, c) V) of the EMG columns (the 6 leading analog inputs dropped).
    """
    lines = path.read_text().splitlines()
    rate_hz = float(lines[1].split(",")[0])
    names = lines[3].split(",")
    data = np.loadtxt(lines[5:], delimiter=",")
    first = names.index("EMG1")
    return rate_hz, names[first:], data[:, first:]


def load_kineticstoolkit(path: Path):
    """CSV with a header row ``Time,BicepsBrachiiR``; returns (time_s, (n,) V)."""
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    return data[:, 0], data[:, 1]


def load_biosppy(path: Path):
    """OpenSignals text: ``#`` header (rate, resolution), one column of 12-bit ADC counts.

    Converted to volts with the BITalino EMG sensor transfer function
    V = (ADC / 2^n - 1/2) * VCC / G, VCC = 3.3 V, G = 1009 (an assumption about the sensor).
    Returns (rate_hz, (n,) V, ADC limit in V).
    """
    rate_hz, bits = None, None
    with path.open() as fh:
        for line in fh:
            if not line.startswith("#"):
                break
            if "Sampling Rate" in line:
                rate_hz = float(line.split("=")[-1])
            if "Resolution" in line:
                bits = int(line.split("=")[-1])
    counts = np.loadtxt(path, comments="#")
    volts = (counts / 2**bits - 0.5) * 3.3 / 1009.0
    return rate_hz, volts, 0.5 * 3.3 / 1009.0


def reference_envelope(x, fs, window):
    sos = butter(2, [20.0, 450.0], btype="band", output="sos", fs=fs)
    b, a = iirnotch(50.0, 30.0, fs=fs)
    y = filtfilt(b, a, sosfiltfilt(sos, np.asarray(x, dtype=np.float64), axis=0), axis=0)
    return uniform_filter1d(np.abs(y), size=window, axis=0, mode="reflect")


def test_pyomeca_shoulder_2000hz():
    rate_hz, names, x = load_pyomeca(_need("pyomeca-shoulder-analogs-2000hz.csv"))
    assert rate_hz == 2000.0 and x.shape == (11600, 32)
    t = np.arange(len(x)) / rate_hz
    out = emg_envelope(t, x, rate_hz, SETTINGS)
    assert out.valid.all() and out.window_samples == 201
    ref = reference_envelope(x, rate_hz, 201)
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9 * np.max(ref)
    flat = np.ptp(x, axis=0) == 0  # channels exported as all zeros: nothing recorded
    assert flat.sum() == 19
    for ch, name in enumerate(names):
        recs = channel_qc(
            x[:, ch], out.filtered[:, ch], out.valid, rate_hz, name, DELSYS_RANGE_V, 50.0,
            SETTINGS.bandpass_hz, QC,
        )  # fmt: skip
        assert all(r["stage"] == "emg" and r["muscle"] == name for r in recs)
        if flat[ch]:
            assert [r["code"] for r in recs] == ["emg-detached"]
            assert recs[0]["severity"] == "error"
        else:
            assert is_usable(recs), recs


def test_kineticstoolkit_biceps_1926hz():
    t, x = load_kineticstoolkit(_need("kineticstoolkit-biceps-brachii-1926hz.csv"))
    rate_hz = (len(t) - 1) / (t[-1] - t[0])
    assert 1920.0 < rate_hz < 1930.0
    out = emg_envelope(t, x, rate_hz, SETTINGS)
    # time stamps are rounded to 10 us, so the spacing jitters, but no sample is missing
    assert len(out.segments.bounds) == 1 and out.valid.all()
    assert out.window_samples == 193  # 0.1 s * 1926 Hz = 192.6 -> odd 193
    ref = reference_envelope(x[:, None], rate_hz, 193)
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9 * np.max(ref)
    recs = channel_qc(
        x, out.filtered[:, 0], out.valid, rate_hz, "BB", DELSYS_RANGE_V, 50.0,
        SETTINGS.bandpass_hz, QC,
    )  # fmt: skip
    assert is_usable(recs), recs


def test_biosppy_bursts_1000hz_contractions():
    rate_hz, v, limit_v = load_biosppy(_need("biosppy-emg-bursts-1000hz.txt"))
    assert rate_hz == 1000.0
    t = np.arange(len(v)) / rate_hz
    out = emg_envelope(t, v, rate_hz, SETTINGS)
    ref = reference_envelope(v[:, None], rate_hz, 101)
    assert np.max(np.abs(out.envelope - ref)) <= 1e-9 * np.max(ref)
    recs = channel_qc(
        v, out.filtered[:, 0], out.valid, rate_hz, "EMG", limit_v, 50.0, SETTINGS.bandpass_hz, QC
    )
    assert is_usable(recs), recs
    # Four strong bursts are visible in a plot of the file: ~1.5-1.8 s, ~15.5-17 s, and two
    # short ones near 25.7 s and 26.5 s (the weak activity around 36-41 s stays below threshold).
    detect = ContractionSettings(
        expected_count=4,
        expected_duration_s=1.0,
        rest_percentile=10.0,
        active_percentile=99.0,
        on_fraction=0.3,
        off_fraction=0.15,
        min_duration_s=0.1,
        merge_gap_s=0.5,
        duration_tolerance=2.0,
        min_contrast=3.0,
    )
    res = mvc_from_trial(t, out.envelope[:, 0], out.valid, rate_hz, "EMG", detect)
    seen = np.array([[1.5, 1.8], [15.5, 17.0], [25.65, 25.85], [26.45, 26.65]])
    assert res.intervals_s.shape == (4, 2)
    assert np.max(np.abs(res.intervals_s - seen)) < 0.3
    assert res.qc == ()
    # the file's global envelope maximum lies in the long burst, so the MVC is that maximum
    assert res.mvc_v == np.max(out.envelope[:, 0])
    assert 15.5 < t[np.argmax(out.envelope[:, 0])] < 17.0


def real_channels():
    """(name, rate_hz, raw (n,) V) of every recorded channel of the three files."""
    rate_hz, names, x = load_pyomeca(_need("pyomeca-shoulder-analogs-2000hz.csv"))
    out = [(n, rate_hz, x[:, i]) for i, n in enumerate(names) if np.ptp(x[:, i]) > 0]
    t, bb = load_kineticstoolkit(_need("kineticstoolkit-biceps-brachii-1926hz.csv"))
    out.append(("BB", (len(t) - 1) / (t[-1] - t[0]), bb))
    rate_hz, v, _ = load_biosppy(_need("biosppy-emg-bursts-1000hz.txt"))
    return [*out, ("EMG", rate_hz, v)]


def test_mains_check_equals_scipy_welch_on_real_channels(monkeypatch):
    """The mains check's rows on every recorded channel equal those from scipy's welch per
    valid run (the check's route before issue 30), and its fast ratios (raw and filtered) lie
    within their bounds of welch's, the bounds far inside the printed digit."""
    checked = []
    for name, rate_hz, raw in real_channels():
        out = emg_envelope(np.arange(raw.size) / rate_hz, raw, rate_hz, SETTINGS)
        args = (out.valid, rate_hz, 50.0, QC.mains_half_width_hz, SETTINGS.bandpass_hz)
        for y in (raw, out.filtered[:, 0]):
            ours, bound = emg_qc.fast_band_power_ratio(y, *args, QC.welch_segment_s)
            theirs = band_power_ratio(y, *args, QC.welch_segment_s)
            assert abs(ours - theirs) <= bound < 1e-9, name
        rows = emg_qc.check_mains(
            raw, out.filtered[:, 0], out.valid, rate_hz, name, 50.0, SETTINGS.bandpass_hz, QC
        )
        checked.append((name, rate_hz, raw, out, rows))
    welch_rows(monkeypatch)
    assert len(checked) == 15  # 13 recorded pyomeca channels, the biceps, the bursts
    for name, rate_hz, raw, out, rows in checked:
        assert rows == emg_qc.check_mains(
            raw, out.filtered[:, 0], out.valid, rate_hz, name, 50.0, SETTINGS.bandpass_hz, QC
        ), name
