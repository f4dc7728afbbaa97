"""Any Lab Streaming Layer stream as a device (pylsl, optional extra ``lsl``).

The stream is found by name on the local network, opened with LSL's clock synchronisation and
de-jittering, so its sample times are on the recording host's LSL clock (``local_clock``,
monotonic) whatever machine sent them: ``time_correction`` is applied by the library.

The stream's LSL type decides where it goes in the recording:

| LSL type | channels | topic | kind |
| --- | --- | --- | --- |
| EMG | any | /emg/raw | emg (channel labels from the stream, else the protocol's muscles) |
| Joints, Robot | 9 | /robot/joints | joints |
| Pose, Mocap, EMTracker | 8 (x y z qw qx qy qz error) | /aurora/<stream name> | pose |
| Digital | any | /emg/digital | digital (the EMG system's digital input, 0/1) |
| Trigger | 1 | /robot/trigger | trigger (irregular: one sample per edge, the level after it) |
| anything else | any | /lsl/<stream name> | emg (generic float32 channels) |

Each channel's ``<unit>`` is read from the stream's description, as the XDF importer reads it:
EMG stated in V, mV or µV is scaled to V, and EMG in another unit or none is refused with one
line (``pipeline.core.units``); a /lsl/ topic keeps the units the stream states, and a joints, pose
or trigger stream must state the recording's units or none.

Only regular-rate numeric streams can be recorded live. ``pipeline.importers.xdf`` routes the
streams of a LabRecorder file with the same ``route``, so a live recording and an import of the
same session agree; it also takes the irregular Trigger and string-marker streams.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from pipeline.acquisition.cutter import BlockCutter
from pipeline.acquisition.device import (
    Block,
    Device,
    DeviceConfigError,
    DeviceConnectionError,
    DeviceInfo,
    DeviceRuntimeError,
    StreamInfo,
    import_driver,
    monotonic,
)
from pipeline.core.units import not_volts, volt_factors
from pipeline.recording.schema import (
    JOINT_CHANNELS,
    JOINT_UNITS,
    POSE_CHANNELS,
    POSE_UNITS,
    TRIGGER_CHANNELS,
    TRIGGER_UNITS,
)

CHECK_FIND = ("the sending program is running", "stream name", "same network", "firewall")


def _channel_fields(info, key: str) -> list[str]:
    """The ``key`` (label, unit) of every channel of the stream's XML description, in order."""
    out = []
    ch = info.desc().child("channels").child("channel")
    while not ch.empty():
        out.append(ch.child_value(key).strip())
        ch = ch.next_sibling()
    return out


def _labels(info) -> list[str]:
    """Channel labels from the stream's XML description (empty if it has none)."""
    out = _channel_fields(info, "label")
    return out if len(out) == info.channel_count() and all(out) else []


def stated_units(info) -> list[str]:
    """(n,) each channel's ``<unit>`` as the stream states it ("" where it states none)."""
    out = _channel_fields(info, "unit")
    return out if len(out) == info.channel_count() else [""] * info.channel_count()


def stream_units(name: str, topic: str, kind: str, chans, want, stated) -> tuple[tuple, np.ndarray]:
    """(units recorded, (n,) factor per channel) of a stream routed to ``topic``.

    EMG (/emg/raw) is scaled to V from V, mV or µV; another unit, or none, is a
    DeviceConfigError naming the channel. A /lsl/ topic keeps the units the stream states;
    a fixed-unit topic (joints, pose, trigger) must state its units or none.
    """
    if kind == "emg" and topic == "/emg/raw":
        bad = not_volts(stated)
        if bad:
            j = bad[0]
            raise DeviceConfigError(
                name,
                f"EMG channel {chans[j]!r}: unit {stated[j] or 'not given'!r} is not V, mV or "
                "µV, so its values cannot be recorded in V",
                ("the sending program's channel <unit>",),
            )
        return tuple(want), volt_factors(stated)
    if topic.startswith("/lsl/"):
        return tuple(stated), np.ones(len(stated))
    wrong = [j for j, (u, w) in enumerate(zip(stated, want, strict=True)) if u and u != w]
    if wrong:
        j = wrong[0]
        raise DeviceConfigError(
            name,
            f"channel {chans[j]!r}: unit {stated[j]!r}, {topic} is recorded in {want[j]}",
            ("the sending program's channel <unit>",),
        )
    return tuple(want), np.ones(len(stated))


def route(stream_type: str, stream_name: str, n: int, labels: Sequence[str], muscles=()):
    """(device name, StreamInfo fields without rate) for an LSL stream (see the module table)."""
    t = stream_type.strip().lower()
    safe = "".join(c if c.isalnum() or c in "-_" else "-" for c in stream_name) or "stream"
    if t == "emg":
        chans = tuple(labels) or (tuple(muscles) if len(muscles) == n else ())
        chans = chans or tuple(f"ch{i + 1}" for i in range(n))
        return "emg", ("/emg/raw", "emg", chans, ("V",) * n)
    if t in ("joints", "robot") and n == len(JOINT_CHANNELS):
        return "robot", ("/robot/joints", "joints", JOINT_CHANNELS, JOINT_UNITS)
    if t in ("pose", "mocap", "emtracker") and n == len(POSE_CHANNELS):
        return "aurora", (f"/aurora/{safe}", "pose", POSE_CHANNELS, POSE_UNITS)
    if t == "digital":
        chans = tuple(labels) or tuple(f"ch{i + 1}" for i in range(n))
        return "emg", ("/emg/digital", "digital", chans, ("1",) * n)
    if t == "trigger" and n == len(TRIGGER_CHANNELS):
        return "robot", ("/robot/trigger", "trigger", TRIGGER_CHANNELS, TRIGGER_UNITS)
    chans = tuple(labels) or tuple(f"ch{i + 1}" for i in range(n))
    return f"lsl-{safe}", (f"/lsl/{safe}", "emg", chans, ("",) * n)


class LslDevice(Device):
    """An LSL inlet on the stream named ``stream_name``.

    muscles: the protocol's muscle names, used for an EMG stream without channel labels.
    resolve_timeout_s: how long to look for the stream on the network.
    """

    def __init__(
        self,
        stream_name: str,
        *,
        muscles: Sequence[str] = (),
        resolve_timeout_s: float = 5.0,
        block_s: float = 0.1,
    ):
        super().__init__()
        self.stream_name = stream_name
        self.name = f"lsl:{stream_name}"
        self.muscles = tuple(muscles)
        self.resolve_timeout_s = float(resolve_timeout_s)
        self.block_s = float(block_s)
        self._lsl = None
        self._inlet = None
        self._cutter: BlockCutter | None = None
        self._index = 0
        self._scale = np.ones(0)

    def _open(self) -> DeviceInfo:
        lsl = import_driver("pylsl", self.name, "lsl", "Lab Streaming Layer (pylsl)")
        self._lsl = lsl
        found = lsl.resolve_byprop("name", self.stream_name, 1, self.resolve_timeout_s)
        if not found:
            raise DeviceConnectionError(
                self.name,
                f"no LSL stream named {self.stream_name!r} within {self.resolve_timeout_s:g} s",
                CHECK_FIND,
            )
        flags = lsl.proc_clocksync | lsl.proc_dejitter
        inlet = lsl.StreamInlet(found[0], max_buflen=60, processing_flags=flags)
        try:
            info = inlet.info(self.resolve_timeout_s)
        except Exception as exc:  # pylsl's TimeoutError / LostError
            inlet.close_stream()
            raise DeviceConnectionError(
                self.name, f"stream found but not answering ({exc})", CHECK_FIND
            ) from None
        rate = float(info.nominal_srate())
        n = int(info.channel_count())
        if rate <= 0:
            raise DeviceConfigError(
                self.name, "irregular-rate stream (markers) cannot be recorded", ("stream type",)
            )
        if info.channel_format() == lsl.cf_string:
            raise DeviceConfigError(self.name, "string stream cannot be recorded")
        name, (topic, kind, chans, want) = route(
            info.type(), self.stream_name, n, _labels(info), self.muscles
        )
        try:
            units, self._scale = stream_units(
                self.name, topic, kind, chans, want, stated_units(info)
            )
        except DeviceConfigError:
            inlet.close_stream()
            raise
        self.name = name
        self._inlet = inlet
        self._rate, self._kind, self._topic, self._n = rate, kind, topic, n
        return DeviceInfo(
            name=name,
            model=f"LSL {info.type() or 'stream'} '{self.stream_name}'",
            serial=info.source_id() or info.uid(),
            nominal_rate_hz=rate,
            streams=(StreamInfo(topic, kind, chans, units, rate),),
            extra={
                "hostname": info.hostname(),
                "lsl_version": int(info.version()),
                "clock": "LSL local_clock of the recording host (clock-corrected, de-jittered)",
            },
        )

    def _start(self) -> None:
        k = max(1, round(self.block_s * self._rate))
        dtype = np.float32 if self._kind == "emg" else np.float64
        self._cutter = BlockCutter(self._topic, self._n, self._rate, k, dtype)
        self._index = 0
        try:
            self._inlet.open_stream(self.resolve_timeout_s)
        except Exception as exc:
            raise DeviceConnectionError(
                self.name, f"cannot open the stream ({exc})", CHECK_FIND
            ) from None

    def read(self, timeout_s: float) -> list[Block]:
        try:
            samples, stamps = self._inlet.pull_chunk(timeout=timeout_s, max_samples=4096)
        except Exception as exc:  # pylsl.LostError: the sender went away
            raise DeviceRuntimeError(
                self.name, f"stream lost ({exc})", ("the sending program", "network")
            ) from None
        if not stamps:
            return []
        values = np.asarray(samples, dtype=np.float64).reshape(len(stamps), self._n)
        values = values * self._scale[None, :]  # to the recorded units (EMG in V)
        counters = self._index + np.arange(len(stamps))
        self._index += len(stamps)
        return self._cutter.add(counters, np.asarray(stamps), values, monotonic())

    def drain(self) -> list[Block]:
        return self._cutter.flush(monotonic()) if self._cutter else []

    def _stop(self) -> None:
        try:
            self._inlet.close_stream()
        except Exception:
            pass

    def _close(self) -> None:
        self._inlet = None
