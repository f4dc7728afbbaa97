"""The one interface every acquisition device implements (hardware, simulated or replayed).

A device's life: ``open()`` connects and returns its ``DeviceInfo`` (model, serial, streams);
``start()`` begins sampling; ``read(timeout_s)`` returns the blocks that arrived since the last
call (possibly none); ``drain()`` hands over a last partial block; ``stop()`` ends sampling; ``close()`` releases the port or driver. A device
is a context manager (``with dev:`` opens and closes it). ``finished`` turns True when a finite
source (simulation, replay, file) has delivered everything.

Every ``Block`` carries the device's own sample times (its clock or sample counter, s) and the
host's monotonic receive time; the recorder keeps both (device time in the message, host time as
the MCAP log time). Expected faults raise ``DeviceError`` subclasses whose message names the
device and what to check; the CLI prints them without a traceback.
"""

from __future__ import annotations

import importlib
import time
from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from pipeline.core.errors import ExocompatError


class DeviceError(ExocompatError):
    """A device cannot be used. ``device`` names it, ``check`` lists what the user should check.

    The message reads ``device 'aurora': cannot open /dev/ttyUSB0 (check: port, cable)``.
    """

    exit_code = 2

    def __init__(self, device: str, reason: str, check: Sequence[str] = ()):
        self.device = device
        self.reason = reason
        self.check = tuple(check)
        hint = f" (check: {', '.join(self.check)})" if self.check else ""
        super().__init__(f"device {device!r}: {reason}{hint}")


class DriverMissingError(DeviceError):
    """The optional package (or vendor SDK) a device adapter needs is not installed."""


class DeviceConnectionError(DeviceError):
    """The device did not answer: port, cable, power, network address."""


class DeviceConfigError(DeviceError):
    """The device answered but its configuration does not fit the protocol (tools, channels)."""


class DeviceRuntimeError(DeviceError):
    """The device failed while sampling (link lost, driver error)."""

    exit_code = 1


@dataclass(frozen=True)
class StreamInfo:
    """One recording topic a device produces.

    kind: "joints", "trigger", "pose", "emg" or "digital" (the recording format's kinds).
    channels, units: column names and unit strings in column order.
    nominal_rate_hz: the stream's nominal sample rate; None for event streams (trigger).
    """

    topic: str
    kind: str
    channels: tuple[str, ...]
    units: tuple[str, ...]
    nominal_rate_hz: float | None


@dataclass(frozen=True)
class DeviceInfo:
    """What a device says about itself once open.

    name: the key of the ``devices`` metadata record ("robot", "aurora", "emg", ...).
    extra: further JSON-serialisable facts kept in the description (port, firmware, clock).
    """

    name: str
    model: str
    serial: str
    nominal_rate_hz: float
    streams: tuple[StreamInfo, ...]
    channels: tuple[str, ...] = ()
    units: tuple[str, ...] = ()
    extra: Mapping[str, object] = field(default_factory=dict)

    def record(self) -> dict:
        """The description stored in the recording's ``devices`` metadata record."""
        channels, units = self.channels, self.units
        if not channels:
            channels = tuple(c for s in self.streams for c in s.channels)
            units = tuple(u for s in self.streams for u in s.units)
        return {
            **dict(self.extra),
            "model": self.model,
            "serial": self.serial,
            "nominal_rate_hz": float(self.nominal_rate_hz),
            "channels": list(channels),
            "units": list(units),
            "topics": [s.topic for s in self.streams],
        }


@dataclass(frozen=True)
class Block:
    """Consecutive samples of one topic as the device delivered them.

    time_s: (k,) float64 device time of each sample (s, the device's clock or counter / rate).
    data: (k, c) values in the stream's channel order (float32 for emg, float64 otherwise).
    valid: (k,) bool, False where the device flagged a sample missing; None when all are valid.
    host_time_s: host monotonic time (s, ``time.monotonic``) when the block was received.
    sequence: the device's own block number on this topic (0, 1, ...; events: event number),
        or None to let the recorder number blocks consecutively. A jump records lost blocks.
    """

    topic: str
    time_s: np.ndarray
    data: np.ndarray
    valid: np.ndarray | None
    host_time_s: float
    sequence: int | None = None

    @property
    def n_samples(self) -> int:
        return int(self.time_s.shape[0])


class Device(ABC):
    """Base class of all devices; see the module docstring for the life cycle.

    Subclasses implement ``_open``, ``_start``, ``read``, ``_stop`` and ``_close``; the public
    methods keep the state machine (closed -> open -> started -> open -> closed) consistent and
    idempotent, so a recorder can always call ``stop()`` and ``close()`` in ``finally`` blocks.
    """

    #: Key of the device in the ``devices`` metadata, also used in error messages.
    name: str = "device"

    def __init__(self) -> None:
        self._info: DeviceInfo | None = None
        self._started = False

    # -- life cycle --------------------------------------------------------------------------

    def open(self) -> DeviceInfo:
        if self._info is None:
            self._info = self._open()
        return self._info

    @property
    def info(self) -> DeviceInfo:
        if self._info is None:
            raise DeviceError(self.name, "used before open()")
        return self._info

    def start(self) -> None:
        self.open()
        if not self._started:
            self._start()
            self._started = True

    def stop(self) -> None:
        if self._started:
            self._started = False
            self._stop()

    def close(self) -> None:
        self.stop()
        if self._info is not None:
            self._info = None
            self._close()

    def __enter__(self) -> Device:
        self.open()
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()

    @property
    def finished(self) -> bool:
        """True once a finite source has delivered all its data (live devices: never)."""
        return False

    @property
    def device_dropped(self) -> int:
        """Blocks the device itself lost (overflowed buffer) that carry no sequence jump."""
        return 0

    # -- to implement ------------------------------------------------------------------------

    @abstractmethod
    def _open(self) -> DeviceInfo: ...

    def _start(self) -> None:  # noqa: B027 (optional hook)
        pass

    @abstractmethod
    def read(self, timeout_s: float) -> list[Block]:
        """Blocks received since the last call; waits at most ``timeout_s`` for the first."""

    def drain(self) -> list[Block]:
        """Partial blocks still held when sampling ends (called once, before ``stop``)."""
        return []

    def _stop(self) -> None:  # noqa: B027 (optional hook)
        pass

    def _close(self) -> None:  # noqa: B027 (optional hook)
        pass


def import_driver(module: str, device: str, extra: str, what: str) -> ModuleType:
    """Import an optional driver package, or raise DriverMissingError saying how to install it.

    module: the import name ("pylsl"); extra: the exocompat extra that provides it ("lsl");
    what: a short description for the message ("Lab Streaming Layer (pylsl)").
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise DriverMissingError(
            device,
            f"{what} is not installed ({exc})",
            check=(f"pip install 'exocompat[{extra}]'", "driver"),
        ) from None


def monotonic() -> float:
    """Host receive time (s): the monotonic clock, immune to wall-clock changes."""
    return time.monotonic()
