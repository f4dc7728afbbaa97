"""The arm-swing induction study kind (Bloom et al. IV-A; docs/armswing.md).

One task per trial (condition x motor frequency), each independent of the others: IMU angles,
steady cycles, cross-correlation, ROM and peak torque (``pipeline.armswing.analysis``). No
cohort statistics; the report holds Tables II-III and the Fig. 9 analogue.
"""

from __future__ import annotations

from functools import partial
from pathlib import Path

import pandas as pd

from pipeline import __version__, tables
from pipeline.armswing.analysis import TRACE_CYCLES, analyse_trial
from pipeline.armswing.protocol import (
    SCHEMA,
    ArmswingProtocol,
    SwingTrial,
    check_rules,
    task_frequency,
)
from pipeline.armswing.report import html_report, pdf_report
from pipeline.atomic import write_bytes, write_text
from pipeline.kinds.base import CohortInputs, ReportInputs, StudyKind
from pipeline.layout import TrialId
from pipeline.protocol import build
from pipeline.runner.plan import Task, TaskResult
from pipeline.runner.trial import TrialInput, run_trial, task_key

COLUMNS = {
    "xcorr.csv": ("subject", "condition", "frequency_hz", "r", "lag_s"),
    "rom_torque.csv": ("subject", "condition", "frequency_hz", "rom_deg", "peak_torque_nm"),
}


def load_protocol(file: Path, table: dict) -> ArmswingProtocol:
    """The arm-swing protocol from a parsed TOML document, rules checked."""
    protocol = build(file, table, SCHEMA)
    check_rules(protocol, file)
    return protocol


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
    tasks = []
    for trial in expected_trials(protocol, subject):
        if trial in trials:
            path = trials[trial]
            keys = (path.name, file_hashes[str(path)])
            inp = TrialInput(trial, path, "armswing", keys, cache_root, protocol.sha256)
            tasks.append(Task(task_key(trial), subject, swing_task, (inp, protocol)))
    return tasks


def swing_task(inp: TrialInput, protocol: ArmswingProtocol) -> TaskResult:
    """One trial: its xcorr, rom_torque and qc rows; the ``TrialResult`` (traces) as payload."""
    return run_trial(inp, partial(_analyse, inp.path, inp.trial, protocol))


def _analyse(path: Path, trial: TrialId, protocol: ArmswingProtocol) -> TaskResult:
    swing = SwingTrial(trial.subject, trial.condition, task_frequency(trial.task))
    res = analyse_trial(path, swing, protocol)
    rows = {
        "xcorr.csv": [res.xcorr_row()],
        "rom_torque.csv": [res.rom_torque_row()],
        "qc.csv": list(res.qc),
    }
    return TaskResult(rows=rows, payload=res)


def make_table(name: str, rows: list[dict] | pd.DataFrame) -> pd.DataFrame:
    """xcorr.csv / rom_torque.csv with fixed columns, rows sorted by subject, condition, f;
    qc.csv as every kind's."""
    if name not in COLUMNS:
        return tables.make_table(name, rows)
    frame = pd.DataFrame(rows, columns=list(COLUMNS[name]))
    order = frame.assign(_f=frame["frequency_hz"].astype(float))
    order = order.sort_values(["subject", "condition", "_f"], kind="mergesort")
    return order.drop(columns="_f").reset_index(drop=True)


def cohort(
    tables_: dict[str, pd.DataFrame], protocol: ArmswingProtocol, inputs: CohortInputs
) -> tuple[dict[str, pd.DataFrame], list[dict]]:
    """No cohort statistics: the report shows the means over subjects beside the paper's."""
    return {}, []


def report(
    tables_: dict[str, pd.DataFrame],
    protocol: ArmswingProtocol,
    out_dir: Path,
    inputs: ReportInputs,
) -> None:
    """OUT/report.html and report.pdf; the traces figure shows the first subject analysed."""
    results = [p for p in inputs.payloads.values() if p is not None]
    fig_subject = results[0].trial.subject if results else ""
    traces = {
        (r.trial.condition, r.trial.frequency_hz): r
        for r in results
        if r.trial.subject == fig_subject
    }
    study = inputs.result.study
    html = html_report(
        study_name=study.name,
        protocol=protocol,
        xcorr=tables_["xcorr.csv"],
        rom_torque=tables_["rom_torque.csv"],
        qc=tables_["qc.csv"],
        traces=traces,
        fig_subject=fig_subject,
        n_subjects=len(study.subjects),
        inputs=inputs.result.input_sha256,
        exocompat_version=__version__,
        trace_cycles=TRACE_CYCLES,
    )
    write_text(out_dir / "report.html", html)
    write_bytes(out_dir / "report.pdf", pdf_report(html))


def generate(spec, n_subjects: int, seed: int, out, *, force: bool, jobs: int, progress) -> None:
    """A synthetic bench with its ground truth (``pipeline.armswing.synth``)."""
    from pipeline.armswing.synth import generate_bench

    generate_bench(spec.path, n_subjects, seed, out, force=force, progress=progress)


KIND = StudyKind(
    name="armswing-induction",
    load_protocol=load_protocol,
    expected_trials=expected_trials,
    required_topics=required_topics,
    plan=plan,
    tables=("xcorr.csv", "rom_torque.csv", "qc.csv"),
    make_table=make_table,
    cohort=cohort,
    report=report,
    generate=generate,
)
