"""Rebuild a study folder of MCAP trials from a BIDS dataset written by ``exocompat export``.

Each ``sourcedata/sub-*/*_recording.json`` of the export names, per stream, the BIDS file and
columns that hold its samples (motion ``.tsv`` with a LATENCY column, the lossless EMG
``sourcedata/*_emg.tsv.gz``, the robot trigger rows of ``*_events.tsv``) and the blocks the
original recording had lost. The trial is written again with ``RecordingWriter``: same device
times, values, missing-sample flags and block sequence numbers, so the analysis gives the same
tables (docs/export.md).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.atomic import write_bytes
from pipeline.errors import RecordingError, StudyError, UsageError
from pipeline.labels import parse_run
from pipeline.layout import TrialId, check_inside, check_trial
from pipeline.protocol import load_protocol, load_study
from pipeline.recording.writer import DEFAULT_BLOCK_S, RecordingWriter

MISSING = "n/a"


def _read_table(path: Path, *, header: bool) -> np.ndarray:
    """(n, c) float64 values of a BIDS TSV (``n/a`` -> NaN); RecordingError naming the file."""
    try:
        frame = pd.read_csv(
            path,
            sep="\t",
            header=0 if header else None,
            na_values=[MISSING],
            keep_default_na=False,
            dtype=np.float64,
        )
    except (OSError, ValueError) as exc:
        raise RecordingError(path, f"not a readable TSV of numbers ({exc})") from None
    return frame.to_numpy()


def _with_dropped_blocks(t, d, v, gaps, block_samples: int, period_s: float):
    """Re-insert placeholder blocks where the original stream lost some.

    Returns (time_s, data, valid, drop_blocks) for ``RecordingWriter.write_stream``: a dropped
    block's sequence number is consumed without writing it, exactly as the recorder saw it.
    """
    parts_t, parts_d, parts_v, drop = [], [], [], []
    start, block = 0, 0
    for after_seq, missing, t_before, _ in gaps:
        stop = int(np.searchsorted(t, t_before, side="right"))
        parts_t.append(t[start:stop])
        parts_d.append(d[start:stop])
        parts_v.append(v[start:stop])
        block = after_seq + 1
        n = missing * block_samples
        parts_t.append(t_before + period_s * np.arange(1, n + 1))
        parts_d.append(np.zeros((n, d.shape[1])))
        parts_v.append(np.zeros(n, dtype=bool))
        drop += list(range(block, block + missing))
        start = stop
    parts_t.append(t[start:])
    parts_d.append(d[start:])
    parts_v.append(v[start:])
    return np.concatenate(parts_t), np.concatenate(parts_d), np.concatenate(parts_v), drop


def _stream_samples(
    root: Path, spec: dict, cache: dict
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(time_s (n,), data (n, c), valid (n,)) of one stream from its BIDS file."""
    if "events" in spec:
        path = root / spec["events"]
        events = pd.read_csv(path, sep="\t", keep_default_na=False)
        rows = events[events["trial_type"] == spec["trial_type"]]
        t = rows["time_s"].to_numpy(dtype=np.float64)
        return t, rows["value"].to_numpy(dtype=np.float64)[:, None], np.ones(t.size, dtype=bool)
    path = root / spec["file"]
    if path not in cache:
        cache[path] = _read_table(path, header=path.name.endswith(".tsv.gz"))
    table = cache[path]
    data = table[:, spec["columns"]]
    valid = ~np.all(np.isnan(data), axis=1)
    return table[:, spec["time_column"]], data, valid


def import_trial(root: Path, manifest_path: Path, study_dir: Path, protocol=None) -> Path:
    """Write the MCAP file one ``*_recording.json`` describes into ``study_dir``; its path.

    RecordingError naming the file when the description or a data file it names is unusable;
    UsageError when its trial labels break ``layout.check_trial`` (against ``protocol``, the
    study's, when given).
    """
    try:
        manifest = json.loads(manifest_path.read_text())
        trial = manifest["metadata"]["trial"]
        trial_id = TrialId(trial["subject"], trial["task"], trial["condition"])
        where = f"{manifest_path}:metadata.trial."
        check_trial(protocol, trial_id, parse_run(trial.get("run", "1")), lambda k: where + k)
        check_inside(study_dir, trial_id.path(study_dir))
        return _import_trial(root, manifest, study_dir)
    except (OSError, ValueError) as exc:
        raise RecordingError(manifest_path, f"cannot rebuild the recording ({exc})") from None
    except (KeyError, TypeError, IndexError) as exc:
        raise RecordingError(manifest_path, f"malformed recording description ({exc!r})") from None


def _import_trial(root: Path, manifest: dict, study_dir: Path) -> Path:
    meta = manifest["metadata"]
    trial = meta["trial"]
    out = TrialId(trial["subject"], trial["task"], trial["condition"]).path(study_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    devices = {name: json.loads(value) for name, value in meta["devices"].items()}
    cache: dict = {}
    streams = {}
    for topic, spec in sorted(manifest["streams"].items()):
        t, d, v = _stream_samples(root, spec, cache)
        rate = spec["nominal_rate_hz"]
        drop: list[int] = []
        if spec["gaps"]:
            block_samples = max(1, round(DEFAULT_BLOCK_S * rate))
            t, d, v, drop = _with_dropped_blocks(t, d, v, spec["gaps"], block_samples, 1 / rate)
        streams[topic] = {"time_s": t, "data": d, "valid": v, "drop_blocks": drop}
    t0 = min((s["time_s"][0] for s in streams.values() if s["time_s"].size), default=0.0)
    w = RecordingWriter(out, trial=trial, devices=devices)
    try:
        for topic, spec in sorted(manifest["streams"].items()):
            w.add_stream(
                topic,
                kind=spec["kind"],
                channels=spec["channels"],
                units=spec["units"],
                nominal_rate_hz=spec["nominal_rate_hz"],
            )
            # Log times: device time from the earliest first sample (the writer needs >= 0).
            streams[topic]["host_time_s"] = np.maximum(streams[topic]["time_s"] - t0, 0.0)
        w.write_streams(streams)
    except BaseException:
        w.abort()
        raise
    if manifest.get("recovered"):
        w.abort()  # recovered from an unfinished file: written unfinished again, reported alike
    else:
        w.close()
    return out


def import_bids_dataset(bids_dir: str | Path, study_dir: str | Path) -> list[Path]:
    """Rebuild the study exported to ``bids_dir`` as a study folder ``study_dir`` (new or empty).

    Returns the MCAP files written. UsageError when ``bids_dir`` is not an exocompat BIDS export
    or ``study_dir`` already holds files.
    """
    root, study = Path(bids_dir), Path(study_dir)
    src = root / "sourcedata"
    manifests = sorted(src.glob("sub-*/*_recording.json"))
    if not (root / "dataset_description.json").is_file() or not manifests:
        raise UsageError(
            f"{root}: not a BIDS dataset exported by exocompat (needs dataset_description.json "
            "and sourcedata/sub-*/*_recording.json)"
        )
    if study.exists() and any(study.iterdir()):
        raise UsageError(f"{study}: the study folder to import into must be new or empty")
    if not (src / "study.toml").is_file():
        raise StudyError(f"{src / 'study.toml'}: missing (the export keeps the study file there)")
    study.mkdir(parents=True, exist_ok=True)
    for extra in sorted(src.glob("*.toml")):
        write_bytes(study / extra.name, extra.read_bytes())
    truth = src / "ground_truth"  # a synthetic study's truth tables
    for f in sorted(truth.rglob("*")) if truth.is_dir() else []:
        if f.is_file():
            write_bytes(study / "ground_truth" / f.relative_to(truth), f.read_bytes())
    protocol = load_protocol(load_study(study).protocol_ref, study)
    return [import_trial(root, m, study, protocol) for m in manifests]
