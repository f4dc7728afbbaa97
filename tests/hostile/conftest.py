"""Fixtures of the hostile-input matrix: one small study generated and run once per session.

Every case works in a world of its own (``World``): a hard-linked copy of the base study (a
mutation replaces a file, never writes into a shared one), a protocol copy, an OUT folder
and, for ``run`` cases, a copy of the base run's result store so that only what the case
changed is recomputed.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import pytest

from pipeline.kinds.shoulder.synth.cohort import generate_study
from pipeline.runner.study import run_study

from .matrix import World

REPO = Path(__file__).resolve().parents[2]
COHORT = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"


@pytest.fixture(scope="session")
def base(tmp_path_factory) -> tuple[Path, Path]:
    """(study, out): a 1-subject paper-cohort study (seed 1) and its run (tables only, as the
    matrix's ``run --no-report`` cases make it, so that a verified manifest can be reused)."""
    root = tmp_path_factory.mktemp("hostile-base")
    generate_study(COHORT, 1, 1, root / "study", jobs=1)
    run_study(root / "study", root / "out", jobs=1, report=False)
    return root / "study", root / "out"


@pytest.fixture
def world(base, tmp_path) -> World:
    """A fresh world for one case (see the module docstring)."""
    study, out = base
    w = World(root=tmp_path, study=tmp_path / "study", out=tmp_path / "out")
    shutil.copytree(study, w.study, copy_function=os.link)
    w.base_out = out
    return w
