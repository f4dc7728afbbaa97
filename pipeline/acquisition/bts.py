"""BTS FREEEMG through BTS's BioDAQ SDK (.NET, loaded with pythonnet; optional extra ``bts``).

The SDK's ``BTS.BioDAQ.Core`` namespace provides ``BioDAQ`` (the receiver: ``Attach``,
``UpdateStatusInfo``, ``SensorsView``, ``Sinks``, ``Trigger``, ``Arm``, ``Start``, ``Stop``,
``Reset``, ``Dispose``), ``QueueSink`` (a sink whose per-channel queues are read with
``QueueSize(ch)`` and ``ReadDataBufferByChannel(ch) -> (status, values)``), ``BioDAQExitStatus``
and ``TriggerSource``. The SDK ships with BTS's licence as DLLs (``bts.biodaq.core.dll`` and
its dependencies); point ``dll_dir`` (``--bts-sdk``) at the folder that holds them.

Channels: SDK channel i carries EMG probe i; ``channels`` maps the protocol's muscles to channel
indices (default: muscle j on channel j). The receiver's digital trigger input, to which the
robot's digital output is wired, is read as channel ``digital_channel`` (default: the one after
the last muscle) and stored as 0/1 on ``/emg/digital``. The device clock is the sample index:
sample n is at n / rate_hz (1 kHz). Values are multiplied by ``scale_to_v`` (1.0 if the SDK
returns volts; 1e-6 if it returns microvolts -- check your SDK version's manual).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Mapping, Sequence
from types import SimpleNamespace

import numpy as np

from pipeline.acquisition.cutter import BlockCutter
from pipeline.acquisition.device import (
    Block,
    Device,
    DeviceConfigError,
    DeviceConnectionError,
    DeviceInfo,
    DeviceRuntimeError,
    DriverMissingError,
    StreamInfo,
    import_driver,
    monotonic,
)

#: DLLs of the BioDAQ SDK that must be referenced (their dependencies load from the same folder).
SDK_DLLS = ("bts.biodaq.core.dll",)
CHECK_ATTACH = (
    "receiver USB cable and power",
    "FTDI driver",
    "BioDAQ SDK licence",
    "BTS EMG-Analyzer closed (one program at a time)",
)


def load_biodaq(dll_dir: str | os.PathLike | None) -> SimpleNamespace:
    """Load the SDK through pythonnet: BioDAQ, QueueSink, BioDAQExitStatus, TriggerSource."""
    clr = import_driver("clr", "emg", "bts", "pythonnet (the .NET bridge)")
    folder = os.fspath(dll_dir) if dll_dir else os.environ.get("BTS_BIODAQ_SDK", "")
    if folder:
        if folder not in sys.path:
            sys.path.append(folder)
        for dll in SDK_DLLS:
            path = os.path.join(folder, dll)
            if not os.path.isfile(path):
                raise DriverMissingError(
                    "emg", f"{path} not found", ("--bts-sdk folder", "BioDAQ SDK installation")
                )
    try:
        for dll in SDK_DLLS:
            clr.AddReference(os.path.join(folder, dll) if folder else dll[: -len(".dll")])
        import importlib

        core = importlib.import_module("BTS.BioDAQ.Core")
    except Exception as exc:  # pythonnet raises its own FileNotFoundException types
        raise DriverMissingError(
            "emg",
            f"cannot load the BioDAQ SDK ({exc})",
            ("--bts-sdk folder or BTS_BIODAQ_SDK", "BioDAQ SDK licence", ".NET runtime"),
        ) from None
    return SimpleNamespace(
        BioDAQ=core.BioDAQ,
        QueueSink=core.QueueSink,
        BioDAQExitStatus=core.BioDAQExitStatus,
        TriggerSource=core.TriggerSource,
    )


class FreeEmgDevice(Device):
    """BTS FREEEMG receiver: ``/emg/raw`` (muscles, V) and ``/emg/digital`` (trigger input).

    muscles: channel names in the protocol's order. channels: muscle -> SDK channel index.
    sdk: the loaded SDK namespace (tests pass a fake with the same names); None loads it
        from ``dll_dir`` with pythonnet.
    """

    name = "emg"

    def __init__(
        self,
        muscles: Sequence[str],
        *,
        channels: Mapping[str, int] | None = None,
        digital_channel: int | None = None,
        rate_hz: float,
        model: str,
        scale_to_v: float = 1.0,
        dll_dir: str | os.PathLike | None = None,
        sdk=None,
        block_s: float = 0.1,
        threshold: float = 0.5,
    ):
        super().__init__()
        self.muscles = tuple(muscles)
        self.channels = dict(channels) if channels else {m: i for i, m in enumerate(self.muscles)}
        missing = [m for m in self.muscles if m not in self.channels]
        if missing:
            raise DeviceConfigError(self.name, f"no channel for {', '.join(missing)}")
        used = list(self.channels[m] for m in self.muscles)
        self.digital_channel = max(used) + 1 if digital_channel is None else int(digital_channel)
        self.rate_hz = float(rate_hz)
        self.model = model
        self.scale_to_v = float(scale_to_v)
        self.dll_dir = dll_dir
        self.threshold = float(threshold)
        self.block_samples = max(1, round(block_s * self.rate_hz))
        self._sdk = sdk
        self._bio = None
        self._sink = None
        self._pending: dict[int, list[np.ndarray]] = {}
        self._index = 0  # sample index of the next sample (the device clock)

    @property
    def _read_order(self) -> list[int]:
        return [self.channels[m] for m in self.muscles] + [self.digital_channel]

    def _ok(self, status) -> bool:
        return status == self._sdk.BioDAQExitStatus.Success

    def _open(self) -> DeviceInfo:
        if self._sdk is None:
            self._sdk = load_biodaq(self.dll_dir)
        sdk = self._sdk
        bio = sdk.BioDAQ()
        status = bio.Attach()
        if not self._ok(status):
            raise DeviceConnectionError(self.name, f"BioDAQ Attach failed ({status})", CHECK_ATTACH)
        self._bio = bio
        try:
            bio.UpdateStatusInfo()
            views = list(bio.SensorsView.Values)
            off = [
                m
                for m in self.muscles
                if self.channels[m] >= len(views)
                or not bool(getattr(views[self.channels[m]], "Connected", False))
            ]
            if off:
                raise DeviceConfigError(
                    self.name,
                    f"probe(s) for {', '.join(off)} not connected "
                    f"({len(views)} probe(s) known to the receiver)",
                    ("probes switched on and paired", "probe batteries", "--bts-channels"),
                )
            sink = sdk.QueueSink()
            sink.Init()
            bio.Sinks.Add(sink)
            self._sink = sink
        except BaseException:
            self._close()
            raise
        serial = str(getattr(bio, "SerialNumber", "") or "unknown")
        return DeviceInfo(
            name=self.name,
            model=self.model,
            serial=serial,
            nominal_rate_hz=self.rate_hz,
            streams=(
                StreamInfo(
                    "/emg/raw", "emg", self.muscles, ("V",) * len(self.muscles), self.rate_hz
                ),
                StreamInfo("/emg/digital", "digital", ("trigger",), ("1",), self.rate_hz),
            ),
            channels=self.muscles,
            units=("V",) * len(self.muscles),
            extra={
                "sdk_channels": {m: self.channels[m] for m in self.muscles},
                "digital_channel": self.digital_channel,
                "clock": f"sample index / {self.rate_hz:g} Hz",
                "scale_to_v": self.scale_to_v,
            },
        )

    def _start(self) -> None:
        self._pending = {c: [] for c in self._read_order}
        self._index = 0
        self._emg = BlockCutter(
            "/emg/raw", len(self.muscles), self.rate_hz, self.block_samples, np.float32
        )
        self._dig = BlockCutter("/emg/digital", 1, self.rate_hz, self.block_samples)
        bio, sdk = self._bio, self._sdk
        bio.Trigger(sdk.TriggerSource.Software)
        for label, step in (("Arm", bio.Arm), ("Start", bio.Start)):
            status = step()
            if not self._ok(status):
                raise DeviceConnectionError(
                    self.name, f"BioDAQ {label} failed ({status})", CHECK_ATTACH
                )

    def read(self, timeout_s: float) -> list[Block]:
        deadline = monotonic() + timeout_s
        while True:
            got = self._pull()
            if got or monotonic() >= deadline:
                break
            time.sleep(min(0.005, max(0.0, deadline - monotonic())))
        return self._cut(monotonic())

    def _pull(self) -> bool:
        got = False
        try:
            for ch in self._read_order:
                if self._sink.QueueSize(int(ch)) <= 0:
                    continue
                status, values = self._sink.ReadDataBufferByChannel(int(ch))
                if values is None:
                    continue
                arr = np.fromiter(values, dtype=np.float64, count=len(values))
                if arr.size:
                    self._pending[ch].append(arr)
                    got = True
        except Exception as exc:  # .NET exceptions from the SDK
            raise DeviceRuntimeError(
                self.name, f"reading the BioDAQ queue failed: {exc}", ("receiver USB cable",)
            ) from None
        return got

    def _cut(self, host: float) -> list[Block]:
        """Emit the samples present on every channel (channels arrive in uneven chunks)."""
        have = {c: sum(a.size for a in parts) for c, parts in self._pending.items()}
        n = min(have.values())
        if n == 0:
            return []
        cols = []
        for c in self._read_order:
            joined = np.concatenate(self._pending[c])
            cols.append(joined[:n])
            self._pending[c] = [joined[n:]] if joined.size > n else []
        counters = self._index + np.arange(n)
        t = counters / self.rate_hz
        self._index += n
        emg = (np.column_stack(cols[:-1]) * self.scale_to_v).astype(np.float32)
        dig = (cols[-1] > self.threshold).astype(np.float64)[:, None]
        return self._emg.add(counters, t, emg, host) + self._dig.add(counters, t, dig, host)

    def drain(self) -> list[Block]:
        self._pull()
        host = monotonic()
        return self._cut(host) + self._emg.flush(host) + self._dig.flush(host)

    def _stop(self) -> None:
        try:
            self._bio.Stop()
        except Exception:
            pass  # stopping a receiver that went away: nothing left to save

    def _close(self) -> None:
        bio, self._bio = self._bio, None
        if bio is None:
            return
        for step in ("Stop", "Reset", "Dispose"):
            try:
                if step == "Reset":
                    bio.Sinks.Clear()
                getattr(bio, step)()
            except Exception:
                pass
