"""Replay a recorded trial's streams as live devices (real time or N times faster).

The file is walked with the recording package's tolerant scanner (so an unfinished, recovered
file replays too) and every message is decoded as one block, keeping its sequence number,
device times, values, missing flags and MCAP log time. Each device of the file (robot, aurora,
emg, by topic prefix) becomes a ``PlaybackDevice`` releasing its blocks at their log times, so a
recorder fed by a replay writes the same blocks, bit for bit, as the original file.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.acquisition.device import DeviceInfo, StreamInfo
from pipeline.acquisition.playback import DEFAULT_BUFFER_S, PlaybackDevice, SourceBlock
from pipeline.core.errors import RecordingError
from pipeline.kinds.shoulder.sim import device_of, playback_devices
from pipeline.recording.mcapscan import MESSAGE_HEADER, read_bytes, scan_file
from pipeline.recording.schema import KIND_SPECS, MESSAGE_CLASSES, SPEC_BY_MESSAGE

_LOG_TIME = np.dtype("<u8")


@dataclass(frozen=True)
class FileTrial:
    """A recording read block by block.

    trial: the ``trial`` metadata; devices: device name -> description (parsed JSON);
    streams: topic -> StreamInfo; blocks: topic -> blocks in file order, release_s = log time (s);
    payloads: topic -> raw protobuf payload of each block (same order; for re-publishing);
    schema_names: topic -> protobuf message name; recovered: the file had no footer.
    """

    path: Path
    trial: dict[str, str]
    devices: dict[str, dict]
    streams: dict[str, StreamInfo]
    blocks: dict[str, list[SourceBlock]]
    payloads: dict[str, list[bytes]]
    schema_names: dict[str, str]
    recovered: bool


def read_file_blocks(path: str | os.PathLike) -> FileTrial:
    """Every block of a recording with its log time; RecordingError for an unusable file."""
    path = Path(path)
    buf = read_bytes(path)
    scan = scan_file(path, buf)
    if not scan.channels:
        raise RecordingError(path, "no complete chunk: nothing to replay")
    trial = dict(scan.metadata.get("trial", {}))
    devices = {}
    for name, text in scan.metadata.get("devices", {}).items():
        try:
            devices[name] = json.loads(text)
        except ValueError:
            raise RecordingError(path, f"'devices' entry {name!r} is not valid JSON") from None
    streams, blocks, payloads, names = {}, {}, {}, {}
    data = scan.data
    for cid in sorted(scan.channels):
        ch = scan.channels[cid]
        schema = scan.schemas.get(ch.schema_id)
        spec = SPEC_BY_MESSAGE.get(schema.name) if schema is not None else None
        if spec is None:
            continue  # a foreign channel: not ours to replay
        info = _stream_info(path, ch.topic, spec, ch.metadata)
        starts, stops = scan.messages.get(cid, ([], []))
        cls = MESSAGE_CLASSES[spec.message]
        out, raw = [], []
        for a, b in zip(starts, stops, strict=True):
            log_ns = int(np.frombuffer(data, _LOG_TIME, 1, a - MESSAGE_HEADER + 6)[0])
            payload = bytes(data[a:b])
            try:
                msg = cls.FromString(payload)
            except Exception:  # protobuf's DecodeError: skip it as the reader does
                continue
            out.append(_block(info, msg, log_ns * 1e-9))
            raw.append(payload)
        streams[ch.topic], blocks[ch.topic], payloads[ch.topic] = info, out, raw
        names[ch.topic] = spec.message
    return FileTrial(
        path, trial, devices, streams, blocks, payloads, names, recovered=not scan.finished
    )


def _stream_info(path: Path, topic: str, spec, meta: dict[str, str]) -> StreamInfo:
    def names(key: str):
        try:
            value = json.loads(meta.get(key) or "null")
        except ValueError:
            value = None
        return tuple(value) if isinstance(value, list) else None

    kind = meta.get("kind") or spec.kind
    if KIND_SPECS.get(kind) is not spec:
        raise RecordingError(path, f"kind {kind!r} does not match its schema", stream=topic)
    channels = names("channels") or spec.channels
    if channels is None:
        raise RecordingError(path, "channel names missing from the metadata", stream=topic)
    units = names("units") or spec.units or ("",) * len(channels)
    rate_text = meta.get("nominal_rate_hz") or ""
    rate = float(rate_text) if rate_text else None
    return StreamInfo(topic, kind, tuple(channels), tuple(units), rate)


def _block(info: StreamInfo, msg, release_s: float) -> SourceBlock:
    """One decoded message as a block, rebuilding implicit times as the format defines them."""
    spec = KIND_SPECS[info.kind]
    c = len(info.channels)
    if spec.layout == "event":
        t = np.array([msg.time_s], dtype=np.float64)
        return SourceBlock(release_s, info.topic, t, np.array([[float(msg.level)]]), None,
                           int(msg.sequence))  # fmt: skip
    if spec.layout == "columns":
        cols = [np.array(getattr(msg, ch), dtype=np.float64) for ch in spec.channels]
        d = np.column_stack(cols) if cols[0].size else np.empty((0, c))
    elif spec.layout == "float32" and len(msg.samples_f64):  # sample_format float64 (import)
        d = np.array(msg.samples_f64, dtype=np.float64).reshape(-1, c)
    elif spec.layout == "float32":
        d = np.array(msg.samples, dtype=np.float32).reshape(-1, c)
    else:
        d = np.array(msg.levels, dtype=np.float64).reshape(-1, c)
    k = d.shape[0]
    if len(msg.time_s):
        t = np.array(msg.time_s, dtype=np.float64)
    else:
        t = msg.t0_s + np.arange(k, dtype=np.float64) * msg.period_s
    valid = None
    if len(msg.missing):
        valid = ~np.array(msg.missing, dtype=bool)
    return SourceBlock(release_s, info.topic, t, d, valid, int(msg.sequence))


def replay_devices(
    path: str | os.PathLike, *, speed: float = 1.0, buffer_s: float = DEFAULT_BUFFER_S
) -> tuple[list[PlaybackDevice], FileTrial]:
    """One playback device per device of the recording, sharing one clock."""
    ft = read_file_blocks(path)
    infos: dict[str, DeviceInfo] = {}
    blocks: dict[str, list[SourceBlock]] = {}
    for topic in ft.streams:
        name = device_of(topic)
        blocks.setdefault(name, []).extend(ft.blocks[topic])
    for name in blocks:
        desc = dict(ft.devices.get(name, {}))
        mine = tuple(s for t, s in ft.streams.items() if device_of(t) == name)
        rate = desc.pop("nominal_rate_hz", None) or next(
            (s.nominal_rate_hz for s in mine if s.nominal_rate_hz), 0.0
        )
        desc.pop("topics", None)
        infos[name] = DeviceInfo(
            name=name,
            model=str(desc.pop("model", "unknown")),
            serial=str(desc.pop("serial", "")),
            nominal_rate_hz=float(rate),
            streams=mine,
            channels=tuple(desc.pop("channels", ())),
            units=tuple(desc.pop("units", ())),
            extra={**desc, "source": f"replay:{Path(path).name}"},
        )
    return playback_devices(infos, blocks, speed=speed, buffer_s=buffer_s), ft
