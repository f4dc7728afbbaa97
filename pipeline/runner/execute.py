"""Which executor runs a study's plan: the local process pool (default) or a Dask cluster.

Both return what ``run_serial`` returns, so the choice never changes a table
(docs/scale.md). Dask is imported only when ``executor="dask"``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pipeline.core.errors import UsageError
from pipeline.runner.dask_executor import CONNECT_TIMEOUT_S
from pipeline.runner.plan import Task, TaskResult, collect
from pipeline.runner.pool import iter_local

EXECUTORS = ("local", "dask")


@dataclass(frozen=True)
class Executor:
    """How to run a plan: ``name`` (``local`` or ``dask``); ``jobs``, the local pool's worker
    processes; ``scheduler``, a Dask scheduler address (``tcp://host:8786``; ``None`` starts a
    LocalCluster); ``workers``, that LocalCluster's worker processes (default: ``jobs``);
    ``connect_timeout_s``, how long a ``scheduler`` has to answer; ``log_file``, where Dask's
    log records go (``OUT/dask.log`` in a run) instead of the console."""

    name: str = "local"
    jobs: int = 1
    scheduler: str | None = None
    workers: int | None = None
    connect_timeout_s: float = CONNECT_TIMEOUT_S
    log_file: Path | None = None

    def __post_init__(self):
        if self.name not in EXECUTORS:
            raise UsageError(f"--executor {self.name!r}: choose from {', '.join(EXECUTORS)}")
        if self.name == "local" and (self.scheduler or self.workers):
            raise UsageError("--scheduler and --workers need --executor dask")
        if self.workers is not None and self.workers < 1:
            raise UsageError("--workers must be at least 1")
        if not 0 < self.connect_timeout_s <= 3600:  # NaN fails too
            raise UsageError(
                f"--connect-timeout {self.connect_timeout_s}: give seconds in (0, 3600]"
            )


def prepare(executor: Executor, modules: Sequence[str] = ()) -> None:
    """Start, before the plan exists, what ``executor`` is slow to start: for a Dask local
    cluster, the process its workers fork from, with ``modules`` imported in it
    (``dask_executor.warm_up``), so that import overlaps the hashing of the recordings; for a
    ``scheduler``, that it answers (``dask_executor.probe_scheduler``)."""
    if executor.name == "dask" and executor.scheduler is None:
        from pipeline.runner.dask_executor import warm_up

        warm_up(modules)
    elif executor.name == "dask":  # a wrong address fails now, not after the hashing
        from pipeline.runner.dask_executor import probe_scheduler

        probe_scheduler(executor.scheduler, executor.connect_timeout_s)


def run_plan(
    tasks: Sequence[Task],
    executor: Executor,
    *,
    on_subject_done: Callable[[str], None] | None = None,
    on_note: Callable[[str], None] | None = None,
) -> dict[str, TaskResult]:
    """Run ``tasks`` with ``executor``; ``on_subject_done(subject)`` in subject order,
    ``on_note(line)`` with the dashboard's address when a Dask LocalCluster starts."""
    return collect(iter_plan(tasks, executor, on_note=on_note), on_subject_done)


def iter_plan(
    tasks: Sequence[Task], executor: Executor, *, on_note: Callable[[str], None] | None = None
) -> Iterator[tuple[str, dict[str, TaskResult]]]:
    """(subject, its tasks' results in plan order), subject after subject in plan order, as
    ``executor`` finishes them (``on_note`` as for ``run_plan``)."""
    if executor.name == "local":
        return iter_local(tasks, jobs=executor.jobs)
    from pipeline.runner.dask_executor import iter_dask

    workers = executor.workers or executor.jobs
    note = on_note or (lambda line: None)
    return iter_dask(
        tasks,
        scheduler=executor.scheduler,
        workers=workers,
        on_dashboard=lambda a: note(f"dask: local cluster of {workers} workers, dashboard {a}"),
        connect_timeout_s=executor.connect_timeout_s,
        log_file=executor.log_file,
        on_note=note,
    )


def map_on(executor: Executor, fn: Callable[[Any], Any], items: Sequence[Any]) -> list:
    """``[fn(item) for item in items]``, in the items' order, on ``executor``'s workers.

    For the cohort step's independent parts (the SPM families): ``local`` and a Dask local
    cluster, a pool of as many processes on this machine (``jobs``; the cluster's ``workers``),
    one item at a time to whichever is free; a Dask ``scheduler``, its cluster's workers. One
    item, or one worker: this process. ``fn`` and the items must pickle.
    """
    items = list(items)
    if executor.name == "dask" and executor.scheduler is not None and len(items) > 1:
        from pipeline.runner.dask_executor import map_dask

        return map_dask(
            executor.scheduler,
            fn,
            items,
            connect_timeout_s=executor.connect_timeout_s,
            log_file=executor.log_file,
        )
    workers = min(executor.workers or executor.jobs, len(items))
    if workers <= 1:
        return [fn(item) for item in items]
    try:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            return list(pool.map(fn, items))
    except BrokenProcessPool:  # a worker was killed (OOM, kill -9): the parts are pure, redo here
        return [fn(item) for item in items]
