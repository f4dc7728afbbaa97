"""Benchmark of the study runner (issues 4 and 7); prints its figures, asserts nothing.

Generates the paper cohort with 8 and 32 subjects under /tmp (reused when present), then measures
on this machine:
- load_recording alone over every file of the 8-subject cohort (one process);
- the stages without cache and without report, one process: ratio of recorded duration to
  processing time, and ratio to the load-only time;
- the whole `exocompat run` (report included) with --jobs 2: wall time and peak memory (largest
  worker or parent RSS);
- a rerun with nothing changed (cache), as a fraction of the full run;
- 32 subjects against 8 (stages, one process).
Timings are medians of ``REPEATS`` runs; the machine is shared, so read ratios, not seconds.

``--before REV`` (issue 30) instead compares REV's code with this tree's on the same 8-subject
cohort: the whole ``exocompat run --jobs 2 --force`` of each, with the report and with
``--no-report``, in fresh processes into fresh OUT folders, interleaved (REV, this, this, REV,
...) so that a change of the machine's load hits both alike. REV's files are extracted with
``git archive`` into a temporary folder (no worktree left in the repository), this tree's
package, protocols and cohort specs copied beside them at the start (edits made during the
benchmark do not reach it), and each run with the same virtual environment, its build's folder
first on PYTHONPATH; the benchmark refuses, naming it, when a requirement of REV's
``pyproject.toml`` (its Python version and ``[project]`` dependencies: ``exocompat run`` as
benchmarked needs no extra) is not met by this virtual environment, says which of REV's
``constraints.txt`` pins differ from the installed versions (the tables' comparison shows
whether that matters), and checks in each build's interpreter that ``pipeline`` is imported
from that build's folder. It prints each run's wall
and CPU time (the run's process and every process it waited for: its workers), the medians,
the ratio this / REV of each pair and their median, the report's share of each build's run,
the load average beside each figure, and whether the tables of the last pair are
byte-identical (bench/compare_tables.py).
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
COHORT = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
WORK = Path(os.environ.get("EXOCOMPAT_BENCH_DIR", "/tmp/exocompat-bench"))
REPEATS = 3


def cohort(n: int) -> Path:
    from pipeline.kinds.shoulder.synth.cohort import generate_study

    study = WORK / f"paper-{n}"
    if not (study / "study.toml").is_file():
        generate_study(COHORT, n, 1, study, force=True, jobs=2)
    return study


def median_time(fn, repeats: int = REPEATS) -> float:
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times)


def recorded_duration_s(study: Path) -> tuple[float, list[Path]]:
    from pipeline.recording.reader import load_recording

    files = sorted(study.glob("sub-*/*.mcap"))
    total = 0.0
    for f in files:
        rec = load_recording(f)
        total += max(s.time_s[-1] - s.time_s[0] for s in rec.streams.values() if s.n_samples)
    return total, files


def cli_run(study: Path, out: Path, *extra: str) -> tuple[float, float]:
    """Wall time (s) and peak RSS (MB) of one `exocompat run` in a fresh process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pipeline.cli",
            "run",
            str(study),
            "--out",
            str(out),
            "--quiet",
            *extra,
        ],
        check=False,
        stdout=subprocess.DEVNULL,
    )
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(before, after) / 1024.0


def figures() -> None:
    """The issue-4/7 figures of this tree alone."""
    from pipeline.recording.reader import load_recording
    from pipeline.runner.study import run_study

    WORK.mkdir(parents=True, exist_ok=True)
    s8 = cohort(8)
    duration, files = recorded_duration_s(s8)
    print(f"8-subject cohort: {len(files)} recordings, {duration / 60:.1f} min recorded")

    load_s = median_time(lambda: [load_recording(f) for f in files])
    stages_s = median_time(
        lambda: run_study(s8, WORK / "out-stages", jobs=1, use_cache=False, report=False)
    )
    print(f"load_recording only:            {load_s:6.2f} s")
    print(
        f"stages, 1 process, no cache:    {stages_s:6.2f} s  = {duration / stages_s:6.0f}x real "
        f"time, {stages_s / load_s:.2f}x the load-only time"
    )

    out = WORK / "out-full"
    shutil.rmtree(out, ignore_errors=True)
    full = [cli_run(s8, out, "--jobs", "2", "--force") for _ in range(REPEATS)]
    wall = statistics.median(w for w, _ in full)
    peak = max(m for _, m in full)
    print(f"exocompat run --jobs 2 (report included): {wall:6.2f} s, peak RSS {peak:.0f} MB")
    cached = statistics.median(cli_run(s8, out, "--jobs", "2")[0] for _ in range(REPEATS))
    print(
        f"rerun, nothing changed (cache): {cached:6.2f} s = {100 * cached / wall:.1f} % of a "
        "full run"
    )

    s32 = cohort(32)
    t32 = median_time(
        lambda: run_study(s32, WORK / "out-32", jobs=1, use_cache=False, report=False)
    )
    print(
        f"32 subjects, stages, 1 process: {t32:6.2f} s = {t32 / stages_s:.2f}x the 8-subject "
        "cost (linear: 4.00x)"
    )


#: Extras of REV's pyproject.toml that ``exocompat run`` as benchmarked uses (no --format
#: parquet, no --executor dask): none.
RUN_EXTRAS: tuple[str, ...] = ()


def git(*args: str) -> bytes:
    return subprocess.run(["git", *args], cwd=REPO, capture_output=True, check=True).stdout


def extract(rev: str, dest: Path) -> str:
    """REV's tracked files under ``dest`` (``git archive``); returns REV's full commit id."""
    sha = git("rev-parse", "--verify", f"{rev}^{{commit}}").decode().strip()
    with tarfile.open(fileobj=io.BytesIO(git("archive", "--format=tar", sha))) as tar:
        tar.extractall(dest / "tree", filter="data")
    return sha


def snapshot(dest: Path) -> Path:
    """This tree's code as it is now, copied under ``dest`` (the files a run reads: the
    package, the protocols, the cohort specs), so that editing the tree during a long
    benchmark cannot mix two versions into one figure."""
    skip = shutil.ignore_patterns("__pycache__", "*.pyc")
    # Protocols and cohort specs are package data inside it.
    shutil.copytree(REPO / "pipeline", dest / "pipeline", ignore=skip, dirs_exist_ok=True)
    return dest


def unmet_requirements(pyproject: Path, extras: tuple[str, ...] = RUN_EXTRAS) -> list[str]:
    """REV's requirements that this interpreter's installed packages do not satisfy.

    pyproject: REV's ``pyproject.toml``. Checks ``requires-python`` and every ``[project]``
    dependency (and those of ``extras``) whose marker applies here against the installed
    version (``importlib.metadata``), prereleases allowed. Returns one line per unmet one,
    e.g. ``scipy>=1.18 (installed: 1.17.1)``; empty when REV can run in this environment.
    """
    import tomllib
    from importlib import metadata

    from packaging.requirements import Requirement
    from packaging.specifiers import SpecifierSet

    project = tomllib.loads(pyproject.read_text(encoding="utf-8")).get("project", {})
    here = ".".join(map(str, sys.version_info[:3]))
    unmet = []
    python = SpecifierSet(project.get("requires-python", ""))
    if not python.contains(here, prereleases=True):
        unmet.append(f"requires-python {python} (this interpreter: {here})")
    optional = project.get("optional-dependencies", {})
    wanted = list(project.get("dependencies", []))
    for extra in extras:
        if extra not in optional:
            unmet.append(f"extra {extra!r} (not defined by REV's pyproject.toml)")
        wanted += optional.get(extra, [])
    for text in wanted:
        req = Requirement(text)
        if req.marker is not None and not any(
            req.marker.evaluate({"extra": e}) for e in (*extras, "")
        ):
            continue
        try:
            version = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            unmet.append(f"{text} (not installed)")
            continue
        if not req.specifier.contains(version, prereleases=True):
            unmet.append(f"{text} (installed: {version})")
    return unmet


def other_pins(constraints: Path) -> list[str]:
    """REV's ``name==version`` pins that differ from the installed versions (not installed
    packages are left out: REV's run imports only what its requirements name)."""
    from importlib import metadata

    from packaging.requirements import InvalidRequirement, Requirement

    differ = []
    for line in constraints.read_text(encoding="utf-8").splitlines():
        text = line.split("#", 1)[0].strip()
        try:
            req = Requirement(text) if text else None
        except InvalidRequirement:
            continue
        if req is None or not any(s.operator == "==" for s in req.specifier):
            continue
        try:
            version = metadata.version(req.name)
        except metadata.PackageNotFoundError:
            continue
        if not req.specifier.contains(version, prereleases=True):
            differ.append(f"{text} (installed: {version})")
    return differ


def build_env(tree: Path) -> dict:
    """The environment that makes this interpreter import ``pipeline`` from ``tree``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [env.get("PYTHONPATH")])])
    return env


def imported_from(env: dict) -> Path:
    """The folder ``pipeline`` is imported from, in a fresh interpreter with ``env``."""
    code = "import pipeline.cli, pathlib; print(pathlib.Path(pipeline.__file__).resolve().parent)"
    done = subprocess.run(
        [sys.executable, "-c", code], env=env, cwd=WORK, capture_output=True, text=True, check=True
    )
    return Path(done.stdout.strip())


def timed_run(env: dict, study: Path, out: Path, report: bool) -> dict:
    """Wall and CPU time (s) of one ``exocompat run`` in a fresh process into a fresh ``out``.

    CPU time is user + system of the run's process and of every process it waited for (its
    workers), from ``wait4``; the load average is the 1-minute one at the start.
    """
    shutil.rmtree(out, ignore_errors=True)
    cmd = [sys.executable, "-m", "pipeline.cli", "run", str(study), "--out", str(out)]
    cmd += ["--jobs", "2", "--force", "--quiet", *([] if report else ["--no-report"])]
    load = os.getloadavg()[0]
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, cwd=WORK, stdout=subprocess.DEVNULL)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t0
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode not in (0, 1):  # 1: trials excluded, still a complete run
        raise SystemExit(f"{' '.join(cmd)}: exit {proc.returncode}")
    return {"wall_s": wall, "cpu_s": usage.ru_utime + usage.ru_stime, "load": load}


def compare_builds(
    rev: str, study: Path, pairs: int, modes: tuple[bool, ...] = (True, False)
) -> int:
    """Interleaved runs of REV's code and this tree's; prints the figures; 1 if tables differ."""
    from compare_tables import compare

    with tempfile.TemporaryDirectory(prefix="exocompat-before-", dir=WORK) as tmp:
        sha = extract(rev, Path(tmp))
        rev_tree = Path(tmp) / "tree"
        unmet = unmet_requirements(rev_tree / "pyproject.toml")
        if unmet:
            print(f"{rev}: this virtual environment does not meet REV's {'; '.join(unmet)}")
            return 2
        pins = rev_tree / "constraints.txt"
        for line in other_pins(pins) if pins.is_file() else ():
            print(f"note: {rev} pins {line}")
        this_tree = snapshot(Path(tmp) / "this")
        builds = {"before": build_env(rev_tree), "this": build_env(this_tree)}
        for name, tree in (("before", rev_tree), ("this", this_tree)):
            where = imported_from(builds[name])
            if where != (tree / "pipeline").resolve():
                print(f"{name}: pipeline is imported from {where}, not {tree / 'pipeline'}")
                return 2
        head = git("rev-parse", "--short", "HEAD").decode().strip()
        dirty = " + uncommitted changes" if git("status", "--porcelain", "--", "pipeline") else ""
        print(f"before = {sha[:7]} ({rev}), this = {head}{dirty}; {study.name}, --jobs 2")
        print(f"{os.cpu_count()} cores; load average at the start {os.getloadavg()[0]:.1f}")
        runs = {(b, r): [] for b in builds for r in modes}
        for i in range(pairs):
            order = ("before", "this") if i % 2 == 0 else ("this", "before")
            for report in modes:
                for name in order:
                    out = WORK / f"out-{name}-{'report' if report else 'tables'}"
                    fig = timed_run(builds[name], study, out, report)
                    runs[(name, report)].append(fig)
                    print(
                        f"pair {i + 1} {name:6s} {'report' if report else 'no report':9s} "
                        f"wall {fig['wall_s']:6.1f} s  CPU {fig['cpu_s']:6.1f} s  "
                        f"load {fig['load']:.1f}",
                        flush=True,
                    )
        print(
            "\nmedians (s)       |  before wall  CPU |  this wall  CPU | this/before wall  CPU"
            " | median of pair ratios wall  CPU"
        )
        for report in modes:
            a, b = runs[("before", report)], runs[("this", report)]
            med = {
                k: [statistics.median(r[k] for r in x) for x in (a, b)] for k in ("wall_s", "cpu_s")
            }
            pair = {
                k: statistics.median(y[k] / x[k] for x, y in zip(a, b, strict=True))
                for k in ("wall_s", "cpu_s")
            }
            print(
                f"{'with report' if report else 'no report':17s} | {med['wall_s'][0]:11.1f} "
                f"{med['cpu_s'][0]:5.1f} | {med['wall_s'][1]:9.1f} {med['cpu_s'][1]:5.1f} | "
                f"{med['wall_s'][1] / med['wall_s'][0]:16.2f} {med['cpu_s'][1] / med['cpu_s'][0]:5.2f}"
                f" | {pair['wall_s']:26.2f} {pair['cpu_s']:5.2f}"
            )
        for name in builds if len(modes) == 2 else ():
            for k in ("wall_s", "cpu_s"):
                shares = [
                    1 - t[k] / r[k]
                    for r, t in zip(runs[(name, True)], runs[(name, False)], strict=True)
                ]
                print(
                    f"report share of the run, {name:6s} ({k[:-2]}): median of pairs "
                    f"{statistics.median(shares):.1%} (each: {', '.join(f'{x:.0%}' for x in shares)})"
                )
        loads = [r["load"] for x in runs.values() for r in x]
        print(f"load average during the runs: {min(loads):.1f} to {max(loads):.1f}")
    bad = 0
    for report in modes:
        kind = "report" if report else "tables"
        old, new = WORK / f"out-before-{kind}" / "tables", WORK / f"out-this-{kind}" / "tables"
        verdicts = {p.name: compare(p, new / p.name) for p in sorted(old.glob("*.csv"))}
        extra = sorted({p.name for p in new.glob("*.csv")} - set(verdicts))
        same = [n for n, v in verdicts.items() if v == "identical"]
        print(
            f"tables ({'with report' if report else 'no report'}): {len(same)} of "
            f"{len(verdicts)} byte-identical"
        )
        for n, v in verdicts.items():
            if v != "identical":
                print(f"  {n}: {v}")
                bad += 1
        for n in extra:
            print(f"  {n}: only in this tree's tables")
            bad += 1
        if not verdicts:
            print(f"  no tables from {old}: nothing was compared")
            bad += 1
    return 1 if bad else 0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", metavar="REV", help="compare with REV's code (issue 30)")
    parser.add_argument("--pairs", type=int, default=3, help="with --before: runs of each")
    parser.add_argument("--subjects", type=int, default=8, help="with --before: cohort size")
    parser.add_argument(
        "--runs",
        choices=("both", "report", "no-report"),
        default="both",
        help="with --before: runs with the report, without it, or both (the report's share)",
    )
    args = parser.parse_args()
    if args.before is None:
        figures()
        return
    WORK.mkdir(parents=True, exist_ok=True)
    modes = {"both": (True, False), "report": (True,), "no-report": (False,)}[args.runs]
    sys.exit(compare_builds(args.before, cohort(args.subjects), args.pairs, modes))


if __name__ == "__main__":
    main()
