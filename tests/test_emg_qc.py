"""EMG quality checks: each fault is found on a synthetic signal that has it, not on a clean one."""

from __future__ import annotations

import itertools
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.signal import butter, get_window, sosfiltfilt, welch

from pipeline.kinds import load_protocol
from pipeline.stages import emg_qc
from pipeline.stages.emg_filters import emg_envelope
from pipeline.stages.emg_qc import (
    band_power_ratio,
    channel_qc,
    check_gaps,
    check_peak_vs_mvc,
    fast_band_power_ratio,
    is_usable,
    qc_record,
    settled,
    welch_power,
)
from pipeline.stages.emg_segments import true_runs

REFERENCE = load_protocol("nesm-gamma")

FS = 1000.0
LIMIT_V = 0.005
EMG = REFERENCE.emg  # the reference protocol's [emg] table
QC = REFERENCE.emg_qc  # its [emg_qc] table


def clean_emg(duration_s=10.0, rms_v=5e-5, seed=0):
    """Band-limited noise (30-200 Hz) with a slow activation and an electrode offset, V."""
    rng = np.random.default_rng(seed)
    n = int(duration_s * FS)
    t = np.arange(n) / FS
    sos = butter(4, [30.0, 200.0], btype="band", output="sos", fs=FS)
    c = sosfiltfilt(sos, rng.standard_normal(n))
    act = 0.2 + 0.8 * np.sin(np.pi * t / duration_s) ** 2
    x = c / c.std() * act
    return t, rms_v * x / np.sqrt(np.mean(x**2)) + 2e-4


def run_qc(t, x, gaps=None):
    env = emg_envelope(t, x, FS, EMG, gaps=gaps)
    return channel_qc(
        x, env.filtered[:, 0], env.valid, FS, "MD", LIMIT_V, EMG.notch_hz, EMG.bandpass_hz, QC
    )


def codes(records):
    return [(r["severity"], r["code"]) for r in records]


def test_record_shape():
    r = qc_record("warning", "x", "msg", "TD")
    assert r == {
        "stage": "emg",
        "severity": "warning",
        "code": "x",
        "message": "msg",
        "muscle": "TD",
    }
    assert qc_record("info", "x", "m", None)["muscle"] == ""
    with pytest.raises(ValueError):
        qc_record("fatal", "x", "m", "TD")


def test_clean_signal_has_no_records():
    t, x = clean_emg()
    recs = run_qc(t, x)
    assert recs == []
    assert is_usable(recs)


@pytest.mark.parametrize("level_v", [0.0, 2e-7])
def test_detached_electrode(level_v):
    t, _ = clean_emg()
    rng = np.random.default_rng(1)
    x = 3e-3 + level_v * rng.standard_normal(len(t))  # offset only (or sub-microvolt noise)
    recs = run_qc(t, x)
    assert codes(recs) == [("error", "emg-detached")]
    assert ("flat" if level_v == 0 else "near-zero") in recs[0]["message"]
    assert not is_usable(recs)


def test_saturation_warning_and_error():
    t, x = clean_emg(seed=2)
    few = x.copy()
    few[3000:3010] = LIMIT_V  # one 10 ms run at the rail: 0.1 % of samples
    assert codes(run_qc(t, few)) == [("warning", "emg-saturation")]
    many = np.clip(x * 150.0, -LIMIT_V, LIMIT_V)  # amplifier driven into the rails often
    recs = run_qc(t, many)
    assert ("error", "emg-saturation") in codes(recs)
    assert not is_usable(recs)
    # isolated samples at the limit are not a run
    single = x.copy()
    single[[100, 5000, 9000]] = -LIMIT_V
    assert codes(run_qc(t, single)) == []


def test_mains_before_and_after_notch():
    t, x = clean_emg(seed=3)
    on_nominal = x + 2e-4 * np.sin(2 * np.pi * 50.0 * t)  # 50 Hz RMS ~3x the EMG's
    recs = run_qc(t, on_nominal)
    assert codes(recs) == [("info", "emg-mains")]  # the notch removes it
    off_nominal = x + 2e-4 * np.sin(2 * np.pi * 50.8 * t)  # grid off nominal: the notch misses
    assert codes(run_qc(t, off_nominal)) == [
        ("info", "emg-mains"),
        ("warning", "emg-mains-residual"),
    ]


def test_band_power_ratio_of_pure_tone_and_gaps():
    t = np.arange(int(8 * FS)) / FS
    tone = np.sin(2 * np.pi * 50.0 * t)
    valid = np.ones_like(t, dtype=bool)
    r = band_power_ratio(tone, valid, FS, 50.0, 1.0, (20.0, 450.0), 1.0)
    assert r > 0.99  # all power of a 50 Hz tone sits in the mains band
    valid[::500] = False  # no run >= 1 s left
    assert np.isnan(band_power_ratio(tone, valid, FS, 50.0, 1.0, (20.0, 450.0), 1.0))


@pytest.mark.parametrize(
    ("n", "rate_hz", "nper"),
    [(10_000, 1000.0, 1000), (9_700, 1926.0, 1926), (8_001, 2000.0, 2000), (3_000, 1000.0, 333),
     (40_000, 1000.0, 1000)],  # 79 segments: two blocks of WELCH_BLOCK_BYTES
)  # fmt: skip
def test_welch_power_is_scipy_welch(n, rate_hz, nper):
    """Scaled as welch scales it, the per-bin power is welch's density: every bin when the
    segments' means are removed, every bin from 2 on when they are not."""
    x = np.random.default_rng(n).standard_normal(n) * 1e-4 + 1e-3  # with an electrode offset
    theirs = welch(x, fs=rate_hz, nperseg=nper)[1]
    k = np.arange(nper // 2 + 1)
    one_sided = np.where((k > 0) & (2 * k != nper), 2.0, 1.0)
    win = get_window("hann", nper)  # welch's default window, not the module's copy of it
    scale = one_sided / (rate_hz * float(win @ win) * n)
    for detrend, first in ((True, 0), (False, 2)):
        ours = welch_power(x, [(0, n)], nper, detrend) * scale
        np.testing.assert_allclose(ours[first:], theirs[first:], rtol=1e-11, atol=0)
    assert not np.isclose(welch_power(x, [(0, n)], nper, False)[0] * scale[0], theirs[0])


def test_true_runs_against_a_scan_of_the_mask():
    """Every run of True (start inclusive, stop exclusive), from a plain scan with groupby: empty,
    all-True, all-False masks and runs touching either end included."""
    rng = np.random.default_rng(3)
    masks = [np.zeros(0, bool), np.ones(5, bool), np.zeros(5, bool)]
    masks += [rng.random(n) < p for n in (1, 2, 7, 300) for p in (0.2, 0.5, 0.9) for _ in range(5)]
    for mask in masks:
        runs, i = [], 0
        for value, group in itertools.groupby(mask.tolist()):
            size = len(list(group))
            if value:
                runs.append((i, i + size))
            i += size
        got = true_runs(mask)
        assert got.dtype == np.int64 and got.shape == (len(runs), 2)
        assert [tuple(r) for r in got.tolist()] == runs


def hostile_signals(count: int):
    """(x, valid, rate_hz, band_hz, segment_s, half_width_hz) of signals with offsets up to 1e5
    times their noise, drifts, float32, dropped stretches, several rates and bands."""
    rng = np.random.default_rng(7)
    for _ in range(count):
        rate_hz = float(rng.choice([1000.0, 1926.0, 2000.0]))
        n = int(rng.integers(1500, 12_000))
        t = np.arange(n) / rate_hz
        x = (
            rng.standard_normal(n) * 10 ** rng.uniform(-6, -3)
            + rng.choice([0, 1]) * 10 ** rng.uniform(-5, -1)
            + 10 ** rng.uniform(-7, -3) * np.sin(2 * np.pi * rng.uniform(45, 55) * t)
            + rng.choice([0, 1]) * 10 ** rng.uniform(-6, -2) * t
        )
        x = x.astype(np.float32) if rng.random() < 0.5 else x
        valid = np.ones(n, bool)
        for _ in range(rng.integers(0, 4)):
            a = rng.integers(0, n)
            valid[a : a + rng.integers(1, 300)] = False
        band_hz = (float(rng.choice([0.0, 1.0, 20.0])), float(rng.choice([450.0, 1000.0])))
        segment_s = float(rng.choice([1.0, 0.5, 0.333]))
        yield x, valid, rate_hz, band_hz, segment_s, float(rng.choice([0.0, 1.0, 2.5]))


def test_fast_ratio_within_its_bound_of_scipy_welch():
    """On 150 hostile signals the fast ratio, in float64 and in float32, lies within its error
    bound of welch's (with room to spare: measured at most 1e-3 of the bound in float64), and is
    NaN exactly where welch's is."""
    worst = 0.0
    for x, valid, rate_hz, band_hz, segment_s, half_width_hz in hostile_signals(150):
        args = (valid, rate_hz, 50.0, half_width_hz, band_hz, segment_s)
        theirs = band_power_ratio(x, *args)
        for dtype in (np.float64, np.float32):
            ours, bound = fast_band_power_ratio(x, *args, dtype=dtype)
            assert np.isnan(ours) == np.isnan(theirs)
            if np.isfinite(theirs):
                assert abs(ours - theirs) <= bound
                worst = max(worst, abs(ours - theirs) / bound if bound else 0.0)
    assert worst < 0.1


def test_settled_leaves_the_limit_and_the_printed_digit_to_welch():
    assert settled(0.05, 1e-12, 0.1) and settled(0.2, 1e-12, 0.1)
    assert not settled(0.1 + 1e-13, 1e-13, 0.1)  # the decision could go either way
    assert not settled(0.12350000000001, 1e-13, 0.1)  # prints 12.4 %, or 12.3 % if 1e-13 less
    assert settled(0.12349, 1e-13, 0.1) and settled(0.12351, 1e-13, 0.1)
    assert not settled(0.3, float("inf"), 0.1)
    assert settled(float("nan"), 0.0, 0.1) and not settled(float("nan"), float("inf"), 0.1)
    assert settled(0.12350000000001, 1e-13, 0.1, printed=False)  # only its side of the limit


BOTH = (np.float32, np.float64)


def test_mains_ratio_falls_back_to_welch_when_unsettled(monkeypatch):
    t, x = clean_emg(duration_s=3.0)
    valid = np.ones(t.size, bool)
    args = (FS, 50.0, QC.mains_half_width_hz, EMG.bandpass_hz, QC.welch_segment_s)
    theirs = band_power_ratio(x, valid, *args)
    for ratio, bound in ((0.1235, 1e-12), (0.3, float("inf")), (0.1 + 1e-13, 1e-13)):
        fast = lambda *a, r=(ratio, bound), **kw: r  # noqa: E731
        monkeypatch.setattr(emg_qc, "fast_band_power_ratio", fast)
        assert emg_qc.mains_ratio(x, valid, 0.1, *args, printed=False, precisions=BOTH) == theirs
    monkeypatch.setattr(emg_qc, "fast_band_power_ratio", lambda *a, **kw: (0.0735, 1e-12))
    assert (
        emg_qc.mains_ratio(x, valid, 0.1, *args, printed=False, precisions=BOTH) == 0.0735
    )  # not printed
    assert emg_qc.mains_ratio(x, valid, 0.1, *args, printed=True, precisions=BOTH) == theirs
    precisions = []

    def fast(*a, dtype):  # float32 leaves it open, float64 settles it
        precisions.append(dtype)
        return (0.3, 1e-3) if dtype is np.float32 else (0.3, 1e-12)

    monkeypatch.setattr(emg_qc, "fast_band_power_ratio", fast)
    assert emg_qc.mains_ratio(x, valid, 0.1, *args, printed=False, precisions=BOTH) == 0.3
    assert precisions == [np.float32, np.float64]


def welch_rows(monkeypatch):
    """Make check_mains take welch's ratios (the check before issue 30) for its rows."""

    def welch_ratio(x, valid, limit, *args, **kw):
        return band_power_ratio(x, valid, *args)

    monkeypatch.setattr(emg_qc, "mains_ratio", welch_ratio)


def limit_amplitude(x, tone, ratio_of) -> float:
    """The amplitude ``a`` (V) at which ``ratio_of(x + a * tone)`` crosses the mains limit
    (bisection in log a; the ratio grows with a)."""
    lo, hi = 1e-3 * x.std(), 1e3 * x.std()
    for _ in range(40):
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if ratio_of(x + mid * tone) < QC.mains_ratio_limit else (lo, mid)
    return float(np.sqrt(lo * hi))


def with_filtered(x, valid):
    """(x, its band-passed + notched signal, ``valid`` and the envelope's valid samples)."""
    env = emg_envelope(np.arange(x.size) / FS, x, FS, EMG)
    return x, env.filtered[:, 0], valid & env.valid


def check_mains_of(x, filtered, valid):
    return emg_qc.check_mains(x, filtered, valid, FS, "MD", EMG.notch_hz, EMG.bandpass_hz, QC)


def test_mains_decisions_near_the_limit_equal_scipy_welch(monkeypatch):
    """Channels whose mains share before or after the notch lies within ±20 % of the limit (on
    and off nominal, with and without a dropped block): the same qc rows, messages with their
    percentages included, as with scipy's welch per valid run."""
    t, x = clean_emg(duration_s=6.0, seed=5)
    whole = np.ones(t.size, bool)
    gap = whole.copy()
    gap[2500:2540] = False

    def before(y):  # only to place the grid: the fast ratio is accurate enough for that
        args = (whole, FS, 50.0, QC.mains_half_width_hz, EMG.bandpass_hz, 1.0)
        return fast_band_power_ratio(y, *args)[0]

    def after(y):
        return before(emg_envelope(t, y, FS, EMG).filtered[:, 0])

    signals = []
    for f, ratio_of in ((50.0, before), (50.4, before), (50.4, after), (51.3, after)):
        tone = np.sin(2 * np.pi * f * t)
        a = limit_amplitude(x, tone, ratio_of)
        for factor in np.linspace(0.9, 1.1, 9):  # the ratio goes about as a²
            signals += [(x + factor * a * tone, v) for v in (whole, gap)]
    signals = [with_filtered(y, v) for y, v in signals]
    ours = [check_mains_of(*signal) for signal in signals]
    welch_rows(monkeypatch)
    assert [check_mains_of(*signal) for signal in signals] == ours
    for code in ("emg-mains", "emg-mains-residual"):  # the grid straddles both limits
        flagged = [any(r["code"] == code for r in recs) for recs in ours]
        assert 0 < sum(flagged) < len(flagged), code


def test_dropped_blocks():
    assert check_gaps(None, 60.0, QC) == []
    assert check_gaps(np.zeros((0, 2)), 60.0, QC) == []
    recs = check_gaps([[10.0, 10.02], [20.0, 20.04]], 60.0, QC)
    assert codes(recs) == [("warning", "emg-dropped-blocks")]
    assert recs[0]["message"].startswith("2 gap(s) spanning 0.060 s") and recs[0]["muscle"] == ""
    reader_style = [SimpleNamespace(t_start_s=5.0, t_end_s=5.041, missing_blocks=2)]
    recs = check_gaps(reader_style, 60.0, QC)
    assert recs[0]["message"].startswith("1 gap(s), 2 block(s) missing, spanning 0.041 s")
    assert codes(check_gaps([[0.0, 15.0]], 60.0, QC)) == [("error", "emg-dropped-blocks")]


def test_peak_far_above_mvc():
    assert check_peak_vs_mvc(90.0, "PM", QC) == []
    assert codes(check_peak_vs_mvc(210.0, "PM", QC)) == [("warning", "emg-peak-above-mvc")]
    assert check_peak_vs_mvc(float("nan"), "PM", QC) == []
