"""The calibrated time series of a study's task trials, and their resampling onto frame grids.

Uses the analysis' own stages (``analysis.analyse_calib``, ``analyse_cor``, ``task_series``):
the tracker calibration (eq. 6-7) and GH sphere fit (eq. 8-9) of Pan et al., IEEE TNSRE 2023,
as in docs/method.md. A subject whose calib or cor trial fails leaves out its task trials.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from pipeline.config.layout import TrialId
from pipeline.core.errors import ExocompatError
from pipeline.export.staging import StudySource
from pipeline.kinds.shoulder import trial as analysis

#: Marker name of the glenohumeral centre P_GH beside the tracker sensors.
GH_MARKER = "GH"


@dataclass(frozen=True)
class TrialSeries:
    """One task trial's series, or why it has none (``series`` None, ``problem`` set)."""

    trial: TrialId
    series: analysis.TaskSeries | None
    problem: str = ""


def study_series(source: StudySource) -> Iterator[TrialSeries]:
    """The calibrated series of every task trial found, subject by subject, in trial order."""
    protocol = source.protocol
    for subject in source.study.subjects:
        trials = {t: p for t, p in source.trials.items() if t.subject == subject}
        tasks = [t for t in trials if t.condition]
        if not tasks:
            continue
        calib_t, cor_t = TrialId(subject, "calib"), TrialId(subject, "cor")
        missing = [t.task for t in (calib_t, cor_t) if t not in trials]
        if missing:
            for t in tasks:
                yield TrialSeries(t, None, f"{t.label}: left out: no {missing[0]} trial")
            continue
        try:
            calib = analysis.analyse_calib(trials[calib_t], protocol).payload
            gh = analysis.analyse_cor(trials[cor_t], protocol).payload
        except ExocompatError as exc:
            for t in tasks:
                yield TrialSeries(t, None, f"{t.label}: left out: calibration failed: {exc}")
            continue
        for t in tasks:
            try:
                yield TrialSeries(t, analysis.task_series(trials[t], t, protocol, calib, gh))
            except ExocompatError as exc:
                yield TrialSeries(t, None, f"{t.label}: left out: {exc}")


def markers_m(series: analysis.TaskSeries) -> dict[str, np.ndarray]:
    """Marker name -> (m, 3) position in frame O (m): the sensor origins, then P_GH."""
    return {**series.origins_m, GH_MARKER: series.p_gh_m}


def frame_grid(t: np.ndarray, rate_hz: float) -> np.ndarray:
    """(f,) regular times (s) at ``rate_hz`` from t[0] to no later than t[-1]."""
    n = int(np.floor((t[-1] - t[0]) * rate_hz + 1e-9)) + 1
    return t[0] + np.arange(n) / rate_hz


def resample(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """(f, c) linear interpolation of (n, c) ``values`` at ``grid``; NaN next to NaN samples.

    Grid times outside [t[0], t[-1]] are NaN.
    """
    values = np.asarray(values, dtype=np.float64).reshape(len(t), -1)
    out = np.empty((grid.size, values.shape[1]))
    for j in range(values.shape[1]):
        out[:, j] = np.interp(grid, t, values[:, j], left=np.nan, right=np.nan)
    return out
