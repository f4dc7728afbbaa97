"""Run a plan on Dask: one graph node per task, the plan's dependencies as the graph's edges.

``run_dask(tasks, scheduler=None, workers=N)`` submits every task of the plan (one per trial,
plus each subject's metrics) to a ``distributed`` cluster, each with the futures of its
dependencies, so one subject's trials spread over all workers. Without a scheduler address it
starts a ``LocalCluster`` of ``workers`` single-threaded worker processes; with one
(``tcp://host:8786``) it connects to that running cluster, whose workers must see the study
folder at the same path (docs/scale.md).

The results equal ``run_serial``'s: tasks are pure functions of their arguments and their
dependencies' payloads, and the caller assembles the tables in plan order. A worker that dies
mid-task is replaced and its tasks rerun (``retries`` per task, set explicitly); a task that
raises is the kind's guard's business (a qc row), never the executor's; Dask reruns it too
(``retries``) in case the fault was the worker's, not the task's.

Dask is an optional dependency (``pip install exocompat[dask]``), imported only here.
"""

from __future__ import annotations

import logging
import pickle
import uuid
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from typing import Any

from pipeline.errors import UsageError
from pipeline.runner.plan import Task, TaskResult, by_subject, call, check_plan, collect

CONNECT_TIMEOUT = "20s"  # to reach a --scheduler address before giving up
RETRIES = 3  # reruns of a task whose worker died; a task that raises is not retried by Dask


@dataclass
class DaskStats:
    """What a Dask run moved and where: filled by ``run_dask`` when passed in.

    ``result_bytes`` maps a task key to the size in bytes of its pickled ``TaskResult`` (what
    the worker sends back); ``dashboard`` is the local cluster's dashboard address, or "".
    """

    result_bytes: dict[str, int] = field(default_factory=dict)
    dashboard: str = ""


def require_distributed() -> None:
    """Raise a one-line UsageError when dask.distributed is not installed."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        raise UsageError(
            "--executor dask needs dask and distributed: pip install 'exocompat[dask]'"
        ) from None


def _run_task(task: Task, *deps: tuple[TaskResult, int]) -> tuple[TaskResult, int]:
    """A graph node: run ``task`` with its dependencies' payloads (``deps`` are their nodes'
    values); its result and the size in bytes of that result pickled, as sent back."""
    result = call(task, [r.payload for r, _ in deps])
    return result, len(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))


def _client(scheduler: str | None, workers: int, retries: int):
    """A ``distributed.Client``: connected to ``scheduler``, or to a new LocalCluster whose
    scheduler reruns a task up to ``retries`` times when its worker dies."""
    require_distributed()
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        try:
            return Client(scheduler, timeout=CONNECT_TIMEOUT)
        except OSError as exc:
            raise UsageError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
    # Dask sets MALLOC_TRIM_THRESHOLD_ in its workers to hand freed memory back to the OS at
    # once; the stages allocate and free large arrays all the time, so each one is faulted
    # in again: at 64 subjects 32 s of system time against 9 s, and 119 s against 96 s of wall.
    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    settings = {
        "distributed.scheduler.allowed-failures": retries,
        "distributed.nanny.pre-spawn-environ": environ,
    }
    with dask.config.set(settings):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
    return Client(cluster)


def run_dask(
    tasks: Sequence[Task],
    *,
    scheduler: str | None = None,
    workers: int = 2,
    on_subject_done: Callable[[str], None] | None = None,
    on_dashboard: Callable[[str], None] | None = None,
    stats: DaskStats | None = None,
    retries: int = RETRIES,
) -> dict[str, TaskResult]:
    """Run ``tasks`` as a Dask graph; the same results as ``run_serial(tasks)``, in plan order
    (``iter_dask`` collected; ``on_subject_done(subject)`` in subject order)."""
    per_subject = iter_dask(
        tasks,
        scheduler=scheduler,
        workers=workers,
        on_dashboard=on_dashboard,
        stats=stats,
        retries=retries,
    )
    return collect(per_subject, on_subject_done)


def iter_dask(
    tasks: Sequence[Task],
    *,
    scheduler: str | None = None,
    workers: int = 2,
    on_dashboard: Callable[[str], None] | None = None,
    stats: DaskStats | None = None,
    retries: int = RETRIES,
) -> Iterator[tuple[str, dict[str, TaskResult]]]:
    """(subject, its tasks' results in plan order) as each subject's tasks are all done, in
    subject order, from a Dask graph of every task.

    ``workers`` is the number of worker processes of the local cluster (ignored with a
    ``scheduler`` address); ``on_dashboard(address)`` is called once when a local cluster
    starts. A subject's futures are released once gathered, so neither the cluster nor the
    caller keeps the results of the subjects already handed over.
    """
    check_plan(tasks)
    if workers < 1:
        raise UsageError("--workers must be at least 1")
    stats = stats if stats is not None else DaskStats()
    client = _client(scheduler, workers, retries)
    run_id = uuid.uuid4().hex[:8]  # a rerun on a long-lived cluster never meets old keys
    cluster = None if scheduler else client.cluster
    try:
        if cluster is not None:
            stats.dashboard = client.dashboard_link or ""
            if on_dashboard and stats.dashboard:
                on_dashboard(stats.dashboard)
        futures: dict[str, Any] = {}
        for t in tasks:
            futures[t.key] = client.submit(
                _run_task,
                t,
                *[futures[d] for d in t.deps],
                key=f"exocompat-{run_id}-{t.key}",
                pure=False,
                retries=retries,
            )
        for subject, group in by_subject(tasks).items():
            values = client.gather([futures.pop(t.key) for t in group])
            results: dict[str, TaskResult] = {}
            for t, (result, size) in zip(group, values, strict=True):
                results[t.key] = result
                stats.result_bytes[t.key] = size
            yield subject, results
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
