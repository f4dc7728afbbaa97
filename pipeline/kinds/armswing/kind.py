"""The arm-swing induction study kind (Bloom et al. IV-A; docs/armswing.md).

One task per trial (condition x motor frequency), each independent of the others: IMU angles,
steady cycles, cross-correlation, ROM and peak torque (``pipeline.kinds.armswing.analysis``). No
cohort statistics; the report holds Tables II-III and the Fig. 9 analogue.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import pandas as pd

from pipeline._version import __version__
from pipeline.kinds.api import (
    CohortInputs,
    ReportInputs,
    StudyKind,
    Task,
    TaskResult,
    TrialId,
    TrialInput,
    run_trial,
    settings_sha256,
    task_key,
)
from pipeline.kinds.armswing.analysis import analyse_trial, sort_trial_rows, trace_rows
from pipeline.kinds.armswing.means import swing_means
from pipeline.kinds.armswing.protocol import (
    ArmswingProtocol,
    SwingTrial,
    build_protocol,
    task_frequency,
)
from pipeline.kinds.armswing.report import build_armswing_report
from pipeline.kinds.armswing.tables import TABLES
from pipeline.results import tables

#: The protocol settings (``ArmswingProtocol`` attributes) a trial's analysis reads, all its
#: cache key holds of the protocol (tests/test_cache_keys.py checks them against the code).
TRIAL_SETTINGS = ("analysis", "arm", "devices", "induction")


def expected_trials(protocol: ArmswingProtocol, subject: str) -> list[TrialId]:
    """Every trial of one subject (bench arm), condition-major."""
    return [TrialId(subject, t.task, t.condition) for t in protocol.trials(subject)]


def required_topics(protocol: ArmswingProtocol, trial: TrialId) -> tuple[str, ...]:
    """The two IMUs' topics."""
    return protocol.required_topics(trial.task)


def plan(
    protocol: ArmswingProtocol,
    subject: str,
    trials: dict[TrialId, Path],
    file_hashes: dict[str, str],
    cache_root: Path | None,
) -> list[Task]:
    """One independent task per trial found, in the protocol's order."""
    settings = settings_sha256(protocol, TRIAL_SETTINGS)
    tasks = []
    for trial in expected_trials(protocol, subject):
        if trial in trials:
            path = trials[trial]
            keys = (path.name, file_hashes[str(path)])
            inp = TrialInput(trial, path, "armswing", keys, cache_root, settings)
            tasks.append(Task(task_key(trial), subject, swing_task, (inp, protocol)))
    return tasks


def swing_task(inp: TrialInput, protocol: ArmswingProtocol) -> TaskResult:
    """One trial: its xcorr, rom_torque, swing_traces and qc rows (no payload: nothing depends
    on it, and the report reads swing_traces.csv)."""
    return run_trial(inp, partial(_analyse, inp.path, inp.trial, protocol))


def _analyse(path: Path, trial: TrialId, protocol: ArmswingProtocol) -> TaskResult:
    swing = SwingTrial(trial.subject, trial.condition, task_frequency(trial.task))
    res = analyse_trial(path, swing, protocol)
    rows = {
        "xcorr.csv": [res.xcorr_row()],
        "rom_torque.csv": [res.rom_torque_row()],
        "swing_traces.csv": trace_rows(res),
        "qc.csv": list(res.qc),
    }
    return TaskResult(rows=rows)


def make_table(name: str, rows: list[dict] | pd.DataFrame) -> pd.DataFrame:
    """xcorr.csv / rom_torque.csv / swing_traces.csv with fixed columns, rows sorted by
    subject, condition, frequency (and time); qc.csv as every kind's."""
    if name == "qc.csv":
        return tables.make_table(TABLES[name], rows)
    frame = pd.DataFrame(rows, columns=list(TABLES[name].columns))
    return sort_trial_rows(frame, *(("t_s",) if name == "swing_traces.csv" else ()))


def cohort(
    tables_: dict[str, pd.DataFrame], protocol: ArmswingProtocol, inputs: CohortInputs
) -> tuple[dict[str, pd.DataFrame], list[dict]]:
    """swing_means.csv: the means over subjects that the report sets beside the paper's."""
    return {"swing_means.csv": swing_means(tables_["xcorr.csv"], tables_["rom_torque.csv"])}, []


def report(
    tables_: dict[str, pd.DataFrame],
    protocol: ArmswingProtocol,
    out_dir: Path,
    inputs: ReportInputs,
) -> None:
    """OUT/report.html, report.pdf and OUT/figures/, drawn from the tables alone."""
    study = inputs.result.study
    build_armswing_report(
        tables_,
        protocol,
        out_dir,
        study_name=study.name,
        subjects=study.subjects,
        provenance={
            "versions": {"exocompat": __version__},
            "inputs_sha256": inputs.result.input_sha256,
        },
        jobs=inputs.jobs,
    )


def generate(spec, n_subjects: int, seed: int, out, *, force: bool, jobs: int, progress) -> None:
    """A synthetic bench with its ground truth (``pipeline.kinds.armswing.synth``)."""
    from pipeline.kinds.armswing.synth import generate_bench

    generate_bench(spec.path, n_subjects, seed, out, force=force, progress=progress)


KIND = StudyKind(
    name="armswing-induction",
    load_protocol=build_protocol,
    expected_trials=expected_trials,
    required_topics=required_topics,
    plan=plan,
    tables=("xcorr.csv", "rom_torque.csv", "swing_traces.csv", "qc.csv"),
    cohort_tables=("swing_means.csv",),
    make_table=make_table,
    table_specs=TABLES,
    cohort=cohort,
    report=report,
    generate=generate,
)
