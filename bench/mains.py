"""Benchmark of the EMG mains check (issue 30): ``check_mains`` against its scipy.welch route.

Workload: one 60-s task trial's channel at 1 kHz as the reader delivers it (float32 volts,
activation-modulated noise, 50 Hz mains, an offset), raw and band-passed + notched, checked
with the reference protocol's settings; and the same with two dropped 20-ms blocks (three
valid runs). The route it replaced is the same function with each run's spectrum from
``scipy.signal.welch`` (the check before issue 30). Both are timed in CPU time of this process,
interleaved in rounds of ``--calls`` calls, the median round reported with the machine's load.
The decisions and ratios of the two routes are printed side by side. Target: <= 10 %.

    .venv/bin/python bench/mains.py [--rounds 15] [--calls 20]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from unittest import mock

import numpy as np
from scipy.signal import welch

from pipeline.kinds import load_protocol
from pipeline.stages import emg_qc
from pipeline.stages.emg_filters import emg_envelope

REFERENCE = load_protocol("nesm-gamma")
FS = 1000.0


def channel(seconds: float = 60.0, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(raw (n,) float32 V, band-passed and notched (n,) float64 V) of one task-trial channel."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FS)) / FS
    act = 0.1 + 0.9 * np.sin(np.pi * t / 5.0) ** 2
    raw = 1e-4 * rng.standard_normal(t.size) * act + 2e-5 * np.sin(2 * np.pi * 50 * t) + 1e-3
    raw = raw.astype(np.float32)
    return raw, emg_envelope(t, raw, FS, REFERENCE.emg).filtered[:, 0]


def scipy_density(x: np.ndarray, rate_hz: float, nper: int) -> np.ndarray:
    """The spectrum of one run as the check computed it before: scipy.signal.welch."""
    return welch(x, fs=rate_hz, nperseg=nper)[1]


def check(raw, filtered, valid) -> list:
    e = REFERENCE.emg
    return emg_qc.check_mains(
        raw, filtered, valid, FS, "TD", e.notch_hz, e.bandpass_hz, REFERENCE.emg_qc
    )


def round_cpu_s(calls: int, raw, filtered, valid, old: bool) -> float:
    patch = mock.patch.object(emg_qc, "welch_density", scipy_density) if old else mock.MagicMock()
    with patch:
        t0 = time.process_time()
        for _ in range(calls):
            check(raw, filtered, valid)
        return (time.process_time() - t0) / calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--calls", type=int, default=20)
    args = parser.parse_args()
    raw, filtered = channel()
    whole = np.ones(raw.size, bool)
    gaps = whole.copy()
    gaps[20_000:20_020] = gaps[40_000:40_020] = False
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    for name, valid in (("no gap", whole), ("two gaps", gaps)):
        with mock.patch.object(emg_qc, "welch_density", scipy_density):
            before = check(raw, filtered, valid)
        now = check(raw, filtered, valid)
        rounds = {True: [], False: []}
        for _ in range(args.rounds):
            for old in (True, False):
                rounds[old].append(round_cpu_s(args.calls, raw, filtered, valid, old))
        old_ms, new_ms = (1e3 * statistics.median(rounds[k]) for k in (True, False))
        print(
            f"{name:8s}: check_mains {new_ms:.2f} ms of CPU, scipy.welch route {old_ms:.2f} ms: "
            f"{new_ms / old_ms:.1%} (target <= 10 %); rows {'equal' if before == now else 'DIFFER'}"
            f" ({len(now)}: {', '.join(r['code'] for r in now) or 'none'})"
        )
    print(f"load average after {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
