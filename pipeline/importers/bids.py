"""Rebuild a study folder of MCAP trials from a BIDS dataset written by ``exocompat export``.

Each ``sourcedata/sub-*/*_recording.json`` of the export names, per stream, the BIDS file and
columns that hold its samples (motion ``.tsv`` with a LATENCY column, the lossless EMG
``sourcedata/*_emg.tsv.gz``, the robot trigger rows of ``*_events.tsv``) and the blocks the
original recording had lost. The trial is written again with ``RecordingWriter``: same device
times, values, missing-sample flags and block sequence numbers, so the analysis gives the same
tables (docs/export.md).
"""

from __future__ import annotations

import gzip
import json
import math
import os
import shutil
import tempfile
import zlib
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.config.layout import TrialId, check_inside
from pipeline.config.study import load_study
from pipeline.core.atomic import write_bytes
from pipeline.core.errors import RecordingError, StudyError, UsageError
from pipeline.core.labels import parse_run
from pipeline.kinds import load_protocol
from pipeline.kinds.trials import check_trial
from pipeline.recording.writer import DEFAULT_BLOCK_S, RecordingWriter

MISSING = "n/a"


#: What a damaged gzip or TSV raises while it is read (a cut .tsv.gz ends in EOFError).
READ_ERRORS = (OSError, ValueError, EOFError, zlib.error, gzip.BadGzipFile, UnicodeDecodeError)


def _read_table(path: Path, *, header: bool, text: bool = False) -> np.ndarray:
    """(n, c) float64 values of a BIDS TSV (``n/a`` -> NaN), or str with ``text``;
    RecordingError naming the file."""
    try:
        frame = pd.read_csv(
            path,
            sep="\t",
            header=0 if header else None,
            na_values=[] if text else [MISSING],
            keep_default_na=False,
            dtype=str if text else np.float64,
        )
    except READ_ERRORS as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        kind = "text TSV" if text else "TSV of numbers"
        raise RecordingError(path, f"not a readable {kind} ({first})") from None
    if text:
        table = frame.to_numpy(dtype=object)
        table[:, 0] = frame.iloc[:, 0].astype(np.float64)
        return table
    return frame.to_numpy()


def _rows(spec: dict, n: int) -> np.ndarray:
    """Row indices of a stream in its file: every row, or its ``rows`` ranges [start, stop)."""
    if "rows" not in spec:
        return np.arange(n)
    rows = np.concatenate([np.arange(a, b) for a, b in spec["rows"]] or [np.zeros(0, int)])
    if rows.size and (rows.min() < 0 or rows.max() >= n or np.any(np.diff(rows) <= 0)):
        raise ValueError(f"rows {spec['rows']} not increasing inside the file's {n} rows")
    return rows.astype(np.int64)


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
    text = bool(spec.get("text"))
    if (path, text) not in cache:
        cache[path, text] = _read_table(path, header=path.name.endswith(".tsv.gz"), text=text)
    table = cache[path, text]
    table = table[_rows(spec, table.shape[0])]
    data = table[:, spec["columns"]]
    valid = np.ones(len(data), bool) if text else ~np.all(np.isnan(data), axis=1)
    return table[:, spec["time_column"]].astype(np.float64), data, valid


def _rate(topic: str, spec: dict) -> float | None:
    """The stream's nominal rate (Hz, finite and > 0), or None for an event stream."""
    rate = spec["nominal_rate_hz"]
    if rate is None and spec["kind"] in ("trigger", "marker"):
        return None
    if isinstance(rate, bool) or not isinstance(rate, (int, float)):
        raise ValueError(f"{topic}: nominal_rate_hz {rate!r} is not a number")
    if not (math.isfinite(rate) and rate > 0):
        raise ValueError(f"{topic}: nominal_rate_hz {rate!r} must be finite and > 0")
    return float(rate)


def import_trial(root: Path, manifest_path: Path, study_dir: Path, protocol=None) -> Path:
    """Write the MCAP file one ``*_recording.json`` describes into ``study_dir``; its path.

    RecordingError naming the file when the description or a data file it names is unusable;
    UsageError when its trial labels break ``pipeline.kinds.trials.check_trial`` (against ``protocol``, the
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
    except RecordingError:
        raise
    except (*READ_ERRORS, ArithmeticError) as exc:
        first = (str(exc).splitlines() or [type(exc).__name__])[0]
        raise RecordingError(manifest_path, f"cannot rebuild the recording ({first})") from None
    except (KeyError, TypeError, IndexError) as exc:
        raise RecordingError(manifest_path, f"malformed recording description ({exc!r})") from None


def _import_trial(root: Path, manifest: dict, study_dir: Path) -> Path:
    meta = manifest["metadata"]
    trial = meta["trial"]
    out = TrialId(trial["subject"], trial["task"], trial["condition"]).path(study_dir)  # checked
    out.parent.mkdir(parents=True, exist_ok=True)
    devices = {name: json.loads(value) for name, value in meta["devices"].items()}
    cache: dict = {}
    streams = {}
    for topic, spec in sorted(manifest["streams"].items()):
        rate = _rate(topic, spec)
        t, d, v = _stream_samples(root, spec, cache)
        drop: list[int] = []
        if spec["gaps"] and rate is not None:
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


def is_exocompat_export(root: Path) -> bool:
    """True when ``root`` is a BIDS dataset written by ``exocompat export`` (the exact way back)."""
    src = Path(root) / "sourcedata"
    return (Path(root) / "dataset_description.json").is_file() and any(
        src.glob("sub-*/*_recording.json")
    )


def import_bids_dataset(
    bids_dir: str | Path,
    study_dir: str | Path,
    map_path: str | Path | None = None,
    *,
    allow_missing: bool = False,
    report=None,
) -> list[Path]:
    """Import the BIDS dataset ``bids_dir`` as a study folder ``study_dir`` (new or empty).

        An export of exocompat is rebuilt exactly from its ``sourcedata``; any other BIDS dataset
        is read by ``pipeline.importers.bids_generic`` (EMG EDF/BDF and motion TSV, entities mapped
        by ``map_path``; ``allow_missing`` as for ``exocompat import``; ``report(line, ok)`` gets
    one line per data file). The study is written into
        a new folder beside ``study_dir`` and moved into place when complete, so a failed import
        leaves nothing behind and can simply be run again. Returns the MCAP files written.
        UsageError when ``bids_dir`` is not a BIDS dataset or ``study_dir`` already holds files.
    """
    root, study = Path(bids_dir), Path(study_dir)
    if not (root / "dataset_description.json").is_file():
        raise UsageError(f"{root}: not a BIDS dataset (no dataset_description.json)")
    if study.exists() and (not study.is_dir() or any(study.iterdir())):
        raise UsageError(f"{study}: the study folder to import into must be new or empty")
    exact = is_exocompat_export(root)
    if exact and map_path is not None:
        raise UsageError(f"{root}: an exocompat export is rebuilt exactly; it takes no --map")
    if exact and not (root / "sourcedata" / "study.toml").is_file():
        raise StudyError(
            f"{root / 'sourcedata' / 'study.toml'}: missing (the export keeps the study file there)"
        )
    study.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{study.name}.", suffix=".import", dir=study.parent))
    try:
        if exact:
            written = _import_export(root, stage)
        else:
            from pipeline.importers.bids_generic import import_foreign_dataset

            written = import_foreign_dataset(
                root, stage, map_path, allow_missing=allow_missing, report=report
            )
        os.chmod(stage, 0o777 & ~_umask())
        if study.exists():
            study.rmdir()  # checked empty above
        os.replace(stage, study)
    finally:
        if stage.exists():
            shutil.rmtree(stage)
    return [study / p.relative_to(stage) for p in written]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _import_export(root: Path, study: Path) -> list[Path]:
    """Rebuild an exocompat export's study in the (new, empty) folder ``study``."""
    src = root / "sourcedata"
    for extra in sorted(src.glob("*.toml")):
        write_bytes(study / extra.name, extra.read_bytes())
    truth = src / "ground_truth"  # a synthetic study's truth tables
    for f in sorted(truth.rglob("*")) if truth.is_dir() else []:
        if f.is_file():
            write_bytes(study / "ground_truth" / f.relative_to(truth), f.read_bytes())
    protocol = load_protocol(load_study(study).protocol_ref, study)
    manifests = sorted(src.glob("sub-*/*_recording.json"))
    return [import_trial(root, m, study, protocol) for m in manifests]
