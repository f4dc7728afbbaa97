"""The shoulder-compatibility protocol: its schema (frozen dataclasses) and cross-field rules.

The dataclasses below are the schema of ``pipeline/kinds/shoulder/protocols/nesm-gamma.toml``; ``build_reference`` builds
it from a parsed document with the generic machinery (``pipeline.config.schema``: unknown,
missing, mistyped or out-of-range keys name ``file:key`` and the rule), then checks the
cross-field rules (analysed repetitions <= repetitions, a band edge below Nyquist, ...).
``pipeline.kinds.load_protocol`` picks the kind's schema from ``[protocol] kind``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from pipeline.config.keys import about
from pipeline.config.schema import (
    MAX_COUNT,
    MAX_CYCLE_POINTS,
    MAX_RATE_HZ,
    ProtocolFile,
    build_table,
    load_file,
    resolve_path,
)
from pipeline.config.schema import fail as fail_at
from pipeline.core.errors import ProtocolError
from pipeline.core.resources import package_folder
from pipeline.stages.emg_mvc import ContractionSettings
from pipeline.stages.emg_qc import EmgQcSettings
from pipeline.stages.emg_settings import EmgSettings, EmgSettingsError, check_settings

#: The kind this schema belongs to (``[protocol] kind``).
KIND_NAME = "shoulder-compatibility"
#: The protocol files shipped with the kind (package data).
PROTOCOLS_DIR = package_folder("pipeline.kinds.shoulder", "protocols")
#: The cohort specs of the synthetic generator shipped with the kind (package data).
COHORTS_DIR = package_folder("pipeline.kinds.shoulder", "cohorts")

KNOWN_TASKS = ("abd-frontal", "flex-sagittal", "flex-horizontal")
KNOWN_CONDITIONS = ("baseline", "unlocked", "locked")
#: The condition pairs compared pairwise (the waveform statistics, Pan et al. 2023 III-E), in
#: table order: comparison ``first-second``.
CONDITION_PAIRS = (("unlocked", "locked"), ("baseline", "unlocked"), ("baseline", "locked"))


@dataclass(frozen=True)
class RobotDevice:
    """The exoskeleton's encoders (Pan et al. 2023 III-B)."""

    model: str = field(metadata=about("device model, in the Methods text"))
    rate_hz: float = field(
        metadata=about("nominal encoder rate", "Hz", 0, MAX_RATE_HZ, lo_open=True)
    )
    model_file: str = field(
        metadata=about("DH model of the robot (path relative to the protocol file)")
    )
    joints: tuple[str, ...] = field(metadata=about("encoder channels, in stream order"))
    units: tuple[str, ...] = field(metadata=about("unit of each joint channel (rad or m)"))
    joints_topic: str = field(metadata=about("recording topic of the encoder stream"))
    trigger_topic: str = field(
        metadata=about("recording topic of the robot's trigger events (wired sync)")
    )
    sync_joints: tuple[str, ...] = field(
        metadata=about("joints whose speed shows the abrupt sync movement")
    )
    limb_angle_joints: tuple[str, str, str, str, str] = field(
        metadata=about("channels of theta_1, theta_2, theta_p2, theta_p3, theta_p4 (eq. 12)")
    )
    passive_joints: tuple[str, str, str, str] = field(
        metadata=about("channels of the passive chain, in the DH model's order (robot CoR, eq. 5)")
    )


@dataclass(frozen=True)
class TrackerDevice:
    """The NDI Aurora electromagnetic tracker (Pan et al. 2023 III-B, III-C-1)."""

    model: str = field(metadata=about("device model, in the Methods text"))
    rate_hz: float = field(
        metadata=about("nominal tracker rate", "Hz", 0, MAX_RATE_HZ, lo_open=True)
    )
    sensors: tuple[str, ...] = field(metadata=about("sensors worn in the task trials"))
    calibration_sensor: str = field(
        metadata=about("sensor at the end B of the calibration link (calib trial)")
    )
    trunk_sensor: str = field(metadata=about("sensor on the sternum: P_Trk"))
    arm_sensor: str = field(metadata=about("sensor on the upper arm: limb angle and sync event"))
    acromion_sensor: str = field(metadata=about("sensor on the acromion: frame of P_GH"))
    topic_prefix: str = field(metadata=about("sensor NAME streams on topic_prefix + NAME"))

    def topic(self, sensor: str) -> str:
        """The recording topic of one sensor's pose stream."""
        return self.topic_prefix + sensor


@dataclass(frozen=True)
class EmgDevice:
    """The BTS FREEEMG surface EMG (Pan et al. 2023 III-B)."""

    model: str = field(metadata=about("device model, in the Methods text"))
    rate_hz: float = field(metadata=about("nominal EMG rate", "Hz", 0, MAX_RATE_HZ, lo_open=True))
    muscles: tuple[str, ...] = field(metadata=about("EMG channels, one MVC trial each"))
    adc_limit_v: float = field(
        metadata=about("input range of the amplifier (saturation level)", "V", 0, lo_open=True)
    )
    raw_topic: str = field(metadata=about("recording topic of the raw EMG"))
    digital_topic: str = field(
        metadata=about("recording topic of the receiver's digital input (wired sync)")
    )


@dataclass(frozen=True)
class Devices:
    robot: RobotDevice = field(metadata=about("robot encoders"))
    aurora: TrackerDevice = field(metadata=about("electromagnetic tracker"))
    emg: EmgDevice = field(metadata=about("surface EMG"))


@dataclass(frozen=True)
class Movement:
    """Task trials (Pan et al. 2023 III-D): repetitions, pace, windows, segmentation."""

    repetitions: int = field(
        metadata=about("back-and-forth repetitions per trial", "", 1, MAX_COUNT)
    )
    analysed_repetitions: int = field(
        metadata=about("the last this many repetitions are analysed (III-E-2)", "", 1, MAX_COUNT)
    )
    metronome_bpm: float = field(metadata=about("metronome pace", "1/min", 0, lo_open=True))
    beats_per_repetition: int = field(metadata=about("metronome beats per repetition", "", 1, 100))
    zero_pose_window_s: tuple[float, float] = field(
        metadata=about("zero-pose hold, from the stream's first sample", "s", 0)
    )
    zero_pose_max_angle_dev_deg: float = field(
        metadata=about(
            "zero-pose samples further from the medoid are outliers", "deg", 0, lo_open=True
        )
    )
    sync_event_window_s: tuple[float, float] = field(
        metadata=about("window holding the abrupt sync movement; repetitions come after", "s", 0)
    )
    cycle_boundary: Literal["zero-pose", "min", "max"] = field(
        metadata=about("limb-angle turning point at which cycles start and end")
    )
    prominence_fraction: float = field(
        metadata=about(
            "a repetition's peak rises at least this fraction of the angle's range",
            "",
            0,
            1,
            lo_open=True,
            hi_open=True,
        )
    )
    cycle_points: int = field(
        metadata=about("points of a time-normalised cycle (0..100 %)", "", 2, MAX_CYCLE_POINTS)
    )

    @property
    def repetition_s(self) -> float:
        """Nominal duration of one back-and-forth repetition, s."""
        return self.beats_per_repetition * 60.0 / self.metronome_bpm


@dataclass(frozen=True)
class Mvc:
    """MVC trials (Pan et al. 2023 III-C-2) and the contraction detector's parameters."""

    contractions: int = field(metadata=about("MVCs per muscle", "", 1, 100))
    contraction_s: float = field(metadata=about("length of each MVC", "s", 0, lo_open=True))
    rest_s: float = field(metadata=about("rest between MVCs", "s", 0, lo_open=True))
    rest_percentile: float = field(
        metadata=about("envelope percentile taken as the rest level", "%", 0, 100)
    )
    active_percentile: float = field(
        metadata=about("envelope percentile taken as the contraction level", "%", 0, 100)
    )
    on_fraction: float = field(
        metadata=about(
            "start threshold, fraction of the way from rest to contraction level",
            "",
            0,
            1,
            lo_open=True,
            hi_open=True,
        )
    )
    off_fraction: float = field(
        metadata=about(
            "end threshold (hysteresis), below on_fraction", "", 0, 1, lo_open=True, hi_open=True
        )
    )
    min_duration_s: float = field(metadata=about("shorter detections are discarded", "s", 0))
    merge_gap_s: float = field(metadata=about("detections closer than this are one", "s", 0))
    duration_tolerance: float = field(
        metadata=about(
            "a contraction this far (fraction) off contraction_s gets an info row", "", 0
        )
    )
    min_contrast: float = field(
        metadata=about("contraction level must be at least this multiple of the rest level", "", 1)
    )

    def contraction_settings(self) -> ContractionSettings:
        """The detector settings of ``pipeline.stages.emg_mvc`` for these trials."""
        return ContractionSettings(
            expected_count=self.contractions,
            expected_duration_s=self.contraction_s,
            rest_percentile=self.rest_percentile,
            active_percentile=self.active_percentile,
            on_fraction=self.on_fraction,
            off_fraction=self.off_fraction,
            min_duration_s=self.min_duration_s,
            merge_gap_s=self.merge_gap_s,
            duration_tolerance=self.duration_tolerance,
            min_contrast=self.min_contrast,
        )


@dataclass(frozen=True)
class SyncLink:
    """One clock mapping: ``target`` onto ``reference`` in trials of ``conditions``."""

    conditions: tuple[str, ...] = field(metadata=about("conditions whose trials use this link"))
    reference: Literal["robot", "aurora", "emg"] = field(
        metadata=about("device whose clock is the reference")
    )
    target: Literal["robot", "aurora", "emg"] = field(
        metadata=about("device mapped onto the reference clock")
    )
    method: Literal["trigger", "abrupt-movement", "common-clock"] = field(
        metadata=about("how the offset is found (docs/method.md)")
    )


@dataclass(frozen=True)
class SyncSettings:
    """Clock alignment (Pan et al. 2023 III-B); parameters of ``pipeline.stages.sync``."""

    electromechanical_delay_s: float = field(
        metadata=about("EMG burst lead over the movement it causes (robot-free trials)", "s", 0, 1)
    )
    trigger_threshold: float = field(
        metadata=about(
            "a trigger level (robot event, EMG digital sample) at or above this is high",
            "",
            0,
            1,
            lo_open=True,
        )
    )
    pair_tolerance_s: float = field(
        metadata=about(
            "trigger edges further apart after alignment are unpaired", "s", 0, lo_open=True
        )
    )
    grid_hz: float = field(
        metadata=about(
            "common grid of the abrupt-movement cross-correlation",
            "Hz",
            0,
            MAX_RATE_HZ,
            lo_open=True,
        )
    )
    smooth_s: float = field(metadata=about("Gaussian SD applied to both event signals", "s", 0))
    emg_smooth_s: float = field(
        metadata=about("... when the reference is the EMG burst (noisier, broader)", "s", 0)
    )
    window_s: float = field(
        metadata=about("half-width of the correlated window around the event", "s", 0, lo_open=True)
    )
    max_lag_s: float = field(
        metadata=about("largest lag searched around the peak-to-peak offset", "s", 0, lo_open=True)
    )
    min_snr: float = field(
        metadata=about(
            "the event peak stands this many robust SDs above the median", "", 0, lo_open=True
        )
    )
    ambiguity_ratio: float = field(
        metadata=about(
            "a second peak this fraction of the first makes the event ambiguous",
            "",
            0,
            1,
            lo_open=True,
            hi_open=True,
        )
    )
    separation_s: float = field(metadata=about("peaks closer than this are one event", "s", 0))
    min_correlation: float = field(
        metadata=about("lowest acceptable normalised cross-correlation", "", 0, 1)
    )
    links: tuple[SyncLink, ...] = field(metadata=about("the clock mappings, per condition"))

    def links_for(self, condition: str) -> tuple[SyncLink, ...]:
        """The sync links used in trials of ``condition``."""
        return tuple(link for link in self.links if condition in link.conditions)


@dataclass(frozen=True)
class Calibration:
    """Tracker calibration (Pan et al. 2023 III-C-3, eq. 6-7)."""

    T_B_O: tuple[tuple[float, ...], ...] = field(
        metadata=about("pose of the calibration link's end B in the robot frame O (CAD), 4x4", "m")
    )
    static_window_s: tuple[float, float] = field(
        metadata=about("CAL sensor still on the link, from the stream's first sample", "s", 0)
    )
    max_position_dev_m: float = field(
        metadata=about("samples further from the medoid are outliers", "m", 0, lo_open=True)
    )
    max_angle_dev_deg: float = field(
        metadata=about("... or turned further from it", "deg", 0, lo_open=True)
    )
    min_inlier_fraction: float = field(
        metadata=about("fewer inliers than this: the link was not still", "", 0, 1, lo_open=True)
    )


@dataclass(frozen=True)
class GhFit:
    """GH centre identification (Pan et al. 2023 III-C-4, eq. 8-9)."""

    min_span_deg: float = field(
        metadata=about("a narrower sweep cannot locate the centre", "deg", 0, 180, lo_open=True)
    )
    min_minor_span_deg: float = field(
        metadata=about("... nor a sweep this flat", "deg", 0, 180, lo_open=True)
    )
    refine: bool = field(metadata=about("geometric refinement after the algebraic fit"))


@dataclass(frozen=True)
class Gaps:
    """Tracker dropouts: short ones filled, long ones exclude the cycles they touch."""

    max_fill_samples: int = field(
        metadata=about(
            "longest dropout filled (linear / slerp); longer ones exclude cycles", "", 0, 10_000
        )
    )
    min_cycles: int = field(
        metadata=about("fewer clean cycles left: trial excluded", "", 1, MAX_COUNT)
    )
    rate_tolerance_pct: float = field(
        metadata=about(
            "a stream's rate this far from its device's rate_hz: trial excluded",
            "%",
            0,
            lo_open=True,
        )
    )


@dataclass(frozen=True)
class CorTracking:
    """Robot CoR against P_GH (``pipeline.stages.cor_tracking``, docs/method.md)."""

    max_lag_s: float = field(
        metadata=about("lag searched either way, below half a repetition", "s", 0, lo_open=True)
    )
    lag_min_sd_mm: float = field(
        metadata=about("axes whose CoR moves less (SD) get no lag", "mm", 0)
    )
    subtract_noise: bool = field(
        metadata=about("dynamic RMS minus the tracker's white noise (second differences)")
    )


@dataclass(frozen=True)
class SpmStatistics:
    """Waveform statistics (``pipeline.stats.spm``): SPM1D of the mean cycles at ``alpha``."""

    enabled: bool = field(metadata=about("run the SPM step"))
    correction: Literal["bonferroni", "sidak"] = field(
        metadata=about("over the three pairwise comparisons of a family")
    )
    # spm1d refuses more than 10000 without a force flag
    permutations: int = field(
        metadata=about("permutations of a non-parametric test (all when fewer)", "", 100, 10000)
    )
    seed: int = field(metadata=about("seed of the permutation draws", "", 0, 2**32 - 1))


@dataclass(frozen=True)
class Statistics:
    """Scalar statistics (Pan et al. 2023 III-F)."""

    alpha: float = field(
        metadata=about("significance level of every test", "", 0, 1, lo_open=True, hi_open=True)
    )
    kinematic_normality: Literal["differences", "conditions"] = field(
        metadata=about("Shapiro-Wilk on the paired differences or on each condition (kinematics)")
    )
    emg_normality: Literal["conditions", "residuals"] = field(
        metadata=about("Shapiro-Wilk on each condition or on the rANOVA residuals (EMG)")
    )
    adjust: Literal["bonf", "holm"] = field(metadata=about("post hoc p-value correction"))
    # A protocol without [statistics.spm] runs no SPM step.
    spm: SpmStatistics | None = field(
        default=None, metadata=about("waveform statistics (optional table)", optional=True)
    )


@dataclass(frozen=True)
class Protocol(ProtocolFile):
    """A validated study protocol. ``path`` and ``sha256`` identify the file it came from."""

    conditions: tuple[str, ...] = field(metadata=about("conditions of every task (III)"))
    tasks: tuple[str, ...] = field(metadata=about("shoulder tasks (III-D)"))
    robot_conditions: tuple[str, ...] = field(
        metadata=about("conditions in which the robot is worn (limb angle from its encoders)")
    )
    devices: Devices = field(metadata=about("the recording devices"))
    movement: Movement = field(metadata=about("task trials"))
    mvc: Mvc = field(metadata=about("MVC trials and contraction detector"))
    emg: EmgSettings = field(metadata=about("EMG chain (III-E-3)"))
    emg_qc: EmgQcSettings = field(metadata=about("EMG signal checks"))
    sync: SyncSettings = field(metadata=about("clock alignment (III-B)"))
    calibration: Calibration = field(metadata=about("tracker calibration (III-C-3)"))
    gh_fit: GhFit = field(metadata=about("GH centre sphere fit (III-C-4)"))
    gaps: Gaps = field(metadata=about("tracker and encoder dropouts"))
    statistics: Statistics = field(metadata=about("statistics (III-F)"))
    cor_tracking: CorTracking = field(metadata=about("robot CoR tracking of P_GH"))

    @property
    def reference_results_path(self) -> Path | None:
        """Absolute path of the paper's reported results, or None when the protocol has none."""
        ref = self.protocol.reference_results
        return (self.path.parent / ref).resolve() if ref else None

    @property
    def robot_model_path(self) -> Path:
        """Absolute path of the robot's DH model file."""
        return (self.path.parent / self.devices.robot.model_file).resolve()

    def mvc_tasks(self) -> tuple[str, ...]:
        """Task names of the MVC trials, one per muscle: ``mvc-<MUSCLE>``."""
        return tuple(f"mvc-{m}" for m in self.devices.emg.muscles)


# ---------------------------------------------------------------------------------------------
# Cross-field rules


def _check_rules(p: Protocol, file: Path) -> None:
    """Cross-field rules; every broken rule is reported in one ``ProtocolError``."""
    errors: list[str] = []

    def fail(key: str, rule: str) -> None:
        errors.append(f"{file}:{key}: {rule}")

    def window(key: str, w: tuple[float, float]) -> None:
        if w[0] >= w[1]:
            fail(key, f"window start must be before its end, got [{w[0]}, {w[1]}]")

    for i, c in enumerate(p.conditions):
        if c not in KNOWN_CONDITIONS:
            fail(f"conditions[{i}]", f"must be one of {KNOWN_CONDITIONS}, got {c!r}")
    for i, t in enumerate(p.tasks):
        if t not in KNOWN_TASKS:
            fail(f"tasks[{i}]", f"must be one of {KNOWN_TASKS}, got {t!r}")
    for i, c in enumerate(p.robot_conditions):
        if c not in p.conditions:
            fail(f"robot_conditions[{i}]", f"{c!r} is not one of the conditions")
    if "baseline" in p.robot_conditions:
        fail("robot_conditions", "baseline is recorded without the robot")

    m = p.movement
    if m.analysed_repetitions > m.repetitions:
        fail(
            "movement.analysed_repetitions",
            f"must be <= movement.repetitions ({m.repetitions}), got {m.analysed_repetitions}",
        )
    window("movement.zero_pose_window_s", m.zero_pose_window_s)
    window("movement.sync_event_window_s", m.sync_event_window_s)
    window("calibration.static_window_s", p.calibration.static_window_s)
    if p.cor_tracking.max_lag_s >= m.repetition_s / 2:
        fail_at(
            file,
            "cor_tracking.max_lag_s",
            f"must be below half a repetition ({m.repetition_s / 2:g} s): a periodic movement "
            f"correlates again one period later, got {p.cor_tracking.max_lag_s}",
        )

    for key, names in (
        ("devices.emg.muscles", p.devices.emg.muscles),
        ("devices.aurora.sensors", p.devices.aurora.sensors),
        ("devices.robot.joints", p.devices.robot.joints),
    ):
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            fail(key, f"names must be unique, {', '.join(repeated)} repeated")
    r = p.devices.robot
    if len(r.joints) != len(r.units):
        fail("devices.robot.units", f"needs one unit per joint ({len(r.joints)})")
    for key in ("sync_joints", "limb_angle_joints", "passive_joints"):
        for i, j in enumerate(getattr(r, key)):
            if j not in r.joints:
                fail(f"devices.robot.{key}[{i}]", f"{j!r} is not one of devices.robot.joints")
    a = p.devices.aurora
    for key in ("trunk_sensor", "arm_sensor", "acromion_sensor"):
        if getattr(a, key) not in a.sensors:
            fail(f"devices.aurora.{key}", f"{getattr(a, key)!r} is not one of the sensors")
    if not (a.topic_prefix.startswith("/") and a.topic_prefix.endswith("/")):
        fail("devices.aurora.topic_prefix", f"must start and end with '/', got {a.topic_prefix!r}")
    topics = {
        "devices.robot.joints_topic": r.joints_topic,
        "devices.robot.trigger_topic": r.trigger_topic,
        "devices.emg.raw_topic": p.devices.emg.raw_topic,
        "devices.emg.digital_topic": p.devices.emg.digital_topic,
    }
    for key, topic in topics.items():
        if not topic.startswith("/"):
            fail(key, f"must be a topic starting with '/', got {topic!r}")
        elif topic.startswith(a.topic_prefix):
            fail(key, f"must not start with devices.aurora.topic_prefix ({a.topic_prefix!r})")
    if len(set(topics.values())) < len(topics):
        fail("devices", f"topics must be distinct, got {sorted(topics.values())}")

    try:
        check_settings(p.emg, p.devices.emg.rate_hz)
    except EmgSettingsError as exc:
        fail(f"emg.{exc.key}" if exc.key else "emg", f"{exc.rule} (devices.emg.rate_hz)")
    if p.mvc.off_fraction >= p.mvc.on_fraction:
        fail("mvc.off_fraction", "must be below mvc.on_fraction (hysteresis)")

    for i, link in enumerate(p.sync.links):
        key = f"sync.links[{i}]"
        for c in link.conditions:
            if c not in p.conditions:
                fail(f"{key}.conditions", f"{c!r} is not one of the conditions")
        if link.reference == link.target:
            fail(key, "reference and target must be different streams")
        if link.method == "trigger" and {link.reference, link.target} != {"robot", "emg"}:
            fail(f"{key}.method", "the wired trigger links robot and emg only")
    for c in p.conditions:
        targets = {link.target for link in p.sync.links_for(c)}
        needed = {"aurora"} | ({"emg"} if c in p.robot_conditions else set())
        if not needed <= targets:
            fail("sync.links", f"condition {c!r} has no link for {sorted(needed - targets)}")

    spm = p.statistics.spm
    if spm is not None and spm.enabled:
        from pipeline.stats.spm import corrected_alpha  # the tests' own α′

        alpha = corrected_alpha(p.statistics.alpha, len(CONDITION_PAIRS), spm.correction)
        if spm.permutations < math.ceil(1 / alpha):  # spm1d refuses fewer draws
            fail(
                "statistics.spm.permutations",
                f"must be >= {math.ceil(1 / alpha)} (1 / the corrected alpha {alpha:.5g} of a "
                f"pairwise test), got {spm.permutations}",
            )

    t = p.calibration.T_B_O
    if len(t) != 4 or any(len(row) != 4 for row in t):
        fail("calibration.T_B_O", "must be a 4x4 matrix (4 rows of 4 numbers)")
    else:
        try:
            _check_homogeneous(file, "calibration.T_B_O", t)
        except ProtocolError as exc:
            errors.append(str(exc))
    if errors:
        raise ProtocolError("\n".join(errors))


def _check_homogeneous(file: Path, key: str, t: tuple[tuple[float, ...], ...]) -> None:
    """A rigid transform: bottom row 0 0 0 1 and an orthonormal, right-handed rotation block."""
    if tuple(t[3]) != (0.0, 0.0, 0.0, 1.0):
        fail_at(file, key, f"bottom row must be 0 0 0 1, got {' '.join(str(v) for v in t[3])}")
    r = [row[:3] for row in t[:3]]
    for i in range(3):
        for j in range(3):
            dot = sum(r[k][i] * r[k][j] for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                fail_at(file, key, "rotation block must be orthonormal (R^T R = I within 1e-6)")
    det = (
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    )
    if det < 0:
        fail_at(file, key, "rotation block must be right-handed (det = +1), got a reflection")


def load(name_or_path: str | Path, base: Path | None = None) -> Protocol:
    """A shoulder-compatibility protocol by name (shipped in ``PROTOCOLS_DIR``) or path, read
    with this kind's schema (``pipeline.kinds.load_protocol`` reads any kind's).

    A file whose ``[protocol] kind`` names another kind raises a ``ProtocolError`` naming both
    kinds instead of this schema's errors about its keys.
    """

    def build_own(path: Path, table: dict) -> Protocol:
        info = table.get("protocol")
        kind = info.get("kind") if isinstance(info, dict) else None
        if isinstance(kind, str) and kind != KIND_NAME:
            fail_at(path, "protocol.kind", f"{kind!r} is not this study kind ({KIND_NAME!r})")
        return build_reference(path, table)

    path = resolve_path(name_or_path, base, (PROTOCOLS_DIR,))
    return load_file(path, build_own, (PROTOCOLS_DIR,))


def build_reference(file: Path, table: dict) -> Protocol:
    """The shoulder-compatibility protocol from a parsed TOML document, rules checked."""
    proto = build_table(file, "", table, Protocol)
    _check_rules(proto, file)
    return proto
