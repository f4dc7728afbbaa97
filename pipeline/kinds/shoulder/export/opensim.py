"""OpenSim files of each task trial: markers (.trc) and coordinates (.mot).

``SUBJECT/<trial>.trc``: the tracker sensor origins and the GH centre P_GH as markers in the
robot frame O (mm), resampled onto a regular grid at the tracker's nominal rate on the trial's
reference clock (docs/method.md); frames inside a long tracker dropout are ``NaN`` (missing).
``SUBJECT/<trial>.mot``: the limb angle and, with the robot, its joint angles (deg), at the
limb angle's own sample times. Formats: OpenSim's TRC and Storage (.mot) files, as read by
``TimeSeriesTableVec3`` and ``Storage``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.core.atomic import write_text
from pipeline.export.staging import ExportResult, StudySource, files_export, staged_outdir
from pipeline.kinds.shoulder.export.series import frame_grid, markers_m, resample, study_series
from pipeline.kinds.shoulder.trial import TaskSeries


def _num(x: float) -> str:
    """Shortest text that reads back to the same float64; ``NaN`` for a missing marker."""
    return "NaN" if x != x else repr(float(x))


def trc_text(name: str, time_s: np.ndarray, markers_mm: dict[str, np.ndarray], rate_hz: float):
    """A TRC file (PathFileType 4): (f,) frame times (s) and marker -> (f, 3) positions (mm)."""
    n, labels = len(time_s), list(markers_mm)
    head = [
        f"PathFileType\t4\t(X/Y/Z)\t{name}",
        "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame"
        "\tOrigNumFrames",
        f"{rate_hz:g}\t{rate_hz:g}\t{n}\t{len(labels)}\tmm\t{rate_hz:g}\t1\t{n}",
        "Frame#\tTime\t" + "\t".join(f"{m}\t\t" for m in labels),
        "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, len(labels) + 1)),
        "",
    ]
    data = np.hstack([markers_mm[m] for m in labels])
    rows = [
        "\t".join([str(k + 1), _num(t), *map(_num, data[k])]) for k, t in enumerate(time_s.tolist())
    ]
    return "\n".join(head + rows) + "\n"


def mot_text(name: str, time_s: np.ndarray, columns: dict[str, np.ndarray]) -> str:
    """A Storage (.mot) file in degrees: (n,) times (s) and column -> (n,) values (deg)."""
    labels = list(columns)
    head = [
        name,
        "version=1",
        f"nRows={len(time_s)}",
        f"nColumns={len(labels) + 1}",
        "inDegrees=yes",
        "endheader",
        "\t".join(["time", *labels]),
    ]
    data = np.column_stack([time_s] + [columns[c] for c in labels])
    return "\n".join(head + ["\t".join(map(_num, row)) for row in data.tolist()]) + "\n"


def mot_columns(series: TaskSeries) -> dict[str, np.ndarray]:
    """limb_angle and the robot's rotational joints (deg); prismatic joints (m) are left out."""
    cols = {"limb_angle": np.rad2deg(series.theta_rad)}
    if series.joints is not None:
        for ch, unit in zip(series.joints.channels, series.joints.units, strict=True):
            if unit == "rad":
                cols[ch] = np.rad2deg(series.joints.column(ch))
    return cols


def export_opensim(source: StudySource, out_dir: Path, *, force: bool = False) -> ExportResult:
    """Write a .trc and a .mot per task trial of the study into ``out_dir/SUBJECT/``.

    ``out_dir`` is replaced whole when it is an earlier OpenSim export (or with ``force``).
    """
    with staged_outdir(source, out_dir, files_export((".trc", ".mot")), force=force) as root:
        return _write_opensim(source, root)


def _write_opensim(source, root: Path) -> ExportResult:
    rate = source.protocol.devices.aurora.rate_hz
    written, skipped = 0, []
    for item in study_series(source):
        if item.series is None:
            skipped.append(item.problem)
            continue
        s, stem = item.series, Path(item.trial.filename).stem
        grid = frame_grid(s.tracker_t, rate)
        mm = {m: resample(s.tracker_t, p, grid) * 1e3 for m, p in markers_m(s).items()}
        folder = root / item.trial.subject
        write_text(folder / f"{stem}.trc", trc_text(f"{stem}.trc", grid, mm, rate))
        write_text(folder / f"{stem}.mot", mot_text(stem, s.theta_t, mot_columns(s)))
        written += 1
    return ExportResult(written, tuple(skipped))
