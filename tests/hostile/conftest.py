"""Fixtures of the hostile-input matrix: one small study generated and run once per test run.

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

from .matrix import World


@pytest.fixture(scope="session")
def base(small_study, small_run) -> tuple[Path, Path]:
    """(study, out): the session's 1-subject paper-cohort study (seed 1) and its run (tables
    only, as the matrix's ``run --no-report`` cases make it, so that a verified manifest can be
    reused), shared with the other test files (tests/conftest.py)."""
    return small_study, small_run[0]


@pytest.fixture
def world(base, tmp_path) -> World:
    """A fresh world for one case (see the module docstring)."""
    study, out = base
    w = World(root=tmp_path, study=tmp_path / "study", out=tmp_path / "out")
    shutil.copytree(study, w.study, copy_function=os.link)
    w.base_out = out
    return w
