"""The cohort step's parts on the run's workers (``pipeline.runner.execute.map_on``)."""

from __future__ import annotations

import os

import pytest

from pipeline.runner.execute import Executor, map_on


def square_and_pid(x: int) -> tuple[int, int]:
    return x * x, os.getpid()


def test_local_pool_keeps_the_items_order_and_runs_on_workers():
    items = list(range(12))
    out = map_on(Executor("local", jobs=2), square_and_pid, items)
    assert [v for v, _ in out] == [x * x for x in items]
    assert os.getpid() not in {pid for _, pid in out}


def test_one_job_or_one_item_runs_here():
    assert map_on(Executor("local", jobs=1), square_and_pid, [3, 4]) == [
        (9, os.getpid()),
        (16, os.getpid()),
    ]
    assert map_on(Executor("local", jobs=2), square_and_pid, [5]) == [(25, os.getpid())]
    assert map_on(Executor("local", jobs=2), square_and_pid, []) == []


@pytest.mark.slow
def test_dask_scheduler_runs_them_on_its_workers_in_order():
    pytest.importorskip("distributed")
    from distributed import LocalCluster

    items = list(range(7))
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        ex = Executor("dask", scheduler=cluster.scheduler_address)
        out = map_on(ex, square_and_pid, items)
        workers = {w.pid for w in cluster.scheduler.workers.values()}
    assert [v for v, _ in out] == [x * x for x in items]
    assert {pid for _, pid in out} <= workers
