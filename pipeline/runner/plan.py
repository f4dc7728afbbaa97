"""A study's work as a plan: per-trial tasks with their real dependencies, run by an executor.

A study kind turns the trials it found into a list of ``Task`` (``StudyKind.plan``): for the
shoulder-compatibility study calib, cor and the MVC trials, then every task trial (which needs
them), then the subject's metrics (which need the task trials). An executor runs the list and
returns every task's ``TaskResult``; which executor (one process, a local pool, a Dask cluster)
never changes a result, because the tables are assembled in plan order, not completion order.

Contract of a task's ``fn``: a module-level function (so worker processes and Dask can pickle
it), called as ``fn(*task.args, *[results[d].payload for d in task.deps])``, returning a
``TaskResult``. It must not raise for an expected fault: the kind's guard turns a fault into qc
rows and a ``None`` payload, which dependents receive as ``None``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any


@dataclass
class TaskResult:
    """What a task returns: table rows, the payload its dependents get, bookkeeping.

    ``rows`` maps a table name (``kinematics.csv``) to its new rows; ``tracebacks`` are the
    unexpected errors met (for ``errors.log``); ``cache_hits``/``cache_misses`` count the result
    store's answers.
    """

    rows: dict[str, list[dict]] = field(default_factory=dict)
    payload: Any = None
    tracebacks: list[str] = field(default_factory=list)
    cache_hits: int = 0
    cache_misses: int = 0


@dataclass(frozen=True)
class Task:
    """One unit of work: usually one trial of one subject, or one subject's metrics.

    ``key`` is unique in the study (``"sub-01/calib"``); ``subject`` groups a subject's tasks
    (progress is reported per subject); ``deps`` are keys of earlier tasks of the plan whose
    payloads are appended to ``args``, in that order.
    """

    key: str
    subject: str
    fn: Callable[..., TaskResult]
    args: tuple = ()
    deps: tuple[str, ...] = ()


def check_plan(tasks: Sequence[Task]) -> None:
    """Raise ValueError unless keys are unique and every dependency is an earlier task."""
    seen: set[str] = set()
    for t in tasks:
        if t.key in seen:
            raise ValueError(f"plan: task {t.key!r} appears twice")
        missing = [d for d in t.deps if d not in seen]
        if missing:
            raise ValueError(f"plan: task {t.key!r} depends on {missing}, not earlier tasks")
        seen.add(t.key)


def check_within_subjects(tasks: Sequence[Task]) -> None:
    """Raise ValueError if a task depends on another subject's task: executors ship and
    release a subject's tasks together."""
    subject_of = {t.key: t.subject for t in tasks}
    for t in tasks:
        if any(subject_of[d] != t.subject for d in t.deps):
            raise ValueError(f"plan: task {t.key!r} depends on another subject's task")


def call(task: Task, dep_payloads: Iterable[Any]) -> TaskResult:
    """Run one task with its dependencies' payloads."""
    return task.fn(*task.args, *dep_payloads)


def run_serial(tasks: Sequence[Task]) -> dict[str, TaskResult]:
    """Run ``tasks`` in plan order in this process: the reference every executor must equal."""
    check_plan(tasks)
    results: dict[str, TaskResult] = {}
    for t in tasks:
        results[t.key] = call(t, [results[d].payload for d in t.deps])
    return results


def by_subject(tasks: Sequence[Task]) -> dict[str, list[Task]]:
    """The plan split per subject, each part in plan order (subjects in first-seen order)."""
    groups: dict[str, list[Task]] = {}
    for t in tasks:
        groups.setdefault(t.subject, []).append(t)
    return groups


def collect(
    per_subject: Iterable[tuple[str, dict[str, TaskResult]]],
    on_subject_done: Callable[[str], None] | None = None,
) -> dict[str, TaskResult]:
    """The results of a per-subject stream merged (task key -> result, in plan order)."""
    results: dict[str, TaskResult] = {}
    for subject, subject_results in per_subject:
        results.update(subject_results)
        if on_subject_done is not None:
            on_subject_done(subject)
    return results
