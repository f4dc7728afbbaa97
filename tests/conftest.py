"""Shared fixtures: paths to the repository, its protocols and the shared real-data folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
# $EXOCOMPAT_REAL_DATA points elsewhere (a worktree whose sibling is not shared/)
REAL_DATA = Path(os.environ.get("EXOCOMPAT_REAL_DATA") or SHARED / "real-data")


@pytest.fixture
def real_data() -> Path:
    """The shared real-recordings folder; skip the test where it is not beside the repository."""
    if not REAL_DATA.is_dir():
        pytest.skip(f"real-data folder not found at {REAL_DATA}")
    return REAL_DATA


PAPER_COHORT = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"


@pytest.fixture(scope="session")
def paper_study(tmp_path_factory) -> Path:
    """The paper cohort's model with 3 subjects (seed 7), generated once per test session."""
    from pipeline.kinds.shoulder.synth.cohort import generate_study

    study = tmp_path_factory.mktemp("paper") / "study"
    generate_study(PAPER_COHORT, 3, 7, study, jobs=2)
    return study


@pytest.fixture(scope="session")
def paper_run(paper_study):
    """``(out_dir, RunResult)`` of ``run_study`` on ``paper_study`` with its report (HTML and
    PDF) and ``formats=("csv", "parquet")``, run once per test session; tests that need only
    tables reuse it. Read it, never write to it."""
    from pipeline.runner.study import run_study

    out = paper_study.parent / "out"  # beside the study: tests find one from the other
    return out, run_study(paper_study, out, jobs=2, formats=("csv", "parquet"))
