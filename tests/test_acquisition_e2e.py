"""A subject rehearsed with `exocompat record --devices sim` analyses like a generated one.

The sim devices run the generator's forward model, so a study recorded through the recorder
(threads, queue, block cutting, flushing) must give the same tables, byte for byte, as the
study the generator writes for the same cohort and seed, and so the same accuracy against the
generator's ground truth.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.cli import main
from pipeline.kinds import load_protocol
from pipeline.kinds.trials import expected_trials
from pipeline.runner.study import run_study

REPO = Path(__file__).resolve().parents[1]
COHORT = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
SEED = 1  # the seed of the session's 1-subject study (tests/conftest.py: small_study)
#: Playback speed of the sim devices. The recorder's queue holds minutes of real-time blocks, so
#: at 100x a writer starved of CPU for about a second (a loaded 2-core CI machine) drops blocks
#: and `record` rightly exits 1; at 25x it takes about four seconds of starvation.
SPEED = "25"


@pytest.mark.slow
def test_recorded_sim_subject_equals_generated_subject(tmp_path, small_run):
    recorded = tmp_path / "recorded"
    protocol = load_protocol("nesm-gamma")
    for t in expected_trials(protocol, "sub-01"):
        args = ["record", "--protocol", "nesm-gamma", "--subject", "sub-01", "--task", t.task,
                "--devices", "sim", "--speed", SPEED, "--out", str(recorded), "--quiet",
                "--cohort", str(COHORT), "--seed", str(SEED)]  # fmt: skip
        if t.condition:
            args += ["--condition", t.condition]
        assert main(args) == 0, t.label
    a = run_study(recorded, tmp_path / "out-recorded", jobs=1, report=False)
    generated_out, b = small_run  # generate_study(COHORT, 1, SEED) and its run, report=False
    assert a.n_errors == 0
    for name in ("sync.csv", "calibration.csv", "kinematics.csv", "emg_mvc.csv", "emg_peaks.csv"):
        assert (tmp_path / "out-recorded" / "tables" / name).read_bytes() == (
            generated_out / "tables" / name
        ).read_bytes(), name
    assert len(a.tables["kinematics.csv"]) == len(b.tables["kinematics.csv"]) == 3 * 3 + 3 * 2 * 7
