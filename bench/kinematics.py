"""Benchmark of the kinematic stages (issue 4); prints its figures, asserts nothing.

On the paper cohort (8 and 32 subjects, generated under /tmp and reused): per subject, the
calib and cor trials and every task trial through sync, calibration, GH centre, limb angle,
segmentation and metrics (``analysis.analyse_task(..., emg=False)``; the EMG envelope is still
computed in robot-free trials, whose tracker is synchronised on the EMG burst), in one process.
Figures: recorded duration / processing time, processing time / ``load_recording`` time for the
same files, and the 32-subject cost over the 8-subject cost. Medians of ``REPEATS`` runs.
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from pipeline.config.layout import TrialId
from pipeline.config.study import load_study
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.trials import discover_trials
from pipeline.recording.reader import load_recording

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import cohort  # noqa: E402  (same generated cohorts as bench/run.py)

REPEATS = 3


def kinematic_pass(study_root: Path) -> None:
    study = load_study(study_root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    found = discover_trials(study.root, protocol, study.subjects).found
    for s in study.subjects:
        calib = analysis.analyse_calib(found[TrialId(s, "calib")], protocol).payload
        gh = analysis.analyse_cor(found[TrialId(s, "cor")], protocol).payload
        for task in protocol.tasks:
            for cond in protocol.conditions:
                t = TrialId(s, task, cond)
                analysis.analyse_task(found[t], t, protocol, calib, gh, {}, emg=False)


def kinematic_files(study_root: Path) -> list[Path]:
    return sorted(
        p
        for p in study_root.glob("sub-*/*.mcap")
        if "_cond-" in p.name or "calib" in p.name or "cor" in p.name
    )


def median_s(fn, repeats=REPEATS) -> float:
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return statistics.median(out)


def main() -> None:
    s8 = cohort(8)
    files = kinematic_files(s8)
    recorded = 0.0
    for f in files:
        rec = load_recording(f)
        recorded += max(s.time_s[-1] - s.time_s[0] for s in rec.streams.values() if s.n_samples)
    load = median_s(lambda: [load_recording(f) for f in files])
    kin8 = median_s(lambda: kinematic_pass(s8))
    print(f"8 subjects: {len(files)} recordings, {recorded / 60:.1f} min recorded")
    print(f"load_recording only:   {load:6.2f} s")
    print(
        f"kinematic stages:      {kin8:6.2f} s = {recorded / kin8:5.0f}x real time, "
        f"{kin8 / load:.2f}x the load-only time (load included)"
    )
    s32 = cohort(32)
    kin32 = median_s(lambda: kinematic_pass(s32))
    print(
        f"32 subjects:           {kin32:6.2f} s = {kin32 / kin8:.2f}x the 8-subject cost "
        "(linear: 4.00x)"
    )


if __name__ == "__main__":
    main()
