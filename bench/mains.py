"""Benchmark of the EMG mains check (issue 30): this tree's ``check_mains`` against two earlier ones.

The earlier ones are ``pipeline/stages/emg_qc.py`` as committed at ``--old`` (a077b7c:
``scipy.signal.welch`` per valid run) and at ``--today`` (a73f56b: the Welch segments as one
batched real FFT), read with ``git show`` and run beside this tree's module. Workload: one
60-s task trial's channel at 1 kHz as the reader delivers it (float32 volts,
activation-modulated noise, 50 Hz mains, an electrode offset), raw and band-passed + notched,
checked with the reference protocol's settings; the same with two dropped 20-ms blocks (three
valid runs); and, with each, a mains amplitude that puts the raw ratio above the limit (an
``emg-mains`` row). Each route is timed in CPU time of this process, interleaved in rounds of
``--calls`` calls, and the median round reported per channel with the machine's load; the rows
of the three routes are compared (messages, with their percentages, included). Target: new <=
10 % of old.

    .venv/bin/python bench/mains.py [--rounds 15] [--calls 20] [--old a077b7c] [--today a73f56b]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time
import types
from pathlib import Path

import numpy as np

from pipeline.kinds import load_protocol
from pipeline.stages import emg_qc
from pipeline.stages.emg_filters import emg_envelope

REFERENCE = load_protocol("nesm-gamma")
FS = 1000.0
ROOT = Path(__file__).resolve().parents[1]
#: Modules the earlier revisions import under the names they had before the package-per-kind
#: layout (docs/developing.md): their names today.
MOVED = {"pipeline.protocol_keys": "pipeline.config.keys"}


def module_at(rev: str) -> types.ModuleType:
    """``pipeline/stages/emg_qc.py`` as committed at ``rev``, imported as a module of its own."""
    done = subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{rev}:pipeline/stages/emg_qc.py"],
        capture_output=True,
        text=True,
    )
    if done.returncode != 0:
        sys.exit(f"bench/mains.py: cannot read emg_qc.py at {rev}: {done.stderr.strip()}")
    source = done.stdout
    for old, new in MOVED.items():
        source = source.replace(f"from {old} import", f"from {new} import")
    module = types.ModuleType(f"emg_qc_at_{rev}")
    sys.modules[module.__name__] = module  # dataclasses look their module up
    exec(compile(source, f"{rev}:pipeline/stages/emg_qc.py", "exec"), module.__dict__)
    return module


def channel(mains_v: float, seconds: float = 60.0, seed: int = 0):
    """(raw (n,) float32 V, band-passed and notched (n,) float64 V) of one task-trial channel."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(seconds * FS)) / FS
    act = 0.1 + 0.9 * np.sin(np.pi * t / 5.0) ** 2
    raw = 1e-4 * rng.standard_normal(t.size) * act + mains_v * np.sin(2 * np.pi * 50 * t) + 1e-3
    raw = raw.astype(np.float32)
    return raw, emg_envelope(t, raw, FS, REFERENCE.emg).filtered[:, 0]


def check(module, raw, filtered, valid) -> list:
    e = REFERENCE.emg
    settings = module.EmgQcSettings(**vars(REFERENCE.emg_qc))
    return module.check_mains(raw, filtered, valid, FS, "TD", e.notch_hz, e.bandpass_hz, settings)


def round_cpu_ms(module, calls: int, *signals) -> float:
    t0 = time.process_time()
    for _ in range(calls):
        check(module, *signals)
    return 1e3 * (time.process_time() - t0) / calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=15)
    parser.add_argument("--calls", type=int, default=20)
    parser.add_argument("--old", default="a077b7c", help="the scipy.welch route's commit")
    parser.add_argument("--today", default="a73f56b", help="the batched-FFT route's commit")
    args = parser.parse_args()
    routes = {"old": module_at(args.old), "today": module_at(args.today), "new": emg_qc}
    whole = np.ones(int(60 * FS), bool)
    gaps = whole.copy()
    gaps[20_000:20_020] = gaps[40_000:40_020] = False
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print("CPU per channel (raw and filtered), median of rounds, ms; new / old, new / today")
    for mains_v, label in ((2e-5, "clean"), (3e-5, "mains")):
        raw, filtered = channel(mains_v)
        for gap_label, valid in (("no gap", whole), ("two gaps", gaps)):
            rows = {k: check(m, raw, filtered, valid) for k, m in routes.items()}
            times = {k: [] for k in routes}
            for _ in range(args.rounds):
                for k, m in routes.items():
                    times[k].append(round_cpu_ms(m, args.calls, raw, filtered, valid))
            ms = {k: statistics.median(v) for k, v in times.items()}
            same = rows["new"] == rows["old"] == rows["today"]
            codes = ", ".join(r["code"] for r in rows["new"]) or "no row"
            print(
                f"{label}, {gap_label:8s}: old {ms['old']:6.2f}  today {ms['today']:5.2f}  "
                f"new {ms['new']:5.2f}  {ms['new'] / ms['old']:5.1%} {ms['new'] / ms['today']:5.1%}"
                f"  rows {'equal' if same else 'DIFFER'} ({codes})"
            )
    print(f"load average after {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()
