"""`exocompat validate`: a complete study passes; each kind of problem is listed, exit 1."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from pipeline.cli import main

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def one_subject(small_study) -> Path:
    """The session's 1-subject paper-cohort study (tests/conftest.py); copied before a change."""
    return small_study


@pytest.mark.slow
def test_complete_study_passes(one_subject, capsys):
    assert main(["validate", str(one_subject)]) == 0
    assert "0 error(s)" in capsys.readouterr().err


@pytest.mark.slow
def test_each_problem_is_listed(one_subject, tmp_path, capsys):
    study = tmp_path / "study"
    shutil.copytree(one_subject, study)
    sub = study / "sub-01"
    (sub / "sub-01_cond-locked_task-abd-frontal.mcap").unlink()  # missing
    (sub / "notes.mcap").write_bytes(b"not a trial")  # unexpected
    (sub / "sub-01_task-mvc-TD.mcap").write_bytes(b"\x00" * 100)  # unreadable
    # a recording filed under the wrong name: its metadata names another task
    shutil.copy(
        sub / "sub-01_cond-unlocked_task-flex-sagittal.mcap",
        sub / "sub-01_cond-unlocked_task-flex-horizontal.mcap",
    )
    assert main(["validate", str(study)]) == 1
    out = capsys.readouterr().out
    assert "sub-01_cond-locked_task-abd-frontal.mcap: missing" in out
    assert "notes.mcap: not a trial of this protocol" in out
    assert "sub-01_task-mvc-TD.mcap: unreadable" in out
    assert "metadata trial.task is 'flex-sagittal', expected 'flex-horizontal'" in out


def test_unusable_study_is_exit_2(tmp_path, capsys):
    assert main(["validate", str(tmp_path / "nowhere")]) == 2
    assert "not a study folder" in capsys.readouterr().err
    (tmp_path / "study.toml").write_text('[study]\nprotocol = "nope"\nsubjects = ["sub-01"]\n')
    assert main(["validate", str(tmp_path)]) == 2
    assert "no such protocol file" in capsys.readouterr().err


@pytest.mark.slow
def test_armswing_study_validates(tmp_path, capsys):
    from pipeline.kinds.armswing.synth import generate_bench

    study = tmp_path / "bench"
    generate_bench(
        REPO / "pipeline/kinds/armswing/cohorts/armswing-bench.toml", 1, 2, study, force=False
    )
    assert main(["validate", str(study)]) == 0
    next(study.glob("sub-01/*.mcap")).unlink()
    assert main(["validate", str(study)]) == 1
    assert ": missing (expected by the protocol)" in capsys.readouterr().out
