"""Shared fixtures: paths to the repository, its protocols and the shared real-data folder."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
REAL_DATA = SHARED / "real-data"


@pytest.fixture
def real_data() -> Path:
    """The shared real-recordings folder; skip the test where it is not beside the repository."""
    if not REAL_DATA.is_dir():
        pytest.skip(f"real-data folder not found at {REAL_DATA}")
    return REAL_DATA


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory):
    """(study, out, RunResult) of the 3-subject paper cohort (seed 7), generated and run once per
    session with the report and ``formats=("csv", "parquet")``. Read it, never write to it."""
    from pipeline.study import run_study
    from pipeline.synth.cohort import generate_study

    root = tmp_path_factory.mktemp("paper")
    study = root / "study"
    generate_study(REPO / "data/synthetic/paper-cohort.toml", 3, 7, study, jobs=2)
    result = run_study(study, root / "out", jobs=2, formats=("csv", "parquet"))
    return study, root / "out", result
