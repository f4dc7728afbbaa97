"""Runner of an arm-swing induction study: every trial of every subject, tables and report.

``run_study`` is called by ``pipeline.study.run_study`` for protocols of kind
``armswing-induction``. It analyses each expected trial (``analysis.analyse_trial``); a missing
or unusable trial becomes an ``error`` row of qc.csv and the rest goes on. Trials are cheap
(two 60 Hz streams of under a minute), so they run in this process and are not cached.
Writes ``OUT/tables/{xcorr,rom_torque,swing_traces,qc}.csv``, ``OUT/report.html``,
``OUT/report.pdf`` and ``OUT/figures/`` (the report: ``pipeline.armswing.report``, from the tables).
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from pipeline import __version__
from pipeline.armswing.analysis import (
    TrialResult,
    analyse_trial,
    sort_trial_rows,
    swing_traces_table,
)
from pipeline.armswing.protocol import ArmswingProtocol, parse_filename
from pipeline.armswing.report import build_armswing_report
from pipeline.atomic import write_csv
from pipeline.cache import file_sha256
from pipeline.errors import ExocompatError, StudyError
from pipeline.progress import Progress
from pipeline.protocol import Study
from pipeline.tables import make_table, qc_row

COLUMNS = {
    "xcorr.csv": ("subject", "condition", "frequency_hz", "r", "lag_s"),
    "rom_torque.csv": ("subject", "condition", "frequency_hz", "rom_deg", "peak_torque_nm"),
}


def make_result_table(name: str, rows: list[dict]) -> pd.DataFrame:
    """xcorr.csv / rom_torque.csv with fixed columns, rows sorted by subject, condition, f."""
    return sort_trial_rows(pd.DataFrame(rows, columns=list(COLUMNS[name])))


def run_study(
    study: Study,
    protocol: ArmswingProtocol,
    out_dir: Path,
    *,
    jobs: int | None = None,
    use_cache: bool = True,
    progress: Progress | None = None,
):
    """Analyse every trial and write tables and report; return a ``pipeline.study.RunResult``.

    ``jobs`` and ``use_cache`` are accepted for the common interface and not needed here.
    """
    from pipeline.study import RunResult

    del jobs, use_cache
    out_dir = Path(out_dir).resolve()
    if study.root == out_dir or out_dir in study.root.parents:
        raise StudyError(f"{out_dir}: the output folder must not contain or be the study folder")
    progress = progress or Progress(quiet=True)
    qc = [
        qc_row(label, "", "", "study", "error", "bad-subject-label", why)
        for label, why in study.rejected_subjects
    ]
    results: list[TrialResult] = []
    hashes: dict[str, str] = {}
    expected = [t for s in study.subjects for t in protocol.trials(s)]
    progress.start("trials", len(expected))
    for trial in expected:
        path = trial.path(study.root)
        if not path.is_file():
            qc.append(
                qc_row(
                    trial.subject,
                    trial.task,
                    trial.condition,
                    "study",
                    "error",
                    "missing-trial",
                    f"{path}: missing (expected by protocol {protocol.name})",
                )
            )
            progress.advance(trial.filename)
            continue
        hashes[str(path)] = file_sha256(path)
        try:
            res = analyse_trial(path, trial, protocol)
        except ExocompatError as exc:
            message = str(exc) if str(path) in str(exc) else f"{path}: {exc}"
            qc.append(
                qc_row(
                    trial.subject,
                    trial.task,
                    trial.condition,
                    "armswing",
                    "error",
                    getattr(exc, "code", "unreadable"),
                    message,
                )
            )
        else:
            results.append(res)
            qc.extend(res.qc)
        progress.advance(trial.filename)
    progress.finish()
    wanted = {t.path(study.root) for t in expected}
    for s in study.subjects:
        for p in sorted(study.subject_dir(s).glob("*.mcap")):
            if p not in wanted:
                why = (
                    "not named like a trial" if parse_filename(p.name) is None else "not asked for"
                )
                qc.append(
                    qc_row(
                        "",
                        "",
                        "",
                        "study",
                        "warning",
                        "unexpected-file",
                        f"{p}: {why} (protocol {protocol.name}); ignored",
                    )
                )

    tables = {
        "xcorr.csv": make_result_table("xcorr.csv", [r.xcorr_row() for r in results]),
        "rom_torque.csv": make_result_table(
            "rom_torque.csv", [r.rom_torque_row() for r in results]
        ),
        "swing_traces.csv": swing_traces_table(results),
        "qc.csv": make_table("qc.csv", qc),
    }
    for name, table in tables.items():
        write_csv(out_dir / "tables" / name, table)

    build_armswing_report(
        tables,
        protocol,
        out_dir,
        study_name=study.name,
        subjects=study.subjects,
        provenance={"versions": {"exocompat": __version__}, "inputs_sha256": hashes},
    )
    return RunResult(
        study=study,
        protocol=protocol,
        tables=tables,
        input_sha256=dict(sorted(hashes.items())),
        cache_hits=0,
        cache_misses=len(results),
    )
