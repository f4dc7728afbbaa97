"""Run a plan on Dask: one graph node per task, the plan's dependencies as the graph's edges.

``run_dask(tasks, scheduler=None, workers=N)`` submits the tasks of the plan (one per trial,
plus each subject's metrics) to a ``distributed`` cluster, each with the futures of its
dependencies, so one subject's trials spread over all workers; a few subjects at a time
(``subjects_in_flight``), in plan order (each task's priority). Without a scheduler address it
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
import multiprocessing
import os
import pickle
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pipeline.core.errors import UsageError
from pipeline.runner.plan import (
    Task,
    TaskResult,
    by_subject,
    call,
    check_plan,
    check_within_subjects,
    collect,
)

CONNECT_TIMEOUT_S = 10.0  # default of --connect-timeout: a --scheduler must answer within it
RETRIES = 3  # reruns of a task whose worker died; a task that raises is not retried by Dask
# Subjects submitted ahead of the one handed over, per worker thread: a subject has at most
# nine trials to run at once, and its first ones need its calib, cor and MVC trials done.
IN_FLIGHT_PER_THREAD = 4
MIN_IN_FLIGHT = 8  # for a cluster whose workers are still starting (a batch queue)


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


def subjects_in_flight(client: Any) -> int:
    """How many subjects' tasks the cluster may hold: ``IN_FLIGHT_PER_THREAD`` per worker
    thread it has now (read again as workers come and go), at least ``MIN_IN_FLIGHT``."""
    threads = sum(client.nthreads().values())
    return max(MIN_IN_FLIGHT, IN_FLIGHT_PER_THREAD * threads)


def graph_key(task: Task, run_id: str) -> tuple[str, str]:
    """The Dask key of ``task``: (``<fn>-<run_id>``, the plan's key).

    Dask groups tasks by the key's first part, so each stage (``calib_task``, ``task_trial``,
    ...) is a group of its own: the scheduler then holds back only the tasks without
    dependencies (its root-task queue) and sends a subject's trials as soon as their inputs
    exist. Under one group name for all, the first subject's MVC trials waited in that queue
    until the workers ran dry, and each subject's results were gathered only at the end.
    """
    return f"{task.fn.__name__}-{run_id}", task.key


def _run_task(task: Task, *deps: tuple[TaskResult, int]) -> tuple[TaskResult, int]:
    """A graph node: run ``task`` with its dependencies' payloads (``deps`` are their nodes'
    values); its result and the size in bytes of that result pickled, as sent back."""
    result = call(task, [r.payload for r, _ in deps])
    return result, len(pickle.dumps(result, protocol=pickle.HIGHEST_PROTOCOL))


def _worker_environ() -> dict[str, str]:
    """The environment Dask's nanny gives a local worker before it starts, less
    MALLOC_TRIM_THRESHOLD_.

    Dask sets MALLOC_TRIM_THRESHOLD_ in its workers to hand freed memory back to the OS at
    once; the stages allocate and free large arrays all the time, so each one is faulted in
    again: at 64 subjects 32 s of system time against 9 s, and 119 s against 96 s of wall.
    """
    import dask

    environ = dict(dask.config.get("distributed.nanny.pre-spawn-environ", {}))
    environ.pop("MALLOC_TRIM_THRESHOLD_", None)
    return {k: str(v) for k, v in environ.items() if v is not None}


def _fork_method() -> str | None:
    """``forkserver`` where this OS has it (Linux, macOS), else None (Dask's default, spawn)."""
    return "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else None


def warm_up(modules: Sequence[str] = ()) -> None:
    """Start the process a local cluster's workers are forked from, with distributed and
    ``modules`` (the study kind's) imported in it, where the OS has a fork server.

    A spawned worker imports distributed and the pipeline itself, about 2 s of CPU each, and
    the first task waits for it. Forked from the server, a worker starts with them loaded, so
    the import happens once; started before the run hashes its recordings, it overlaps them.
    The server gets the workers' environment (``_worker_environ``): numpy's BLAS reads its
    thread count when imported, there. The server starts with SIGINT ignored: on Ctrl-C the
    main process stops the cluster, and a worker does not print its own KeyboardInterrupt
    traceback. Does nothing when the server runs already (its
    modules are kept) or the OS has none.
    """
    if _fork_method() is None:
        return
    from multiprocessing import forkserver

    require_distributed()
    multiprocessing.get_context("forkserver").set_forkserver_preload(["distributed", *modules])
    environ = _worker_environ()
    saved = {k: os.environ.get(k) for k in environ}
    os.environ.update(environ)
    try:
        with _sigint_ignored():  # inherited by the server, so by every worker forked from it
            forkserver.ensure_running()
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def check_scheduler_address(address: str) -> None:
    """UsageError (one line) unless ``address`` parses as a Dask address (``tcp://host:8786``)."""
    require_distributed()
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            parse_host_port(location)
    except (ValueError, TypeError) as exc:
        raise UsageError(
            f"--scheduler {address!r}: not a Dask scheduler address, e.g. tcp://host:8786 ({exc})"
        ) from None


def probe_scheduler(address: str, timeout_s: float) -> None:
    """UsageError (one line) unless a Dask scheduler at ``address`` answers an ``identity``
    request within ``timeout_s``: a port that accepts and says nothing (not a Dask server)
    would otherwise hang the client, whose own timeout does not cover its handshake."""
    import asyncio

    check_scheduler_address(address)
    from distributed.comm import connect

    async def identity() -> dict:
        # connect's own timeout covers a refused port (OSError); ours, a silent one
        comm = await asyncio.wait_for(connect(address, timeout=timeout_s), timeout_s + 1)
        try:
            await asyncio.wait_for(comm.write({"op": "identity"}), timeout_s)
            return await asyncio.wait_for(comm.read(), timeout_s)
        finally:
            comm.abort()

    try:
        reply = asyncio.run(identity())
    except TimeoutError:
        raise UsageError(
            f"--scheduler {address}: no Dask scheduler answered within {timeout_s:g} s "
            "(--connect-timeout); is it the address of a running scheduler?"
        ) from None
    except (OSError, ValueError, TypeError) as exc:
        raise UsageError(f"--scheduler {address}: cannot connect ({exc})") from None
    if not isinstance(reply, dict) or reply.get("type") != "Scheduler":
        raise UsageError(f"--scheduler {address}: the server there is not a Dask scheduler")


@contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored in this process while the block runs (where signals can be set: the main
    thread)."""
    import signal

    try:
        saved = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:  # not the main thread
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, saved)


#: Loggers whose records a run keeps off the console (``_logs_to_file``).
DASK_LOGGERS = ("distributed", "tornado", "bokeh", "asyncio")


class _Kept(logging.Handler):
    """Counts the records it gets and writes them to ``path`` (or drops them: None)."""

    def __init__(self, path):
        super().__init__()
        self.count = 0
        self.file = logging.FileHandler(path, "w", encoding="utf-8", delay=True) if path else None
        if self.file is not None:
            self.file.setFormatter(
                logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s")
            )

    def emit(self, record: logging.LogRecord) -> None:
        self.count += record.levelno >= logging.WARNING
        if self.file is not None:
            self.file.emit(record)

    def close(self) -> None:
        if self.file is not None:
            self.file.close()
        super().close()


@contextmanager
def _logs_to_file(path, note: Callable[[str], None]) -> Iterator[None]:
    """While the block runs, the records of Dask's loggers (and asyncio's, where the client's
    loop reports its tasks) go to ``path`` instead of the console; then one ``note`` line says
    how many warnings and errors there were. A killed worker or Ctrl-C otherwise prints
    Dask's tracebacks, several screens of them, over the run's one line."""
    if path is not None:
        Path(path).unlink(missing_ok=True)  # an earlier run's
    kept = _Kept(path)
    loggers = [logging.getLogger(n) for n in DASK_LOGGERS]
    loggers += [
        lg
        for name, lg in logging.root.manager.loggerDict.items()
        if isinstance(lg, logging.Logger) and lg.handlers and name.split(".")[0] in DASK_LOGGERS
    ]
    saved = {lg: (lg.handlers[:], lg.propagate) for lg in loggers}
    for lg in saved:
        lg.handlers, lg.propagate = [kept], False
    try:
        yield
    finally:
        for lg, (handlers, propagate) in saved.items():
            lg.handlers, lg.propagate = handlers, propagate
        kept.close()
        if kept.count:
            where = f"; details in {path}" if path else ""
            note(f"dask: {kept.count} warning(s) or error(s) from the cluster{where}")


@contextmanager
def _connected(
    scheduler: str | None, workers: int, retries: int, connect_timeout_s: float = CONNECT_TIMEOUT_S
) -> Iterator[Any]:
    """A ``distributed.Client``, closed on exit: connected to ``scheduler``, or to a new
    LocalCluster of ``workers`` processes (closed too) whose scheduler reruns a task up to
    ``retries`` times when its worker dies, its workers forked from ``warm_up``'s server where
    the OS has one. The local cluster's settings hold while it runs: a nanny restarting a
    killed worker reads them again."""
    require_distributed()
    import dask
    from distributed import Client, LocalCluster

    if scheduler:
        probe_scheduler(scheduler, connect_timeout_s)
        try:
            client = Client(scheduler, timeout=f"{connect_timeout_s}s")
        except (OSError, ValueError) as exc:
            raise UsageError(f"--scheduler {scheduler}: cannot connect ({exc})") from None
        with client:
            yield client
        return
    warm_up()
    with dask.config.set(_local_settings(retries)):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=":0",
            silence_logs=logging.CRITICAL,  # a worker logs to the console: only if it must
        )
        with cluster, Client(cluster) as client:
            yield client


# Housekeeping of a local cluster's processes, less often than Dask's defaults (10 ms, 20 ms,
# 500 ms): each wake-up takes the GIL from the task running in that process. Together they
# cut the workers' context switches from about 8,000 to 2,400 in an 8-subject run, and its
# wall time by 9 % (three interleaved pairs, docs/scale.md). What they feed is the
# dashboard's profile and system plots, and the warning about a blocked event loop. Dask's
# debugging logs keep their last 50 entries, not 1,000: the log of messages sent to the
# workers held every task's arguments (a protocol each), and the main process grew by 45 MB
# over a 64-subject run (16 MB with 50).
HOUSEKEEPING = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.admin.low-level-log-length": 50,
}


def _local_settings(retries: int) -> dict:
    """Dask settings of a local cluster, while it starts and while it runs (a nanny restarting
    a killed worker reads them again)."""
    settings = {
        **HOUSEKEEPING,
        "distributed.scheduler.allowed-failures": retries,
        "distributed.nanny.pre-spawn-environ": _worker_environ(),
    }
    if method := _fork_method():
        settings["distributed.worker.multiprocessing-method"] = method
    return settings


def run_dask(
    tasks: Sequence[Task],
    *,
    scheduler: str | None = None,
    workers: int = 2,
    on_subject_done: Callable[[str], None] | None = None,
    on_dashboard: Callable[[str], None] | None = None,
    stats: DaskStats | None = None,
    retries: int = RETRIES,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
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
        connect_timeout_s=connect_timeout_s,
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
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    log_file: Path | None = None,
    on_note: Callable[[str], None] | None = None,
) -> Iterator[tuple[str, dict[str, TaskResult]]]:
    """(subject, its tasks' results in plan order) as each subject's tasks are all done, in
    subject order, from a Dask graph of every task.

    ``workers`` is the number of worker processes of the local cluster (ignored with a
    ``scheduler`` address); ``on_dashboard(address)`` is called once when a local cluster
    starts; Dask's log records go to ``log_file`` (or nowhere) and ``on_note`` gets one line
    when there were warnings or errors; a ``scheduler`` that does not answer within ``connect_timeout_s`` is a UsageError.
    The cluster holds the tasks of ``subjects_in_flight`` subjects at a time: the next
    subject's are submitted as one is handed over and its futures released, so neither the
    scheduler nor the caller grows with the cohort. A task may depend only on tasks of its own
    subject.
    """
    check_plan(tasks)
    check_within_subjects(tasks)
    if workers < 1:
        raise UsageError("--workers must be at least 1")
    stats = stats if stats is not None else DaskStats()
    run_id = uuid.uuid4().hex[:8]  # a rerun on a long-lived cluster never meets old keys
    logs = _logs_to_file(log_file, on_note or (lambda line: None))
    with logs, _connected(scheduler, workers, retries, connect_timeout_s) as client:
        if not scheduler:
            stats.dashboard = client.dashboard_link or ""
            if on_dashboard and stats.dashboard:
                on_dashboard(stats.dashboard)
        priority = {t.key: len(tasks) - i for i, t in enumerate(tasks)}
        futures: dict[str, Any] = {}

        def submit(group: list[Task]) -> None:
            for t in group:
                futures[t.key] = client.submit(
                    _run_task,
                    t,
                    *[futures[d] for d in t.deps],
                    key=graph_key(t, run_id),
                    pure=False,
                    retries=retries,
                    priority=priority[t.key],  # plan order: each subject done before the next
                )

        groups = list(by_subject(tasks).values())
        submitted = 0
        for done, group in enumerate(groups):
            ahead = done + subjects_in_flight(client)
            while submitted < min(ahead, len(groups)):
                submit(groups[submitted])
                submitted += 1
            subject = group[0].subject
            values = client.gather([futures.pop(t.key) for t in group])
            results: dict[str, TaskResult] = {}
            for t, (result, size) in zip(group, values, strict=True):
                results[t.key] = result
                stats.result_bytes[t.key] = size
            yield subject, results


def map_dask(
    scheduler: str,
    fn: Callable[[Any], Any],
    items: Sequence[Any],
    *,
    connect_timeout_s: float = CONNECT_TIMEOUT_S,
    log_file: Path | None = None,
    on_note: Callable[[str], None] | None = None,
) -> list:
    """``[fn(item) for item in items]`` on the workers of the cluster at ``scheduler``, in the
    items' order (the cohort step's parts, ``execute.map_on``); the connection and the logs
    follow the run's settings, as in ``iter_dask``."""
    with (
        _logs_to_file(log_file, on_note or (lambda line: None)),
        _connected(scheduler, 0, RETRIES, connect_timeout_s) as client,
    ):
        return client.gather(client.map(fn, list(items), pure=False))
