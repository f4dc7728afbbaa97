"""What a view of one trial needs besides the trial: protocol, calibration, GH fit, MVCs.

The trial's subject's ``calib``, ``cor`` and ``mvc-<MUSCLE>`` recordings are found beside it
(the study layout, ``STUDY/sub-XX/``) and analysed by the pipeline's own functions
(``analysis.analyse_calib``, ``analyse_cor``, ``analyse_mvc``). With ``--results OUT`` (the
``--out`` of ``exocompat run``) the GH centre and the MVCs are those of OUT's tables, so the
view shows what that run used; the tables hold only the position and angle of T_B^S, so the
calibration is computed from the calib trial and checked against them: a mismatch (the run
read other files, or another protocol) is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config.layout import TrialId
from pipeline.config.study import load_study
from pipeline.core.errors import ExocompatError, StageError, UsageError
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.protocol import load as load_protocol
from pipeline.recording.types import Recording
from pipeline.stages.calibrate import TrackerCalibration
from pipeline.stages.ghfit import SphereFit

#: Largest difference (mm, deg) between a recomputed calibration value and a results table's.
#: Both come from the same function on the same file; the table's text round-trips the double.
CALIB_TOL = 1e-9


@dataclass(frozen=True)
class ViewInputs:
    """calibration, gh, mvc_v (muscle -> V); source: quantity -> where it came from."""

    protocol: Protocol
    trial: TrialId
    calibration: TrackerCalibration
    gh: SphereFit
    mvc_v: dict[str, float]
    source: dict[str, str]


def find_protocol(rec: Recording, given: str | None) -> Protocol:
    """``given`` (name or path); else the study's (``study.toml`` two folders up); else the
    protocol named in the recording's metadata."""
    if given:
        proto = load_protocol(given)
    else:
        root = rec.path.resolve().parent.parent
        if (root / "study.toml").is_file():
            study = load_study(root)
            proto = load_protocol(study.protocol_ref, base=study.root)
        elif rec.trial.get("protocol"):
            proto = load_protocol(rec.trial["protocol"])
        else:
            raise UsageError(
                f"{rec.path}: no study.toml beside its subject folder; give --protocol"
            )
    if not isinstance(proto, Protocol):
        raise UsageError(f"{proto.path}: exocompat view shows trials of the reference protocol")
    return proto


def _sibling(rec: Recording, subject: str, task: str) -> Path:
    path = rec.path.parent / TrialId(subject, task).filename
    if not path.is_file():
        raise UsageError(f"{rec.path}: the subject's {task} trial {path.name} is not beside it")
    return path


def _table(results: Path, name: str) -> pd.DataFrame:
    path = results / "tables" / name
    if not path.is_file():
        raise UsageError(f"{results}: no tables/{name} (give the --out of exocompat run)")
    return pd.read_csv(path)


def _quantities(table: pd.DataFrame, subject: str) -> dict[str, float]:
    rows = table[table["subject"] == subject]
    return dict(zip(rows["quantity"], rows["value"].astype(float), strict=True))


def _check_calibration(calib: TrackerCalibration, values: dict[str, float], where: str) -> None:
    for quantity, (value, _) in calib.quantities().items():
        if quantity not in values:
            raise UsageError(f"{where}: no {quantity} row for this subject")
        if not abs(values[quantity] - value) <= CALIB_TOL * max(1.0, abs(value)):
            raise UsageError(
                f"{where}: {quantity} is {values[quantity]!r}, the calib trial gives {value!r}; "
                "the results come from other recordings or another protocol"
            )


def gh_from_table(values: dict[str, float], where: str) -> SphereFit:
    """The GH fit as calibration.csv holds it (centre in the AM frame, radius; mm -> m)."""
    keys = ("gh_center_x", "gh_center_y", "gh_center_z", "gh_radius")
    missing = [k for k in keys if k not in values]
    if missing:
        raise UsageError(f"{where}: no {', '.join(missing)} rows for this subject")
    centre = np.array([values[k] for k in keys[:3]]) / 1e3
    rms = values.get("cor_residual_rms", float("nan")) / 1e3
    return SphereFit(centre, values["gh_radius"] / 1e3, rms, (np.nan, np.nan), 0, False)


def view_inputs(
    rec: Recording, protocol: Protocol, results: Path | None, trial: TrialId
) -> ViewInputs:
    """Calibration, GH fit and MVCs of ``trial``'s subject (see the module docstring)."""
    if not trial.condition:
        raise UsageError(
            f"{rec.path}: {trial.task} is not a task trial; exocompat view shows task trials"
        )
    s = trial.subject
    calib_path = _sibling(rec, s, "calib")
    try:
        calib = analysis.analyse_calib(calib_path, protocol).payload
    except ExocompatError as exc:
        raise StageError(
            "view-calibration", f"{rec.path}: the subject's calibration failed: {exc}"
        ) from None
    source = {"calibration": "calib trial"}
    muscles = protocol.devices.emg.muscles
    if results is not None:
        where = f"{results / 'tables' / 'calibration.csv'} [{s}]"
        values = _quantities(_table(results, "calibration.csv"), s)
        _check_calibration(calib, values, where)
        gh = gh_from_table(values, where)
        mvc_table = _table(results, "emg_mvc.csv")
        rows = mvc_table[mvc_table["subject"] == s]
        mvc = dict(zip(rows["muscle"], rows["mvc_v"].astype(float), strict=True))
        source.update(calibration="calib trial, checked against results", gh="results",
                      mvc="results")  # fmt: skip
        return ViewInputs(protocol, trial, calib, gh, mvc, source)
    cor_path = _sibling(rec, s, "cor")
    try:
        gh = analysis.analyse_cor(cor_path, protocol).payload
    except ExocompatError as exc:
        raise StageError("view-gh-fit", f"{rec.path}: the subject's GH fit failed: {exc}") from None
    mvc = {}
    for m in muscles:
        path = rec.path.parent / TrialId(s, f"mvc-{m}").filename
        if path.is_file():
            try:
                mvc[m] = float(analysis.analyse_mvc(path, protocol, m).payload.mvc_v)
            except ExocompatError:
                continue  # that muscle's envelope is left out of the view, as in the analysis
    source.update(gh="cor trial", mvc="mvc trials")
    return ViewInputs(protocol, trial, calib, gh, mvc, source)
