"""Hostile runs and callers: two runs into one OUT, a damaged store, a killed worker, bad
subject lists and Dask addresses, the public Python API given wrong arguments, and protocol
sizes without bounds.

The lock cases hold OUT's lock the way a running ``exocompat run`` does (another open file
description in this process conflicts as another process would); the killed-worker tests kill
the worker from inside a task, so they need no timing.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from pipeline.core.errors import UsageError
from pipeline.runner.lock import LOCK_NAME, out_lock
from pipeline.runner.plan import Task, TaskResult, run_serial
from pipeline.runner.pool import run_local

from .matrix import Case, World, check, params
from .test_out_state import SAME_BUT_QC, _trial_entries
from .test_protocols import _edit

RUN = lambda w: ["run", str(w.study), "--out", str(w.out), "--jobs", "1", "--quiet", "--no-report"]  # noqa: E731
VALIDATE = lambda w: ["validate", str(w.study)]  # noqa: E731
IN_USE = "another exocompat run is writing into this output folder"
_held: dict[str, int] = {}  # OUT -> the descriptor of the lock a case holds


def _hold_lock(w: World) -> None:
    """OUT in use: its lock held, as by a full run in its cohort step."""
    import fcntl

    w.out.mkdir(exist_ok=True)
    fd = os.open(w.out / LOCK_NAME, os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    _held[str(w.out)] = fd


def _out_unchanged(w: World) -> None:
    """The refused run wrote nothing into OUT; then the lock is released."""
    os.close(_held.pop(str(w.out)))
    assert sorted(p.name for p in w.out.iterdir()) == [LOCK_NAME]
    assert (w.out / LOCK_NAME).stat().st_size == 0


_silent: dict[str, tuple] = {}  # OUT -> (address, close) of its case's silent server


def _silent_server(w: World) -> None:
    """A TCP server on 127.0.0.1 that accepts connections and never says a word."""
    import socket
    import threading

    pytest.importorskip("distributed")
    server = socket.create_server(("127.0.0.1", 0))
    accepted = []

    def serve() -> None:
        while True:
            try:
                accepted.append(server.accept()[0])
            except OSError:  # closed: the case is over
                return

    threading.Thread(target=serve, daemon=True).start()

    def close() -> None:
        for sock in [server, *accepted]:
            sock.close()

    _silent[str(w.out)] = (f"tcp://127.0.0.1:{server.getsockname()[1]}", close)


def _entry_is_a_folder(w: World) -> None:
    """A store entry replaced by a folder (a write that failed half-way)."""
    path = _trial_entries(w)[0]
    path.unlink()
    path.mkdir()


def _no_internal_error(w: World) -> None:
    SAME_BUT_QC(w)
    assert "internal-error" not in (w.out / "tables" / "qc.csv").read_text()


CASES = [
    Case(
        "run-out-in-use",
        "runs",
        "a second run into an OUT in use",
        RUN,
        2,
        IN_USE,
        setup=_hold_lock,
        after=_out_unchanged,
    ),
    Case(
        "run-subjects-force-during-run",
        "runs",
        "--subjects sub-01 --force while a full run holds OUT",
        lambda w: [*RUN(w), "--subjects", "sub-01", "--force"],
        2,
        IN_USE,
        setup=_hold_lock,
        after=_out_unchanged,
    ),
    Case(
        "run-subjects-empty",
        "runs",
        "--subjects ''",
        lambda w: [*RUN(w), "--subjects", ""],
        2,
        "--subjects '': give subject labels",
    ),
    Case(
        "run-subjects-empty-item",
        "runs",
        "--subjects sub-01,",
        lambda w: [*RUN(w), "--subjects", "sub-01,"],
        2,
        "--subjects 'sub-01,': give subject labels",
    ),
    Case(
        "store-entry-is-folder",
        "runs",
        "a result-store entry replaced by a folder",
        RUN,
        0,
        "result-store entries, recomputed",
        qc="cache-entry-corrupt",
        setup=_entry_is_a_folder,
        warm=True,
        after=_no_internal_error,
    ),
    Case(
        "proto-contractions-huge",
        "protocol sizes",
        "mvc.contractions = 100000",
        VALIDATE,
        2,
        "mvc.contractions: must be <= 100",
        setup=_edit(("contractions = 3", "contractions = 100000")),
    ),
    Case(
        "proto-cycle-points-int-huge",
        "protocol sizes",
        "cycle_points = 1000000000",
        VALIDATE,
        2,
        "movement.cycle_points: must be <= 10001, got 1000000000",
        setup=_edit(("cycle_points = 101", "cycle_points = 1000000000")),
    ),
    Case(
        "proto-repetitions-huge",
        "protocol sizes",
        "repetitions and analysed_repetitions = 10**7",
        VALIDATE,
        2,
        "movement.repetitions: must be <= 1000",
        setup=_edit(
            ("repetitions = 12", "repetitions = 10000000"),
            ("analysed_repetitions = 10", "analysed_repetitions = 10000000"),
        ),
    ),
    Case(
        "proto-grid-hz-huge",
        "protocol sizes",
        "sync.grid_hz = 1e12 (the cross-correlation grid)",
        lambda w: ["run", str(w.study), "--out", str(w.out), "--jobs", "1"],
        2,
        "sync.grid_hz: must be <=",
        setup=_edit(("grid_hz = 1000.0", "grid_hz = 1e12")),
    ),
    Case(
        "dask-scheduler-not-a-url",
        "Dask",
        "--scheduler 'not a url'",
        lambda w: [*RUN(w), "--executor", "dask", "--scheduler", "not a url"],
        2,
        "--scheduler 'not a url': not a Dask scheduler address",
        setup=lambda w: pytest.importorskip("distributed"),
    ),
    Case(
        "dask-scheduler-silent-server",
        "Dask",
        "--scheduler: a TCP server on 127.0.0.1 that accepts and says nothing",
        lambda w: [
            *RUN(w),
            "--executor",
            "dask",
            "--scheduler",
            _silent[str(w.out)][0],
            "--connect-timeout",
            "1",
        ],
        2,
        "no Dask scheduler answered within 1 s",
        setup=lambda w: _silent_server(w),
        after=lambda w: _silent.pop(str(w.out))[1](),
    ),
    Case(
        "dask-connect-timeout-zero",
        "Dask",
        "--connect-timeout 0",
        lambda w: [
            *RUN(w),
            "--executor",
            "dask",
            "--scheduler",
            "tcp://127.0.0.1:9",
            "--connect-timeout",
            "0",
        ],
        2,
        "--connect-timeout 0.0: give seconds in (0, 3600]",
    ),
]


@pytest.mark.parametrize("case", params(CASES))
def test_runner_api(case: Case, world: World) -> None:
    check(case, world)


# -- the lock --------------------------------------------------------------------------------

HOLD = "import sys, time; from pipeline.runner.lock import out_lock\nwith out_lock(sys.argv[1]):\n    print('held', flush=True); time.sleep(60)"


def test_a_killed_runs_lock_does_not_block_the_next(tmp_path) -> None:
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLD, str(tmp_path)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(UsageError, match=IN_USE), out_lock(tmp_path):
            pass
    finally:
        os.kill(holder.pid, signal.SIGKILL)
        holder.wait()
    with out_lock(tmp_path):  # the kernel dropped the dead run's lock
        pass


def test_a_process_forked_during_a_run_does_not_keep_the_lock(tmp_path) -> None:
    """A pool worker orphaned by a killed run must not hold OUT: forked children close it."""
    started_r, started_w = os.pipe()
    with out_lock(tmp_path):
        child = os.fork()
        if child == 0:  # pragma: no cover - the child: its fork handlers have run
            import time

            os.write(started_w, b"x")
            time.sleep(3)
            os._exit(0)
        assert os.read(started_r, 1) == b"x"
    try:
        with out_lock(tmp_path):  # released by the parent although the child still lives
            pass
    finally:
        os.kill(child, signal.SIGKILL)
        os.waitpid(child, 0)
        os.close(started_r)
        os.close(started_w)


# -- a killed worker -------------------------------------------------------------------------


def _add(a, *deps) -> TaskResult:
    total = a + sum(d or 0 for d in deps)
    return TaskResult(rows={"t.csv": [{"a": a, "total": total}]}, payload=total)


def _kill_once(marker: str, a, *deps) -> TaskResult:
    """Kill this worker the first time (``kill -9``); the rerun computes."""
    if not os.path.exists(marker):
        Path(marker).write_text("killed")
        os.kill(os.getpid(), signal.SIGKILL)
    return _add(a, *deps)


def _kill_always(a, *deps) -> TaskResult:
    os.kill(os.getpid(), signal.SIGKILL)


def _plan(killer: Task | None = None) -> list[Task]:
    """Four subjects' calib, cor, task and metrics; ``killer`` replaces sub-02's cor."""
    tasks = []
    for s in ("sub-01", "sub-02", "sub-03", "sub-04"):
        tasks += [
            Task(f"{s}/calib", s, _add, (1,)),
            Task(f"{s}/cor", s, _add, (10,)),
            Task(f"{s}/task", s, _add, (100,), (f"{s}/calib", f"{s}/cor")),
            Task(f"{s}/metrics", s, _add, (0,), (f"{s}/task",)),
        ]
    if killer is not None:
        tasks[5] = killer
    return tasks


def test_the_local_pool_reruns_the_tasks_of_a_killed_worker(tmp_path) -> None:
    marker = str(tmp_path / "killed")
    got = run_local(_plan(Task("sub-02/cor", "sub-02", _kill_once, (marker, 10))), jobs=2)
    assert os.path.exists(marker)  # the worker was killed
    assert got == run_serial(_plan())


def test_a_task_that_kills_every_worker_becomes_a_qc_row(tmp_path) -> None:
    got = run_local(_plan(Task("sub-02/cor", "sub-02", _kill_always, (10,))), jobs=2)
    ref = run_serial(_plan())
    assert {k for k in got if got[k] != ref[k]} == {"sub-02/cor", "sub-02/task", "sub-02/metrics"}
    (row,) = got["sub-02/cor"].rows["qc.csv"]
    assert (row["subject"], row["severity"], row["code"]) == ("sub-02", "error", "worker-died")
    assert "died 3 times" in row["message"]
    assert got["sub-02/task"].payload == 101  # its dependents ran with a None payload


# -- the public Python API -------------------------------------------------------------------

TRIAL = "/nonexistent/sub-01_task-abd-frontal_cond-locked.mcap"  # checked before it is read


def _sphere():
    from pipeline.stages.ghfit import SphereFit

    return SphereFit.__new__(SphereFit)  # a SphereFit's type is all the check looks at


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"calibration": "calib.mcap"}, TypeError, "calibration must be the calib trial's"),
        ({"calibration": "_sphere"}, TypeError, "calibration must be .* not SphereFit"),
        ({"gh": 3.0}, TypeError, "gh must be the cor trial's result"),
        ({"mvc": {"TD": 5}}, TypeError, r"mvc\['TD'\] must be the mvc-TD trial's result"),
        ({"mvc": {"XX": None}}, ValueError, "mvc: 'XX' is not a muscle of the protocol"),
        ({"mvc": ["TD"]}, TypeError, "mvc must be a dict"),
        ({"emg": "no"}, TypeError, "emg must be True or False"),
        ({"recording": 5}, TypeError, "recording must be a Recording or a path, not int"),
        ({"protocol": None}, TypeError, "protocol must be a Protocol or a path"),
    ],
)
def test_analyse_trial_names_the_wrong_argument(kwargs, error, message) -> None:
    from pipeline.kinds.shoulder.one_trial import analyse_trial

    args = {"recording": TRIAL, "protocol": "nesm-gamma"}
    args.update({k: _sphere() if v == "_sphere" else v for k, v in kwargs.items()})
    with pytest.raises(error, match=message):
        analyse_trial(args.pop("recording"), args.pop("protocol"), **args)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"subjects": "sub-01"}, TypeError, "subjects must be a tuple or list of str"),
        ({"subjects": ()}, ValueError, "subjects must name at least one subject"),
        ({"jobs": 0}, ValueError, "jobs must be at least 1"),
        ({"jobs": 1.5}, TypeError, "jobs must be an int"),
        ({"formats": ("xlsx",)}, ValueError, r"formats: unknown \['xlsx'\]"),
        ({"formats": "csv"}, TypeError, "formats must be a tuple or list of str"),
        ({"executor": "dask"}, TypeError, "executor must be an Executor"),
        ({"progress": True}, TypeError, "progress must be a Progress"),
        ({"representative": 1}, TypeError, "representative must be a subject label"),
        ({"command": "exocompat run"}, TypeError, "command must be a list of str"),
        ({"out_dir": None}, TypeError, "out_dir must be a path"),
    ],
)
def test_run_study_names_the_wrong_argument(kwargs, error, message, tmp_path) -> None:
    from pipeline.runner.study import run_study

    args = {"study_root": tmp_path / "study", "out_dir": tmp_path / "out", **kwargs}
    with pytest.raises(error, match=message):
        run_study(args.pop("study_root"), args.pop("out_dir"), **args)
    assert not (tmp_path / "out").exists()  # refused before anything was made


@pytest.mark.parametrize(
    "boundaries, n_points, error, message",
    [
        ([5.0, 3.0, 1.0], 11, ValueError, "boundaries_s must be strictly increasing: 5.0 s"),
        ([1.0, 1.0, 3.0], 11, ValueError, "strictly increasing"),
        ([1.0, float("nan"), 5.0], 11, ValueError, "boundaries_s holds 1 non-finite"),
        ([1.0], 11, ValueError, "boundaries_s must be 1-D with at least 2 values"),
        ([1.0, 3.0, 5.0], 0, ValueError, "n_points must be at least 2"),
        ([1.0, 3.0, 5.0], 2.5, TypeError, "n_points must be an int"),
    ],
)
def test_cycles_from_stream_refuses_bad_boundaries(boundaries, n_points, error, message) -> None:
    import numpy as np

    from pipeline.recording.types import Stream
    from pipeline.stages.cycles import Cycles

    t = np.linspace(0.0, 10.0, 101)
    valid = np.ones(101, bool)
    stream = Stream("/x", "pose", t, np.sin(t)[:, None], ("a",), ("m",), 10.0, valid, ())
    with pytest.raises(error, match=message):
        Cycles.from_stream(stream, boundaries, n_points=n_points)
    assert Cycles.from_stream(stream, [1.0, 3.0, 5.0], n_points=11).epochs.shape == (2, 11, 1)


# -- protocol sizes --------------------------------------------------------------------------


def _int_keys(cls, prefix: str = ""):
    """(dotted key, range metadata) of every int field of a protocol schema, nested included."""
    import dataclasses
    import typing

    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        nested = [a for a in (typing.get_args(kind) or (kind,)) if dataclasses.is_dataclass(a)]
        for sub in nested:
            yield from _int_keys(sub, f"{prefix}{f.name}.")
        if kind is int:
            yield prefix + f.name, f.metadata.get("range")


@pytest.mark.parametrize(
    "schema",
    [
        "pipeline.kinds.shoulder.protocol:Protocol",
        "pipeline.kinds.armswing.protocol:ArmswingProtocol",
    ],
)
def test_every_count_key_of_the_protocol_has_an_upper_bound(schema) -> None:
    import importlib

    module, name = schema.split(":")
    keys = dict(_int_keys(getattr(importlib.import_module(module), name)))
    assert len(keys) >= 5, keys  # the walk found the nested tables
    unbounded = sorted(k for k, r in keys.items() if r is None or r[0] is None or r[1] is None)
    assert not unbounded, f"count keys without a range: {unbounded}"


# -- Dask's logs -----------------------------------------------------------------------------


def test_dask_log_records_go_to_the_log_file_and_one_console_line(tmp_path) -> None:
    import io
    import logging

    from pipeline.runner.dask_executor import _logs_to_file

    console = io.StringIO()
    handler = logging.StreamHandler(console)  # as distributed's own, on its logger
    logging.getLogger("distributed").addHandler(handler)
    notes: list[str] = []
    try:
        with _logs_to_file(tmp_path / "dask.log", notes.append):
            logging.getLogger("distributed.nanny").error("Worker process died unexpectedly")
            logging.getLogger("asyncio").error("Task exception was never retrieved")
        assert logging.getLogger("distributed").handlers[-1] is handler  # restored
    finally:
        logging.getLogger("distributed").removeHandler(handler)
    assert console.getvalue() == ""
    assert notes == [
        f"dask: 2 warning(s) or error(s) from the cluster; details in {tmp_path / 'dask.log'}"
    ]
    assert "Worker process died unexpectedly" in (tmp_path / "dask.log").read_text()


CTRL_C = """
import sys, time
from pathlib import Path
from pipeline.runner.dask_executor import iter_dask
from pipeline.runner.plan import Task
from tests.hostile.test_runner_api import _sleepy
out = Path(sys.argv[1])
tasks = [Task(f"s{i}/t", f"s{i}", _sleepy, (str(out), i)) for i in range(2)]
try:
    for _ in iter_dask(tasks, workers=1, log_file=out / "dask.log", on_note=print):
        pass
except KeyboardInterrupt:
    print("interrupted", file=sys.stderr)
    sys.exit(130)
"""


def _sleepy(out: str, i: int) -> TaskResult:
    """A task that says it started (a file), then takes long enough to be interrupted."""
    import time

    Path(out, f"started-{i}").touch()
    time.sleep(30)
    return TaskResult(payload=i)


@pytest.mark.slow
def test_ctrl_c_during_a_dask_run_prints_no_dask_traceback(tmp_path) -> None:
    pytest.importorskip("distributed")
    import time

    run = subprocess.Popen(
        [sys.executable, "-c", CTRL_C, str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group: Ctrl-C reaches every process of it
        cwd=Path(__file__).resolve().parents[2],
    )
    deadline = time.monotonic() + 90
    while not list(tmp_path.glob("started-*")) and time.monotonic() < deadline:
        time.sleep(0.2)
    os.killpg(run.pid, signal.SIGINT)
    out, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    assert "Traceback" not in err and "Traceback" not in out, err
    assert err.strip().splitlines()[-1] == "interrupted"


def test_analyse_trial_refuses_another_kinds_protocol_object() -> None:
    from pipeline.kinds import load_protocol
    from pipeline.kinds.shoulder.one_trial import analyse_trial

    with pytest.raises(UsageError, match="analyse_trial runs the nesm-gamma study kind"):
        analyse_trial(TRIAL, load_protocol("armswing-induction"))
