"""Read one trial's MCAP file into numpy streams, recovering files whose writer died.

``load_recording`` is the only way the pipeline reads a recording. It scans the file front to
back (``mcapscan``: read-only, tolerant of a missing footer), decodes each channel's blocks
(``blocks``: vectorised over messages) and reports what it noticed. Findings that do not stop
the data from being used (sequence gaps, non-increasing time, a recovered file, skipped
chunks) go to ``Recording.problems``; anything that does raises
``RecordingError(path, reason, stream)``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from pipeline.core.errors import RecordingError
from pipeline.recording import wire
from pipeline.recording.blocks import ImplausibleSequence, decode_blocks, time_problems
from pipeline.recording.mcapscan import Channel, Scan, Schema, read_bytes, scan_file
from pipeline.recording.schema import (
    EMG_FLOAT64,
    F_EVENT_LEVEL,
    F_EVENT_TIME,
    F_SEQUENCE,
    KIND_SPECS,
    MESSAGE_CLASSES,
    SPEC_BY_MESSAGE,
    KindSpec,
)
from pipeline.recording.types import Gap, Recording, Stream
from pipeline.recording.writer import DEVICE_KEYS, TRIAL_KEYS


class _Unsupported(Exception):
    """A channel this reader cannot decode (foreign schema or encoding); it is skipped."""


def load_recording(path: str | os.PathLike) -> Recording:
    """Read the MCAP recording at ``path``.

    Raises RecordingError for a file that cannot be used: missing, empty, not MCAP, cut short
    before its header, or lacking valid ``trial`` / ``devices`` metadata.
    """
    path = Path(path)
    scan = scan_file(path, read_bytes(path))
    if not scan.finished and not scan.channels:
        raise RecordingError(path, "recording was cut short before its first complete chunk")
    _check_metadata(path, scan.metadata)
    problems = list(scan.problems)
    if not scan.finished:
        problems.insert(
            0,
            f"recording was not finished (no footer): recovered {scan.n_messages} messages "
            f"from {scan.n_chunks} complete chunk(s)",
        )
    streams: dict[str, Stream] = {}
    for channel_id in sorted(scan.channels):
        ch = scan.channels[channel_id]
        try:
            stream, found = _decode_channel(path, scan, ch, scan.schemas.get(ch.schema_id))
        except _Unsupported as exc:
            problems.append(f"{ch.topic}: not read: {exc}")
            continue
        streams[ch.topic] = stream
        problems.extend(f"{ch.topic}: {p}" for p in found)
    return Recording(
        path=path,
        metadata=scan.metadata,
        streams=streams,
        recovered=not scan.finished,
        recovered_messages=0 if scan.finished else scan.n_messages,
        problems=tuple(problems),
        corrupt_chunks=tuple(scan.corrupt_chunks),
    )


def _check_metadata(path: Path, metadata: dict[str, dict[str, str]]) -> None:
    trial = metadata.get("trial")
    if trial is None:
        raise RecordingError(path, "missing the 'trial' metadata record (subject, task, ...)")
    missing = [k for k in TRIAL_KEYS if k not in trial]
    if missing:
        raise RecordingError(path, f"'trial' metadata lacks {', '.join(missing)}")
    devices = metadata.get("devices")
    if devices is None:
        raise RecordingError(path, "missing the 'devices' metadata record")
    for name, value in devices.items():
        try:
            desc = json.loads(value)
        except ValueError:
            raise RecordingError(path, f"'devices' entry {name!r} is not valid JSON") from None
        if not isinstance(desc, dict) or any(k not in desc for k in DEVICE_KEYS):
            raise RecordingError(
                path, f"'devices' entry {name!r} needs the keys {', '.join(DEVICE_KEYS)}"
            )


def _decode_channel(
    path: Path, scan: Scan, ch: Channel, schema: Schema | None
) -> tuple[Stream, list[str]]:
    if ch.message_encoding != "protobuf" or schema is None or schema.encoding != "protobuf":
        raise _Unsupported(f"message encoding {ch.message_encoding!r} is not protobuf")
    spec = SPEC_BY_MESSAGE.get(schema.name)
    if spec is None:
        raise _Unsupported(f"unknown schema {schema.name!r}")
    kind = ch.metadata.get("kind", spec.kind)
    if KIND_SPECS.get(kind) is not spec:
        raise _Unsupported(f"kind {kind!r} does not match schema {schema.name!r}")
    sample_format = ch.metadata.get("sample_format", "float32")
    if sample_format == "float64" and kind == "emg":
        spec = EMG_FLOAT64
    elif sample_format != "float32":
        raise _Unsupported(f"sample_format {sample_format!r} is not one this reader knows")
    starts, stops = scan.messages.get(ch.id, (np.empty(0, np.int64), np.empty(0, np.int64)))
    channels = _json_tuple(ch.metadata.get("channels")) or spec.channels
    units = _json_tuple(ch.metadata.get("units"))
    rate = _float_or_none(ch.metadata.get("nominal_rate_hz"))
    if spec.layout in ("event", "text"):
        decode = _decode_events if spec.layout == "event" else _decode_markers
        time_s, data, gaps, problems = decode(scan.data, starts, stops, spec)
        valid = np.ones(time_s.size, dtype=bool)
        rate = None
    else:
        if channels is None:
            raise _Unsupported("channel metadata 'channels' is missing")
        try:
            out = decode_blocks(scan.data, starts, stops, spec, len(channels))
        except ImplausibleSequence as exc:
            raise RecordingError(path, str(exc), stream=ch.topic) from None
        time_s, data, valid, gaps = out.time_s, out.data, out.valid, out.gaps
        problems = list(out.problems)
        if out.names is not None and out.names != tuple(channels):
            problems.append(f"blocks name channels {out.names}, metadata says {channels}")
        if rate is None and out.period_s:
            rate = 1.0 / out.period_s
        usable = _usable_samples(kind, data)
        unusable = None if usable is None else valid & ~usable
        if unusable is not None and unusable.any():
            valid = valid & ~unusable
            problems.append(
                f"{int(unusable.sum())} non-finite sample(s){' or zero quaternions' if kind == 'pose' else ''} "
                "treated as missing"
            )
    if units is None or len(units) != len(channels):
        units = spec.units if spec.units is not None else ("",) * len(channels)
    stream = Stream(
        topic=ch.topic,
        kind=kind,
        time_s=_read_only(time_s),
        data=_read_only(data),
        channels=tuple(channels),
        units=tuple(units),
        nominal_rate_hz=rate,
        valid=_read_only(valid),
        gaps=gaps,
        n_messages=len(starts),
    )
    return stream, problems


def _decode_events(buf: bytes, starts, stops, spec: KindSpec):
    """Trigger events (one small message each): (time_s (n,), levels (n, 1), gaps, problems)."""
    cls = MESSAGE_CLASSES[spec.message]
    problems: list[str] = []
    seq, times, levels = [], [], []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        s, t, level = 0, 0.0, 0
        try:
            for f, wt, x, _ in wire.scan(buf, a, b):
                if f == F_SEQUENCE and wt == wire.WT_I64:
                    s = wire.unpack_u64(buf, x)
                elif f == F_EVENT_TIME and wt == wire.WT_I64:
                    t = wire.unpack_f64(buf, x)
                elif f == F_EVENT_LEVEL and wt == wire.WT_VARINT:
                    level = x
                elif f in (F_SEQUENCE, F_EVENT_TIME, F_EVENT_LEVEL):
                    raise wire.WireError("unexpected wire type")
        except wire.WireError:
            try:
                msg = cls.FromString(buf[a:b])
            except Exception:  # protobuf's DecodeError
                problems.append("skipped an undecodable event")
                continue
            s, t, level = int(msg.sequence), float(msg.time_s), int(msg.level)
        seq.append(s)
        times.append(t)
        levels.append(1.0 if level else 0.0)
    data = np.array(levels, dtype=np.float64)
    return _event_stream(seq, times, data, problems)


def _decode_markers(buf: bytes, starts, stops, spec: KindSpec):
    """String markers (few, so decoded by the compiled class): (time_s, texts (n, 1), ...)."""
    cls = MESSAGE_CLASSES[spec.message]
    problems: list[str] = []
    seq, times, texts = [], [], []
    for a, b in zip(starts.tolist(), stops.tolist(), strict=True):
        try:
            msg = cls.FromString(buf[a:b])
        except Exception:  # protobuf's DecodeError
            problems.append("skipped an undecodable marker")
            continue
        seq.append(int(msg.sequence))
        times.append(float(msg.time_s))
        texts.append(str(msg.text))
    return _event_stream(seq, times, np.array(texts, dtype=object), problems)


def _event_stream(seq, times, values, problems):
    """Events in sequence order: (time_s (n,), values (n, 1), gaps, problems)."""
    s = np.array(seq, dtype=np.int64)
    order = np.argsort(s, kind="stable")
    s = s[order]
    time_s = np.array(times, dtype=np.float64)[order]
    data = values[order].reshape(-1, 1)
    gaps = tuple(
        Gap(int(s[g]), int(s[g + 1] - s[g] - 1), float(time_s[g]), float(time_s[g + 1]))
        for g in np.flatnonzero(np.diff(s) > 1).tolist()
    )
    if gaps:
        problems.append(f"{len(gaps)} gap(s) in the event sequence")
    problems.extend(time_problems(time_s))
    return time_s, data, gaps, problems


def _usable_samples(kind: str, data: np.ndarray) -> np.ndarray | None:
    """(n,) bool: rows whose values are all finite, and for a pose a non-zero quaternion;
    None when every row is (the usual case, found by whole-array checks first).

    Such samples are kept as recorded but flagged missing (``valid`` False), so the gap policy
    of the analysis applies to them as to a dropout the device itself flagged.
    """
    finite = np.isfinite(data)
    all_finite = bool(finite.all())
    if all_finite and kind != "pose":
        return None
    ok = np.ones(data.shape[0], dtype=bool)
    if not all_finite:
        # Per row from the few non-finite cells (a reduction along a short axis is slow).
        ok[np.flatnonzero(~finite.reshape(-1)) // max(data.shape[1], 1)] = False
    if kind == "pose":
        # The norm is at least the largest |component|: only rows where that is tiny (or NaN:
        # such rows are already unusable) need the norm itself.
        q = data[:, 3:7]
        unsure = np.flatnonzero(ok & ~(_largest_abs(q) > 2e-9))
        if all_finite and unsure.size == 0:
            return None
        with np.errstate(invalid="ignore", over="ignore"):
            ok[unsure] = np.linalg.norm(q[unsure], axis=1) > 1e-9
    return ok


def _largest_abs(q: np.ndarray) -> np.ndarray:
    """(n,) the largest |component| of each row of q (n, 4), NaN-free input."""
    a = np.abs(q)
    return np.maximum(np.maximum(a[:, 0], a[:, 1]), np.maximum(a[:, 2], a[:, 3]))


def _json_tuple(text: str | None) -> tuple[str, ...] | None:
    if not text:
        return None
    try:
        value = json.loads(text)
    except ValueError:
        return None
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        return None
    return tuple(value)


def _float_or_none(text: str | None) -> float | None:
    try:
        return float(text) if text else None
    except ValueError:
        return None


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a
