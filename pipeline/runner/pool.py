"""The local process pool, surviving a worker that dies (``kill -9``, the OOM killer).

A dead worker breaks a ``ProcessPoolExecutor``: every subject it holds fails with
``BrokenProcessPool``. The subjects the broken pool held are then suspects (the one that killed
it is among them, or nothing did: the kill came from outside) and rerun apart: task after task,
each in a process of its own (``run_isolated``), while a new pool goes on with the others. A
task whose process dies ``1 + retries`` times becomes a qc ``error`` row, ``worker-died``, for
its trial, and its dependents get a ``None`` payload, as for any failed trial. The tasks are
pure functions of their arguments, so a rerun gives the results a clean run gives.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from concurrent.futures.thread import ThreadPoolExecutor

from pipeline.results.tables import qc_row
from pipeline.runner.plan import (
    Task,
    TaskResult,
    by_subject,
    call,
    check_plan,
    check_within_subjects,
    collect,
    run_serial,
)
from pipeline.runner.trial import TrialInput, error_row

RETRIES = 2  # reruns of a task whose process died, before it becomes a qc row
# Subjects submitted per worker: one running and one queued, so a worker that finishes starts
# the next subject while this process is busy taking in the last one. (A broken pool makes all
# of them suspects; rerun apart, a task costs one fork more.)
AHEAD = 2


def iter_pool(
    groups: Mapping[str, Sequence[Task]], jobs: int, retries: int = RETRIES
) -> Iterator[tuple[str, dict[str, TaskResult]]]:
    """(subject, its tasks' results in plan order) in subject order, from ``jobs`` processes
    running one subject's tasks per call (``groups``: subject -> its tasks, in plan order)."""
    order = list(groups)
    queue = deque(order)  # to submit, in plan order
    suspects: set[str] = set()  # held by a pool that broke: rerun task by task
    ready: dict[str, dict[str, TaskResult]] = {}
    owner: dict[Future, ProcessPoolExecutor | None] = {}  # None: an isolated run (a thread)
    running: dict[Future, str] = {}
    pool: ProcessPoolExecutor | None = None
    isolated = ThreadPoolExecutor(max_workers=jobs)  # each thread waits on its own processes
    turn = 0
    try:
        while turn < len(order):
            while queue and len(running) < AHEAD * jobs:
                subject = queue.popleft()
                if subject in suspects:
                    future = isolated.submit(run_isolated, groups[subject], retries)
                    owner[future] = None
                else:
                    pool = pool or ProcessPoolExecutor(max_workers=min(jobs, len(order)))
                    future = pool.submit(run_serial, groups[subject])
                    owner[future] = pool
                running[future] = subject
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            broken: set[ProcessPoolExecutor] = set()
            for future in finished:
                try:
                    ready[running[future]] = future.result()
                except BrokenProcessPool:
                    broken.add(owner[future])
                    continue
                del running[future], owner[future]
            for dead in broken:  # every subject it held is a suspect, rerun apart
                lost = [f for f in running if owner[f] is dead]
                suspects.update(running[f] for f in lost)
                queue.extendleft(sorted((running.pop(f) for f in lost), key=order.index)[::-1])
                for f in lost:
                    del owner[f]
                dead.shutdown(wait=False)
                pool = None if pool is dead else pool
            while turn < len(order) and order[turn] in ready:
                yield order[turn], ready.pop(order[turn])
                turn += 1
    finally:
        if pool is not None:
            pool.shutdown(wait=True, cancel_futures=True)
        isolated.shutdown(wait=True, cancel_futures=True)


def run_isolated(tasks: Sequence[Task], retries: int) -> dict[str, TaskResult]:
    """``run_serial(tasks)`` with each task in a process of its own, run again when that
    process dies, at most ``retries`` times; then the task's result is a ``worker-died`` row."""
    results: dict[str, TaskResult] = {}
    for task in tasks:
        payloads = [results[d].payload for d in task.deps]
        for _ in range(1 + retries):
            with ProcessPoolExecutor(max_workers=1) as solo:
                try:
                    results[task.key] = solo.submit(call, task, payloads).result()
                    break
                except BrokenProcessPool:
                    continue
        else:
            results[task.key] = worker_died(task, 1 + retries)
    return results


def worker_died(task: Task, times: int) -> TaskResult:
    """The result of a task whose process died ``times`` times: one qc ``error`` row naming its
    trial (the task's ``TrialInput``) or, for a subject step, the task."""
    why = f"the worker process running it died {times} times (killed, or out of memory)"
    inp = next((a for a in task.args if isinstance(a, TrialInput)), None)
    if inp is not None:
        row = error_row(inp, "worker-died", f"{inp.path}: excluded: {why}")
    else:
        row = qc_row(task.subject, "", "", "runner", "error", "worker-died", f"{task.key}: {why}")
    return TaskResult(rows={"qc.csv": [row]})


def run_local(
    tasks: Sequence[Task],
    *,
    jobs: int = 1,
    on_subject_done: Callable[[str], None] | None = None,
) -> dict[str, TaskResult]:
    """Every task's result (task key -> result) of ``iter_local``; ``on_subject_done(subject)``
    in subject order as each finishes."""
    return collect(iter_local(tasks, jobs=jobs), on_subject_done)


def iter_local(
    tasks: Sequence[Task], *, jobs: int = 1
) -> Iterator[tuple[str, dict[str, TaskResult]]]:
    """(subject, its tasks' results in plan order) as each subject finishes, in subject order,
    from ``jobs`` local worker processes (one subject's tasks per process call).

    Dependencies must stay within a subject (the local pool ships a subject's tasks together);
    a worker that dies does not stop the run (``iter_pool``).
    A subject's results are handed over and dropped, so the caller holds one at a time.
    """
    check_plan(tasks)
    check_within_subjects(tasks)
    groups = by_subject(tasks)
    if jobs <= 1 or len(groups) <= 1:
        for subject, group in groups.items():
            yield subject, run_serial(group)
        return
    yield from iter_pool(groups, jobs)  # a killed worker's subjects are rerun
