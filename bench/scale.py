"""Benchmark of scaling out (issue 18, docs/scale.md); prints its figures, asserts nothing.

On the paper cohort with 8 and 64 subjects (generated once under EXOCOMPAT_SCALE_DIR, default
/tmp/exocompat-scale, and reused), without the report:
- wall time of the whole ``run_study`` with the local pool (``--jobs 2``) against a 2-worker
  Dask LocalCluster (``--executor dask --workers 2``), each run in a fresh process into a fresh
  OUT (the store is written, nothing is reused); the Dask overhead is the ratio minus one; and
  the CPU seconds of the run's process and its workers, which move less than wall time when
  the machine's speed changes from one minute to the next;
- the peak RSS of that parent process and of its largest worker (``getrusage``), and the
  parent's 64 / 8 subject ratio (target <= 1.2: the per-cycle tables are streamed to disk);
- the bytes a Dask run moves per subject: the pickled tasks sent to the workers and the
  pickled results they send back (measured on a rerun into the same OUT: same results, from
  the store);
- a simulated 1000-subject plan: its number of tasks and dependencies, its pickled size, and
  the scheduler's memory with the whole graph submitted to a cluster with no workers, so
  nothing executes (a run submits a window of subjects at a time, ``subjects_in_flight``:
  this is what a scheduler holding the whole plan would need).
Timings are medians of ``--repeats`` runs (default 3) below 64 subjects and of
``--large-repeats`` (default 1, about 3 min a pair here) from 64 on; the machine is
shared, so read ratios, not seconds; each interleaved pair's ratio is printed too, with their
median, which a drift of the machine's speed over the benchmark moves least.
``--sizes 8`` skips the 64-subject part (~5 min here).
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import resource
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
COHORT = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
WORK = Path(os.environ.get("EXOCOMPAT_SCALE_DIR", "/tmp/exocompat-scale"))
EXECUTORS = ("local", "dask")


def cohort(n: int) -> Path:
    """The n-subject paper cohort (seed 1), generated once."""
    from pipeline.kinds.shoulder.synth.cohort import generate_study

    study = WORK / f"paper-{n}"
    if not (study / "study.toml").is_file():
        generate_study(COHORT, n, 1, study, force=True, jobs=2)
    return study


def child(study: Path, out: Path, executor: str) -> None:
    """One run in this (fresh) process; prints its wall time and peak RSS as JSON."""
    from pipeline.runner.execute import Executor
    from pipeline.runner.study import run_study

    ex = Executor(executor, jobs=2, workers=2 if executor == "dask" else None)
    t0 = time.perf_counter()
    run_study(study, out, jobs=2, report=False, executor=ex)
    wall = time.perf_counter() - t0
    # Dask's local workers are forked by multiprocessing's fork server (dask_executor.warm_up),
    # a child of this process: their CPU time and RSS reach RUSAGE_CHILDREN once it has exited
    # (it would at this process's exit; stopped here with the method CPython's tests use).
    from multiprocessing import forkserver

    forkserver._forkserver._stop()
    kib = 1024  # ru_maxrss is KiB on Linux
    me, workers = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
    print(
        json.dumps(
            {
                "wall_s": wall,
                "cpu_s": me.ru_utime + me.ru_stime + workers.ru_utime + workers.ru_stime,
                "parent_mb": me.ru_maxrss * kib / 1e6,
                "worker_mb": workers.ru_maxrss * kib / 1e6,
            }
        )
    )


def one_run(study: Path, executor: str) -> dict:
    out = WORK / f"out-{study.name}-{executor}"
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, __file__, "--child", str(study), str(out), executor]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def plan_of(study_root: Path, out: Path | None):
    """The study's plan as run_study builds it (``out``: its store; None, no cache)."""
    from pipeline.kinds.trials import discover_trials
    from pipeline.runner.study import _trial_sha256, open_study, plan_study

    scratch = WORK / "scratch-out"
    study, protocol, kind, _ = open_study(study_root, out or scratch, None)
    disc = discover_trials(study.root, protocol, study.subjects)
    hashes = {str(p): _trial_sha256(p) for p in disc.found.values()}
    cache = out / "cache" if out is not None else None
    return plan_study(kind, study, protocol, disc, hashes, cache), len(study.subjects)


def bytes_moved(study: Path) -> tuple[float, float]:
    """(bytes sent to the workers, bytes sent back) per subject, on a rerun from the store."""
    from pipeline.runner.dask_executor import DaskStats, run_dask

    tasks, n = plan_of(study, WORK / f"out-{study.name}-dask")
    stats = DaskStats()
    run_dask(tasks, workers=2, stats=stats)
    sent = sum(len(pickle.dumps(t, protocol=pickle.HIGHEST_PROTOCOL)) for t in tasks)
    return sent / n, sum(stats.result_bytes.values()) / n


def simulated_plan(n_subjects: int, template: Path) -> dict:
    """Graph size and scheduler memory of an ``n_subjects`` plan, submitted, never executed."""
    import psutil
    from distributed import Client, LocalCluster

    from pipeline.runner.dask_executor import _run_task

    tasks, n = plan_of(template, None)
    per_subject = [t for t in tasks if t.subject == tasks[0].subject]
    big = []
    for i in range(n_subjects):  # the template's first subject, relabelled
        s = f"sub-{i + 1:04d}"
        rename = {t.key: f"{s}/{t.key.split('/', 1)[1]}" for t in per_subject}
        big += [
            type(t)(rename[t.key], s, t.fn, t.args, tuple(rename[d] for d in t.deps))
            for t in per_subject
        ]
    edges = sum(len(t.deps) for t in big)
    graph_mb = len(pickle.dumps(big, protocol=pickle.HIGHEST_PROTOCOL)) / 1e6
    me = psutil.Process()
    with LocalCluster(n_workers=0, processes=True, dashboard_address=None) as cluster:
        with Client(cluster) as client:
            before = me.memory_info().rss
            t0 = time.perf_counter()
            futures: dict = {}
            for t in big:
                deps = [futures[d] for d in t.deps]
                futures[t.key] = client.submit(_run_task, t, *deps, key=t.key, pure=False)
            while client.run_on_scheduler(_n_scheduler_tasks) < len(big):
                time.sleep(0.2)
            submit_s = time.perf_counter() - t0
            after = me.memory_info().rss
            client.cancel(list(futures.values()))
    return {
        "tasks": len(big),
        "edges": edges,
        "graph_mb": graph_mb,
        "submit_s": submit_s,
        "scheduler_mb": (after - before) / 1e6,
    }


def _n_scheduler_tasks(dask_scheduler) -> int:
    return len(dask_scheduler.tasks)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="8,64", help="cohort sizes (subjects)")
    parser.add_argument("--repeats", type=int, default=3, help="runs per figure below 64")
    parser.add_argument(
        "--large-repeats", type=int, default=1, help="runs per figure at 64 subjects and more"
    )
    parser.add_argument("--simulate", type=int, default=1000, help="subjects of the plan")
    parser.add_argument("--child", nargs=3, metavar=("STUDY", "OUT", "EXECUTOR"))
    args = parser.parse_args()
    if args.child:
        child(Path(args.child[0]), Path(args.child[1]), args.child[2])
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(
        "subjects | executor | wall s (median) | CPU s (median) | parent peak RSS MB | "
        "worker peak RSS MB"
    )
    figures: dict[tuple[int, str], dict] = {}
    for n in sizes:
        study = cohort(n)
        repeats = args.repeats if n < 64 else args.large_repeats
        runs = {ex: [] for ex in EXECUTORS}
        for _ in range(repeats):  # interleaved, so a change of load hits both alike
            for ex in EXECUTORS:
                runs[ex].append(one_run(study, ex))
        walls = ", ".join(
            f"{a['wall_s']:.1f} / {b['wall_s']:.1f}"
            for a, b in zip(runs["local"], runs["dask"], strict=True)
        )
        print(f"{n:8d} | each run (local / dask): {walls}")
        pairs = [
            b["wall_s"] / a["wall_s"] - 1 for a, b in zip(runs["local"], runs["dask"], strict=True)
        ]
        print(
            f"{n:8d} | Dask overhead of each pair: {', '.join(f'{r:+.0%}' for r in pairs)}; "
            f"median pair {statistics.median(pairs):+.1%}"
        )
        for ex in EXECUTORS:
            fig = {k: statistics.median(r[k] for r in runs[ex]) for k in runs[ex][0]}
            figures[(n, ex)] = fig
            print(
                f"{n:8d} | {ex:8s} | {fig['wall_s']:15.1f} | {fig['cpu_s']:14.1f} | "
                f"{fig['parent_mb']:18.0f} | {fig['worker_mb']:18.0f}"
            )
    for n in sizes:
        local, dask = figures[(n, "local")], figures[(n, "dask")]
        print(
            f"{n} subjects: Dask overhead {dask['wall_s'] / local['wall_s'] - 1:+.1%} of wall "
            f"(target <= 15 % at 64), {dask['cpu_s'] / local['cpu_s'] - 1:+.1%} of CPU time"
        )
    if len(sizes) > 1:
        lo, hi = sizes[0], sizes[-1]
        for ex in EXECUTORS:
            ratio = figures[(hi, ex)]["parent_mb"] / figures[(lo, ex)]["parent_mb"]
            print(f"{ex}: parent peak RSS {hi} / {lo} subjects = {ratio:.2f} (target <= 1.2)")
    sent, back = bytes_moved(cohort(sizes[0]))
    print(
        f"bytes moved per subject: {sent / 1e3:.0f} kB of tasks to the workers, "
        f"{back / 1e3:.0f} kB of results back"
    )
    sim = simulated_plan(args.simulate, cohort(sizes[0]))
    from pipeline.runner import dask_executor

    print(
        f"simulated {args.simulate}-subject plan: {sim['tasks']} tasks, {sim['edges']} "
        f"dependencies, {sim['graph_mb']:.1f} MB pickled; submitted in {sim['submit_s']:.0f} s, "
        f"scheduler (and client) process +{sim['scheduler_mb']:.0f} MB (nothing executed; "
        f"a run holds {dask_executor.MIN_IN_FLIGHT}+ subjects at a time, not the whole plan)"
    )


if __name__ == "__main__":
    main()
