"""NDI Aurora electromagnetic tracker through scikit-surgerynditracker (optional extra ``ndi``).

The tracker is opened as ``tracker type = aurora`` on a serial port with quaternion output and a
smoothing buffer of 1 (raw frames: the pipeline does its own filtering). The Aurora has no
trigger I/O; its device clock is its frame counter: sample time = frame number / frame rate
(40 Hz in the reference study, protocol ``devices.aurora.rate_hz``). The tracker is polled
faster than it measures, so frames are de-duplicated by frame number; a frame number that is
skipped becomes a missing sample. A tool that is out of the field volume (or unplugged) comes
back as NaN and is recorded as a missing sample.

Each wired tool has a port handle; ``tools`` maps the protocol's sensor names to port handles
(``{"SC": 10, "UA": 11, "AM": 12}``). Without a map the tools' port handles, in ascending
order, are given the protocol's sensor names in order.

Units: NDI reports millimetres; the recording stores metres. The error value stays in mm (RMS).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence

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
from pipeline.recording.schema import POSE_CHANNELS, POSE_UNITS

CHECK_OPEN = ("serial port name", "USB cable", "System Control Unit powered", "dialout group")


def _default_factory(config: dict):
    mod = import_driver(
        "sksurgerynditracker.nditracker", "aurora", "ndi", "scikit-surgerynditracker"
    )
    return mod.NDITracker(config)


class AuroraDevice(Device):
    """An NDI Aurora as a device with one pose topic per sensor (``/aurora/<sensor>``).

    serial_port: e.g. "/dev/ttyUSB0" or "COM3" (None: let the library probe the ports).
    sensors: the sensor names to record (the protocol's, or its calibration sensor).
    tools: sensor name -> port handle (int); None assigns handles in ascending order.
    tracker_factory: builds the tracker from the configuration dict (tests pass a fake;
        the default imports scikit-surgerynditracker's ``NDITracker``).
    tracker_type: "aurora" for hardware, "dummy" for the library's test tracker (which has no
        tracking state: start/stop are not sent to it).
    extra_config: more configuration keys (e.g. "romfiles" for the dummy tracker).
    """

    name = "aurora"

    def __init__(
        self,
        serial_port: str | None,
        sensors: Sequence[str],
        *,
        tools: Mapping[str, int] | None = None,
        rate_hz: float,
        model: str,
        serial: str = "unknown",
        block_s: float = 0.1,
        tracker_factory: Callable[[dict], object] | None = None,
        tracker_type: str = "aurora",
        extra_config: Mapping[str, object] | None = None,
    ):
        super().__init__()
        self.serial_port = serial_port
        self.sensors = tuple(sensors)
        self.tools = dict(tools) if tools else None
        self.rate_hz = float(rate_hz)
        self.model, self.serial = model, serial
        self.block_samples = max(1, round(block_s * self.rate_hz))
        self._factory = tracker_factory or _default_factory
        self.tracker_type = tracker_type
        self.extra_config = dict(extra_config or {})
        self._tracker = None
        self._handles: dict[object, str] = {}  # port handle -> sensor
        self._cutters: dict[str, BlockCutter] = {}
        self.out_of_volume = 0  # samples reported missing by the tracker

    def config(self) -> dict:
        """The scikit-surgerynditracker configuration used to open the tracker."""
        cfg = {
            **self.extra_config,
            "tracker type": self.tracker_type,
            "use quaternions": True,
            "smoothing buffer": 1,
        }
        if self.serial_port is not None:
            cfg["serial port"] = self.serial_port
        return cfg

    def _open(self) -> DeviceInfo:
        where = self.serial_port or "auto-probed serial port"
        try:
            tracker = self._factory(self.config())
        except (OSError, ValueError, KeyError) as exc:
            first = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
            raise DeviceConnectionError(
                self.name, f"cannot open the tracker on {where}: {first}", CHECK_OPEN
            ) from None
        self._tracker = tracker
        try:
            handles, descriptions = tracker.get_tool_descriptions()
            self._handles = self._map_tools(list(handles))
        except BaseException:
            self._close()
            raise
        firmware = getattr(tracker, "_get_firmware_version", lambda: "")()
        return DeviceInfo(
            name=self.name,
            model=self.model,
            serial=self.serial,
            nominal_rate_hz=self.rate_hz,
            streams=tuple(
                StreamInfo(f"/aurora/{s}", "pose", POSE_CHANNELS, POSE_UNITS, self.rate_hz)
                for s in self.sensors
            ),
            channels=self.sensors,
            units=("m; quaternion; mm",) * len(self.sensors),
            extra={
                "serial_port": where,
                "firmware": str(firmware).strip(),
                "port_handles": {s: _jsonable(h) for h, s in self._handles.items()},
                "clock": f"frame number / {self.rate_hz:g} Hz",
            },
        )

    def _map_tools(self, handles: list) -> dict[object, str]:
        if self.tools is None:
            if len(handles) < len(self.sensors):
                raise DeviceConfigError(
                    self.name,
                    f"{len(handles)} tool(s) found ({', '.join(map(str, handles)) or 'none'}), "
                    f"{len(self.sensors)} sensors needed ({', '.join(self.sensors)})",
                    ("sensor cables plugged into the System Control Unit", "--ndi-tools"),
                )
            ordered = sorted(handles, key=lambda h: (h is None, str(h) if h is None else h))
            return dict(zip(ordered[: len(self.sensors)], self.sensors, strict=True))
        missing = [s for s in self.sensors if s not in self.tools]
        if missing:
            raise DeviceConfigError(
                self.name, f"no port handle given for {', '.join(missing)}", ("--ndi-tools",)
            )
        absent = [f"{s}={self.tools[s]}" for s in self.sensors if self.tools[s] not in handles]
        if absent:
            raise DeviceConfigError(
                self.name,
                f"port handle(s) {', '.join(absent)} not among the tools found "
                f"({', '.join(map(str, handles)) or 'none'})",
                ("sensor cables", "--ndi-tools"),
            )
        return {self.tools[s]: s for s in self.sensors}

    def _start(self) -> None:
        self._last_frame: dict[str, int] = {}
        self._cutters = {
            s: BlockCutter(f"/aurora/{s}", len(POSE_CHANNELS), self.rate_hz, self.block_samples)
            for s in self.sensors
        }
        if self.tracker_type == "dummy":
            return
        try:
            self._tracker.start_tracking()
        except (OSError, ValueError) as exc:
            raise DeviceConnectionError(
                self.name, f"cannot start tracking: {exc}", CHECK_OPEN
            ) from None

    def read(self, timeout_s: float) -> list[Block]:
        try:
            handles, _, frames, tracking, quality = self._tracker.get_frame()
        except (OSError, ValueError) as exc:
            raise DeviceRuntimeError(
                self.name, f"reading a frame failed: {exc}", ("USB cable", "power")
            ) from None
        host = monotonic()
        out: list[Block] = []
        for h, frame, pose, q in zip(handles, frames, tracking, quality, strict=True):
            sensor = self._handles.get(h)
            f = int(frame)
            if sensor is None or f <= self._last_frame.get(sensor, f - 1):
                continue  # not ours, or a frame already seen (polled faster than measured)
            self._last_frame[sensor] = f
            row, ok = pose_row(pose, q)
            self.out_of_volume += int(not ok)
            out += self._cutters[sensor].add([f], [f / self.rate_hz], row[None, :], host, [ok])
        # A frame takes 1/rate to measure: polling at twice the rate sees every frame.
        if not out:
            time.sleep(min(timeout_s, 0.5 / self.rate_hz))
        return out

    def drain(self) -> list[Block]:
        host = monotonic()
        return [b for c in self._cutters.values() for b in c.flush(host)]

    def _stop(self) -> None:
        if self.tracker_type == "dummy":
            return
        try:
            self._tracker.stop_tracking()
        except (OSError, ValueError):
            pass  # the link is gone; closing below reports nothing more useful

    def _close(self) -> None:
        tracker, self._tracker = self._tracker, None
        if tracker is not None:
            try:
                tracker.close()
            except (OSError, ValueError):
                pass


def pose_row(pose, quality) -> tuple[np.ndarray, bool]:
    """One recording row (x, y, z m; qw, qx, qy, qz; error mm) from a quaternion-mode pose.

    pose: (1, 7) or (7,) as scikit-surgerynditracker returns with ``use quaternions``:
    qw, qx, qy, qz, x, y, z (mm). Returns the row and False when the tool was missing (NaN).
    """
    p = np.asarray(pose, dtype=np.float64).reshape(-1)
    row = np.empty(len(POSE_CHANNELS))
    row[0:3] = p[4:7] / 1000.0  # mm -> m
    row[3:7] = p[0:4]
    row[7] = float(quality) if quality is not None else np.nan
    ok = bool(np.all(np.isfinite(row[:7])))
    if not ok:
        row[:] = np.nan
    return row, ok


def _jsonable(handle):
    return handle if isinstance(handle, int | str) or handle is None else str(handle)


def parse_tools(text: str) -> dict[str, int]:
    """``"SC=10,UA=11,AM=0x0C"`` -> {"SC": 10, "UA": 11, "AM": 12} (port handles, int)."""
    out = {}
    for part in filter(None, (p.strip() for p in text.split(","))):
        name, sep, value = part.partition("=")
        if not sep or not name:
            raise ValueError(f"--ndi-tools: {part!r} is not SENSOR=HANDLE")
        out[name.strip()] = int(value.strip(), 0)
    return out
