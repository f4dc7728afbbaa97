"""Scaling out (docs/scale.md): the Dask executor and partial runs give the local run's bytes.

On a copy of the session's 3-subject paper cohort with two faults (one corrupt task trial, one
missing MVC trial): ``--executor dask --scheduler`` on a running 2-worker cluster, the same
with a worker killed mid-run, and ``--subjects`` subsets run one after another into one OUT
(the last on a LocalCluster of its own), each against the local pool's tables, file by file.
"""

from __future__ import annotations

import os
import shutil
import signal
import threading
import time
from pathlib import Path

import pytest

from pipeline.cli import main

CORRUPT = "sub-02/sub-02_cond-locked_task-abd-frontal.mcap"
MISSING = "sub-03/sub-03_task-mvc-TD.mcap"

pytestmark = pytest.mark.slow  # runs of a generated cohort


def tables_of(out: Path) -> dict[str, bytes]:
    """Every file of OUT/tables by name, as bytes."""
    return {p.name: p.read_bytes() for p in sorted((out / "tables").iterdir())}


def run(study: Path, out: Path, *extra: str) -> int:
    """``exocompat run STUDY --out OUT --no-report --quiet EXTRA...``; its exit code."""
    return main(["run", str(study), "--out", str(out), "--no-report", "--quiet", *extra])


@pytest.fixture(scope="module")
def faulty_study(paper_study, tmp_path_factory) -> Path:
    """The session cohort with one task trial's bytes scrambled and one MVC trial removed."""
    study = tmp_path_factory.mktemp("scale") / "study"
    shutil.copytree(paper_study, study)
    data = bytearray((study / CORRUPT).read_bytes())
    data[len(data) // 3 : len(data) // 3 + 4096] = bytes(4096)
    (study / CORRUPT).write_bytes(bytes(data))
    (study / MISSING).unlink()
    return study


@pytest.fixture(scope="module")
def cluster():
    """A running 2-worker Dask cluster for ``--scheduler`` (its scheduler in this process)."""
    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": 3}):
        with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as c:
            yield c.scheduler_address


@pytest.fixture(scope="module")
def local_tables(faulty_study) -> dict[str, bytes]:
    """The reference: the local pool's tables (``--jobs 2``)."""
    out = faulty_study.parent / "out-local"
    assert run(faulty_study, out, "--jobs", "2") == 1  # the faults are excluded trials
    return tables_of(out)


def test_the_faults_are_qc_rows(local_tables):
    qc = local_tables["qc.csv"].decode()
    assert "missing-trial" in qc and "sub-03_task-mvc-TD.mcap" in qc
    assert CORRUPT.split("/")[1] in qc
    assert b"sub-03" in local_tables["kinematics.csv"]  # the rest of the study went on


def test_dask_gives_the_local_tables(faulty_study, local_tables, cluster, tmp_path):
    out = tmp_path / "out"
    assert run(faulty_study, out, "--executor", "dask", "--scheduler", cluster) == 1
    assert tables_of(out) == local_tables


def test_a_worker_killed_mid_run_still_gives_the_local_tables(
    faulty_study, local_tables, cluster, tmp_path
):
    """A worker process is killed (SIGKILL) once the first trial result is stored."""
    import psutil

    out, killed, finished = tmp_path / "out", [], threading.Event()

    def workers() -> list[int]:
        """PIDs of the cluster's worker processes (spawned children of this process)."""
        pids = []
        for child in psutil.Process().children():
            try:
                if "spawn_main" in " ".join(child.cmdline()):
                    pids.append(child.pid)
            except psutil.NoSuchProcess:  # a short-lived helper process ended meanwhile
                continue
        return pids

    def kill_a_worker():
        while not finished.is_set() and not killed:
            pids = workers()
            if pids and list((out / "cache" / "store").rglob("*.json")):
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
            time.sleep(0.05)

    killer = threading.Thread(target=kill_a_worker)
    killer.start()
    try:
        code = run(faulty_study, out, "--executor", "dask", "--scheduler", cluster)
    finally:
        finished.set()
        killer.join()
    assert killed, "no worker was killed"
    assert code == 1
    assert tables_of(out) == local_tables


def test_subject_subsets_compose_into_the_whole_study(faulty_study, local_tables, tmp_path):
    out = tmp_path / "out"
    assert run(faulty_study, out, "--subjects", "sub-02", "--jobs", "1") == 1
    first = tables_of(out)
    assert "stats_kinematics.csv" not in first  # 1 of 3 subjects: no cohort statistics yet
    assert b"sub-01" not in first["kinematics.csv"] and b"sub-02" in first["kinematics.csv"]
    assert b"sub-03" not in first["qc.csv"]  # nor sub-03's missing trial
    assert run(faulty_study, out, "--subjects", "sub-01,sub-02", "--stats") == 1
    partial = tables_of(out)
    assert "stats_kinematics.csv" in partial and b"sub-03" not in partial["kinematics.csv"]
    assert run(faulty_study, out, "--subjects", "sub-03", "--executor", "dask") == 1
    assert tables_of(out) == local_tables  # sub-01 and sub-02 came from the store


def test_unknown_subjects_and_misplaced_options_are_usage_errors(faulty_study, tmp_path, capsys):
    assert run(faulty_study, tmp_path / "o", "--subjects", "sub-01,sub-99") == 2
    assert "sub-99 not a subject of the study" in capsys.readouterr().err
    assert run(faulty_study, tmp_path / "o", "--workers", "2") == 2
    assert "need --executor dask" in capsys.readouterr().err
