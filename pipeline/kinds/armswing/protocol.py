"""Schema of an arm-swing induction protocol (``kind = "armswing-induction"``) and trial names.

``pipeline.kinds.load_protocol`` builds ``ArmswingProtocol`` from the TOML with the generic
builder (every field required, ``file:key: rule`` errors) and then calls ``check_rules``.

Trial files: ``STUDY/sub-01/sub-01_cond-inplane_task-swing-0p67hz.mcap`` (condition, then the
motor frequency with ``p`` for the decimal point, two decimals).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from pipeline.config.keys import about
from pipeline.config.schema import (
    MAX_COUNT,
    MAX_RATE_HZ,
    ProtocolFile,
    build,
    load_file,
    resolve_path,
)
from pipeline.config.schema import fail as _fail
from pipeline.core.resources import package_folder

KNOWN_CONDITIONS = ("inplane", "outofplane")
_TASK_RE = re.compile(r"^swing-(?P<int>[0-9]+)p(?P<frac>[0-9]{2})hz$")
_NAME_RE = re.compile(
    r"^(?P<subject>sub-[A-Za-z0-9]+)_cond-(?P<condition>[a-z]+)_task-(?P<task>swing-[0-9]+p[0-9]{2}hz)"
    r"\.mcap$"
)


@dataclass(frozen=True)
class ImuDevice:
    """The IMUs (Bloom et al. IV-A: Xsens, 60 Hz), one on the arm and one on the motor shaft."""

    model: str = field(metadata=about("IMU model, in the recordings' device metadata"))
    rate_hz: float = field(metadata=about("nominal IMU rate", "Hz", 0, MAX_RATE_HZ, lo_open=True))
    arm_topic: str = field(metadata=about("recording topic of the arm IMU's pose stream"))
    motor_topic: str = field(metadata=about("recording topic of the motor IMU's pose stream"))
    arm_axis: tuple[float, float, float] = field(
        metadata=about("swing axis in the arm IMU's own frame (unit vector)")
    )
    motor_axis: tuple[float, float, float] = field(
        metadata=about("shaft axis in the motor IMU's own frame (unit vector)")
    )
    arm_sense: int = field(
        metadata=about("+1 / -1: sense of the arm IMU's angle against the arm's flexion", "", -1, 1)
    )


@dataclass(frozen=True)
class Devices:
    imu: ImuDevice = field(metadata=about("the two IMUs"))


@dataclass(frozen=True)
class Induction:
    """What the motor does in each trial (Bloom et al. IV-A)."""

    amplitude_deg: float = field(
        metadata=about("motor amplitude (half range)", "deg", 0, 90, lo_open=True)
    )
    frequencies_hz: tuple[float, ...] = field(
        metadata=about("motor frequencies, one trial each (two decimals)", "Hz", 0, 5, lo_open=True)
    )
    cycles: int = field(metadata=about("full motor cycles analysed per trial", "", 1, MAX_COUNT))
    conditions: tuple[str, ...] = field(metadata=about("arm conditions: inplane, outofplane"))


@dataclass(frozen=True)
class Arm:
    """The passive arm as a one-DOF pendulum about the shoulder axis."""

    mass_kg: float = field(metadata=about("mass of the arm", "kg", 0, lo_open=True))
    com_distance_m: float = field(
        metadata=about("centre of mass from the shoulder axis", "m", 0, lo_open=True)
    )
    inertia_kgm2: float = field(
        metadata=about("moment of inertia about the shoulder axis", "kg m^2", 0, lo_open=True)
    )
    source: str = field(metadata=about("where the values come from, in the report"))


@dataclass(frozen=True)
class Analysis:
    """Parameters of the analysis (docs/armswing.md)."""

    rest_window_s: tuple[float, float] = field(
        metadata=about("arm hanging still before the motor starts: the zero angle", "s", 0)
    )
    min_cycle_amplitude_fraction: float = field(
        metadata=about(
            "a motor cycle is full when its half range reaches this of the amplitude",
            "",
            0,
            1,
            lo_open=True,
        )
    )
    max_frequency_error: float = field(
        metadata=about(
            "measured vs nominal motor frequency (fraction) before a warning",
            "",
            0,
            1,
            lo_open=True,
        )
    )
    max_lag_s: float = field(
        metadata=about("cross-correlation lags searched, either way", "s", 0, lo_open=True)
    )
    derivative: Literal["butterworth", "savgol"] = field(
        metadata=about("angular acceleration by low-pass + differences or Savitzky-Golay")
    )
    lowpass_hz: float = field(metadata=about("Butterworth cut-off", "Hz", 0, lo_open=True))
    lowpass_order: int = field(
        metadata=about("Butterworth order (applied forward and backward)", "", 1, 8)
    )
    savgol_window: int = field(
        metadata=about("Savitzky-Golay window (odd), samples", "", 3, 10_001)
    )
    savgol_polyorder: int = field(metadata=about("Savitzky-Golay polynomial order", "", 2, 20))
    max_invalid_fraction: float = field(
        metadata=about("more IMU samples flagged invalid than this excludes a trial", "", 0, 1)
    )


@dataclass(frozen=True)
class ArmswingProtocol(ProtocolFile):
    """A validated arm-swing induction protocol. ``path`` and ``sha256`` name its file."""

    devices: Devices = field(metadata=about("the recording devices"))
    induction: Induction = field(metadata=about("the motor's induction"))
    arm: Arm = field(metadata=about("the passive arm"))
    analysis: Analysis = field(metadata=about("analysis parameters"))

    def trials(self, subject: str) -> list[SwingTrial]:
        """Every trial the protocol asks of one subject (bench arm), condition-major."""
        return [
            SwingTrial(subject, c, f)
            for c in self.induction.conditions
            for f in self.induction.frequencies_hz
        ]

    def required_topics(self, task: str) -> tuple[str, ...]:
        """The recording topics every trial needs: the two IMUs."""
        return (self.devices.imu.arm_topic, self.devices.imu.motor_topic)


SCHEMA = ArmswingProtocol


def task_label(frequency_hz: float) -> str:
    """``swing-0p67hz`` for 0.67 Hz (two decimals)."""
    return "swing-" + f"{frequency_hz:.2f}".replace(".", "p") + "hz"


def task_frequency(task: str) -> float | None:
    """The frequency (Hz) a task label names, or None when it is not a swing task."""
    m = _TASK_RE.match(task)
    return None if m is None else float(f"{m['int']}.{m['frac']}")


@dataclass(frozen=True, order=True)
class SwingTrial:
    """One trial: subject (bench arm), condition, motor frequency."""

    subject: str
    condition: str
    frequency_hz: float

    @property
    def task(self) -> str:
        return task_label(self.frequency_hz)

    @property
    def filename(self) -> str:
        return f"{self.subject}_cond-{self.condition}_task-{self.task}.mcap"

    def path(self, study_root: Path) -> Path:
        return Path(study_root) / self.subject / self.filename


def parse_filename(name: str) -> SwingTrial | None:
    """The trial a file name denotes, or None when it does not follow the naming scheme."""
    m = _NAME_RE.match(name)
    if m is None:
        return None
    return SwingTrial(m["subject"], m["condition"], task_frequency(m["task"]))


def check_rules(p: ArmswingProtocol, file: Path) -> None:
    """Cross-field rules; raise ``ProtocolError`` naming ``file:key``."""
    imu = p.devices.imu
    if imu.arm_sense not in (-1, 1):
        _fail(file, "devices.imu.arm_sense", f"must be 1 or -1, got {imu.arm_sense}")
    for key in ("arm_axis", "motor_axis"):
        norm = math.sqrt(sum(v * v for v in getattr(imu, key)))
        if abs(norm - 1.0) > 1e-6:
            _fail(file, f"devices.imu.{key}", f"must be a unit vector, got norm {norm:.6g}")
    for key in ("arm_topic", "motor_topic"):
        if not getattr(imu, key).startswith("/"):
            _fail(file, f"devices.imu.{key}", "must be a topic starting with '/'")
    if imu.arm_topic == imu.motor_topic:
        _fail(file, "devices.imu.motor_topic", "must differ from devices.imu.arm_topic")
    ind = p.induction
    if not ind.frequencies_hz:
        _fail(file, "induction.frequencies_hz", "must list at least one frequency")
    labels = [task_label(f) for f in ind.frequencies_hz]
    for i, f in enumerate(ind.frequencies_hz):
        if abs(round(f, 2) - f) > 1e-9:
            _fail(file, f"induction.frequencies_hz[{i}]", f"at most two decimals, got {f}")
        if labels.count(labels[i]) > 1:
            _fail(file, f"induction.frequencies_hz[{i}]", f"duplicate frequency {f}")
    if not ind.conditions:
        _fail(file, "induction.conditions", "must list at least one condition")
    for i, c in enumerate(ind.conditions):
        if c not in KNOWN_CONDITIONS:
            _fail(
                file, f"induction.conditions[{i}]", f"must be one of {KNOWN_CONDITIONS}, got {c!r}"
            )
    if len(set(ind.conditions)) != len(ind.conditions):
        _fail(file, "induction.conditions", "conditions must be distinct")
    arm = p.arm
    if arm.inertia_kgm2 < arm.mass_kg * arm.com_distance_m**2:
        _fail(
            file,
            "arm.inertia_kgm2",
            "must be >= mass_kg * com_distance_m^2 (parallel-axis theorem), got "
            f"{arm.inertia_kgm2} < {arm.mass_kg * arm.com_distance_m**2:.4g}",
        )
    a = p.analysis
    w = a.rest_window_s
    if w[0] >= w[1]:
        _fail(file, "analysis.rest_window_s", f"start must be before end, got [{w[0]}, {w[1]}]")
    nyq = imu.rate_hz / 2
    if a.lowpass_hz >= nyq:
        _fail(file, "analysis.lowpass_hz", f"must be below Nyquist ({nyq} Hz, devices.imu.rate_hz)")
    top = max(ind.frequencies_hz)
    if a.lowpass_hz <= top:
        _fail(file, "analysis.lowpass_hz", f"must be above the highest motor frequency ({top} Hz)")
    if a.savgol_window % 2 == 0:
        _fail(file, "analysis.savgol_window", f"must be odd, got {a.savgol_window}")
    if a.savgol_polyorder >= a.savgol_window:
        _fail(file, "analysis.savgol_polyorder", "must be below analysis.savgol_window")
    if a.max_lag_s >= 0.5 / top:
        _fail(
            file,
            "analysis.max_lag_s",
            f"must be below half the shortest period ({0.5 / top:.4g} s) to keep one peak",
        )


#: The protocol files shipped with the kind (package data).
PROTOCOLS_DIR = package_folder("pipeline.kinds.armswing", "protocols")


def build_protocol(file: Path, table: dict) -> ArmswingProtocol:
    """The arm-swing protocol from a parsed TOML document, rules checked."""
    protocol = build(file, table, SCHEMA)
    check_rules(protocol, file)
    return protocol


def load(name_or_path: str | Path, base: Path | None = None) -> ArmswingProtocol:
    """An arm-swing protocol by name (shipped in ``PROTOCOLS_DIR``) or path, read with this
    kind's schema (``pipeline.kinds.load_protocol`` reads any kind's)."""
    path = resolve_path(name_or_path, base, (PROTOCOLS_DIR,))
    return load_file(path, build_protocol, (PROTOCOLS_DIR,))
