"""Simulated devices: the synthetic generator's forward model played as live robot, Aurora, EMG.

``sim_devices`` builds one trial with ``pipeline.kinds.shoulder.synth.trials`` (the same functions, seeds and
faults as ``exocompat synth``), cuts every stream into blocks exactly as the recording writer
would, and hands them to ``PlaybackDevice`` s that release each block at its simulated host
receive time (scaled by ``speed``). A trial recorded from them therefore holds the same samples
and device times as the generator's own file for the same cohort spec, seed and subject.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.acquisition.device import DeviceInfo, StreamInfo
from pipeline.acquisition.playback import (
    DEFAULT_BUFFER_S,
    PlaybackClock,
    PlaybackDevice,
    SourceBlock,
    cut_stream,
)
from pipeline.config.layout import TrialId
from pipeline.core.errors import UsageError
from pipeline.kinds.shoulder.protocol import COHORTS_DIR, Protocol
from pipeline.recording.writer import DEFAULT_BLOCK_S

#: Cohort spec the simulation uses unless told otherwise.
DEFAULT_COHORT = COHORTS_DIR / "paper-cohort.toml"
_SUBJECT_RE = re.compile(r"^sub-(\d+)$")
#: Device of each topic prefix.
DEVICE_OF_PREFIX = {"/robot/": "robot", "/aurora/": "aurora", "/emg/": "emg"}


@dataclass(frozen=True)
class SimTrial:
    """A simulated trial: its id, its streams (``TrialData.streams``) and the generator's tags."""

    trial: TrialId
    streams: dict
    tags: dict[str, str]


def device_of(topic: str) -> str:
    """The device name ("robot", "aurora", "emg") a topic belongs to."""
    for prefix, name in DEVICE_OF_PREFIX.items():
        if topic.startswith(prefix):
            return name
    return topic.strip("/").split("/")[0] or "device"


def simulate_trial(
    protocol: Protocol,
    trial: TrialId,
    *,
    cohort: str | Path = DEFAULT_COHORT,
    seed: int = 1,
) -> SimTrial:
    """Run the generator's forward model for one trial (in memory, no file written).

    trial.subject must be ``sub-NN`` (subject index NN - 1 of the cohort). The cohort spec must
    name the same protocol as ``protocol``.
    """
    from pipeline.kinds.shoulder.synth import trials
    from pipeline.kinds.shoulder.synth.cohort import GENERATOR
    from pipeline.kinds.shoulder.synth.subject import draw_subject
    from pipeline.synth.spec import load_cohort_spec

    spec = load_cohort_spec(cohort)
    if spec.get("cohort", "protocol") != protocol.name:
        raise UsageError(
            f"{spec.path}: cohort is for protocol {spec.get('cohort', 'protocol')!r}, "
            f"not {protocol.name!r}"
        )
    m = _SUBJECT_RE.match(trial.subject)
    if m is None or int(m[1]) < 1:
        raise UsageError(f"--subject {trial.subject!r}: a simulated subject is sub-01, sub-02, ...")
    subj = draw_subject(spec, protocol, seed, int(m[1]) - 1)
    faults = tuple(f for f in spec.faults() if f.get("subject") == subj.label)
    ctx = trials.Context(spec, protocol, seed, subj, faults)
    task, cond = trial.task, trial.condition
    if task in protocol.tasks:
        if cond not in protocol.conditions:
            raise UsageError(
                f"--condition {cond!r}: task {task} needs one of {', '.join(protocol.conditions)}"
            )
        td = trials.task_trial(ctx, task, cond)
    elif cond:
        raise UsageError(f"--condition: task {task} belongs to no condition")
    elif task == "calib":
        td = trials.calib_trial(ctx)
    elif task == "cor":
        td = trials.cor_trial(ctx)
    elif task.startswith("mvc-") and task[4:] in protocol.devices.emg.muscles:
        td = trials.mvc_trial(ctx, task[4:])
    else:
        known = list(protocol.tasks) + ["calib", "cor"] + list(protocol.mvc_tasks())
        raise UsageError(f"--task {task!r}: not a task of {protocol.name} ({', '.join(known)})")
    tags = {
        "synthetic": "true",
        "generator": GENERATOR,
        "sim_cohort": spec.name,
        "sim_cohort_sha256": spec.sha256,
        "sim_seed": str(int(seed)),
    }
    return SimTrial(td.trial, td.streams, tags)


def stream_infos(protocol: Protocol, streams: dict) -> dict[str, StreamInfo]:
    """StreamInfo of each simulated topic (rates from the protocol, as the generator writes)."""
    from pipeline.recording.schema import KIND_SPECS

    d = protocol.devices
    rate = {"robot": d.robot.rate_hz, "aurora": d.aurora.rate_hz, "emg": d.emg.rate_hz}
    out = {}
    for topic, st in streams.items():
        spec = KIND_SPECS[st["kind"]]
        channels = tuple(st.get("channels") or spec.channels)
        units = tuple(st.get("units") or spec.units)
        nominal = None if st["kind"] == "trigger" else rate[device_of(topic)]
        out[topic] = StreamInfo(topic, st["kind"], channels, units, nominal)
    return out


def playback_devices(
    infos: dict[str, DeviceInfo],
    blocks: dict[str, list[SourceBlock]],
    *,
    speed: float,
    buffer_s: float = DEFAULT_BUFFER_S,
    origin_s: float | None = None,
) -> list[PlaybackDevice]:
    """Playback devices (one per DeviceInfo) sharing one clock; blocks keyed by device name."""
    releases = [b.release_s for bl in blocks.values() for b in bl]
    if origin_s is None:
        origin_s = min(releases) if releases else 0.0
    clock = PlaybackClock(origin_s, speed)
    return [
        PlaybackDevice(info, blocks.get(name, []), clock, buffer_s) for name, info in infos.items()
    ]


def sim_devices(
    protocol: Protocol,
    trial: TrialId,
    *,
    cohort: str | Path = DEFAULT_COHORT,
    seed: int = 1,
    speed: float = 1.0,
    buffer_s: float = DEFAULT_BUFFER_S,
) -> tuple[list[PlaybackDevice], dict[str, str]]:
    """The simulated devices of one trial and the trial metadata tags to record with them."""
    from pipeline.kinds.shoulder.synth.io import devices_record

    sim = simulate_trial(protocol, trial, cohort=cohort, seed=seed)
    topics = sorted(sim.streams)
    described = devices_record(protocol, topics)
    sinfo = stream_infos(protocol, sim.streams)
    infos: dict[str, DeviceInfo] = {}
    blocks: dict[str, list[SourceBlock]] = {}
    for topic in topics:
        name = device_of(topic)
        st = sim.streams[topic]
        info = sinfo[topic]
        blocks.setdefault(name, []).extend(
            cut_stream(
                topic,
                st["kind"],
                info.nominal_rate_hz,
                st["time_s"],
                st["data"],
                st["host_time_s"],
                st.get("valid"),
                DEFAULT_BLOCK_S,
            )
        )
    for name in blocks:
        desc = dict(described[name])
        mine = tuple(sinfo[t] for t in topics if device_of(t) == name)
        infos[name] = DeviceInfo(
            name=name,
            model=f"{desc.pop('model')} (simulated)",
            serial=desc.pop("serial"),
            nominal_rate_hz=float(desc.pop("nominal_rate_hz")),
            streams=mine,
            channels=tuple(desc.pop("channels")),
            units=tuple(desc.pop("units")),
            extra={**desc, "source": "sim"},
        )
    return playback_devices(infos, blocks, speed=speed, buffer_s=buffer_s), sim.tags


def expected_streams(protocol: Protocol, trial: TrialId, **kw) -> dict[str, dict]:
    """The generator's arrays of a trial (for tests and checks): topic -> time_s, data, valid."""
    sim = simulate_trial(protocol, trial, **kw)
    out = {}
    for topic, st in sim.streams.items():
        n = len(st["time_s"])
        valid = st.get("valid")
        out[topic] = {
            "time_s": np.asarray(st["time_s"], dtype=np.float64),
            "data": np.asarray(st["data"]).reshape(n, -1),
            "valid": np.ones(n, bool) if valid is None else np.asarray(valid, bool),
        }
    return out
