"""Run a whole study: every stage on every trial, then the statistics, tables and report.

Reads STUDY/study.toml and its protocol, processes the subjects in parallel worker processes,
and writes OUT/tables/*.csv (docs/results-tables.md; with --format csv,parquet also
OUT/tables/*.parquet) and OUT/report.html + OUT/report.pdf. Per-trial
results are cached in OUT/cache/ by the hashes of their input files, the protocol settings they
read and the package version, so a rerun recomputes only what changed. Exit 0 when every trial was processed, 1 when
some trials or cycles were excluded (listed in tables/qc.csv and first in the report), 2 for a
usage, protocol or study-folder error.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from pipeline.core.progress import Progress
from pipeline.runner.arguments import FORMATS
from pipeline.runner.execute import CONNECT_TIMEOUT_S, Executor

HELP = "run a study: sync, calibration, kinematics, EMG, statistics, tables and report"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", type=Path, help="study folder containing study.toml")
    parser.add_argument("--out", type=Path, required=True, help="output folder (created)")
    parser.add_argument(
        "--jobs", type=int, default=None, help="worker processes (default: the machine's cores)"
    )
    parser.add_argument(
        "--force", action="store_true", help="ignore the cache and recompute every trial"
    )
    parser.add_argument(
        "--quiet", action="store_true", help="no progress output, only the final summary"
    )
    parser.add_argument(
        "--format",
        default="csv",
        metavar="csv[,parquet]",
        help="table formats: csv (always written) and parquet beside it, with each column's "
        "unit in the Parquet schema (needs the parquet extra); see docs/results-tables.md",
    )
    parser.add_argument(
        "--no-report",
        action="store_true",
        help="write the tables only (no report.html / report.pdf)",
    )
    parser.add_argument(
        "--representative",
        metavar="SUBJECT",
        default=None,
        help="subject shown in the single-subject figures (default: the one closest to the "
        "group medians, see the report)",
    )
    scale = parser.add_argument_group("scaling out (docs/scale.md)")
    scale.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="local: a process pool on this machine (default); dask: a Dask graph of per-trial "
        "tasks on a cluster (needs the dask extra)",
    )
    scale.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="with --executor dask: a running Dask scheduler (tcp://host:8786) whose workers see "
        "the study folder at the same path (default: start a local cluster)",
    )
    scale.add_argument(
        "--workers",
        type=int,
        default=None,
        help="with --executor dask: worker processes of the local cluster (default: --jobs)",
    )
    scale.add_argument(
        "--connect-timeout",
        metavar="SECONDS",
        type=float,
        default=CONNECT_TIMEOUT_S,
        help="with --scheduler: how long the scheduler has to answer before the run gives up "
        f"(default: {CONNECT_TIMEOUT_S:g})",
    )
    scale.add_argument(
        "--subjects",
        metavar="sub-01,sub-07",
        default=None,
        help="process only these subjects into OUT; the tables hold every subject processed "
        "into OUT so far, and the statistics and report follow once all are there",
    )
    scale.add_argument(
        "--stats",
        action="store_true",
        help="with --subjects: compute the cohort statistics and report on the subjects "
        "processed so far, before all are there",
    )


def run(args: argparse.Namespace) -> int:
    from pipeline.runner.study import run_study

    if args.jobs is not None and args.jobs < 1:
        from pipeline.core.errors import UsageError

        raise UsageError("--jobs must be at least 1")
    formats = table_formats(args.format)
    executor = Executor(
        args.executor,
        scheduler=args.scheduler,
        workers=args.workers,
        connect_timeout_s=args.connect_timeout,
    )
    if executor.name == "dask":
        from pipeline.runner.dask_executor import check_scheduler_address, require_distributed

        require_distributed()  # before the run, not after hashing the study
        if executor.scheduler is not None:
            check_scheduler_address(executor.scheduler)
    subjects = subject_list(args.subjects) if args.subjects is not None else None
    t0 = time.monotonic()
    progress = Progress(quiet=args.quiet)
    result = run_study(
        args.study,
        args.out,
        jobs=args.jobs,
        use_cache=not args.force,
        progress=progress,
        formats=formats,
        report=not args.no_report,
        representative=args.representative,
        executor=executor,
        subjects=subjects,
        stats=args.stats,
    )
    elapsed = time.monotonic() - t0
    with_report = not args.no_report and (Path(args.out) / "report.html").is_file()
    for line in summary_lines(result, args.out, elapsed, with_report=with_report):
        print(line)
    if result.n_errors:
        print(
            f"some trials or cycles were excluded: see {Path(args.out) / 'tables' / 'qc.csv'}",
            file=sys.stderr,
        )
    return 1 if result.n_errors else 0


def subject_list(text: str) -> tuple[str, ...]:
    """The ``--subjects`` list (``sub-01,sub-07``) as a tuple; UsageError for an empty list or
    an empty item (``--subjects ''`` must not mean every subject)."""
    from pipeline.core.errors import UsageError

    subjects = tuple(s.strip() for s in text.split(","))
    if not all(subjects):
        raise UsageError(
            f"--subjects {text!r}: give subject labels separated by commas (sub-01,sub-07)"
        )
    return subjects


def table_formats(text: str) -> tuple[str, ...]:
    """The ``--format`` list (``csv,parquet``) as a tuple; UsageError for an unknown format."""
    from pipeline.core.errors import UsageError

    formats = tuple(f.strip() for f in text.split(",") if f.strip())
    unknown = sorted(set(formats) - set(FORMATS))
    if unknown or not formats:
        choices = ", ".join(FORMATS)
        raise UsageError(f"--format {text!r}: choose from {choices} (e.g. csv,parquet)")
    if "parquet" in formats:
        from pipeline.results.parquet import require_pyarrow

        require_pyarrow()  # before the run, not after it
    return formats


def summary_lines(result, out: Path, elapsed_s: float, with_report: bool = True) -> list[str]:
    """The five-line summary printed at the end of a run."""
    from pipeline import kinds

    qc = result.tables["qc.csv"]
    lines = [
        f"{result.study.name}: {len(result.study.subjects)} subjects, protocol "
        f"{result.protocol.name} {result.protocol.version}; {len(result.input_sha256)} recordings "
        f"({result.cache_hits} cached results reused) in {elapsed_s:.1f} s"
    ]
    lines += kinds.of(result.protocol).summary(result)
    store = int((qc["code"] == "cache-entry-corrupt").sum())
    lines.append(
        f"qc: {result.n_errors} error(s) (trials, cycles or channels excluded), "
        f"{int((qc['severity'] == 'warning').sum())} warning(s)"
        + (f"; {store} damaged or unwritable result-store entries, recomputed" if store else "")
    )
    report = f"report: {Path(out) / 'report.html'} and report.pdf; " if with_report else ""
    lines.append(f"{report}tables: {Path(out) / 'tables'}")
    return lines
