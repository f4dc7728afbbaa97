"""The shoulder-compatibility study kind: the NESM-gamma study (Pan et al., IEEE TNSRE 2023).

Its plan, per subject: the calib trial (tracker calibration), the cor trial (GH centre) and one MVC trial
per muscle; then every task trial, which needs all of them (sync, kinematics, segmentation,
EMG in % MVC); then the subject's metrics against baseline, which need the task trials. Each
trial task is cached by its file name, its sha256, the sha256s of the trials it depends on and
the protocol settings it reads (``TRIAL_SETTINGS``, ``key_settings``).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.core.atomic import csv_text, write_text
from pipeline.kinds.api import (
    CohortInputs,
    Interchange,
    ReportInputs,
    StudyKind,
    Task,
    TaskResult,
    TrialId,
    TrialInput,
    code_fingerprint,
    error_row,
    run_trial,
    settings_sha256,
    task_key,
)
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.preflight import reference_claims
from pipeline.kinds.shoulder.protocol import COHORTS_DIR, Protocol, build_reference
from pipeline.kinds.shoulder.statistics.replication import build_replication
from pipeline.kinds.shoulder.tables import TABLES, make_table

# The tables the trial tasks fill, in the order they are written.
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
#: The JASP/SPSS wide copies: wide table -> (long table, measure columns, value column, unit:
#: None = the long table's unit column).
WIDE_TABLES = {
    "wide_kinematics.csv": ("kinematics.csv", ("task", "metric", "axis"), "value", None),
    "wide_emg_peaks.csv": ("emg_peaks.csv", ("task", "muscle"), "peak_pct_mvc", "% MVC"),
}
#: The per-cycle tables, about 0.7 MB of CSV per subject: written subject by subject.
STREAMED_TABLES = ("trajectories.csv", "emg_profiles.csv")
COHORT_TABLES = (
    "stats_kinematics.csv",
    "stats_emg.csv",
    "emg_changes.csv",
    "descriptives.csv",
    "representative.csv",
    "stats_cor_tracking.csv",
    "spm_clusters.csv",
    "spm_curves.csv",
    "group_curves.csv",
    "replication.csv",
)


#: The protocol settings (``Protocol`` attributes) each trial stage's functions read; its cache
#: key holds these and no others, so editing the description, the statistics or the SPM
#: settings reuses every trial result. tests/test_cache_keys.py checks them against the code.
TRIAL_SETTINGS: dict[str, tuple[str, ...]] = {
    "calibrate": ("calibration", "devices", "gaps", "name"),
    "ghfit": ("devices", "gaps", "gh_fit", "name"),
    "mvc": ("devices", "emg", "emg_qc", "gaps", "mvc", "name"),
    "task": (
        "cor_tracking",
        "devices",
        "emg",
        "emg_qc",
        "gaps",
        "movement",
        "name",
        "robot_conditions",
        "robot_model_path",
        "sync",
    ),
}


def key_settings(stage: str) -> tuple[str, ...]:
    """The settings in a stage's cache key: its own, and for a task trial also those of the
    calib, cor and MVC trials whose results it uses."""
    if stage != "task":
        return TRIAL_SETTINGS[stage]
    return tuple(sorted(set().union(*TRIAL_SETTINGS.values())))


def expected_trials(protocol: Protocol, subject: str) -> list[TrialId]:
    """Every trial the protocol asks of one subject: calib, cor, one MVC per muscle, the tasks."""
    trials = [TrialId(subject, "calib"), TrialId(subject, "cor")]
    trials += [TrialId(subject, t) for t in protocol.mvc_tasks()]
    trials += [TrialId(subject, t, c) for c in protocol.conditions for t in protocol.tasks]
    return trials


def required_topics(protocol: Protocol, trial: TrialId) -> tuple[str, ...]:
    """The recording topics a trial needs for its analysis (docs/recording-format.md)."""
    aurora, emg, robot = protocol.devices.aurora, protocol.devices.emg, protocol.devices.robot
    if trial.task == "calib":
        return (aurora.topic(aurora.calibration_sensor),)
    if trial.task == "cor":
        return (aurora.topic(aurora.arm_sensor), aurora.topic(aurora.acromion_sensor))
    if trial.task.startswith("mvc-"):
        return (emg.raw_topic,)
    topics = tuple(aurora.topic(s) for s in aurora.sensors) + (emg.raw_topic,)
    if trial.condition in protocol.robot_conditions:
        topics += (robot.joints_topic,)
        # The robot-EMG link reads the wired trigger unless it is `common-clock` (as
        # analysis._task_clocks does): then neither trigger topic is needed.
        emg_link = [k for k in protocol.sync.links_for(trial.condition) if k.target == "emg"]
        if not emg_link or emg_link[0].method != "common-clock":
            topics += (robot.trigger_topic, emg.digital_topic)
    return topics


def plan(
    protocol: Protocol,
    subject: str,
    trials: dict[TrialId, Path],
    file_hashes: dict[str, str],
    cache_root: Path | None,
) -> list[Task]:
    """One subject's tasks in order: calib, cor, mvc-<M>, the task trials, the metrics.

    ``trials`` maps each trial found for the subject to its file; ``file_hashes`` maps each file
    (str path) to its sha256. A missing trial has no task; its dependents get ``None``.
    """
    hashes = {t: file_hashes[str(p)] for t, p in trials.items()}
    settings = {stage: settings_sha256(protocol, key_settings(stage)) for stage in TRIAL_SETTINGS}

    def trial_input(trial: TrialId, stage: str, deps: list[TrialId]) -> TrialInput:
        # The file name is part of the key: identical bytes filed as another trial (a copied
        # calib) must be checked as that trial, not answered with the original's result.
        keys = (trials[trial].name, hashes[trial], *[hashes.get(d, "absent") for d in deps])
        return TrialInput(trial, trials[trial], stage, keys, cache_root, settings[stage])

    calib_t, cor_t = TrialId(subject, "calib"), TrialId(subject, "cor")
    mvc_trials = [TrialId(subject, t) for t in protocol.mvc_tasks()]
    muscles = protocol.devices.emg.muscles
    # (trial, stage, fn, extra args, role of its payload for the task trials)
    prep = [(calib_t, "calibrate", calib_task, (), "calib"), (cor_t, "ghfit", cor_task, (), "cor")]
    prep += [
        (t, "mvc", mvc_task, (m,), f"mvc:{m}") for t, m in zip(mvc_trials, muscles, strict=True)
    ]
    tasks: list[Task] = []
    roles: dict[str, str] = {}  # task key -> role
    for trial, stage, fn, extra, role in prep:
        if trial in trials:
            args = (trial_input(trial, stage, []), protocol, *extra)
            tasks.append(Task(task_key(trial), subject, fn, args))
            roles[task_key(trial)] = role
    deps = [calib_t, cor_t, *mvc_trials]
    done: list[tuple[str, str]] = []  # (task, condition) of each task trial, in plan order
    for task in protocol.tasks:
        for condition in protocol.conditions:
            trial = TrialId(subject, task, condition)
            if trial in trials:
                args = (trial_input(trial, "task", deps), protocol, tuple(roles.values()))
                tasks.append(Task(task_key(trial), subject, task_trial, args, tuple(roles)))
                done.append((task, condition))
    summaries = tuple(task_key(TrialId(subject, t, c)) for t, c in done)
    args = (subject, protocol, tuple(done))
    tasks.append(Task(f"{subject}/metrics", subject, metrics_task, args, summaries))
    return tasks


def calib_task(inp: TrialInput, protocol: Protocol) -> TaskResult:
    """The calib trial: the tracker-to-robot calibration (payload) and calibration rows."""
    return run_trial(inp, partial(analysis.analyse_calib, inp.path, protocol))


def cor_task(inp: TrialInput, protocol: Protocol) -> TaskResult:
    """The cor trial: the GH centre sphere fit (payload) and calibration rows."""
    return run_trial(inp, partial(analysis.analyse_cor, inp.path, protocol))


def mvc_task(inp: TrialInput, protocol: Protocol, muscle: str) -> TaskResult:
    """One muscle's MVC trial: its MVC amplitude (payload) and emg_mvc rows."""
    return run_trial(inp, partial(analysis.analyse_mvc, inp.path, protocol, muscle))


def task_trial(inp: TrialInput, protocol: Protocol, roles: tuple[str, ...], *deps) -> TaskResult:
    """One task trial; ``deps`` are the payloads of the trials named by ``roles`` (``calib``,
    ``cor``, ``mvc:<muscle>``). Without calibration or GH centre it is excluded."""
    given = dict(zip(roles, deps, strict=True))
    calib, gh = given.get("calib"), given.get("cor")
    if calib is None or gh is None:
        missing = "calib" if calib is None else "cor"
        message = f"excluded: the subject's {missing} trial is missing or failed"
        row = error_row(replace(inp, stage="kinematics"), "no-calibration", message)
        return TaskResult(rows={"qc.csv": [row]})
    mvc = {
        role.removeprefix("mvc:"): payload
        for role, payload in given.items()
        if role.startswith("mvc:") and payload is not None
    }
    compute = partial(analysis.analyse_task, inp.path, inp.trial, protocol, calib, gh, mvc)
    return run_trial(inp, compute)


def metrics_task(
    subject: str, protocol: Protocol, done: tuple[tuple[str, str], ...], *summaries
) -> TaskResult:
    """The subject's metrics against baseline from its task trials' summaries (``None``: failed)."""
    by_trial = {tc: s for tc, s in zip(done, summaries, strict=True) if s is not None}
    return TaskResult(rows=analysis.subject_metrics(subject, by_trial, protocol).rows)


def cohort(
    tables: dict[str, pd.DataFrame], protocol: Protocol, inputs: CohortInputs
) -> tuple[dict[str, pd.DataFrame], list[dict]]:
    """The statistics (Shapiro-Wilk, then paired or rank tests; SPM when enabled) and the
    replication table; each part cached by the tables it reads."""
    new, qc = inputs.cached(
        "statistics",
        ("kinematics.csv", "emg_peaks.csv", "cor_tracking.csv"),
        partial(analysis.cohort_statistics, tables, protocol),
    )
    inputs.tables_ready({**tables, **new})
    spm = protocol.statistics.spm
    if spm is not None and spm.enabled:
        spm_tables, spm_qc = inputs.cached(
            "spm",
            ("trajectories.csv", "emg_profiles.csv"),
            partial(analysis.cohort_spm, tables, protocol, inputs.map),
        )
        new, qc = {**new, **spm_tables}, [*qc, *spm_qc]
        inputs.tables_ready({**tables, **new})  # the SPM figures start now, not at the report
    replication = _replication(inputs.study_root, protocol, {**tables, **new})
    if replication is not None:
        new = {**new, "replication.csv": replication}
    return new, qc


def _replication(study_root: Path, protocol: Protocol, tables: dict[str, pd.DataFrame]):
    """replication.csv: the paper's reported comparisons beside this study's (and the truth's).

    Written when the protocol names the paper's results; a synthetic study's ground truth (same
    table names under ``STUDY/ground_truth/``) fills the truth column.
    """
    claims = reference_claims(protocol)
    if claims is None:
        return None
    truth = study_root / "ground_truth"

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


def report(
    tables: dict[str, pd.DataFrame], protocol: Protocol, out_dir: Path, inputs: ReportInputs
) -> None:
    """The study report (docs/report.md), skipped when up to date."""
    del tables, protocol  # both are in inputs.result, which the provenance needs whole
    write_report(
        inputs.result,
        out_dir,
        representative=inputs.representative,
        command=inputs.command,
        use_cache=inputs.use_cache,
        table_sha256=inputs.table_sha256,
        jobs=inputs.jobs,
        pool=inputs.started.pool if inputs.started is not None else None,
    )


@dataclass(frozen=True)
class StartedFigures:
    """The report's figures being drawn in ``pool`` while the statistics run."""

    pool: Any
    update: Callable[[dict[str, pd.DataFrame]], None]  # start what these tables suffice for


def start_report(
    tables: dict[str, pd.DataFrame], protocol: Protocol, study, representative, jobs: int
) -> StartedFigures:
    """Start the figures the per-subject tables suffice for (Figs. 8, 10a, 11); the cohort step
    starts the rest as its tables appear (``pipeline.kinds.shoulder.report.build.start_figures``)."""
    from pipeline.kinds.shoulder.report.build import start_figures
    from pipeline.reporting.figure_output import FigurePool

    pool = FigurePool(jobs)
    update = partial(
        start_figures,
        pool,
        protocol=protocol,
        subjects=list(study.subjects),
        representative=representative,
    )
    update(tables)
    return StartedFigures(pool, update)


def write_report(
    result,
    out_dir: Path,
    *,
    representative: str | None = None,
    command: list[str] | None = None,
    use_cache: bool = True,
    table_sha256: dict[str, str] | None = None,
    jobs: int = 1,
    pool=None,
) -> bool:
    """Write OUT/report.html and OUT/report.pdf; return False when skipped as up to date.

    The figures are drawn in ``jobs`` worker processes (the run's ``--jobs``), or by ``pool``,
    which the run started during its statistics (and which is closed here).

    The report is a pure function of the tables, the provenance and the representative subject;
    when none of them changed since the last run (the command line aside), the files on disk
    are already this report and rendering is skipped.
    """
    from pipeline.kinds.shoulder.report.build import build_report
    from pipeline.runner.provenance import run_provenance

    provenance = run_provenance(result, command)
    key_parts = [
        code_fingerprint(),
        representative or "",
        json.dumps(
            {k: v for k, v in provenance.items() if k != "command"}, sort_keys=True, default=str
        ),
    ]
    sha256 = table_sha256 or {
        n: hashlib.sha256(csv_text(t).encode()).hexdigest() for n, t in result.tables.items()
    }
    key_parts += [f"{n}\n{sha256[n]}" for n in sorted(sha256)]
    key = hashlib.sha256("\n".join(key_parts).encode()).hexdigest()
    stamp = out_dir / "cache" / "report.sha256"
    html, pdf = out_dir / "report.html", out_dir / "report.pdf"
    if use_cache and html.is_file() and pdf.is_file() and stamp.is_file():
        if stamp.read_text().strip() == key:
            if pool is not None:
                pool.close()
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
        pool=pool,
    )
    write_text(stamp, key + "\n")
    return True


def input_files(protocol: Protocol) -> dict[str, Path]:
    """The robot model and the paper's reported results, when the protocol names them."""
    files = {}
    if protocol.reference_results_path is not None:
        files["reference_results"] = protocol.reference_results_path
    files["robot_model"] = protocol.robot_model_path
    return files


def summary(result) -> list[str]:
    """The run summary's lines on the kinematic and EMG statistics."""
    alpha = result.protocol.statistics.alpha
    lines = []
    kin = result.tables.get("stats_kinematics.csv")
    if kin is not None and len(kin):
        sig = kin[kin["p"] < alpha]
        best = kin.loc[kin["p"].idxmin()]
        lines.append(
            f"kinematics: {len(sig)} of {len(kin)} unlocked-vs-locked comparisons significant "
            f"(alpha {alpha:g}); strongest: {best['task']} {best['metric']} {best['axis']} "
            f"{best['median_unlocked']:.1f} -> {best['median_locked']:.1f} (p = {best['p']:.2g})"
        )
    emg = result.tables.get("stats_emg.csv")
    if emg is not None and len(emg):
        post = emg[emg["comparison"] != "omnibus"]
        omni = emg[emg["comparison"] == "omnibus"]
        lines.append(
            f"EMG: {int((omni['p'] < alpha).sum())} of {len(omni)} task x muscle omnibus tests "
            f"and {int((post['p_adj'] < alpha).sum())} of {len(post)} adjusted post hoc pairs "
            "significant"
        )
    return lines


#: Cohort-spec keys whose entries the generator checks itself: the fault injector's list and the
#: SPM effect windows (pipeline.kinds.shoulder.synth.windows); the paper cohort has neither.
COHORT_FREE_FORM = ("faults", "spm_windows")


def generate(spec, n_subjects: int, seed: int, out, *, force: bool, jobs: int, progress) -> None:
    """A synthetic cohort with its ground truth (pipeline.kinds.shoulder.synth, the specs in pipeline/kinds/shoulder/cohorts/)."""
    from pipeline.kinds.shoulder.synth.cohort import generate_study
    from pipeline.synth.spec import check_known_keys

    check_known_keys(spec, COHORTS_DIR / "paper-cohort.toml", free_form=COHORT_FREE_FORM)
    generate_study(spec.path, n_subjects, seed, out, force=force, jobs=jobs, progress=progress)


def interchange(protocol: Protocol) -> Interchange:
    """The protocol's EMG muscles and Aurora sensors (the calibration probe last): what imported
    files map onto and the exports write."""
    aurora = protocol.devices.aurora
    return Interchange(
        muscles=tuple(protocol.devices.emg.muscles),
        tracker_sensors=(*aurora.sensors, aurora.calibration_sensor),
    )


def check(protocol: Protocol) -> None:
    """Before any trial runs: the paper's results file the protocol names must be usable."""
    reference_claims(protocol)


KIND = StudyKind(
    name="shoulder-compatibility",
    load_protocol=build_reference,
    expected_trials=expected_trials,
    required_topics=required_topics,
    plan=plan,
    tables=SUBJECT_TABLES,
    streamed_tables={t: {c: f.type for c, f in TABLES[t].fields.items()} for t in STREAMED_TABLES},
    make_table=make_table,
    table_specs=TABLES,
    wide_tables=WIDE_TABLES,
    cohort=cohort,
    cohort_tables=COHORT_TABLES,
    report=report,
    input_files=input_files,
    summary=summary,
    generate=generate,
    start_report=start_report,
    interchange=interchange,
    check=check,
    check_recording=analysis.check_rates,
)
