"""The Dask executor on toy plans: it equals the serial reference, spreads a subject's trials
over workers, survives a killed worker, and measures what each task sends back."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from pipeline.core.errors import UsageError
from pipeline.runner import dask_executor
from pipeline.runner.dask_executor import DaskStats, iter_dask, run_dask
from pipeline.runner.plan import Task, TaskResult, run_serial
from tests.test_runner_plan import add, plan


@pytest.mark.slow
def test_import_and_help_do_not_import_dask():
    code = (
        "import sys, contextlib, io, pipeline, pipeline.cli\n"
        "with contextlib.redirect_stdout(io.StringIO()), contextlib.suppress(SystemExit):\n"
        "    pipeline.cli.main(['run', '--help'])\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('dask', 'distributed')))\n"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "[]"


def where(a, *deps):
    """A task: its row names the process that ran it (its payload is ``a`` plus the deps')."""
    return TaskResult(rows={"t.csv": [{"pid": os.getpid()}]}, payload=a + sum(deps))


def slow_add(marker_dir, a, *deps):
    """``add`` after writing this process's PID to ``marker_dir`` and waiting 0.5 s."""
    (Path(marker_dir) / f"{os.getpid()}-{a}").touch()
    time.sleep(0.5)
    return add(a, *deps)


@pytest.mark.slow
def test_dask_equals_serial_and_reports_subjects_in_order():
    done, stats = [], DaskStats()
    results = run_dask(plan(), workers=2, on_subject_done=done.append, stats=stats)
    assert results == run_serial(plan())
    assert list(results) == [t.key for t in plan()]
    assert done == ["sub-01", "sub-02", "sub-03"]
    assert set(stats.result_bytes) == {t.key for t in plan()}
    assert all(100 < n < 2000 for n in stats.result_bytes.values())
    assert stats.dashboard.startswith("http")


@pytest.mark.slow
def test_one_subjects_trials_run_on_several_workers():
    tasks = [Task(f"sub-01/t{i}", "sub-01", where, (i,)) for i in range(12)]
    tasks.append(Task("sub-01/metrics", "sub-01", add, (0,), tuple(t.key for t in tasks)))
    results = run_dask(tasks, workers=2)
    assert results["sub-01/metrics"].payload == sum(range(12))
    pids = {results[f"sub-01/t{i}"].rows["t.csv"][0]["pid"] for i in range(12)}
    assert len(pids) == 2


def timed(a, *deps):
    """``add``'s payload (``a`` plus the deps') after 20 ms; its row holds when it started and
    ended (s)."""
    start = time.time()
    time.sleep(0.02)
    row = {"start": start, "end": time.time()}
    return TaskResult(rows={"t.csv": [row]}, payload=a + sum(deps))


def root(a):
    """A trial without dependencies (calib, cor, an MVC), timed."""
    return timed(a)


def trial(a, *deps):
    """A task trial, timed."""
    return timed(a, *deps)


def metrics(a, *deps):
    """A subject's metrics, timed."""
    return timed(a, *deps)


def shoulder_like_plan(n_subjects: int) -> list[Task]:
    """Per subject, as the shoulder kind: five trials without dependencies (calib, cor, MVC),
    four task trials that need all five, and the metrics that need the four."""
    tasks = []
    for n in range(1, n_subjects + 1):
        s = f"sub-{n:02d}"
        roots = [Task(f"{s}/r{i}", s, root, (i,)) for i in range(5)]
        trials = [Task(f"{s}/t{i}", s, trial, (i,), tuple(r.key for r in roots)) for i in range(4)]
        tasks += [*roots, *trials, Task(f"{s}/m", s, metrics, (0,), tuple(t.key for t in trials))]
    return tasks


@pytest.mark.slow
def test_subjects_are_computed_in_plan_order():
    """The first subject is done before the last one starts: its results reach the caller
    (which writes them out) while the cluster works on, and the workers do not hold the whole
    study's results to the end. Under one Dask task group for every stage, the first
    subject's last root trials waited in the scheduler's queue until the workers ran dry."""
    tasks = shoulder_like_plan(8)
    results = run_dask(tasks, workers=2)
    times = {k: r.rows["t.csv"][0] for k, r in results.items()}
    first_done = max(t["end"] for k, t in times.items() if k.startswith("sub-01/"))
    last_started = min(t["start"] for k, t in times.items() if k.startswith("sub-08/"))
    assert first_done < last_started


@pytest.mark.slow
def test_the_scheduler_holds_a_few_subjects_at_a_time(monkeypatch):
    """With room for two subjects per worker thread, the scheduler holds the subject just
    handed over (its release is on its way) and the next one, never a subject further ahead,
    while eight are run; at the end it holds nothing, and the results equal the serial
    reference."""
    from distributed import LocalCluster

    monkeypatch.setattr(dask_executor, "IN_FLIGHT_PER_THREAD", 2)
    monkeypatch.setattr(dask_executor, "MIN_IN_FLIGHT", 1)
    tasks = shoulder_like_plan(8)
    held, results = [], {}
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster:
        for _, subject_results in iter_dask(tasks, scheduler=cluster.scheduler_address):
            held.append({int(key[1][4:6]) for key in list(cluster.scheduler.tasks)})
            results.update(subject_results)
        deadline = time.monotonic() + 10
        while cluster.scheduler.tasks and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not cluster.scheduler.tasks
    assert [r.payload for r in results.values()] == [r.payload for r in run_serial(tasks).values()]
    for n, subjects in enumerate(held, start=1):  # sub-n was handed over
        assert subjects <= {n, n + 1}
    assert 2 in held[0]  # the next subject was waiting


def test_each_stage_is_a_dask_task_group_of_its_own():
    from dask.utils import key_split

    tasks = shoulder_like_plan(1)
    keys = [dask_executor.graph_key(t, "0123abcd") for t in tasks]
    assert {key_split(k) for k in keys} == {"root", "trial", "metrics"}
    assert [k[1] for k in keys] == [t.key for t in tasks]


@pytest.mark.slow
def test_a_killed_worker_is_replaced_and_the_results_are_complete(tmp_path):
    """A worker is killed (SIGKILL) while it runs a task; Dask reruns its tasks elsewhere."""
    import threading

    tasks = []
    for s in ("sub-01", "sub-02", "sub-03"):
        tasks += [Task(f"{s}/t{i}", s, slow_add, (str(tmp_path), i)) for i in range(4)]
        tasks.append(Task(f"{s}/metrics", s, add, (0,), tuple(f"{s}/t{i}" for i in range(4))))
    killed = []

    def kill_first_worker():
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline and not killed:
            markers = list(tmp_path.glob("*-*"))
            if markers:
                pid = int(markers[0].name.split("-")[0])
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.05)

    killer = threading.Thread(target=kill_first_worker)
    killer.start()
    results = run_dask(tasks, workers=2)
    killer.join()
    assert killed, "no worker started a task"
    expected = run_serial([Task(t.key, t.subject, add, t.args[1:], t.deps) for t in tasks])
    assert results == expected
    pids = {int(m.name.split("-")[0]) for m in tmp_path.glob("*-*")}
    assert len(pids) >= 2 and killed[0] in pids


@pytest.mark.slow
def test_local_cluster_workers_keep_glibcs_own_trim_threshold():
    """Dask's default MALLOC_TRIM_THRESHOLD_ made the workers fault freed arrays in again
    (3.5x the system time at 64 subjects); the local cluster's workers run without it, and
    keep Dask's other settings (one BLAS thread per worker)."""
    import dask

    with dask_executor._connected(None, 1, 1) as client:
        env = client.run(lambda: dict(os.environ))
    (worker_env,) = env.values()
    assert dask.config.get("distributed.nanny.pre-spawn-environ")["MALLOC_TRIM_THRESHOLD_"]
    assert "MALLOC_TRIM_THRESHOLD_" not in worker_env
    assert worker_env["OMP_NUM_THREADS"] == "1"


@pytest.mark.slow
def test_local_cluster_processes_keep_house_less_often():
    """The workers and the scheduler run with ``HOUSEKEEPING``, not Dask's defaults (the
    worker's profiler on, a 20-ms event-loop tick, 1,000-entry logs), and the caller's
    settings are back afterwards."""
    import dask
    import distributed  # noqa: F401  (its defaults join dask.config on import)

    names = list(dask_executor.HOUSEKEEPING)
    before = [dask.config.get(n) for n in names]
    assert before != list(dask_executor.HOUSEKEEPING.values())
    with dask_executor._connected(None, 1, 1) as client:
        workers = client.run(lambda: [dask.config.get(n) for n in names])
        scheduler = client.run_on_scheduler(lambda: [dask.config.get(n) for n in names])
    assert list(workers.values()) == [list(dask_executor.HOUSEKEEPING.values())]
    assert scheduler == list(dask_executor.HOUSEKEEPING.values())
    assert [dask.config.get(n) for n in names] == before


_PRELOAD_CHECK = """
import sys
from pipeline.runner import dask_executor
dask_executor.warm_up({modules!r})
with dask_executor._connected(None, 2, 1) as client:
    loaded = client.run(lambda: "pipeline.kinds.armswing" in sys.modules)
print(sorted(loaded.values()), "pipeline.kinds.armswing" in sys.modules)
"""


@pytest.mark.slow
@pytest.mark.skipif(dask_executor._fork_method() is None, reason="no fork server on this OS")
def test_local_cluster_workers_fork_from_a_server_with_the_kinds_modules_loaded():
    """``warm_up`` starts the fork server with the kind's module imported: both workers have it
    before any task, though neither the client process nor a task imported it; without it
    in the preload the workers do not (a fresh process each: the server lives as long as
    its parent)."""
    for modules, expected in (
        (["pipeline.kinds.armswing"], "[True, True]"),
        ([], "[False, False]"),
    ):
        done = subprocess.run(
            [sys.executable, "-c", _PRELOAD_CHECK.format(modules=modules)],
            capture_output=True,
            text=True,
            check=True,
            timeout=120,
        )
        assert done.stdout.split("\n")[-2] == f"{expected} False"


@pytest.mark.slow
def test_bad_worker_count_and_unreachable_scheduler_are_usage_errors(monkeypatch):
    with pytest.raises(UsageError, match="--workers"):
        run_dask(plan(), workers=0)
    with pytest.raises(UsageError, match="cannot connect"):
        run_dask(plan(), scheduler="tcp://127.0.0.1:9", workers=1, connect_timeout_s=1.0)
    cross = [Task("x/a", "x", add, (1,)), Task("y/b", "y", add, (1,), ("x/a",))]
    with pytest.raises(ValueError, match="another subject"):  # before any cluster starts
        run_dask(cross, scheduler="tcp://127.0.0.1:9", workers=1)


@pytest.mark.slow
def test_two_studies_with_the_same_keys_share_a_running_scheduler():
    """Two sites' plans (both ``sub-01``..., other inputs) at once on one cluster (--scheduler)."""
    import threading

    from distributed import LocalCluster

    site_b = [Task(t.key, t.subject, t.fn, (t.args[0] * 2,), t.deps) for t in plan()]
    results = {}
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        runs = [
            threading.Thread(
                target=lambda name, tasks: results.update(
                    {name: run_dask(tasks, scheduler=cluster.scheduler_address)}
                ),
                args=(name, tasks),
            )
            for name, tasks in (("a", plan()), ("b", site_b))
        ]
        for r in runs:
            r.start()
        for r in runs:
            r.join()
    assert results["a"] == run_serial(plan())
    assert results["b"] == run_serial(site_b)
    assert results["a"] != results["b"]
