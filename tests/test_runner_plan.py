"""The plan seam: executors equal the serial reference; bad plans are refused."""

import pickle

import pytest

from pipeline.runner.plan import Task, TaskResult, check_plan, run_serial
from pipeline.runner.pool import run_local


def add(a, *deps):
    """A task: its payload is ``a`` plus its dependencies' payloads; one row naming them."""
    total = a + sum(deps)
    return TaskResult(rows={"t.csv": [{"a": a, "total": total}]}, payload=total)


def plan():
    tasks = []
    for s in ("sub-01", "sub-02", "sub-03"):
        tasks += [
            Task(f"{s}/calib", s, add, (1,)),
            Task(f"{s}/cor", s, add, (10,)),
            Task(f"{s}/task", s, add, (100,), (f"{s}/calib", f"{s}/cor")),
            Task(f"{s}/metrics", s, add, (0,), (f"{s}/task",)),
        ]
    return tasks


def test_serial_passes_dependency_payloads_in_order():
    results = run_serial(plan())
    assert results["sub-02/task"].payload == 111
    assert results["sub-02/metrics"].payload == 111
    assert list(results) == [t.key for t in plan()]


def test_local_pool_equals_serial():
    done = []
    local = run_local(plan(), jobs=2, on_subject_done=done.append)
    assert local == run_serial(plan())
    assert done == ["sub-01", "sub-02", "sub-03"]


@pytest.mark.parametrize(
    "tasks, message",
    [
        ([Task("a", "s", add, (1,)), Task("a", "s", add, (1,))], "appears twice"),
        ([Task("b", "s", add, (1,), ("a",)), Task("a", "s", add, (1,))], "not earlier tasks"),
    ],
)
def test_bad_plans_are_refused(tasks, message):
    with pytest.raises(ValueError, match=message):
        check_plan(tasks)


def test_local_pool_refuses_cross_subject_dependencies():
    tasks = [Task("x/a", "x", add, (1,)), Task("y/b", "y", add, (1,), ("x/a",))]
    with pytest.raises(ValueError, match="another subject"):
        run_local(tasks, jobs=2)


def test_shoulder_plan_has_the_real_dependencies(tmp_path):
    """Task trials need calib, cor and every MVC; metrics need the task trials; a missing
    trial has no task and its dependents go without it."""
    from pipeline.kinds import load_protocol
    from pipeline.kinds.shoulder import kind as shoulder
    from pipeline.kinds.trials import expected_trials

    protocol = load_protocol("nesm-gamma")
    trials = {t: tmp_path / t.filename for t in expected_trials(protocol, "sub-01")}
    del trials[next(t for t in trials if t.task == f"mvc-{protocol.devices.emg.muscles[0]}")]
    hashes = {str(p): "0" * 64 for p in trials.values()}
    tasks = shoulder.plan(protocol, "sub-01", trials, hashes, None)
    check_plan(tasks)
    by_key = {t.key: t for t in tasks}
    n_mvc = len(protocol.devices.emg.muscles) - 1
    n_task = len(protocol.tasks) * len(protocol.conditions)
    assert len(tasks) == 2 + n_mvc + n_task + 1
    prep = ("sub-01/sub-01_task-calib", "sub-01/sub-01_task-cor")
    task_trials = [t for t in tasks if t.fn is shoulder.task_trial]
    assert len(task_trials) == n_task
    for t in task_trials:
        assert t.deps[:2] == prep and len(t.deps) == 2 + n_mvc
        assert t.args[0].keys[4] == "absent"  # file, sha256, calib, cor, then the MVCs
    assert by_key["sub-01/metrics"].deps == tuple(t.key for t in task_trials)
    assert pickle.loads(pickle.dumps(tasks)) == tasks  # worker processes and Dask ship them
