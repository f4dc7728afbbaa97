"""Turn ``--devices`` words into devices: sim, replay:FILE, ndi[:PORT], bts, lsl:NAME, udp:PORT.

Hardware adapters are imported only when their word is used, so a base install records from
``sim`` and ``replay`` without any driver package.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pipeline.acquisition.device import Device
from pipeline.config.layout import TrialId
from pipeline.core.errors import UsageError
from pipeline.kinds.shoulder.protocol import Protocol

WORDS = "sim | replay:FILE | ndi[:PORT] | bts | lsl:NAME | udp:[HOST:]PORT"


@dataclass
class Options:
    """Device options from the command line (see ``exocompat record --help``)."""

    speed: float = 1.0
    cohort: str | None = None
    seed: int = 1
    ndi_port: str | None = None
    ndi_tools: str | None = None
    bts_sdk: str | None = None
    bts_channels: str | None = None
    bts_digital_channel: int | None = None
    bts_scale: float = 1.0
    lsl_timeout: float = 5.0
    tags: dict[str, str] = field(default_factory=dict)  # extra trial metadata from sources


def build_devices(words: list[str], protocol: Protocol, trial: TrialId, opt: Options):
    """(devices, paced): paced is True when any device is simulated or replayed."""
    devices: list[Device] = []
    paced = False
    for word in words:
        head, _, rest = word.partition(":")
        if head == "sim" and not rest:
            from pipeline.kinds.shoulder.sim import DEFAULT_COHORT, sim_devices

            devs, tags = sim_devices(
                protocol, trial, cohort=opt.cohort or DEFAULT_COHORT, seed=opt.seed,
                speed=opt.speed,
            )  # fmt: skip
            devices += devs
            opt.tags.update(tags)
            paced = True
        elif head == "replay" and rest:
            from pipeline.kinds.shoulder.replay import replay_devices

            devs, ft = replay_devices(rest, speed=opt.speed)
            devices += devs
            opt.tags.update({k: v for k, v in ft.trial.items() if k in ("synthetic", "generator")})
            opt.tags["replayed_from"] = Path(rest).name
            paced = True
        elif head == "ndi":
            devices.append(_ndi(protocol, trial, rest or opt.ndi_port, opt))
        elif head == "bts" and not rest:
            devices.append(_bts(protocol, opt))
        elif head == "lsl" and rest:
            from pipeline.acquisition.lsl import LslDevice

            devices.append(
                LslDevice(rest, muscles=protocol.devices.emg.muscles, resolve_timeout_s=opt.lsl_timeout)
            )  # fmt: skip
        elif head == "udp" and rest:
            devices.append(_udp(protocol, rest))
        else:
            raise UsageError(f"--devices: {word!r} is not one of {WORDS}")
    return devices, paced


def _ndi(protocol: Protocol, trial: TrialId, port: str | None, opt: Options):
    from pipeline.acquisition.ndi import AuroraDevice, parse_tools

    a = protocol.devices.aurora
    sensors = (a.calibration_sensor,) if trial.task == "calib" else a.sensors
    try:
        tools = parse_tools(opt.ndi_tools) if opt.ndi_tools else None
    except ValueError as exc:
        raise UsageError(str(exc)) from None
    if tools is not None:
        sensors = tuple(s for s in sensors if s in tools) or sensors
    return AuroraDevice(port, sensors, tools=tools, rate_hz=a.rate_hz, model=a.model)


def _bts(protocol: Protocol, opt: Options):
    from pipeline.acquisition.bts import FreeEmgDevice

    e = protocol.devices.emg
    channels = None
    if opt.bts_channels:
        try:
            channels = {
                k.strip(): int(v, 0)
                for k, _, v in (p.partition("=") for p in opt.bts_channels.split(",") if p)
            }
        except ValueError:
            raise UsageError(f"--bts-channels {opt.bts_channels!r}: use MUSCLE=INDEX,...") from None
    return FreeEmgDevice(
        e.muscles,
        channels=channels,
        digital_channel=opt.bts_digital_channel,
        rate_hz=e.rate_hz,
        model=e.model,
        scale_to_v=opt.bts_scale,
        dll_dir=opt.bts_sdk,
    )


def _udp(protocol: Protocol, rest: str):
    from pipeline.acquisition.udp import RobotUdpDevice

    host, _, port = rest.rpartition(":")
    try:
        number = int(port)
    except ValueError:
        raise UsageError(f"--devices udp:{rest}: the port must be a number") from None
    if not 0 <= number < 65536:  # 0: any free port
        raise UsageError(f"--devices udp:{rest}: the port must be in 0-65535")
    r = protocol.devices.robot
    return RobotUdpDevice(number, host or "0.0.0.0", rate_hz=r.rate_hz, model=r.model)
