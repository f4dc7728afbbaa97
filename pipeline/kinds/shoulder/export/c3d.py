"""C3D files of each task trial (ezc3d): points, analogs and events on the reference clock.

``SUBJECT/<trial>.c3d``:
- points: the tracker sensor origins and the GH centre P_GH in the robot frame O (mm),
  resampled onto frames at the tracker's nominal rate; frames inside a long tracker dropout are
  missing (NaN, residual -1);
- analogs: the raw EMG of each muscle (V) resampled onto the EMG's nominal rate, an integer
  number of analog samples per frame;
- events: the cycle boundaries (``cycle_start`` / ``cycle_end``, context ``General``; a cycle
  the analysis excluded is described as such). Times are from the first frame (s).
Frame 1 is at the first tracker sample on the reference clock (docs/method.md).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pipeline.acquisition.device import import_driver
from pipeline.core.atomic import atomic_path
from pipeline.core.errors import UsageError
from pipeline.export.staging import ExportResult, StudySource, files_export, staged_outdir
from pipeline.kinds.shoulder.export.series import frame_grid, markers_m, resample, study_series
from pipeline.kinds.shoulder.trial import TaskSeries


def build_c3d(series: TaskSeries, point_rate_hz: float, analog_rate_hz: float):
    """An ``ezc3d.c3d`` object of one task trial (see the module docstring)."""
    ezc3d = import_driver("ezc3d", "c3d export", "c3d", "ezc3d (C3D writer)")
    per_frame = analog_rate_hz / point_rate_hz
    if abs(per_frame - round(per_frame)) > 1e-9:
        raise UsageError(
            f"C3D needs an integer number of analog samples per frame: EMG {analog_rate_hz} Hz, "
            f"tracker {point_rate_hz} Hz"
        )
    per_frame = round(per_frame)
    frames = frame_grid(series.tracker_t, point_rate_hz)
    markers = {m: resample(series.tracker_t, p, frames) * 1e3 for m, p in markers_m(series).items()}
    analog_t = frames[0] + np.arange(frames.size * per_frame) / analog_rate_hz
    emg = np.where(series.emg.valid[:, None], series.emg.data, np.nan)
    analogs = resample(series.emg_t, emg, analog_t)  # NaN beyond the EMG's end

    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [point_rate_hz]
    c["parameters"]["POINT"]["LABELS"]["value"] = list(markers)
    c["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c["parameters"]["ANALOG"]["RATE"]["value"] = [analog_rate_hz]
    c["parameters"]["ANALOG"]["LABELS"]["value"] = list(series.emg.channels)
    c["parameters"]["ANALOG"]["UNITS"]["value"] = list(series.emg.units)
    points = np.ones((4, len(markers), frames.size))
    points[:3] = np.stack([markers[m].T for m in markers], axis=1)
    c["data"]["points"] = points
    c["data"]["meta_points"] = {
        "residuals": np.where(np.isnan(points[:1]).any(axis=0, keepdims=True), -1.0, 0.0),
        "camera_masks": np.zeros((7, len(markers), frames.size), dtype=bool),
    }
    c["data"]["analogs"] = analogs.T[None, :, :]
    for k, (t0, t1) in enumerate(zip(series.bounds_s[:-1], series.bounds_s[1:], strict=True)):
        note = "excluded from the analysis" if series.excluded[k] else ""
        for label, t in (("cycle_start", t0), ("cycle_end", t1)):
            c.add_event(
                time=[0, float(t - frames[0])], context="General", label=label, description=note
            )
    return c


def export_c3d(source: StudySource, out_dir: Path, *, force: bool = False) -> ExportResult:
    """Write a .c3d per task trial of the opened study (``pipeline.export.source.open_study``) into ``out_dir/SUBJECT/``.

    ``out_dir`` is replaced whole when it is an earlier C3D export (or with ``force``).
    """
    with staged_outdir(source, out_dir, files_export((".c3d",)), force=force) as root:
        return _write_c3d(source, root)


def _write_c3d(source, root: Path) -> ExportResult:
    devices = source.protocol.devices
    written, skipped = 0, []
    for item in study_series(source):
        if item.series is None:
            skipped.append(item.problem)
            continue
        analog_rate = item.series.emg.nominal_rate_hz or devices.emg.rate_hz
        c = build_c3d(item.series, devices.aurora.rate_hz, analog_rate)
        target = root / item.trial.subject / f"{Path(item.trial.filename).stem}.c3d"
        with atomic_path(target) as tmp:
            # ezc3d appends ".c3d" to a name without it: write there, then onto the temporary.
            named = tmp.with_name(tmp.name + ".c3d")
            c.write(str(named))
            os.replace(named, tmp)
        written += 1
    return ExportResult(written, tuple(skipped))
