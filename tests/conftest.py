"""Shared fixtures: paths to the repository, its protocols and the shared real-data folder, and
the generated cohorts and study runs that several test files read.

A generated cohort or a study run is built once per test run, also under pytest-xdist (where
each worker is its own process): the first worker to ask builds it in a folder that every worker
of the run sees, under a file lock; the others wait for it and read it (``shared``). Reading
tests never write into such a folder; a test that changes files works on a copy. Each worker
checks at its end that no file of a shared folder was changed, added or removed.
"""

from __future__ import annotations

import fcntl
import os
import pickle
import shutil
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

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


# -- built once per test run, shared by the xdist workers ---------------------------------------


def _run_folder(tmp_path_factory) -> Path:
    """This test run's folder common to its xdist workers: a worker's base temp is
    ``pytest-N/popen-gwK``, so their parent; without xdist the session's own base temp."""
    base = tmp_path_factory.getbasetemp()
    return base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base


def _listing(folder: Path) -> dict[str, tuple[int, int]]:
    """``{relative path: (size in bytes, mtime in ns)}`` of every file below ``folder``."""
    out = {}
    for path in folder.rglob("*"):
        st = path.lstat()
        if not path.is_dir():
            out[path.relative_to(folder).as_posix()] = (st.st_size, st.st_mtime_ns)
    return out


@contextmanager
def shared(tmp_path_factory, name: str, build: Callable[[Path], Any]) -> Iterator[tuple[Path, Any]]:
    """``(folder, value)``: ``value = build(folder)`` run once per test run; ``build`` creates
    ``folder`` (``name`` is its path below the run's shared folder, e.g. ``"paper/study"``).

    The worker that builds it pickles ``value`` beside the folder; the others load it. A build
    that raised leaves no marker, so the next caller builds again (and fails the same way). On
    exit, fails when a file of the folder was changed, added or removed since it was built.
    """
    root = _run_folder(tmp_path_factory) / "shared"
    folder = root / name
    stem = name.replace("/", "-")
    marker = root / f"{stem}.pickle"
    folder.parent.mkdir(parents=True, exist_ok=True)
    with (root / f"{stem}.lock").open("w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # released when the file is closed
        if not marker.exists():
            shutil.rmtree(folder, ignore_errors=True)  # what a failed build left
            value = build(folder)
            tmp = marker.with_suffix(".tmp")
            tmp.write_bytes(pickle.dumps((value, _listing(folder))))
            tmp.replace(marker)
    value, listing = pickle.loads(marker.read_bytes())
    yield folder, value
    now = _listing(folder)
    changed = sorted(k for k in listing.keys() | now.keys() if listing.get(k) != now.get(k))
    if changed:
        pytest.fail(f"a test wrote into the shared fixture {folder}: {', '.join(changed[:5])}")


PAPER_COHORT = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"


def _generated(spec: Path, n_subjects: int, seed: int) -> Callable[[Path], None]:
    """A ``build`` for ``shared``: ``generate_study(spec, n_subjects, seed)`` into the folder."""

    def build(folder: Path) -> None:
        from pipeline.kinds.shoulder.synth.cohort import generate_study

        generate_study(spec, n_subjects, seed, folder, jobs=2)

    return build


@pytest.fixture(scope="session")
def paper_study(tmp_path_factory) -> Iterator[Path]:
    """The paper cohort's model with 3 subjects (seed 7), generated once per test run."""
    with shared(tmp_path_factory, "paper/study", _generated(PAPER_COHORT, 3, 7)) as (study, _):
        yield study


@pytest.fixture(scope="session")
def paper_run(tmp_path_factory, paper_study) -> Iterator[tuple[Path, Any]]:
    """``(out_dir, RunResult)`` of ``run_study`` on ``paper_study`` with its report (HTML and
    PDF) and ``formats=("csv", "parquet")``, run once per test run; tests that need only
    tables reuse it. Read it, never write to it (copy it first)."""
    from pipeline.runner.study import run_study

    def build(out: Path):
        return run_study(paper_study, out, jobs=2, formats=("csv", "parquet"))

    # beside the study: tests find one from the other
    with shared(tmp_path_factory, "paper/out", build) as (out, result):
        yield out, result


@pytest.fixture(scope="session")
def small_study(tmp_path_factory) -> Iterator[Path]:
    """The paper cohort's model with 1 subject (seed 1), generated once per test run."""
    with shared(tmp_path_factory, "small/study", _generated(PAPER_COHORT, 1, 1)) as (study, _):
        yield study


@pytest.fixture(scope="session")
def small_run(tmp_path_factory, small_study) -> Iterator[tuple[Path, Any]]:
    """``(out_dir, RunResult)`` of ``run_study`` on ``small_study``, tables only (no report),
    run once per test run beside the study. Read it, never write to it (copy it first)."""
    from pipeline.runner.study import run_study

    def build(out: Path):
        return run_study(small_study, out, jobs=1, report=False)

    with shared(tmp_path_factory, "small/out", build) as (out, result):
        yield out, result


FAULTS_COHORT = REPO / "pipeline/kinds/shoulder/cohorts/test-cohort.toml"


@pytest.fixture(scope="session")
def faults_study(tmp_path_factory) -> Iterator[Path]:
    """The test cohort (one of each fault kind, all on sub-01) with 3 subjects (seed 1),
    generated once per test run."""
    with shared(tmp_path_factory, "faults/study", _generated(FAULTS_COHORT, 3, 1)) as (study, _):
        yield study


@pytest.fixture(scope="session")
def faults_run(tmp_path_factory, faults_study) -> Iterator[tuple[Path, int]]:
    """``(out_dir, exit code)`` of ``exocompat run`` on ``faults_study`` with its HTML report
    (the PDF is not rendered: the report tests check it), run once per test run beside the
    study. Read it, never write to it (copy it first)."""
    from pipeline.cli import main

    def build(out: Path) -> int:
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr("pipeline.reporting.builder.print_pdf", lambda html: None)
            mp.setattr("pipeline.reporting.builder.finish_pdf", lambda layout, figures: b"%PDF-")
            return main(["run", str(faults_study), "--out", str(out), "--jobs", "2", "--quiet"])

    with shared(tmp_path_factory, "faults/out", build) as (out, code):
        yield out, code


#: The session fixtures built once per test run by ``shared`` (one worker builds, the others wait).
SHARED_FIXTURES = frozenset(
    ("paper_study", "paper_run", "small_study", "small_run", "faults_study", "faults_run")
)


@pytest.hookimpl(trylast=True)  # after -m and -k have deselected: order what runs
def pytest_collection_modifyitems(config, items):
    """Order the test files for ``-n 2 --dist loadfile --no-loadscope-reorder`` (the Makefile):
    files with slow tests first, so that the long ones start at once and the many short ones
    fill the other worker instead of one long file running alone at the end; and within each
    group, first the file that first needs each shared fixture (it builds it), then the files
    that need none, then the other files that need one. A worker that reaches a fixture which
    the other is still building waits for it: so the file after a builder needs nothing
    shared. A stable sort on each file's first position, the same in every worker."""
    slow_files = {item.path for item in items if item.get_closest_marker("slow")}
    builders, uses = set(), {}
    seen: set[str] = set()
    for item in items:
        needed = SHARED_FIXTURES.intersection(item.fixturenames)
        uses[item.path] = uses.get(item.path, False) or bool(needed)
        if needed - seen:
            builders.add(item.path)
            seen |= needed

    def rank(item) -> tuple[bool, int]:
        role = 0 if item.path in builders else 2 if uses[item.path] else 1
        return item.path not in slow_files, role

    items.sort(key=rank)
