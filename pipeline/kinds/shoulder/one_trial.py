"""Per-trial analysis for notebooks: one call on a loaded recording or a file.

``analyse_trial`` picks the analysis from the trial's task (calib, cor, mvc-<muscle> or a
movement task) and runs the same functions ``run_study`` runs (``pipeline.kinds.shoulder.trial``), so its
rows equal the study tables' rows of that trial. A movement task needs its subject's tracker
calibration, GH fit and MVCs: pass the earlier trials' results (or their payloads).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from pipeline.config.layout import TrialId, recording_trial
from pipeline.config.schema import ProtocolFile
from pipeline.core.errors import UsageError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.tables import make_table
from pipeline.recording.reader import load_recording
from pipeline.recording.types import Recording
from pipeline.stages.calibrate import TrackerCalibration
from pipeline.stages.emg_mvc import MvcResult
from pipeline.stages.ghfit import SphereFit


@dataclass(frozen=True)
class TrialResult:
    """One analysed trial.

    tables: table name (e.g. ``sync.csv``) -> this trial's rows, columns as in the study tables.
    payload: what dependent trials need: a ``TrackerCalibration`` (calib), a ``SphereFit``
        (cor), an ``MvcResult`` (mvc) or a ``TaskSummary`` (tasks: mean cycle trajectories).
    """

    trial: TrialId
    tables: dict[str, pd.DataFrame]
    payload: Any

    @property
    def boundaries_s(self) -> np.ndarray:
        """``(n_cycles + 1,)`` cycle boundaries (s, the trial's reference clock; tasks only)."""
        c = self.tables.get("cycles.csv")
        if c is None or c.empty:
            raise UsageError(f"{self.trial.label}: no cycles (not a movement task)")
        return np.append(c["t_start_s"].to_numpy(), c["t_end_s"].iloc[-1])

    @property
    def keep(self) -> np.ndarray:
        """``(n_cycles,)`` bool: cycles used (not excluded for a tracker dropout)."""
        return ~self.tables["cycles.csv"]["excluded"].to_numpy(bool)


def _check_path_or(value, kind: type, name: str, what: str = "") -> None:
    """TypeError naming ``name`` unless ``value`` is a ``kind`` (``what``: how the message calls
    it) or a path (str or PathLike)."""
    if not isinstance(value, kind | str | os.PathLike):
        what = what or kind.__name__
        raise TypeError(f"{name} must be a {what} or a path, not {type(value).__name__}")


def _check_payload(value, kind: type, name: str, task: str) -> None:
    """TypeError naming ``name`` unless ``value`` is None, a ``kind`` or the ``TrialResult`` of a
    ``task`` trial (whose payload is a ``kind``)."""
    if value is None or isinstance(_payload(value), kind):
        return
    got = type(_payload(value)).__name__
    raise TypeError(
        f"{name} must be the {task} trial's result (a TrialResult or {kind.__name__}), not {got}"
    )


def _check_mvc(mvc, muscles: tuple[str, ...]) -> None:
    """TypeError/ValueError naming ``mvc`` unless it maps muscles of the protocol to MVC results."""
    if mvc is None:
        return
    if not isinstance(mvc, dict):
        raise TypeError(f"mvc must be a dict of muscle -> MVC result, not {type(mvc).__name__}")
    for muscle, result in mvc.items():
        if muscle not in muscles:
            raise ValueError(
                f"mvc: {muscle!r} is not a muscle of the protocol ({', '.join(muscles)})"
            )
        if not isinstance(_payload(result), MvcResult):
            got = type(_payload(result)).__name__
            raise TypeError(
                f"mvc[{muscle!r}] must be the mvc-{muscle} trial's result (a TrialResult or "
                f"MvcResult), not {got}"
            )


def _payload(value):
    return value.payload if isinstance(value, TrialResult) else value


def analyse_trial(
    recording: Recording | str | os.PathLike,
    protocol: Protocol | str | os.PathLike,
    *,
    calibration=None,
    gh=None,
    mvc: dict | None = None,
    emg: bool = True,
) -> TrialResult:
    """Analyse one trial of the NESM-gamma protocol (Pan et al., IEEE TNSRE 2023).

    recording: a ``Recording`` (e.g. from ``load_recording``) or the path of its MCAP file.
    protocol: a ``Protocol`` or a protocol name / TOML path (``load_protocol``).
    calibration, gh: the subject's calib and cor results (``TrialResult`` or payload); needed
        by movement tasks. mvc: muscle -> mvc result; muscles without one are left out of the
        EMG tables with a qc row. emg=False runs the kinematic stages only.

    Raises ``TypeError``/``ValueError`` naming the argument that is not of this form (e.g. an
    ``mvc`` for a muscle the protocol does not record), ``UsageError`` when a movement task
    lacks its calibration or GH fit, and the
    pipeline's ``StageError``/``RecordingError`` for a trial that cannot be analysed.
    """
    _check_path_or(recording, Recording, "recording")
    _check_path_or(protocol, ProtocolFile, "protocol", "Protocol")  # another kind's: below
    _check_payload(calibration, TrackerCalibration, "calibration", "calib")
    _check_payload(gh, SphereFit, "gh", "cor")
    if not isinstance(emg, bool):
        raise TypeError(f"emg must be True or False, not {type(emg).__name__}")
    proto = protocol if isinstance(protocol, ProtocolFile) else load_protocol(protocol)
    if not isinstance(proto, Protocol):
        raise _refuse(proto.path, proto.protocol.kind)
    _check_mvc(mvc, proto.devices.emg.muscles)
    rec = recording if isinstance(recording, Recording) else load_recording(recording)
    trial = recording_trial(rec.path.name, rec.trial)
    if trial.task == "calib":
        outcome = analysis.analyse_calib(rec, proto)
    elif trial.task == "cor":
        outcome = analysis.analyse_cor(rec, proto)
    elif trial.task.startswith("mvc-"):
        outcome = analysis.analyse_mvc(rec, proto, trial.task.removeprefix("mvc-"))
    else:
        if calibration is None or gh is None:
            raise UsageError(
                f"{rec.path}: task trial {trial.label} needs calibration= and gh= (the "
                "subject's calib and cor results)"
            )
        muscles = {m: _payload(r) for m, r in (mvc or {}).items()}
        outcome = analysis.analyse_task(
            rec, trial, proto, _payload(calibration), _payload(gh), muscles, emg=emg
        )
    tables = {name: make_table(name, rows) for name, rows in outcome.rows.items()}
    return TrialResult(trial, tables, outcome.payload)


def _refuse(path, kind: str) -> UsageError:
    return UsageError(
        f"{path}: analyse_trial runs the nesm-gamma study kind; protocol kind {kind!r} runs "
        "through run_study"
    )
