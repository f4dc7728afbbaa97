"""The study runner: discover trials, run the study's plan of trial tasks, write tables.

The plan (``pipeline.kinds.shoulder.plan``) has per subject the calib trial (tracker
calibration), the cor trial (GH centre), one MVC trial per muscle, then every task trial (sync,
kinematics, segmentation, EMG), then the subject's metrics against baseline. Subjects run in
parallel (``jobs`` worker processes, ``pipeline.runner.plan.run_local``). A trial that
cannot be processed becomes ``error`` rows in qc.csv and the rest of the study goes on.
Each per-trial result is cached (``pipeline.cache``) by the hashes of the files it depends on.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from pipeline import analysis, manifest
from pipeline.atomic import csv_text, write_text
from pipeline.cache import Cache, code_fingerprint, file_sha256
from pipeline.errors import UsageError
from pipeline.kinds import shoulder
from pipeline.layout import check_out_dir, discover_trials
from pipeline.preflight import reference_claims
from pipeline.progress import Progress
from pipeline.protocol import Protocol, Study, load_protocol, load_study
from pipeline.runner.execute import Executor, run_plan
from pipeline.runner.parts import (
    load_parts,
    part_of,
    save_part,
    select_subjects,
    trial_sha256_by_subject,
)
from pipeline.runner.plan import by_subject as tasks_by_subject
from pipeline.runner.trial import corrupt_rows
from pipeline.stats.replication import build_replication
from pipeline.tables import make_table, qc_row
from pipeline.wide import wide_tables

# Study kinds with a runner of their own: kind -> module with ``run_study(study, protocol,
# out_dir, *, jobs, use_cache, progress) -> RunResult``.
OTHER_STUDY_KINDS = {"armswing-induction": "pipeline.armswing.study"}

SUBJECT_TABLES = (
    "sync.csv",
    "calibration.csv",
    "kinematics.csv",
    "emg_peaks.csv",
    "emg_mvc.csv",
    "emg_profiles.csv",
    "cycles.csv",
    "trajectories.csv",
    "cor_tracking.csv",
    "qc.csv",
)


@dataclass(frozen=True)
class RunResult:
    """What ``run_study`` produced: the tables, the excluded count and provenance."""

    study: Study
    protocol: Protocol
    tables: dict[str, pd.DataFrame]
    input_sha256: dict[str, str]
    cache_hits: int
    cache_misses: int

    @property
    def n_errors(self) -> int:
        qc = self.tables["qc.csv"]
        return int((qc["severity"] == "error").sum())

    def _repr_html_(self) -> str:
        from pipeline.notebook import run_html

        return run_html(self)


def _trial_sha256(path: Path) -> str:
    """A trial file's sha256; a file that cannot be opened gets a marker and fails when read."""
    try:
        return file_sha256(path)
    except OSError as exc:
        return f"unreadable: {exc.strerror or exc}"


def _default_jobs() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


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
    the cohort statistics and report are made once all subjects are there, or with ``stats``.

    ``report=False`` writes the tables only. ``formats`` containing ``parquet`` also writes
    ``out_dir/tables/*.parquet`` beside the CSVs (which are always written). ``command`` is the command line recorded in the
    report's provenance (default: this process's ``sys.argv``).

    Raises ``StudyError``/``ProtocolError`` (exit 2) when the study cannot be run at all; every
    per-trial fault is a qc row instead.
    """
    study = load_study(study_root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    out_dir = check_out_dir(study.root, out_dir)
    kind = protocol.protocol.kind
    if kind in OTHER_STUDY_KINDS:
        module = importlib.import_module(OTHER_STUDY_KINDS[kind])
        return module.run_study(
            study, protocol, out_dir, jobs=jobs, use_cache=use_cache, progress=progress
        )
    if representative is not None and representative not in study.subjects:
        raise UsageError(
            f"--representative {representative}: not a subject of the study "
            f"({', '.join(study.subjects) or 'none accepted'})"
        )
    progress = progress or Progress(quiet=True)
    claims = reference_claims(protocol)
    disc = discover_trials(study.root, protocol, study.subjects)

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

    cache_root = out_dir / "cache" if use_cache else None
    file_hashes = {str(p): _trial_sha256(p) for _, p in sorted(disc.found.items())}
    by_subject = {
        s: {t: p for t, p in disc.found.items() if t.subject == s} for s in study.subjects
    }
    # --subjects: the other subjects' parts come from earlier runs into this OUT, if any.
    selected = select_subjects(study.subjects, subjects)
    trial_sha256 = trial_sha256_by_subject(by_subject, file_hashes)
    part_cache = Cache(cache_root, protocol.sha256)
    others = [s for s in study.subjects if s not in selected]
    parts = load_parts(part_cache, trial_sha256, others)
    present = [s for s in study.subjects if s in selected or s in parts]
    absent = set(study.subjects) - set(present)
    qc = [row for row in qc if row["subject"] not in absent]
    cohort = not absent or stats
    report = report and cohort
    parquet = "parquet" in formats
    inputs, options = _manifest_key(
        study, protocol, file_hashes, qc, report, representative, formats
    )
    if absent or stats:
        options.update(subjects=present, stats=stats)
    study = replace(study, subjects=tuple(present))
    if use_cache and (previous := _previous_run(out_dir, inputs, options)) is not None:
        return RunResult(
            study,
            protocol,
            previous,
            dict(sorted(file_hashes.items())),
            cache_hits=len(file_hashes),
            cache_misses=0,
        )
    manifest.remove(out_dir)
    jobs = max(1, jobs or _default_jobs())
    executor = replace(executor or Executor(), jobs=jobs)
    tasks = [
        task
        for s in selected
        for task in shoulder.plan(protocol, s, by_subject[s], file_hashes, cache_root)
    ]
    progress.start("subjects", len(selected))
    results = run_plan(tasks, executor, on_subject_done=progress.advance, on_note=progress.note)
    progress.finish()
    for s, group in tasks_by_subject(tasks).items():
        parts[s] = part_of(s, [results[t.key] for t in group])
        save_part(part_cache, parts[s], trial_sha256[s])

    rows: dict[str, list[dict]] = {t: [] for t in SUBJECT_TABLES}
    rows["qc.csv"] += qc + corrupt_rows(part_cache, "")
    for s in present:
        for table, table_rows in parts[s].rows.items():
            rows[table].extend(table_rows)
    tables = {name: make_table(name, rows[name]) for name in SUBJECT_TABLES}

    texts = {name: csv_text(table) for name, table in tables.items()}
    if cohort:
        stats_tables, stats_qc = _statistics(tables, texts, protocol, cache_root, progress)
        tables.update(stats_tables)
        if stats_qc:
            tables["qc.csv"] = make_table(
                "qc.csv", pd.concat([tables["qc.csv"], pd.DataFrame(stats_qc)])
            )
        replication = _replication(study, protocol, tables, claims)
        if replication is not None:
            tables["replication.csv"] = replication
    wide = wide_tables(tables)
    tables.update({name: table for name, (table, _) in wide.items()})

    tracebacks = [tb for s in present for tb in parts[s].tracebacks]
    log = out_dir / "tables" / "errors.log"
    if tracebacks:
        write_text(log, "\n".join(tracebacks))
    elif log.exists():
        log.unlink()
    for name, table in tables.items():
        if name == "qc.csv" or name not in texts:  # qc gained the stats rows; new tables
            texts[name] = csv_text(table)
        write_text(out_dir / "tables" / name, texts[name])
    if parquet:
        from pipeline.parquet import write_parquet_tables

        write_parquet_tables(out_dir / "tables", tables, {n: u for n, (_, u) in wide.items()})
    else:  # no stale Parquet from an earlier run beside these CSVs
        for name in tables:
            (out_dir / "tables" / _parquet_name(name)).unlink(missing_ok=True)
    result = RunResult(
        study=study,
        protocol=protocol,
        tables=tables,
        input_sha256=dict(sorted(file_hashes.items())),
        cache_hits=sum(r.cache_hits for r in results.values()),
        cache_misses=sum(r.cache_misses for r in results.values()),
    )
    if report:
        progress.start("report", 1)
        write_report(
            result,
            out_dir,
            representative=representative,
            command=command,
            use_cache=use_cache,
            jobs=jobs,
        )
        progress.advance("report.html + report.pdf")
        progress.finish()
    written = [f"tables/{name}" for name in sorted(tables)]
    if parquet:
        written += [f"tables/{_parquet_name(name)}" for name in sorted(tables)]
    if not cohort:  # no cohort tables of an earlier run beside this part of the cohort
        for stale in {*(out_dir / "tables").glob("*.csv"), *(out_dir / "tables").glob("*.parquet")}:
            if f"tables/{stale.name}" not in written:
                stale.unlink()
    if report:
        written += ["report.html", "report.pdf"]
        written += [f"figures/{f.name}" for f in sorted((out_dir / "figures").glob("*"))]
    manifest.write(out_dir, inputs, options, written)
    return result


def _statistics(tables, texts, protocol, cache_root, progress):
    """The cohort statistics (and SPM when enabled): (tables, qc rows), cached by the sha256 of
    the tables they read (``texts``: table name -> CSV text) and the protocol."""
    progress.start("statistics", 1)
    stats_cache = Cache(cache_root, protocol.sha256)
    stats_inputs = _text_hashes(texts, ("kinematics.csv", "emg_peaks.csv", "cor_tracking.csv"))
    stats_tables, stats_qc = stats_cache.get_or_compute(
        "statistics",
        stats_inputs,
        lambda: analysis.cohort_statistics(tables, protocol),
    )
    spm = protocol.statistics.spm
    if spm is not None and spm.enabled:
        spm_inputs = _text_hashes(texts, ("trajectories.csv", "emg_profiles.csv"))
        spm_tables, spm_qc = stats_cache.get_or_compute(
            "spm", spm_inputs, lambda: analysis.cohort_spm(tables, protocol)
        )
        stats_tables, stats_qc = {**stats_tables, **spm_tables}, [*stats_qc, *spm_qc]
    progress.advance("statistics")
    progress.finish()
    return stats_tables, [*stats_qc, *corrupt_rows(stats_cache, "")]


def _text_hashes(texts: dict[str, str], names: tuple[str, ...]) -> list[str]:
    """sha256 of each named table's CSV text: the inputs of a cached cohort step."""
    return [hashlib.sha256(texts[n].encode()).hexdigest() for n in names]


def _parquet_name(csv_name: str) -> str:
    return csv_name.removesuffix(".csv") + ".parquet"


def _manifest_key(study, protocol, file_hashes, study_qc, report, representative, formats=("csv",)):
    """(inputs, options) of a run for its manifest: every file read, by sha256, and the
    code, options and study-level qc rows (discovery) its outputs depend on."""
    files = {"study.toml": study.root / "study.toml", "protocol": protocol.path}
    if getattr(protocol, "reference_results_path", None) is not None:
        files["reference_results"] = protocol.reference_results_path
    if hasattr(protocol.devices, "robot"):
        files["robot_model"] = protocol.robot_model_path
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
                table = pd.read_csv(out_dir / name, keep_default_na=False, na_values=[""])
            except (OSError, ValueError, pd.errors.ParserError):
                return None  # EmptyDataError is a ValueError
            tables[name.removeprefix("tables/")] = table.fillna(
                {c: "" for c in ("subject", "task", "condition", "axis", "muscle")}
            )
    return tables if "qc.csv" in tables else None


def write_report(
    result: RunResult,
    out_dir: Path,
    *,
    representative: str | None = None,
    command: list[str] | None = None,
    use_cache: bool = True,
    table_texts: dict[str, str] | None = None,
    jobs: int = 1,
) -> bool:
    """Write OUT/report.html and OUT/report.pdf; return False when skipped as up to date.

    The figures are drawn in ``jobs`` worker processes (the run's ``--jobs``).

    The report is a pure function of the tables, the provenance and the representative subject;
    when none of them changed since the last run (the command line aside), the files on disk
    are already this report and rendering is skipped.
    """
    from pipeline.provenance import run_provenance
    from pipeline.report.build import build_report

    provenance = run_provenance(result, command)
    key_parts = [
        code_fingerprint(),
        representative or "",
        json.dumps(
            {k: v for k, v in provenance.items() if k != "command"}, sort_keys=True, default=str
        ),
    ]
    texts = table_texts or {n: csv_text(t) for n, t in result.tables.items()}
    key_parts += [f"{n}\n{texts[n]}" for n in sorted(texts)]
    key = hashlib.sha256("\n".join(key_parts).encode()).hexdigest()
    stamp = out_dir / "cache" / "report.sha256"
    html, pdf = out_dir / "report.html", out_dir / "report.pdf"
    if use_cache and html.is_file() and pdf.is_file() and stamp.is_file():
        if stamp.read_text().strip() == key:
            return False
    build_report(
        result.tables,
        result.protocol,
        study_name=result.study.name,
        subjects=list(result.study.subjects),
        out_dir=out_dir,
        provenance=provenance,
        representative=representative,
        jobs=jobs,
    )
    write_text(stamp, key + "\n")
    return True


def _replication(study: Study, protocol: Protocol, tables: dict[str, pd.DataFrame], claims):
    """replication.csv: the paper's reported comparisons beside this study's (and the truth's).

    Written when the protocol names the paper's results; a synthetic study's ground truth (same
    table names under ``STUDY/ground_truth/``) fills the truth column.
    """
    if claims is None:
        return None
    truth = study.root / "ground_truth"

    def read_truth(name: str):
        f = truth / name
        return pd.read_csv(f, keep_default_na=False, na_values=[""]) if f.is_file() else None

    return build_replication(
        claims,
        alpha=protocol.statistics.alpha,
        kinematics=tables["kinematics.csv"],
        emg_peaks=tables["emg_peaks.csv"],
        stats_kinematics=tables["stats_kinematics.csv"],
        stats_emg=tables["stats_emg.csv"],
        truth_kinematics=read_truth("kinematics.csv"),
        truth_emg_peaks=read_truth("emg_peaks.csv"),
    )
