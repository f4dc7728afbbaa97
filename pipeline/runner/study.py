"""The one study runner: every kind of study (``pipeline.kinds``) runs through these steps.

``run_study``: open the study and its protocol (the protocol's kind decides the rest) ->
discover the trials (missing and unexpected files become qc rows) -> hash them -> reuse the last
run when its manifest verifies -> plan the kind's trial tasks -> run them (``--jobs`` worker
processes) -> assemble the tables in plan order -> the kind's cohort step (statistics, cached)
-> wide tables -> write the tables atomically (CSV, optionally Parquet) -> the kind's report ->
the manifest, written last.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from functools import partial
from pathlib import Path

import pandas as pd

from pipeline import kinds
from pipeline.config.layout import Discovery, check_out_dir
from pipeline.config.schema import ProtocolFile
from pipeline.config.study import Study, load_study
from pipeline.core.atomic import csv_text, write_text
from pipeline.core.errors import StudyError, UsageError
from pipeline.core.progress import Progress
from pipeline.kinds import load_protocol
from pipeline.kinds.base import CohortInputs, ReportInputs, StudyKind
from pipeline.kinds.trials import discover_trials
from pipeline.results.tables import TableSpec, qc_row
from pipeline.results.wide import wide_tables
from pipeline.runner import manifest
from pipeline.runner.arguments import check_run_arguments
from pipeline.runner.cache import Cache, code_fingerprint, file_sha256
from pipeline.runner.execute import Executor, iter_plan, map_on, prepare
from pipeline.runner.lock import out_lock
from pipeline.runner.parts import (
    Selection,
    in_subject_order,
    part_of,
    save_part,
    select,
    trial_sha256_by_subject,
)
from pipeline.runner.plan import Task, by_subject
from pipeline.runner.stream import TableStream, read_table
from pipeline.runner.trial import corrupt_rows


@dataclass(frozen=True)
class RunResult:
    """What ``run_study`` produced: the tables, the excluded count and provenance.

    The tables streamed to disk (``StudyKind.streamed_tables``: ``trajectories.csv``,
    ``emg_profiles.csv``) hold their string columns as categoricals, read back from the CSV.
    """

    study: Study
    protocol: ProtocolFile
    tables: dict[str, pd.DataFrame]
    input_sha256: dict[str, str]
    cache_hits: int
    cache_misses: int

    @property
    def n_errors(self) -> int:
        qc = self.tables["qc.csv"]
        return int((qc["severity"] == "error").sum())

    def _repr_html_(self) -> str:
        from pipeline.runner.notebook import run_html

        return run_html(self)


def run_study(
    study_root: Path,
    out_dir: Path,
    *,
    jobs: int | None = None,
    use_cache: bool = True,
    progress: Progress | None = None,
    report: bool = True,
    representative: str | None = None,
    command: list[str] | None = None,
    formats: tuple[str, ...] = ("csv",),
    executor: Executor | None = None,
    subjects: tuple[str, ...] | None = None,
    stats: bool = False,
) -> RunResult:
    """Run the study in ``study_root``; write ``out_dir/tables/*.csv`` and the report.

    ``executor`` runs the plan (default: the local pool of ``jobs`` processes; a Dask cluster
    gives the same tables, docs/scale.md). ``subjects`` processes only those; the tables then
    hold every subject processed so far into ``out_dir`` (per-subject parts in its store), and
    the cohort step and report run once all subjects are there, or with ``stats``.

    ``report=False`` writes the tables only. ``formats`` containing ``parquet`` also writes
    ``out_dir/tables/*.parquet`` beside the CSVs (which are always written). ``command`` is the
    command line recorded in the report's provenance (default: this process's ``sys.argv``).

    Raises ``TypeError``/``ValueError`` naming an argument of the wrong type or value
    (``subjects`` is a tuple of labels, never a str), ``UsageError`` when another run holds
    ``out_dir``, ``StudyError``/``ProtocolError`` (exit 2) when the study cannot be run at all; every
    per-trial fault is a qc row instead.
    """
    check_run_arguments(
        study_root, out_dir, jobs=jobs, progress=progress, representative=representative,
        command=command, formats=formats, executor=executor, subjects=subjects,
    )  # fmt: skip
    study, protocol, kind, out_dir = open_study(study_root, out_dir, representative)
    with out_lock(out_dir):  # one run at a time into OUT, --subjects runs included
        if executor is not None:
            prepare(executor, [kind.plan.__module__])  # while the recordings are hashed
        progress = progress or Progress(quiet=True)
        disc = discover_trials(study.root, protocol, study.subjects)
        study_qc = discovery_rows(study, protocol, disc)
        file_hashes = {str(p): _trial_sha256(p) for _, p in sorted(disc.found.items())}
        cache_root = out_dir / "cache" if use_cache else None
        # --subjects: the other subjects' parts come from earlier runs into this OUT, if any.
        part_cache = Cache(cache_root, protocol.sha256)
        trial_sha256 = trial_sha256_by_subject(disc, file_hashes)
        sel = select(part_cache, study.subjects, subjects, trial_sha256)
        study_qc = [row for row in study_qc if row["subject"] not in sel.absent]
        cohort = not sel.absent or stats
        report = report and cohort
        inputs, options = _manifest_key(
            study, protocol, file_hashes, study_qc, report, representative, formats
        )
        if sel.absent or stats:
            options.update(subjects=sel.present, stats=stats)
        study = replace(study, subjects=tuple(sel.present))
        if use_cache and (previous := _previous_run(out_dir, inputs, options)) is not None:
            n = len(file_hashes)
            return RunResult(study, protocol, previous, dict(sorted(file_hashes.items())), n, 0)
        manifest.remove(out_dir)
        jobs = max(1, jobs or _default_jobs())
        executor = replace(executor or Executor(), jobs=jobs, log_file=out_dir / "dask.log")
        planned = replace(study, subjects=tuple(sel.selected))
        tasks = plan_study(kind, planned, protocol, disc, file_hashes, cache_root)
        done = execute(kind, tasks, executor, progress, sel, part_cache, trial_sha256, out_dir)
        tables, texts = done.tables(study_qc, part_cache)
        hashes = {**done.sha256, **{n: _sha256(t) for n, t in texts.items()}}
        started = start_report(kind, report, jobs, tables, protocol, study, representative)
        if cohort:  # a report implies the cohort step (report = report and cohort)
            tables = cohort_step(
                kind, tables, hashes, protocol, study, cache_root, progress, started, executor
            )
        wide = wide_tables(tables, kind.wide_tables)
        tables.update({name: table for name, (table, _) in wide.items()})
        units = {n: u for n, (_, u) in wide.items()}
        write_tables(
            out_dir, tables, texts, kind.table_specs, units, formats, streamed=tuple(done.sha256)
        )
        hashes.update({n: _sha256(t) for n, t in texts.items()})  # with the cohort's tables
        write_errors_log(out_dir, done.tracebacks)
        if not cohort:
            remove_stale_outputs(out_dir, written_files(out_dir, tables, formats, False))
            progress.note(
                f"{len(sel.present)} of {len(sel.present) + len(sel.absent)} subjects in {out_dir}: "
                "the cohort statistics and report follow when all are there (or with --stats)"
            )
        result = RunResult(
            study=study,
            protocol=protocol,
            tables=tables,
            input_sha256=dict(sorted(file_hashes.items())),
            cache_hits=done.cache_hits,
            cache_misses=done.cache_misses,
        )
        if report:
            options_ = ReportInputs(
                result, representative, command, use_cache, jobs, started, table_sha256=hashes
            )
            report_step(kind, result, out_dir, options_, progress)
        manifest.write(out_dir, inputs, options, written_files(out_dir, tables, formats, report))
        return result


def open_study(
    study_root: Path, out_dir: Path, representative: str | None
) -> tuple[Study, ProtocolFile, StudyKind, Path]:
    """The study, its protocol and kind, and the output folder (created); exit-2 errors."""
    study = load_study(study_root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    out_dir = check_out_dir(study.root, out_dir)
    cache = out_dir / "cache"
    if cache.exists() and not cache.is_dir():  # store faults are recomputed: this is not one
        raise StudyError(f"{cache}: exists and is not a folder (the result store goes there)")
    if representative is not None and representative not in study.subjects:
        raise UsageError(
            f"--representative {representative}: not a subject of the study "
            f"({', '.join(study.subjects) or 'none accepted'})"
        )
    kind = kinds.of(protocol)
    kind.check(protocol)
    return study, protocol, kind, out_dir


def discovery_rows(study: Study, protocol: ProtocolFile, disc: Discovery) -> list[dict]:
    """qc rows of the study folder: rejected subject labels, missing trials, unexpected files."""
    qc = [
        qc_row(label, "", "", "study", "error", "bad-subject-label", why)
        for label, why in study.rejected_subjects
    ]
    qc += [
        qc_row(
            t.subject,
            t.task,
            t.condition,
            "study",
            "error",
            "missing-trial",
            f"{t.path(study.root)}: missing (expected by protocol {protocol.name})",
        )
        for t in disc.missing
    ]
    qc += [
        qc_row(
            "",
            "",
            "",
            "study",
            "warning",
            "unexpected-file",
            f"{p}: not a trial of protocol {protocol.name}; ignored",
        )
        for p in disc.unexpected
    ]
    return qc


def plan_study(
    kind: StudyKind,
    study: Study,
    protocol: ProtocolFile,
    disc: Discovery,
    file_hashes: dict[str, str],
    cache_root: Path | None,
) -> list[Task]:
    """The whole study's plan: each subject's tasks (``kind.plan``), subject after subject."""
    tasks: list[Task] = []
    for s in study.subjects:
        found = {t: p for t, p in disc.found.items() if t.subject == s}
        tasks += kind.plan(protocol, s, found, file_hashes, cache_root)
    return tasks


@dataclass
class Executed:
    """The plan's outcome, subject by subject: the streamed tables (already written to
    OUT/tables, ``StudyKind.streamed_tables``) and their sha256, the rows of the other tables,
    the unexpected errors (``errors.log``) in study order and the result store's answers."""

    kind: StudyKind
    sha256: dict[str, str]
    rows: dict[str, list[dict]]
    tracebacks: list[str]
    cache_hits: int = 0
    cache_misses: int = 0
    streams: dict[str, TableStream] = field(default_factory=dict)

    def tables(self, study_qc: list[dict], part_cache: Cache):
        """(every table of the kind, the CSV text of those built here): the streamed ones read
        back from OUT/tables, the others built from their rows with the study's qc rows."""
        rows = {**self.rows, "qc.csv": [*study_qc, *self.rows["qc.csv"]]}
        rows["qc.csv"] += corrupt_rows(part_cache, "")
        built = {name: self.kind.make_table(name, r) for name, r in rows.items()}
        texts = {name: csv_text(table) for name, table in built.items()}
        tables = {
            name: built[name] if name in built else self.streams[name].read()
            for name in self.kind.tables
        }
        return tables, texts


def execute(
    kind: StudyKind,
    tasks: list[Task],
    executor: Executor,
    progress: Progress,
    sel: Selection,
    part_cache: Cache,
    trial_sha256: dict,
    out_dir: Path,
) -> Executed:
    """Run the plan (the local pool or a Dask cluster) and take in each subject's part as it
    comes: stored for later partial runs, its streamed tables' rows appended to OUT/tables, the
    other rows kept. The parent holds one subject's results at a time (docs/scale.md)."""
    streams = {
        name: TableStream(out_dir / "tables" / name, kind.make_table, types)
        for name, types in kind.streamed_tables.items()
    }
    out = Executed(kind, {}, {n: [] for n in kind.tables if n not in streams}, [])
    tracebacks: dict[str, list[str]] = {}
    progress.start("subjects", len(by_subject(tasks)))
    per_subject = iter_plan(tasks, executor, on_note=progress.note)

    def taken_in():
        for subject, results in per_subject:
            out.cache_hits += sum(r.cache_hits for r in results.values())
            out.cache_misses += sum(r.cache_misses for r in results.values())
            part = part_of(subject, results)
            save_part(part_cache, part, trial_sha256.get(subject, {}))
            progress.advance(subject)
            yield part

    try:
        for part in in_subject_order(taken_in(), sel.stored, sel.present):
            for table, table_rows in part.rows.items():
                if table in streams:
                    streams[table].add(table_rows)
                elif table in out.rows:
                    out.rows[table].extend(table_rows)
                else:
                    raise ValueError(
                        f"{kind.name}: a task wrote rows of {table}, not one of its tables"
                    )
            tracebacks[part.subject] = part.tracebacks
    except BaseException:
        for stream in streams.values():
            stream.abort()
        raise
    progress.finish()
    out.sha256 = {name: stream.close() for name, stream in streams.items()}
    out.streams = streams
    out.tracebacks = [tb for s in sel.present for tb in tracebacks.get(s, [])]
    return out


def start_report(kind: StudyKind, report: bool, jobs: int, tables, protocol, study, representative):
    """The kind's report begun early (figures drawn while the statistics run), or None."""
    if not report or jobs <= 1 or kind.start_report is None:
        return None
    return kind.start_report(tables, protocol, study, representative, jobs)


def cohort_step(
    kind: StudyKind,
    tables: dict[str, pd.DataFrame],
    hashes: dict[str, str],
    protocol: ProtocolFile,
    study: Study,
    cache_root: Path | None,
    progress: Progress,
    started,
    executor: Executor,
) -> dict[str, pd.DataFrame]:
    """The tables with the kind's cohort tables added and its qc rows in qc.csv.

    Each cached part of the step depends only on the CSV text of the tables it names (``hashes``:
    name -> sha256 of that text) and the protocol, so a rerun whose inputs did not change reuses it. ``started``: the report begun
    early, told about the tables after each part. ``executor``: whose workers run the step's
    independent parts (``CohortInputs.map``; with a report started: this process).
    """
    cache = Cache(cache_root, protocol.sha256)

    def cached(name, table_names, fn):
        return cache.get_or_compute(name, [hashes[n] for n in table_names], fn)

    progress.start("statistics", 1)
    ready = started.update if started is not None else (lambda tables: None)
    # While a started report draws its figures on the cores, SPM in this process (as before)
    # cost 5.6 s less CPU than in a pool beside them (two interleaved pairs, docs/scale.md).
    spread = [partial(map_on, executor)] if started is None else []  # else CohortInputs' own
    inputs = CohortInputs(study.root, cached, ready, *spread)
    new, qc = kind.cohort(tables, protocol, inputs)
    progress.advance("statistics")
    progress.finish()
    undeclared = sorted(set(new) - set(kind.cohort_tables))
    if undeclared:
        raise ValueError(f"{kind.name}: the cohort step wrote undeclared tables {undeclared}")
    qc = [*qc, *corrupt_rows(cache, "")]
    tables = {**tables, **new}
    if qc:
        tables["qc.csv"] = kind.make_table(
            "qc.csv", pd.concat([tables["qc.csv"], pd.DataFrame(qc)])
        )
    return tables


def write_tables(
    out_dir: Path,
    tables: dict[str, pd.DataFrame],
    texts: dict[str, str],
    specs: Mapping[str, TableSpec],
    units: dict[str, dict],
    formats: tuple[str, ...],
    streamed: tuple[str, ...] = (),
) -> None:
    """OUT/tables/NAME.csv for every table (and NAME.parquet with ``parquet`` in ``formats``).

    ``texts`` holds the CSV text of the tables as assembled; qc.csv, which the cohort step may
    extend, and the tables it added are rendered here; the ``streamed`` ones are written
    already. ``specs``: the kind's table specs, whose fields give the Parquet units, descriptions
    and types; ``units``: column units of the tables they do not describe (the wide tables).
    """
    for name, table in tables.items():
        if name in streamed:
            continue
        if name == "qc.csv" or name not in texts:
            texts[name] = csv_text(table)
        write_text(out_dir / "tables" / name, texts[name])
    if "parquet" in formats:
        from pipeline.results.parquet import write_parquet_tables

        write_parquet_tables(out_dir / "tables", tables, specs, units)
    else:  # no stale Parquet from an earlier run beside these CSVs
        for name in tables:
            (out_dir / "tables" / _parquet_name(name)).unlink(missing_ok=True)


def remove_stale_outputs(out_dir: Path, written: list[str]) -> None:
    """Remove the report and the OUT/tables/*.csv and *.parquet not in ``written``: after a
    partial run, no cohort table or report of an earlier run stays beside part of the cohort."""
    for stale in sorted((out_dir / "tables").glob("*.*")):
        if stale.suffix in (".csv", ".parquet") and f"tables/{stale.name}" not in written:
            stale.unlink()
    for name in ("report.html", "report.pdf"):
        (out_dir / name).unlink(missing_ok=True)


def write_errors_log(out_dir: Path, tracebacks: list[str]) -> None:
    """OUT/tables/errors.log with the unexpected errors met, or none when there were none."""
    log = out_dir / "tables" / "errors.log"
    if tracebacks:
        write_text(log, "\n".join(tracebacks))
    elif log.exists():
        log.unlink()


def report_step(
    kind: StudyKind, result: RunResult, out_dir: Path, inputs: ReportInputs, progress: Progress
) -> None:
    """The kind's report: OUT/report.html and OUT/report.pdf."""
    progress.start("report", 1)
    kind.report(result.tables, result.protocol, out_dir, inputs)
    progress.advance("report.html + report.pdf")
    progress.finish()


def written_files(
    out_dir: Path, tables: dict[str, pd.DataFrame], formats: tuple[str, ...], report: bool
) -> list[str]:
    """The outputs the manifest vouches for, relative to ``out_dir``."""
    written = [f"tables/{name}" for name in sorted(tables)]
    if "parquet" in formats:
        written += [f"tables/{_parquet_name(name)}" for name in sorted(tables)]
    if report:
        written += ["report.html", "report.pdf"]
        written += [f"figures/{f.name}" for f in sorted((out_dir / "figures").glob("*"))]
    return written


def _trial_sha256(path: Path) -> str:
    """A trial file's sha256; a file that cannot be opened gets a marker and fails when read."""
    try:
        return file_sha256(path)
    except OSError as exc:
        return f"unreadable: {exc.strerror or exc}"


def _default_jobs() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _parquet_name(csv_name: str) -> str:
    return csv_name.removesuffix(".csv") + ".parquet"


def _manifest_key(study, protocol, file_hashes, study_qc, report, representative, formats=("csv",)):
    """(inputs, options) of a run for its manifest: every file read, by sha256, and the
    code, options and study-level qc rows (discovery) its outputs depend on."""
    files = {"study.toml": study.root / "study.toml", "protocol": protocol.path}
    files.update(kinds.of(protocol).input_files(protocol))
    files.update(manifest.folder_files(study.root / "ground_truth", "ground_truth"))
    inputs = manifest.input_hashes(files)
    inputs.update(
        {f"recording/{Path(p).relative_to(study.root)}": h for p, h in file_hashes.items()}
    )
    qc_text = "\n".join(json.dumps(row, sort_keys=True) for row in study_qc)
    options = {
        "code": code_fingerprint(),
        "report": report,
        "representative": representative or "",
        "formats": sorted(formats),
        "study_qc_sha256": hashlib.sha256(qc_text.encode()).hexdigest(),
    }
    return dict(sorted(inputs.items())), options


def _previous_run(out_dir: Path, inputs: dict, options: dict) -> dict[str, pd.DataFrame] | None:
    """The tables of the last run into ``out_dir`` when its manifest verifies, else None."""
    names = manifest.reusable_outputs(out_dir, inputs, options)
    if names is None:
        return None
    tables = {}
    for name in names:
        if name.startswith("tables/") and name.endswith(".csv") and name.count("/") == 1:
            try:
                tables[name.removeprefix("tables/")] = read_table(out_dir / name)
            except (OSError, ValueError, pd.errors.ParserError):
                return None  # EmptyDataError is a ValueError
    return tables if "qc.csv" in tables else None
