"""Benchmark of the EMG chain: against bare scipy on the same arrays, and against real time.

Workload: one cohort of the reference study, 8 subjects x (9 task trials of 60 s + 5 MVC trials of
30 s) x 5 channels at 1 kHz (5520 s of recording, 27.6 M samples). Arrays are generated here with
numpy (float32 volts, as the reader delivers them); one subject's 14 arrays are reused for all 8
subjects to keep memory small. Filter cost does not depend on the signal's content.

Targets: ``emg_envelope`` <= 2x bare scipy (same filters called directly, coefficients designed
once), and >= 1000x real time. Figures are medians over ``--runs`` runs.

    .venv/bin/python bench/emg.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
from scipy.ndimage import uniform_filter1d
from scipy.signal import butter, filtfilt, iirnotch, sosfiltfilt

from pipeline.kinds import load_protocol
from pipeline.stages.emg_filters import emg_envelope

REFERENCE = load_protocol("nesm-gamma")

FS = 1000.0
SUBJECTS = 8
TRIALS = [60.0] * 9 + [30.0] * 5  # seconds: task trials, then MVC trials
CHANNELS = 5
SETTINGS = REFERENCE.emg  # the reference protocol's [emg] table


def make_trials(seed: int = 0) -> list[tuple[np.ndarray, np.ndarray]]:
    """One subject's trials: (time_s (n,), data (n, 5) float32 V) with activation and mains."""
    rng = np.random.default_rng(seed)
    out = []
    for duration in TRIALS:
        n = int(duration * FS)
        t = np.arange(n) / FS
        act = 0.1 + 0.9 * np.sin(np.pi * t / 5.0) ** 2  # 5 s repetitions
        x = 1e-4 * rng.standard_normal((n, CHANNELS)) * act[:, None]
        x += 2e-5 * np.sin(2 * np.pi * 50.0 * t)[:, None] + 1e-3
        out.append((t, x.astype(np.float32)))
    return out


def bare_scipy(data: np.ndarray, sos, b, a, window: int) -> np.ndarray:
    y = sosfiltfilt(sos, data.astype(np.float64), axis=0)
    y = filtfilt(b, a, y, axis=0)
    return uniform_filter1d(np.abs(y), size=window, axis=0, mode="reflect")


def time_cohort(fn, trials) -> float:
    t0 = time.perf_counter()
    for _ in range(SUBJECTS):
        for t, x in trials:
            fn(t, x)
    return time.perf_counter() - t0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5, help="repetitions; medians are reported")
    args = parser.parse_args()

    trials = make_trials()
    sos = butter(2, [20.0, 450.0], btype="band", output="sos", fs=FS)
    b, a = iirnotch(50.0, 30.0, fs=FS)
    recorded_s = SUBJECTS * sum(TRIALS)
    n_samples = int(recorded_s * FS) * CHANNELS

    # same numbers from both (checked once, outside the timing)
    t, x = trials[0]
    diff = np.max(np.abs(emg_envelope(t, x, FS, SETTINGS).envelope - bare_scipy(x, sos, b, a, 101)))

    def ours(t, x):
        return emg_envelope(t, x, FS, SETTINGS)

    def bare(t, x):
        return bare_scipy(x, sos, b, a, 101)

    def ours_gaps(t, x):  # two dropped 20 ms blocks per trial
        d = t[-1]
        return emg_envelope(t, x, FS, SETTINGS, gaps=[[d / 3, d / 3 + 0.02], [d / 2, d / 2 + 0.02]])

    runs = {"bare": [], "ours": [], "ours_gaps": []}
    for _ in range(args.runs):
        runs["bare"].append(time_cohort(bare, trials))
        runs["ours"].append(time_cohort(ours, trials))
        runs["ours_gaps"].append(time_cohort(ours_gaps, trials))
    med = {k: statistics.median(v) for k, v in runs.items()}

    print(
        f"workload: {SUBJECTS} subjects x {len(TRIALS)} trials, {recorded_s:.0f} s recorded, "
        f"{CHANNELS} channels at {FS:g} Hz ({n_samples / 1e6:.1f} M samples); "
        f"median of {args.runs} runs"
    )
    print(f"max |ours - bare scipy| on one trial: {diff:.3g} V")
    for key, label in (
        ("bare", "bare scipy"),
        ("ours", "emg_envelope"),
        ("ours_gaps", "emg_envelope, 2 gaps/trial"),
    ):
        s = med[key]
        print(
            f"{label:28s} {s:7.3f} s  {recorded_s / s:8.0f}x real time  "
            f"{n_samples / s / 1e6:6.1f} M samples/s  ratio to bare {s / med['bare']:.2f}"
        )
    ok = med["ours"] <= 2.0 * med["bare"] and recorded_s / med["ours"] >= 1000.0
    print("targets (<= 2x bare scipy, >= 1000x real time):", "met" if ok else "NOT met")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
