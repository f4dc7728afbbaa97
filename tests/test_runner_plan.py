"""The plan seam: executors equal the serial reference; bad plans are refused."""

import pytest

from pipeline.runner.plan import Task, TaskResult, check_plan, run_local, run_serial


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
