"""Writing a synthetic trial and its truth arrays: the only file I/O of the generator's trials."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.recording.writer import RecordingWriter, trial_metadata

_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed member time: the same arrays give the same bytes


def devices_record(protocol: Protocol, topics) -> dict:
    """The ``devices`` metadata for the devices whose topics a trial contains."""
    d = protocol.devices
    out = {}
    if any(t.startswith("/robot/") for t in topics):
        out["robot"] = {
            "model": d.robot.model,
            "serial": "SYNTH-ROBOT-0001",
            "nominal_rate_hz": d.robot.rate_hz,
            "channels": list(d.robot.joints),
            "units": list(d.robot.units),
        }
    sensors = [t.split("/")[-1] for t in topics if t.startswith("/aurora/")]
    if sensors:
        out["aurora"] = {
            "model": d.aurora.model,
            "serial": "SYNTH-AURORA-0001",
            "nominal_rate_hz": d.aurora.rate_hz,
            "channels": sensors,
            "units": ["m; quaternion; mm"] * len(sensors),
        }
    if any(t.startswith("/emg/") for t in topics):
        out["emg"] = {
            "model": d.emg.model,
            "serial": "SYNTH-EMG-0001",
            "nominal_rate_hz": d.emg.rate_hz,
            "channels": list(d.emg.muscles),
            "units": ["V"] * len(d.emg.muscles),
            "adc_limit_v": d.emg.adc_limit_v,
        }
    return out


def _rate(protocol: Protocol, topic: str) -> float:
    d = protocol.devices
    if topic.startswith("/robot/"):
        return d.robot.rate_hz
    if topic.startswith("/aurora/"):
        return d.aurora.rate_hz
    return d.emg.rate_hz


def write_trial(
    path: Path, protocol: Protocol, trial, streams: dict, extra: dict[str, str]
) -> None:
    """Write ``streams`` (topic -> arrays, see ``trials.TrialData``) as one MCAP recording."""
    meta = trial_metadata(trial, 1, protocol, **extra)
    order = sorted(streams)
    with RecordingWriter(path, trial=meta, devices=devices_record(protocol, order)) as w:
        for topic in order:
            st = streams[topic]
            rate = None if st["kind"] == "trigger" else _rate(protocol, topic)
            w.add_stream(
                topic,
                kind=st["kind"],
                channels=st.get("channels"),
                units=st.get("units"),
                nominal_rate_hz=rate,
            )
        w.write_streams(
            {
                t: {
                    k: streams[t][k]
                    for k in ("time_s", "data", "valid", "host_time_s", "drop_blocks")
                    if k in streams[t]
                }
                for t in order
            }
        )


def truncate(path: Path, n_bytes: int) -> None:
    """Cut the last ``n_bytes`` of a file (fault injection)."""
    size = path.stat().st_size
    with open(path, "r+b") as f:
        f.truncate(max(0, size - int(n_bytes)))


def save_npz(path: Path, arrays: dict[str, np.ndarray]) -> None:
    """A compressed ``.npz`` readable by ``numpy.load``, byte-identical for identical arrays."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.asarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            zf.writestr(info, member.getvalue())
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(buf.getvalue())
