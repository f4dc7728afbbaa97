"""A study as a BIDS dataset: motion (tracker, robot), EMG, events, and derivatives.

Layout per trial (``T`` the task label, ``C`` the condition as ``acq-``; docs/export.md)::

    sub-01/motion/sub-01_task-T_tracksys-aurora_acq-C_motion.tsv   (+ _channels.tsv, _motion.json)
    sub-01/motion/sub-01_task-T_tracksys-robot_acq-C_motion.tsv    (trials with the robot)
    sub-01/motion/sub-01_task-T_tracksys-robot_acq-C_events.tsv    (robot-clock events)
    sub-01/emg/sub-01_task-T_acq-C_emg.edf                         (+ _channels.tsv, _emg.json)
    sub-01/emg/sub-01_task-T_acq-C_events.tsv                      (EMG-clock events)
    sourcedata/sub-01/sub-01_task-T_acq-C_recording.json           (how to rebuild the MCAP file)
    sourcedata/sub-01/sub-01_task-T_acq-C_emg.tsv.gz               (EMG exactly as recorded)
    sourcedata/sub-01/sub-01_task-T_acq-C_stream-*.tsv.gz          (any other stream, as recorded)

Motion values are written with the shortest text that reads back to the same float64 and a
LATENCY column holds each sample's device time (s), so ``pipeline.importers.bids`` rebuilds the
recordings exactly. The EDF file is 16-bit (its format's limit) and holds exactly the recorded
samples: an EMG stream whose samples are not one regular sequence at its nominal rate (lost
blocks, flagged samples, a drifting imported clock) gets no EDF file, with a note, and is kept
only in the lossless ``sourcedata`` copy. Each events file belongs to one recording and its
onsets are from that recording's first sample. Samples the device flagged missing are ``n/a``.
"""

from __future__ import annotations

import gzip
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline._version import __version__
from pipeline.config.layout import TrialId
from pipeline.core.atomic import atomic_path, write_bytes, write_text
from pipeline.core.errors import ExocompatError, UsageError
from pipeline.export.edf import edf_bytes, record_layout
from pipeline.export.source import open_study
from pipeline.export.staging import ExportResult, StudySource, staged_outdir
from pipeline.recording.reader import load_recording
from pipeline.recording.types import Recording, Stream
from pipeline.runner.cache import file_sha256

BIDS_VERSION = "1.11.0"  # the first version with the EMG datatype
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


def _write_tsv(path: Path, frame: pd.DataFrame, *, header: bool = True) -> None:
    """Tab-separated, NaN as ``n/a``; floats in pandas' shortest text that reads back exactly."""
    with atomic_path(path) as tmp:
        frame.to_csv(tmp, sep="\t", index=False, header=header, lineterminator="\n", na_rep=MISSING)


def _write_tsv_gz(path: Path, frame: pd.DataFrame) -> None:
    """A gzip TSV with a fixed header (no file name, mtime 0), so equal tables give equal bytes."""
    text = frame.to_csv(sep="\t", index=False, lineterminator="\n", na_rep=MISSING)
    write_bytes(path, gzip.compress(text.encode("utf-8"), compresslevel=1, mtime=0))


def _write_json(path: Path, value: dict) -> None:
    write_text(path, json.dumps(value, indent=2) + "\n")


def _masked(stream: Stream) -> np.ndarray:
    """The stream's values (dtype kept), NaN where the device flagged the sample missing."""
    if stream.data.dtype == object:  # marker text: nothing to mask
        return stream.data
    data = np.array(stream.data, dtype=np.result_type(stream.data, np.float32))
    data[~stream.valid] = np.nan
    return data


def _duration_s(stream: Stream) -> float:
    return float(stream.time_s[-1] - stream.time_s[0]) if stream.n_samples else 0.0


def _row_ranges(rows: np.ndarray) -> list[list[int]]:
    """Sorted row indices as [start, stop) ranges: ``[0, 1, 2, 5]`` -> ``[[0, 3], [5, 6]]``."""
    if not rows.size:
        return []
    runs = np.split(rows, np.flatnonzero(np.diff(rows) != 1) + 1)
    return [[int(r[0]), int(r[-1]) + 1] for r in runs]


def _rows_in(base_t: np.ndarray, s: Stream) -> np.ndarray | None:
    """Rows of ``base_t`` that hold the samples of ``s``; None unless its times are among them."""
    rows = np.searchsorted(base_t, s.time_s)
    inside = rows < base_t.size
    if not inside.all() or not np.array_equal(base_t[rows], s.time_s):
        return None
    return rows if np.all(np.diff(rows) > 0) else None


# ---------------------------------------------------------------------------------------------
# Motion


def _motion_table(streams: list[Stream], device: str) -> tuple[np.ndarray, pd.DataFrame, list]:
    """(values (n, 1 + channels), channels.tsv, manifest columns) of one tracking system.

    The rows are the sample times of the longest stream; a stream with fewer samples at some of
    those times (a sensor that started late or stopped early) is ``n/a`` in the other rows,
    and its manifest entry names its rows, so the way back rebuilds it without a sample more.
    """
    base = max(streams, key=lambda s: s.n_samples)  # the first of the longest
    n = base.n_samples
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
        where = _rows_in(base.time_s, s)
        if where is None:
            raise UsageError(
                f"{s.topic}: sample times not among those of {base.topic}; cannot share a file"
            )
        values = np.full((n, len(s.channels)), np.nan, dtype=_masked(s).dtype)
        values[where] = _masked(s)
        columns.append(values)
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
        entry = {"topic": s.topic, "columns": list(range(col, col + len(s.channels)))}
        if where.size != n:
            entry["rows"] = _row_ranges(where)
        manifest.append(entry)
        col += len(s.channels)
    return np.hstack(columns), pd.DataFrame(rows), manifest


def _motion_sidecar(names: TrialNames, base: Stream, desc: dict, channels: pd.DataFrame, task):
    counts = channels["type"].value_counts()
    sidecar = {
        "TaskName": names.task,
        "TaskDescription": f"exocompat task {task}",
        "SamplingFrequency": float(base.nominal_rate_hz),
        "Manufacturer": desc.get("model", "n/a"),
        "DeviceSerialNumber": str(desc.get("serial", "n/a")),
        "TrackingSystemName": desc.get("model", "n/a"),
        "RecordingDuration": _duration_s(base),
        "RecordingType": "continuous",
        "MotionChannelCount": int(len(channels)),
        "TrackedPointsCount": int(channels["tracked_point"].nunique()),
        "MissingValues": MISSING,
    }
    for kind in MOTION_TYPES:
        sidecar[f"{kind}ChannelCount"] = int(counts.get(kind, 0))
    return sidecar


def _motion_streams(rec: Recording) -> dict[str, list[Stream]]:
    """Tracking system -> its streams with samples (the Aurora sensors, the robot encoders)."""
    groups = {
        "aurora": [
            s
            for t, s in sorted(rec.streams.items())
            if t.startswith("/aurora/") and s.kind == "pose"
        ],
        "robot": [rec.streams[t] for t in ("/robot/joints",) if t in rec.streams],
    }
    return {
        d: [s for s in g if s.n_samples] for d, g in groups.items() if any(s.n_samples for s in g)
    }


def _write_motion(root: Path, names: TrialNames, trial: TrialId, rec: Recording, manifest: dict):
    """The motion files of each tracking system; {device: (data file, first sample time)}."""
    files = {}
    for device, streams in _motion_streams(rec).items():
        stem = names.stem(device)
        folder = root / names.subject / "motion"
        values, channels, columns = _motion_table(streams, device)
        _write_tsv(folder / f"{stem}_motion.tsv", pd.DataFrame(values), header=False)
        _write_tsv(folder / f"{stem}_channels.tsv", channels)
        desc = rec.devices.get(device, {})
        base = max(streams, key=lambda s: s.n_samples)
        sidecar = _motion_sidecar(names, base, desc, channels, trial.task)
        _write_json(folder / f"{stem}_motion.json", sidecar)
        rel = f"motion/{stem}_motion.tsv"
        files[device] = (rel, float(values[0, 0]))
        for c in columns:
            manifest[c["topic"]] = {"file": f"{names.subject}/{rel}", "time_column": 0, **c}
    return files


# ---------------------------------------------------------------------------------------------
# EMG


def edf_problem(stream: Stream) -> str:
    """Why ``stream`` cannot go into an EDF file exactly ("" when it can).

    EDF places sample i at i / rate from the file's start, so each sample's time must round to
    its own index on the nominal-rate grid (no lost blocks, no drift of a sample period or more),
    every sample must be valid and finite, and some record length must tile the samples.
    """
    n, rate = stream.n_samples, stream.nominal_rate_hz
    if stream.gaps:
        lost = sum(g.missing_blocks for g in stream.gaps)
        return f"{lost} lost block(s): the samples are not one regular sequence"
    if not stream.valid.all():
        return f"{int((~stream.valid).sum())} sample(s) flagged missing (EDF has no missing value)"
    if not np.isfinite(stream.data).all():
        return "non-finite samples (EDF has no missing value)"
    grid = (stream.time_s - stream.time_s[0]) * rate
    off = np.abs(grid - np.arange(n))
    if off.max() >= 0.5:
        worst = int(np.argmax(off))
        return (
            f"sample times are not regular at the nominal {rate:g} Hz (sample {worst} lies "
            f"{off[worst]:.2f} periods off its place)"
        )
    if record_layout(n, rate) is None:
        return f"no EDF record length holds {n} samples at {rate:g} Hz exactly"
    return ""


def _edf_signals(raw: Stream, digital: Stream | None, limit_v: float) -> list[dict]:
    """The EDF signals: each EMG channel's samples as recorded, then the trigger input."""
    signals = [
        {
            "label": name,
            "unit": raw.units[j],
            "data": raw.data[:, j].astype(np.float64),
            "range": (-limit_v, limit_v),
        }
        for j, name in enumerate(raw.channels)
    ]
    if digital is not None and np.array_equal(digital.time_s, raw.time_s):
        level = digital.data[:, 0].astype(np.float64)
        signals.append({"label": "trigger", "unit": "", "data": level, "range": (0.0, 1.0)})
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


def _write_lossless(root: Path, rel: str, streams: list[Stream], manifest: dict) -> None:
    """Streams sharing one clock at their recorded values and device times (``.tsv.gz``)."""
    raw = streams[0]
    table = pd.DataFrame({"time_s": raw.time_s})
    for s in streams:
        if not np.array_equal(s.time_s, raw.time_s):
            raise UsageError(f"{s.topic}: samples not aligned with {raw.topic}")
        first = table.shape[1]
        values = _masked(s)
        for j, ch in enumerate(s.channels):
            table[f"{s.topic.rsplit('/', 1)[-1]}_{ch}"] = values[:, j]
        manifest[s.topic] = {
            "file": rel,
            "time_column": 0,
            "columns": list(range(first, table.shape[1])),
            **({"text": True} if s.data.dtype == object else {}),
        }
    _write_tsv_gz(root / rel, table)


def _write_emg(root: Path, names: TrialNames, trial: TrialId, rec: Recording, mains_hz, manifest):
    """The EDF file, its channels and sidecar, and the lossless copy.

    Returns ({"emg": (data file, first sample time)} or {}, notes).
    """
    raw = rec.streams.get("/emg/raw")
    if raw is None or not raw.n_samples:
        return {}, []
    digital = rec.streams.get("/emg/digital")
    aligned = digital is not None and np.array_equal(digital.time_s, raw.time_s)
    lossless = f"sourcedata/{names.subject}/{names.stem()}_emg.tsv.gz"
    _write_lossless(root, lossless, [raw] + ([digital] if aligned else []), manifest)
    problem = edf_problem(raw)
    if problem:
        return {}, [f"{trial.label}: /emg/raw: no EDF file: {problem}; kept in {lossless}"]
    desc = rec.devices.get("emg", {})
    limit = float(desc.get("adc_limit_v") or np.max(np.abs(raw.data)) or 1.0)
    stem, folder = names.stem(), root / names.subject / "emg"
    signals = _edf_signals(raw, digital if aligned else None, limit)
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
    return {"emg": (f"emg/{stem}_emg.edf", float(raw.time_s[0]))}, []


def _write_other_streams(root: Path, names: TrialNames, rec: Recording, manifest: dict) -> None:
    """Every stream no BIDS file holds (an imported trial's extra topics, a trigger without
    robot motion) in ``sourcedata``, at its recorded values, for the way back."""
    for topic, s in sorted(rec.streams.items()):
        if topic in manifest:
            continue
        safe = re.sub(r"[^A-Za-z0-9-]+", "-", topic.strip("/")) or "stream"
        rel = f"sourcedata/{names.subject}/{names.stem()}_stream-{safe}.tsv.gz"
        if any(m.get("file") == rel for m in manifest.values()):
            raise UsageError(f"{topic}: its file name {rel} is taken by another stream")
        _write_lossless(root, rel, [s], manifest)


# ---------------------------------------------------------------------------------------------
# Events

#: The recordings that can carry events; each is named by the device whose clock it runs on.
EVENT_CLOCKS = ("robot", "emg")


def _events(rec: Recording, trial: TrialId, cycles: pd.DataFrame | None) -> pd.DataFrame:
    """Sync events and cycle boundaries with the device clock and time (s) of each."""
    rows = []
    trig = rec.streams.get("/robot/trigger")
    if trig is not None:
        for t, level in zip(trig.time_s, trig.data[:, 0], strict=True):
            rows.append(("robot", float(t), "sync_trigger_robot", int(level)))
    digital = rec.streams.get("/emg/digital")
    if digital is not None and digital.n_samples:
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
            excl = int(bool(r.excluded))
            rows.append((r.clock, float(r.t_start_s), f"cycle_{r.cycle}_start", excl))
            rows.append((r.clock, float(r.t_end_s), f"cycle_{r.cycle}_end", excl))
    return pd.DataFrame(rows, columns=["clock", "time_s", "trial_type", "value"])


def recording_events(events: pd.DataFrame, clock: str, t0_s: float) -> pd.DataFrame:
    """The events on ``clock``, with onset (s) from the recording's first sample at ``t0_s``."""
    frame = events[events["clock"] == clock].copy()
    frame.insert(0, "onset", frame["time_s"] - t0_s)
    frame.insert(1, "duration", 0.0)
    return frame.sort_values(["onset", "trial_type"], kind="stable").reset_index(drop=True)


EVENTS_JSON = {
    "onset": {"Description": "time from the first sample of this recording", "Units": "s"},
    "duration": {"Description": "events are instants", "Units": "s"},
    "clock": {
        "Description": "device clock of time_s (the recording's own)",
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


def _write_events(root: Path, names: TrialNames, events: pd.DataFrame, data: dict, manifest):
    """One events file beside each data file whose clock has events; the files written.

    data: device -> (data file relative to the subject folder, its first sample time (s)).
    """
    written = []
    for clock in EVENT_CLOCKS:
        if clock not in data:
            continue
        mine = recording_events(events, clock, data[clock][1])
        if not len(mine):
            continue
        stem = re.sub(r"_(motion\.tsv|emg\.edf)$", "", data[clock][0])
        rel = f"{names.subject}/{stem}_events.tsv"
        _write_tsv(root / rel, mine)
        written.append(rel)
        if clock == "robot" and (mine["trial_type"] == "sync_trigger_robot").any():
            manifest["/robot/trigger"] = {"events": rel, "trial_type": "sync_trigger_robot"}
    return written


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


#: Columns of cycles.csv the events need (docs/results-tables.md).
CYCLE_COLUMNS = (
    "subject",
    "task",
    "condition",
    "clock",
    "cycle",
    "t_start_s",
    "t_end_s",
    "excluded",
)


def check_results_study(results: Path, source: StudySource) -> None:
    """UsageError unless ``results`` is a finished run on this study's recordings.

    The run's manifest (OUT/manifest.json) names every recording it read with its sha256; each
    must be the study's file of that name with that hash, so that a run on another study with
    the same labels is never mixed in.
    """
    path = Path(results) / "manifest.json"
    try:
        inputs = json.loads(path.read_text(encoding="utf-8"))["inputs"]
        read = {
            k.removeprefix("recording/"): v for k, v in inputs.items() if k.startswith("recording/")
        }
    except FileNotFoundError:
        raise UsageError(f"{path}: missing; --results takes the --out of a finished run") from None
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise UsageError(f"{path}: not a run manifest ({type(exc).__name__})") from None
    if not read:
        raise UsageError(f"{path}: the run read no recordings")
    root = source.study.root
    for rel, sha in sorted(read.items()):
        file = root / rel
        if not file.is_file() or file_sha256(file) != sha:
            raise UsageError(
                f"{results}: a run on another study (its recording {rel} is not this study's "
                f"{'file' if file.is_file() else 'trial'}); give the --out of a run on {root}"
            )


def results_cycles(results: Path, source: StudySource) -> pd.DataFrame | None:
    """The cycle boundaries of a run on this study (None without cycles.csv); UsageError
    naming the file when it is not a cycles table."""
    check_results_study(results, source)
    path = Path(results) / "tables" / "cycles.csv"
    if not path.is_file():
        return None
    try:
        frame = pd.read_csv(path, keep_default_na=False)
    except (UnicodeDecodeError, ValueError, pd.errors.ParserError) as exc:
        first = (str(exc).splitlines() or [""])[0]
        raise UsageError(f"{path}: not a cycles table ({type(exc).__name__}: {first})") from None
    missing = [c for c in CYCLE_COLUMNS if c not in frame.columns]
    if missing:
        raise UsageError(f"{path}: not a cycles table (no column {', '.join(missing)})")
    for col in ("t_start_s", "t_end_s"):
        times = pd.to_numeric(frame[col], errors="coerce")
        if not len(frame) or times.isna().any():
            bad = "no rows" if not len(frame) else f"non-numeric {col}"
            raise UsageError(f"{path}: not a cycles table ({bad})")
        frame[col] = times
    return frame


def is_bids_export(folder: Path) -> bool:
    """True when ``folder`` holds a BIDS dataset that exocompat generated (an earlier export)."""
    try:
        desc = json.loads((folder / "dataset_description.json").read_text(encoding="utf-8"))
        return any(g.get("Name") == "exocompat" for g in desc.get("GeneratedBy", []))
    except (OSError, UnicodeDecodeError, ValueError, AttributeError, TypeError):
        return False


def export_bids(
    study_root: Path, out_dir: Path, results: Path | None = None, *, force: bool = False
) -> ExportResult:
    """Write the study at ``study_root`` as a BIDS dataset in ``out_dir``.

    The dataset is written into a new folder beside ``out_dir`` and moved into place when
    complete: an earlier exocompat export there is replaced whole (no stale file survives);
    any other non-empty folder needs ``force``. A trial that cannot be read is left out and
    named in ``ExportResult.skipped``; an EMG stream kept out of EDF is named in ``notes``.

    results: the output folder of ``exocompat run`` on this study. Its tables go to
    ``derivatives/exocompat/tables/`` and its cycle boundaries into the events files; without
    it the dataset holds the recordings and sync events only.
    """
    source = open_study(study_root)
    _check_unique(source.trials)
    cycles = results_cycles(Path(results), source) if results is not None else None
    protect = () if results is None else (Path(results),)
    with staged_outdir(source, out_dir, is_bids_export, force=force, protect=protect) as root:
        skipped, notes = _write_dataset(root, source, cycles)
        if results is not None:
            _derivatives(root, Path(results), source)
    return ExportResult(len(source.trials) - len(skipped), tuple(skipped), tuple(notes))


def _write_dataset(root: Path, source: StudySource, cycles) -> tuple[list[str], list[str]]:
    """Every trial's files and the dataset files; (left-out trials, notes)."""
    scans: dict[str, list[str]] = {}
    skipped, notes, n_events = [], [], 0
    for trial, path in source.trials.items():
        try:
            rec = load_recording(path)
        except ExocompatError as exc:
            skipped.append(f"{trial.label}: left out: {exc}")
            continue
        names = trial_names(trial)
        manifest: dict[str, dict] = {}
        data = _write_motion(root, names, trial, rec, manifest)
        emg, emg_notes = _write_emg(root, names, trial, rec, source.protocol.emg.notch_hz, manifest)
        data.update(emg)
        notes += emg_notes
        n_events += len(_write_events(root, names, _events(rec, trial, cycles), data, manifest))
        _write_other_streams(root, names, rec, manifest)
        _write_recording_json(root, names, rec, manifest)
        if data:  # a subject folder only with data files (else: sourcedata only)
            scans.setdefault(trial.subject, []).extend(rel for rel, _ in data.values())
        elif not emg_notes:
            notes.append(f"{trial.label}: no stream fits a BIDS datatype; kept in sourcedata only")
    for subject, files in sorted(scans.items()):
        frame = pd.DataFrame({"filename": sorted(files)})
        _write_tsv(root / subject / f"{subject}_scans.tsv", frame)
    if scans:  # the validator refuses a participants table without subject folders
        participants = pd.DataFrame({"participant_id": sorted(scans)})
        _write_tsv(root / "participants.tsv", participants)
    if n_events:  # a sidecar only where it has data files
        _write_json(root / "events.json", EVENTS_JSON)
    _write_json(root / "dataset_description.json", _dataset_description(source))
    write_text(root / "README.md", _readme(source, source.trials))
    _study_files(root, source)
    return skipped, notes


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
