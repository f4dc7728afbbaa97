"""A study as a BIDS dataset: motion (tracker, robot), EMG, events, and derivatives.

Layout per trial (``T`` the task label, ``C`` the condition as ``acq-``; docs/export.md)::

    sub-01/motion/sub-01_task-T_tracksys-aurora_acq-C_motion.tsv   (+ _channels.tsv, _motion.json)
    sub-01/motion/sub-01_task-T_tracksys-robot_acq-C_motion.tsv    (trials with the robot)
    sub-01/emg/sub-01_task-T_acq-C_emg.edf                         (+ _channels.tsv, _emg.json)
    sub-01/sub-01_task-T_acq-C_events.tsv                          (sync events, cycle boundaries)
    sourcedata/sub-01/sub-01_task-T_acq-C_recording.json           (how to rebuild the MCAP file)
    sourcedata/sub-01/sub-01_task-T_acq-C_emg.tsv.gz               (EMG exactly as recorded)

Motion values are written with the shortest text that reads back to the same float64 and a
LATENCY column holds each sample's device time (s), so ``pipeline.importers.bids`` rebuilds the
recordings exactly. The EDF file is 16-bit (its format's limit); the lossless EMG is the
``sourcedata`` copy. Samples the device flagged missing are ``n/a``.
"""

from __future__ import annotations

import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import __version__
from pipeline.atomic import atomic_path, write_bytes, write_text
from pipeline.errors import ExocompatError, UsageError
from pipeline.export.edf import edf_bytes
from pipeline.export.source import ExportResult, StudySource, check_outdir, open_study
from pipeline.layout import TrialId
from pipeline.recording.reader import load_recording
from pipeline.recording.types import Recording, Stream

BIDS_VERSION = "1.10.0"
#: BIDS motion channel type and component of each pose / joint channel.
POSE_TYPES = {
    "x": ("POS", "x"),
    "y": ("POS", "y"),
    "z": ("POS", "z"),
    "qw": ("ORNT", "quat_w"),
    "qx": ("ORNT", "quat_x"),
    "qy": ("ORNT", "quat_y"),
    "qz": ("ORNT", "quat_z"),
    "error": ("MISC", "n/a"),
}
JOINT_TYPE_BY_UNIT = {"rad": "JNTANG", "m": "MISC"}
MOTION_TYPES = (
    "ACCEL",
    "ANGACCEL",
    "GYRO",
    "JNTANG",
    "LATENCY",
    "MAGN",
    "MISC",
    "ORNT",
    "POS",
    "VEL",
)
MISSING = "n/a"


def bids_label(text: str) -> str:
    """A BIDS label: letters and digits only (``abd-frontal`` -> ``abdfrontal``)."""
    return re.sub(r"[^A-Za-z0-9]", "", text)


@dataclass(frozen=True)
class TrialNames:
    """The BIDS names of one trial: entities and the file-name stem without suffix."""

    subject: str  # sub-01
    task: str  # BIDS task label
    acq: str  # BIDS acq label ("" for trials without a condition)

    def stem(self, tracksys: str = "") -> str:
        parts = [self.subject, f"task-{self.task}"]
        parts += [f"tracksys-{tracksys}"] if tracksys else []
        parts += [f"acq-{self.acq}"] if self.acq else []
        return "_".join(parts)


def trial_names(trial: TrialId) -> TrialNames:
    return TrialNames(trial.subject, bids_label(trial.task), bids_label(trial.condition))


def _check_unique(trials) -> None:
    seen: dict[str, TrialId] = {}
    for t in trials:
        key = trial_names(t).stem()
        if key in seen:
            raise UsageError(f"trials {seen[key].label} and {t.label} map to one BIDS name {key}")
        seen[key] = t


# ---------------------------------------------------------------------------------------------
# Values


def _write_tsv(path: Path, frame: pd.DataFrame, *, header: bool = True, **kw) -> None:
    """Tab-separated, NaN as ``n/a``; floats in pandas' shortest text that reads back exactly."""
    with atomic_path(path) as tmp:
        frame.to_csv(
            tmp, sep="\t", index=False, header=header, lineterminator="\n", na_rep=MISSING, **kw
        )


def _write_json(path: Path, value: dict) -> None:
    write_text(path, json.dumps(value, indent=2) + "\n")


def _masked(stream: Stream) -> np.ndarray:
    """The stream's values (dtype kept), NaN where the device flagged the sample missing."""
    data = np.array(stream.data, dtype=np.result_type(stream.data, np.float32))
    data[~stream.valid] = np.nan
    return data


def _duration_s(stream: Stream) -> float:
    return float(stream.time_s[-1] - stream.time_s[0]) if stream.n_samples else 0.0


# ---------------------------------------------------------------------------------------------
# Motion


def _motion_table(streams: list[Stream], device: str) -> tuple[np.ndarray, pd.DataFrame, list]:
    """(values (n, 1 + channels), channels.tsv, manifest columns) of one tracking system."""
    base = streams[0]
    columns = [base.time_s[:, None]]
    rows = [
        {
            "name": "latency",
            "component": "n/a",
            "type": "LATENCY",
            "tracked_point": "n/a",
            "units": "s",
        }
    ]
    manifest = []
    col = 1
    for s in streams:
        if s.n_samples != base.n_samples or not np.array_equal(s.time_s, base.time_s):
            raise UsageError(
                f"{s.topic}: samples not aligned with {base.topic}; cannot share a file"
            )
        columns.append(_masked(s))
        point = s.topic.rsplit("/", 1)[-1] if device == "aurora" else "robot"
        for name, unit in zip(s.channels, s.units, strict=True):
            kind, comp = (
                POSE_TYPES[name]
                if s.kind == "pose"
                else (JOINT_TYPE_BY_UNIT.get(unit, "MISC"), "n/a")
            )
            label = f"{point}_{name}" if device == "aurora" else name
            rows.append(
                {
                    "name": label,
                    "component": comp,
                    "type": kind,
                    "tracked_point": point,
                    "units": unit if unit != "1" else "n/a",
                }
            )
        manifest.append({"topic": s.topic, "columns": list(range(col, col + len(s.channels)))})
        col += len(s.channels)
    return np.hstack(columns), pd.DataFrame(rows), manifest


def _motion_sidecar(names: TrialNames, streams, desc: dict, channels: pd.DataFrame, task: str):
    counts = channels["type"].value_counts()
    sidecar = {
        "TaskName": names.task,
        "TaskDescription": f"exocompat task {task}",
        "SamplingFrequency": float(streams[0].nominal_rate_hz),
        "Manufacturer": desc.get("model", "n/a"),
        "DeviceSerialNumber": str(desc.get("serial", "n/a")),
        "TrackingSystemName": desc.get("model", "n/a"),
        "RecordingDuration": _duration_s(streams[0]),
        "RecordingType": "continuous",
        "MotionChannelCount": int(len(channels)),
        "TrackedPointsCount": int(channels["tracked_point"].nunique()),
        "MissingValues": MISSING,
    }
    for kind in MOTION_TYPES:
        sidecar[f"{kind}ChannelCount"] = int(counts.get(kind, 0))
    return sidecar


def _write_motion(root: Path, names: TrialNames, trial: TrialId, rec: Recording, manifest: dict):
    groups = {
        "aurora": [s for t, s in sorted(rec.streams.items()) if t.startswith("/aurora/")],
        "robot": [rec.streams[t] for t in ("/robot/joints",) if t in rec.streams],
    }
    files = []
    for device, streams in groups.items():
        if not streams:
            continue
        stem = names.stem(device)
        folder = root / names.subject / "motion"
        values, channels, columns = _motion_table(streams, device)
        _write_tsv(folder / f"{stem}_motion.tsv", pd.DataFrame(values), header=False)
        _write_tsv(folder / f"{stem}_channels.tsv", channels)
        desc = rec.devices.get(device, {})
        sidecar = _motion_sidecar(names, streams, desc, channels, trial.task)
        _write_json(folder / f"{stem}_motion.json", sidecar)
        rel = f"motion/{stem}_motion.tsv"
        files.append(rel)
        for c in columns:
            manifest[c["topic"]] = {"file": f"{names.subject}/{rel}", "time_column": 0, **c}
    return files


# ---------------------------------------------------------------------------------------------
# EMG


def _grid(stream: Stream) -> tuple[np.ndarray, np.ndarray]:
    """Sample index of each sample on the nominal-rate grid from the first one, and its length."""
    idx = np.rint((stream.time_s - stream.time_s[0]) * stream.nominal_rate_hz).astype(np.int64)
    return idx, np.int64(idx[-1] + 1 if idx.size else 0)


def _edf_signals(raw: Stream, digital: Stream | None, limit_v: float) -> list[dict]:
    """EDF signals on the nominal grid: dropped blocks and missing samples read as 0."""
    idx, n = _grid(raw)
    signals = []
    for j, name in enumerate(raw.channels):
        x = np.zeros(n)
        x[idx] = np.nan_to_num(_masked(raw)[:, j])
        signals.append(
            {"label": name, "unit": raw.units[j], "data": x, "range": (-limit_v, limit_v)}
        )
    if digital is not None and digital.n_samples == raw.n_samples:
        x = np.zeros(n)
        x[idx] = digital.data[:, 0]
        signals.append({"label": "trigger", "unit": "", "data": x, "range": (0.0, 1.0)})
    return signals


def _emg_sidecar(names: TrialNames, trial: TrialId, raw: Stream, desc: dict, mains_hz: float):
    return {
        "TaskName": names.task,
        "TaskDescription": f"exocompat task {trial.task}",
        "SamplingFrequency": raw.nominal_rate_hz,
        "PowerLineFrequency": mains_hz,
        "SoftwareFilters": "n/a",
        "Manufacturer": desc.get("model", "n/a"),
        "DeviceSerialNumber": str(desc.get("serial", "n/a")),
        "EMGChannelCount": len(raw.channels),
        "EMGReference": "bipolar",
        "EMGGround": "n/a",
        "EMGPlacementScheme": "Other",
        "EMGPlacementSchemeDescription": "one bipolar wireless probe per muscle; channel "
        "names are the muscles",
        "RecordingDuration": _duration_s(raw),
        "RecordingType": "continuous",
    }


def _write_lossless_emg(root: Path, names: TrialNames, streams: list[Stream], manifest: dict):
    """The EMG device's streams at their recorded values and device times (``.tsv.gz``)."""
    raw = streams[0]
    rel = f"sourcedata/{names.subject}/{names.stem()}_emg.tsv.gz"
    table = pd.DataFrame({"time_s": raw.time_s})
    for s in streams:
        if s.n_samples != raw.n_samples or not np.array_equal(s.time_s, raw.time_s):
            raise UsageError(f"{s.topic}: samples not aligned with {raw.topic}")
        first = table.shape[1]
        values = _masked(s)
        for j, ch in enumerate(s.channels):
            table[f"{s.topic.rsplit('/', 1)[-1]}_{ch}"] = values[:, j]
        manifest[s.topic] = {
            "file": rel,
            "time_column": 0,
            "columns": list(range(first, table.shape[1])),
        }
    _write_tsv(root / rel, table, compression={"method": "gzip", "compresslevel": 1, "mtime": 0})


def _write_emg(root: Path, names: TrialNames, trial: TrialId, rec: Recording, mains_hz, manifest):
    """The EDF file, its channels and sidecar, and the lossless copy; the data files written."""
    raw = rec.streams.get("/emg/raw")
    if raw is None or not raw.n_samples:
        return []
    digital = rec.streams.get("/emg/digital")
    streams = [raw] + ([digital] if digital is not None else [])
    _write_lossless_emg(root, names, streams, manifest)
    desc = rec.devices.get("emg", {})
    limit = float(desc.get("adc_limit_v") or np.nanmax(np.abs(_masked(raw))) or 1.0)
    stem, folder = names.stem(), root / names.subject / "emg"
    signals = _edf_signals(raw, digital, limit)
    write_bytes(folder / f"{stem}_emg.edf", edf_bytes(signals, raw.nominal_rate_hz, trial.label))
    channels = pd.DataFrame(
        {
            "name": [s["label"] for s in signals],
            "type": ["EMG"] * len(raw.channels) + ["TRIG"] * (len(signals) - len(raw.channels)),
            "units": [s["unit"] or "n/a" for s in signals],
            "status": "good",
        }
    )
    _write_tsv(folder / f"{stem}_channels.tsv", channels)
    sidecar = _emg_sidecar(names, trial, raw, desc, mains_hz)
    sidecar["TRIGChannelCount"] = len(signals) - len(raw.channels)
    _write_json(folder / f"{stem}_emg.json", sidecar)
    return [f"emg/{stem}_emg.edf"]


# ---------------------------------------------------------------------------------------------
# Events


def _events(rec: Recording, trial: TrialId, cycles: pd.DataFrame | None) -> pd.DataFrame:
    """Sync events and cycle boundaries; onset (s) from the first sample of the event's clock."""
    rows = []
    joints, raw = rec.streams.get("/robot/joints"), rec.streams.get("/emg/raw")
    zero = {
        "robot": joints.time_s[0] if joints is not None and joints.n_samples else None,
        "emg": raw.time_s[0] if raw is not None and raw.n_samples else None,
    }
    trig = rec.streams.get("/robot/trigger")
    if trig is not None and zero["robot"] is not None:
        for t, level in zip(trig.time_s, trig.data[:, 0], strict=True):
            rows.append(("robot", float(t), "sync_trigger_robot", int(level)))
    digital = rec.streams.get("/emg/digital")
    if digital is not None and digital.n_samples and zero["emg"] is not None:
        level = digital.data[:, 0]
        for i in np.flatnonzero(np.diff(level) != 0) + 1:
            rows.append(("emg", float(digital.time_s[i]), "sync_trigger_emg", int(level[i])))
    if cycles is not None:
        mine = cycles[
            (cycles["subject"] == trial.subject)
            & (cycles["task"] == trial.task)
            & (cycles["condition"] == trial.condition)
        ]
        for r in mine.itertuples():
            if zero.get(r.clock) is None:
                continue
            excl = int(bool(r.excluded))
            rows.append((r.clock, float(r.t_start_s), f"cycle_{r.cycle}_start", excl))
            rows.append((r.clock, float(r.t_end_s), f"cycle_{r.cycle}_end", excl))
    frame = pd.DataFrame(rows, columns=["clock", "time_s", "trial_type", "value"])
    frame.insert(
        0, "onset", [t - zero[c] for c, t in zip(frame["clock"], frame["time_s"], strict=True)]
    )
    frame.insert(1, "duration", 0.0)
    return frame.sort_values(["onset", "trial_type"], kind="stable").reset_index(drop=True)


EVENTS_JSON = {
    "onset": {"Description": "time from the first sample of the event's clock", "Units": "s"},
    "duration": {"Description": "events are instants", "Units": "s"},
    "clock": {
        "Description": "device clock of time_s",
        "Levels": {"robot": "robot encoder clock", "emg": "EMG receiver clock"},
    },
    "time_s": {"Description": "event time on its device clock", "Units": "s"},
    "trial_type": {
        "Description": "sync_trigger_robot: the robot's trigger output changed level; "
        "sync_trigger_emg: the EMG receiver's trigger input changed level; cycle_K_start / "
        "cycle_K_end: boundaries of analysed movement cycle K (docs/method.md)"
    },
    "value": {"Description": "trigger level after the change (0/1); for cycles 1 = excluded"},
}


# ---------------------------------------------------------------------------------------------
# Dataset


def _readme(source: StudySource, trials) -> str:
    tasks = sorted({t.task for t in trials})
    conditions = sorted({t.condition for t in trials if t.condition})
    lines = [
        f"# {source.study.name}",
        "",
        "An exoskeleton kinematic-compatibility study exported by exocompat "
        f"{__version__} (protocol {source.protocol.name} {source.protocol.version}).",
        "",
        "Devices: the NDI Aurora tracker and the robot's encoders are motion data "
        "(`tracksys-aurora`, `tracksys-robot`); the surface EMG is EMG data (16-bit EDF, with "
        "the receiver's trigger input as a TRIG channel). Every stream keeps its own device "
        "clock: the LATENCY column of each motion file is the device time (s), and the "
        "`clock` and `time_s` columns of events.tsv say on which clock each event lies.",
        "",
        "Pose positions are in m in the tracker's field-generator frame, orientations as unit "
        "quaternions; robot joint angles in rad, prismatic joints in m. Samples the tracker "
        "flagged missing are n/a.",
        "",
        "`sourcedata/` holds, per trial, the EMG at its recorded float32 values "
        "(`*_emg.tsv.gz`) and a `*_recording.json` that says how to rebuild the original "
        "recording (`exocompat import --format bids`).",
        "",
        "## Label mapping",
        "",
        "exocompat task -> BIDS `task-`:",
        "",
        *[f"- `{t}` -> `task-{bids_label(t)}`" for t in tasks],
        "",
        "exocompat condition -> BIDS `acq-` (trials without a condition have no `acq-`):",
        "",
        *[f"- `{c}` -> `acq-{bids_label(c)}`" for c in conditions],
        "",
    ]
    return "\n".join(lines)


def _dataset_description(source: StudySource) -> dict:
    return {
        "Name": source.study.name,
        "BIDSVersion": BIDS_VERSION,
        "DatasetType": "raw",
        "License": "n/a",
        "Authors": ["n/a"],
        "GeneratedBy": [{"Name": "exocompat", "Version": __version__}],
    }


def _derivatives(root: Path, results: Path, source: StudySource) -> None:
    tables = Path(results) / "tables"
    if not tables.is_dir():
        raise UsageError(f"{results}: no tables/ folder (give the --out folder of exocompat run)")
    out = root / "derivatives" / "exocompat"
    _write_json(
        out / "dataset_description.json",
        {
            "Name": f"{source.study.name}: exocompat results",
            "BIDSVersion": BIDS_VERSION,
            "DatasetType": "derivative",
            "GeneratedBy": [{"Name": "exocompat", "Version": __version__}],
        },
    )
    for csv in sorted(tables.glob("*.csv")):
        with atomic_path(out / "tables" / csv.name) as tmp:
            shutil.copyfile(csv, tmp)
    write_text(
        out / "README.md",
        "Results of `exocompat run` on this dataset: tidy CSV tables, described in the "
        "exocompat documentation (docs/results-tables.md).\n",
    )


def _study_files(root: Path, source: StudySource) -> None:
    """study.toml, a protocol file kept in the study folder and ground truth, for the way back."""
    src = root / "sourcedata"
    write_bytes(src / "study.toml", (source.study.root / "study.toml").read_bytes())
    ref = source.study.root / source.study.protocol_ref
    if ref.is_file() and source.study.root in ref.resolve().parents:
        write_bytes(src / source.study.protocol_ref, ref.read_bytes())
    truth = source.study.root / "ground_truth"  # a synthetic study's truth tables
    for f in sorted(truth.rglob("*")) if truth.is_dir() else []:
        if f.is_file():
            write_bytes(src / "ground_truth" / f.relative_to(truth), f.read_bytes())


def export_bids(study_root: Path, out_dir: Path, results: Path | None = None) -> ExportResult:
    """Write the study at ``study_root`` as a BIDS dataset in ``out_dir``.

    A trial that cannot be read is left out and named in ``ExportResult.skipped``.

    results: the output folder of ``exocompat run`` on this study. Its tables go to
    ``derivatives/exocompat/tables/`` and its cycle boundaries into events.tsv; without it the
    dataset holds the recordings and sync events only.
    """
    source = open_study(study_root)
    root = check_outdir(source, out_dir)
    _check_unique(source.trials)
    cycles = None
    if results is not None:
        path = Path(results) / "tables" / "cycles.csv"
        cycles = pd.read_csv(path, keep_default_na=False) if path.is_file() else None
    scans: dict[str, list[str]] = {}
    skipped = []
    for trial, path in source.trials.items():
        try:
            rec = load_recording(path)
        except ExocompatError as exc:
            skipped.append(f"{trial.label}: left out: {exc}")
            continue
        names = trial_names(trial)
        manifest: dict[str, dict] = {}
        files = _write_motion(root, names, trial, rec, manifest)
        files += _write_emg(root, names, trial, rec, source.protocol.emg.notch_hz, manifest)
        events = _events(rec, trial, cycles)
        if len(events) and files:
            # At the subject level the events apply to the trial's motion and EMG files alike.
            rel = f"{names.subject}/{names.stem()}_events.tsv"
            _write_tsv(root / rel, events)
            if "/robot/trigger" in rec.streams:
                manifest["/robot/trigger"] = {"events": rel, "trial_type": "sync_trigger_robot"}
        _write_recording_json(root, names, rec, manifest)
        scans.setdefault(trial.subject, []).extend(files)
    for subject, files in scans.items():
        _write_tsv(root / subject / f"{subject}_scans.tsv", pd.DataFrame({"filename": files}))
    participants = pd.DataFrame({"participant_id": sorted(scans)})
    _write_tsv(root / "participants.tsv", participants)
    _write_json(root / "events.json", EVENTS_JSON)
    _write_json(root / "dataset_description.json", _dataset_description(source))
    write_text(root / "README.md", _readme(source, source.trials))
    _study_files(root, source)
    if results is not None:
        _derivatives(root, Path(results), source)
    return ExportResult(len(source.trials) - len(skipped), tuple(skipped))


def _write_recording_json(root: Path, names: TrialNames, rec: Recording, manifest: dict) -> None:
    streams = {}
    for topic, s in sorted(rec.streams.items()):
        if topic not in manifest:
            continue
        streams[topic] = {
            "kind": s.kind,
            "channels": list(s.channels),
            "units": list(s.units),
            "nominal_rate_hz": s.nominal_rate_hz,
            "gaps": [[g.after_sequence, g.missing_blocks, g.t_start_s, g.t_end_s] for g in s.gaps],
            **manifest[topic],
        }
    _write_json(
        root / "sourcedata" / names.subject / f"{names.stem()}_recording.json",
        {
            "source": rec.path.name,
            "recovered": rec.recovered,
            "metadata": dict(rec.metadata),
            "streams": streams,
        },
    )
