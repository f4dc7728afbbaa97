"""Study protocol: load a protocol TOML into frozen dataclasses and validate it.

The dataclasses below are the schema. ``load_protocol`` walks the TOML tables against them, so an
unknown key, a missing key, a wrong type or a value out of range raises one ``ProtocolError`` that
names ``file:key`` and the rule broken. Cross-field rules (analysed repetitions <= repetitions, a
band edge below Nyquist, ...) are checked after the structure.

``load_study`` reads ``STUDY/study.toml``, which names the protocol and lists the subjects.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
import types
import typing
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pipeline.errors import ProtocolError, StudyError
from pipeline.stages.emg_mvc import ContractionSettings
from pipeline.stages.emg_qc import EmgQcSettings
from pipeline.stages.emg_settings import EmgSettings, EmgSettingsError, check_settings

PROTOCOLS_DIR = Path(__file__).resolve().parent.parent / "protocols"

KNOWN_TASKS = ("abd-frontal", "flex-sagittal", "flex-horizontal")
KNOWN_CONDITIONS = ("baseline", "unlocked", "locked")
SUBJECT_RE = re.compile(r"^sub-[A-Za-z0-9]+$")


def _rng(lo: float | None = None, hi: float | None = None, *, lo_open=False, hi_open=False):
    """Field metadata: numeric range rule, checked on every number of the field."""
    return {"range": (lo, hi, lo_open, hi_open)}


@dataclass(frozen=True)
class ProtocolInfo:
    name: str
    version: str
    kind: str  # a registered study kind (pipeline.kinds), e.g. "shoulder-compatibility"
    description: str
    # Results a paper reports for this protocol (relative to the protocols folder), compared
    # with a study's in replication.csv; "" for none.
    reference_results: str


@dataclass(frozen=True)
class RobotDevice:
    model: str
    rate_hz: float = field(metadata=_rng(0, None, lo_open=True))
    model_file: str
    joints: tuple[str, ...]
    units: tuple[str, ...]


@dataclass(frozen=True)
class TrackerDevice:
    model: str
    rate_hz: float = field(metadata=_rng(0, None, lo_open=True))
    sensors: tuple[str, ...]
    calibration_sensor: str
    trunk_sensor: str
    arm_sensor: str
    acromion_sensor: str


@dataclass(frozen=True)
class EmgDevice:
    model: str
    rate_hz: float = field(metadata=_rng(0, None, lo_open=True))
    muscles: tuple[str, ...]
    adc_limit_v: float = field(metadata=_rng(0, None, lo_open=True))


@dataclass(frozen=True)
class Devices:
    robot: RobotDevice
    aurora: TrackerDevice
    emg: EmgDevice


@dataclass(frozen=True)
class Movement:
    """Task trials (Pan et al. 2023 III-D): repetitions, pace, windows, segmentation."""

    repetitions: int = field(metadata=_rng(1, None))
    analysed_repetitions: int = field(metadata=_rng(1, None))
    metronome_bpm: float = field(metadata=_rng(0, None, lo_open=True))
    beats_per_repetition: int = field(metadata=_rng(1, None))
    zero_pose_window_s: tuple[float, float] = field(metadata=_rng(0, None))
    zero_pose_max_angle_dev_deg: float = field(metadata=_rng(0, None, lo_open=True))
    sync_event_window_s: tuple[float, float] = field(metadata=_rng(0, None))
    cycle_boundary: Literal["zero-pose", "min", "max"]
    prominence_fraction: float = field(metadata=_rng(0, 1, lo_open=True, hi_open=True))
    cycle_points: int = field(metadata=_rng(2, None))

    @property
    def repetition_s(self) -> float:
        """Nominal duration of one back-and-forth repetition, s."""
        return self.beats_per_repetition * 60.0 / self.metronome_bpm


@dataclass(frozen=True)
class Mvc:
    """MVC trials (Pan et al. 2023 III-C-2) and the contraction detector's parameters."""

    contractions: int = field(metadata=_rng(1, None))
    contraction_s: float = field(metadata=_rng(0, None, lo_open=True))
    rest_s: float = field(metadata=_rng(0, None, lo_open=True))
    rest_percentile: float = field(metadata=_rng(0, 100))
    active_percentile: float = field(metadata=_rng(0, 100))
    on_fraction: float = field(metadata=_rng(0, 1, lo_open=True, hi_open=True))
    off_fraction: float = field(metadata=_rng(0, 1, lo_open=True, hi_open=True))
    min_duration_s: float = field(metadata=_rng(0, None))
    merge_gap_s: float = field(metadata=_rng(0, None))
    duration_tolerance: float = field(metadata=_rng(0, None))
    min_contrast: float = field(metadata=_rng(1, None))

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
    conditions: tuple[str, ...]
    reference: Literal["robot", "aurora", "emg"]
    target: Literal["robot", "aurora", "emg"]
    method: Literal["trigger", "abrupt-movement", "common-clock"]


@dataclass(frozen=True)
class SyncSettings:
    """Clock alignment (Pan et al. 2023 III-B); parameters of ``pipeline.stages.sync``."""

    electromechanical_delay_s: float = field(metadata=_rng(0, 1))
    pair_tolerance_s: float = field(metadata=_rng(0, None, lo_open=True))
    grid_hz: float = field(metadata=_rng(0, None, lo_open=True))
    smooth_s: float = field(metadata=_rng(0, None))
    emg_smooth_s: float = field(metadata=_rng(0, None))
    window_s: float = field(metadata=_rng(0, None, lo_open=True))
    max_lag_s: float = field(metadata=_rng(0, None, lo_open=True))
    min_snr: float = field(metadata=_rng(0, None, lo_open=True))
    ambiguity_ratio: float = field(metadata=_rng(0, 1, lo_open=True, hi_open=True))
    separation_s: float = field(metadata=_rng(0, None))
    min_correlation: float = field(metadata=_rng(0, 1))
    links: tuple[SyncLink, ...]

    def links_for(self, condition: str) -> tuple[SyncLink, ...]:
        """The sync links used in trials of ``condition``."""
        return tuple(link for link in self.links if condition in link.conditions)


@dataclass(frozen=True)
class Calibration:
    """Tracker calibration (Pan et al. 2023 III-C-3, eq. 6-7)."""

    T_B_O: tuple[tuple[float, ...], ...]
    static_window_s: tuple[float, float] = field(metadata=_rng(0, None))
    max_position_dev_m: float = field(metadata=_rng(0, None, lo_open=True))
    max_angle_dev_deg: float = field(metadata=_rng(0, None, lo_open=True))
    min_inlier_fraction: float = field(metadata=_rng(0, 1, lo_open=True))


@dataclass(frozen=True)
class GhFit:
    """GH centre identification (Pan et al. 2023 III-C-4, eq. 8-9)."""

    min_span_deg: float = field(metadata=_rng(0, 180, lo_open=True))
    min_minor_span_deg: float = field(metadata=_rng(0, 180, lo_open=True))
    refine: bool


@dataclass(frozen=True)
class Gaps:
    """Tracker dropouts: short ones filled, long ones exclude the cycles they touch."""

    max_fill_samples: int = field(metadata=_rng(0, None))
    min_cycles: int = field(metadata=_rng(1, None))
    rate_tolerance_pct: float = field(metadata=_rng(0, None, lo_open=True))


@dataclass(frozen=True)
class CorTracking:
    """Robot CoR against P_GH (``pipeline.stages.cor_tracking``, docs/method.md)."""

    max_lag_s: float = field(metadata=_rng(0, None, lo_open=True))  # lag searched, either sign
    lag_min_sd_mm: float = field(metadata=_rng(0, None))  # axes moving less get no lag
    subtract_noise: bool  # dynamic RMS corrected for white tracker noise (second differences)


@dataclass(frozen=True)
class SpmStatistics:
    """Waveform statistics (``pipeline.stats.spm``): SPM1D of the mean cycles at ``alpha``."""

    enabled: bool
    correction: Literal["bonferroni", "sidak"]  # over the three pairwise comparisons of a family
    # of a non-parametric test; spm1d refuses more than 10000 without a force flag
    permutations: int = field(metadata=_rng(100, 10000))
    seed: int = field(metadata=_rng(0, 2**32 - 1))  # of the permutation draws


@dataclass(frozen=True)
class Statistics:
    alpha: float = field(metadata=_rng(0, 1, lo_open=True, hi_open=True))
    kinematic_normality: Literal["differences"]
    emg_normality: Literal["conditions", "residuals"]
    adjust: Literal["bonf", "holm"]
    # Optional table: a protocol without [statistics.spm] runs no SPM step.
    spm: SpmStatistics | None = field(default=None, metadata={"optional": True})


@dataclass(frozen=True)
class ProtocolFile:
    """What every kind of protocol has: its ``[protocol]`` table and the file it came from.

    ``path`` and ``sha256`` are filled by ``load_protocol``, never read from the file.
    """

    protocol: ProtocolInfo
    path: Path = field(default=Path(), kw_only=True, metadata={"internal": True})
    sha256: str = field(default="", kw_only=True, metadata={"internal": True})

    @property
    def name(self) -> str:
        return self.protocol.name

    @property
    def version(self) -> str:
        return self.protocol.version


@dataclass(frozen=True)
class Protocol(ProtocolFile):
    """A validated study protocol. ``path`` and ``sha256`` identify the file it came from."""

    conditions: tuple[str, ...]
    tasks: tuple[str, ...]
    robot_conditions: tuple[str, ...]
    devices: Devices
    movement: Movement
    mvc: Mvc
    emg: EmgSettings
    emg_qc: EmgQcSettings
    sync: SyncSettings
    calibration: Calibration
    gh_fit: GhFit
    gaps: Gaps
    statistics: Statistics
    cor_tracking: CorTracking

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
# Generic TOML -> dataclass conversion with file:key errors


def _fail(file: Path, key: str, rule: str) -> typing.NoReturn:
    raise ProtocolError(f"{file}:{key}: {rule}")


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} values"
    if is_dataclass(tp):
        return "a table"
    return {str: "a string", int: "an integer", float: "a number", bool: "true or false"}.get(
        tp, str(tp)
    )


def _check_range(file: Path, key: str, value: float, spec) -> None:
    lo, hi, lo_open, hi_open = spec
    if not math.isfinite(value):
        _fail(file, key, f"must be a finite number, got {value}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        _fail(file, key, f"must be {'>' if lo_open else '>='} {lo}, got {value}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        _fail(file, key, f"must be {'<' if hi_open else '<='} {hi}, got {value}")


def _convert(file: Path, key: str, value: Any, tp: Any, rng=None) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _convert(file, key, value, [a for a in get_args(tp) if a is not type(None)][0], rng)
    if is_dataclass(tp):
        if not isinstance(value, dict):
            _fail(file, key, f"must be a table, got {type(value).__name__}")
        return _build(file, key, value, tp)
    if origin is Literal:
        if value not in get_args(tp):
            _fail(file, key, f"must be {_type_name(tp)}, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list):
            _fail(file, key, f"must be {_type_name(tp)}, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                _fail(file, key, f"must be {_type_name(tp)}, got {len(value)}")
            item_types = list(args)
        return tuple(
            _convert(file, f"{key}[{i}]", v, t, rng)
            for i, (v, t) in enumerate(zip(value, item_types, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            _fail(file, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(file, key, f"must be an integer, got {value!r}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            _fail(file, key, f"must be a number, got {value!r}")
        value = float(value)
    elif tp is str:
        if not isinstance(value, str):
            _fail(file, key, f"must be a string, got {value!r}")
        return value
    if rng is not None:
        _check_range(file, key, value, rng)
    return value


# Fields filled from elsewhere in the protocol rather than from their own table.
_DERIVED = {EmgSettings: {"cycle_points"}}


def _build(file: Path, prefix: str, table: dict, cls: type) -> Any:
    """Build ``cls`` from a TOML table. Every field is required: no default is taken from code."""
    hints = typing.get_type_hints(cls)
    derived = _DERIVED.get(cls, set())
    spec = [f for f in fields(cls) if not f.metadata.get("internal") and f.name not in derived]
    known = {f.name for f in spec}
    errors = [
        f"{file}:{f'{prefix}.{k}' if prefix else k}: unknown key (expected one of: "
        f"{', '.join(sorted(known))})"
        for k in table
        if k not in known
    ]
    kwargs = {}
    for f in spec:
        where = f"{prefix}.{f.name}" if prefix else f.name
        try:  # every broken key is reported at once, not only the first
            if f.name not in table:
                if f.metadata.get("optional"):
                    continue
                _fail(file, where, f"missing key ({_type_name(hints[f.name])} required)")
            kwargs[f.name] = _convert(
                file, where, table[f.name], hints[f.name], f.metadata.get("range")
            )
        except ProtocolError as exc:
            errors.append(str(exc))
    if errors:
        raise ProtocolError("\n".join(errors))
    return cls(**kwargs)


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
        _fail(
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
    a = p.devices.aurora
    for key in ("trunk_sensor", "arm_sensor", "acromion_sensor"):
        if getattr(a, key) not in a.sensors:
            fail(f"devices.aurora.{key}", f"{getattr(a, key)!r} is not one of the sensors")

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
        _fail(file, key, f"bottom row must be 0 0 0 1, got {' '.join(str(v) for v in t[3])}")
    r = [row[:3] for row in t[:3]]
    for i in range(3):
        for j in range(3):
            dot = sum(r[k][i] * r[k][j] for k in range(3))
            if abs(dot - (1.0 if i == j else 0.0)) > 1e-6:
                _fail(file, key, "rotation block must be orthonormal (R^T R = I within 1e-6)")
    det = (
        r[0][0] * (r[1][1] * r[2][2] - r[1][2] * r[2][1])
        - r[0][1] * (r[1][0] * r[2][2] - r[1][2] * r[2][0])
        + r[0][2] * (r[1][0] * r[2][1] - r[1][1] * r[2][0])
    )
    if det < 0:
        _fail(file, key, "rotation block must be right-handed (det = +1), got a reflection")


# ---------------------------------------------------------------------------------------------
# Public API


def _read_toml(path: Path, error=ProtocolError) -> tuple[dict, bytes]:
    try:
        if path.exists() and not path.is_file():  # a FIFO or device would block or never end
            raise error(f"{path}: not a regular file")
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(raw.decode("utf-8")), raw
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None


def resolve_protocol_path(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A protocol given by name (``nesm-gamma`` -> ``protocols/nesm-gamma.toml``) or by path.

    A relative path is taken relative to ``base`` (the study folder) when given.
    """
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text:
        path = Path(text)
        if not path.is_absolute() and base is not None:
            path = base / path
        return path
    return PROTOCOLS_DIR / f"{text}.toml"


def load_protocol(name_or_path: str | Path, base: Path | None = None) -> Protocol:
    """Load and validate a protocol; raise ``ProtocolError`` naming ``file:key`` and the rule."""
    path = resolve_protocol_path(name_or_path, base)
    if path.exists() and not path.is_file():
        raise ProtocolError(f"{path}: not a regular file (a folder, FIFO or device)")
    if not path.is_file():
        known = sorted(p.stem for p in PROTOCOLS_DIR.glob("*.toml"))
        raise ProtocolError(
            f"{path}: no such protocol file (protocols shipped: {', '.join(known)})"
        )
    table, raw = _read_toml(path)
    proto = _study_kind(path, table).load_protocol(path, table)
    return replace(proto, path=path.resolve(), sha256=hashlib.sha256(raw).hexdigest())


def _study_kind(path: Path, table: dict):
    """The study kind named by ``[protocol] kind``; without a usable name the reference kind,
    whose schema then reports the missing or mistyped key."""
    from pipeline import kinds

    info = table.get("protocol")
    kind = info.get("kind") if isinstance(info, dict) else None
    if not isinstance(kind, str):
        return kinds.get(kinds.DEFAULT)
    if kind not in kinds.names():
        known = ", ".join(repr(k) for k in kinds.names())
        _fail(path, "protocol.kind", f"must be one of {known}, got {kind!r}")
    return kinds.get(kind)


def build_reference(file: Path, table: dict) -> Protocol:
    """The shoulder-compatibility protocol from a parsed TOML document, rules checked."""
    proto = _build(file, "", table, Protocol)
    proto = replace(proto, emg=replace(proto.emg, cycle_points=proto.movement.cycle_points))
    _check_rules(proto, file)
    return proto


def build(file: Path, table: dict, cls: type) -> Any:
    """Build dataclass ``cls`` from a whole TOML document with this module's rules and messages."""
    return _build(file, "", table, cls)


@dataclass(frozen=True)
class Study:
    """A study folder: ``study.toml`` names the protocol and lists the subjects."""

    root: Path
    name: str
    protocol_ref: str
    subjects: tuple[str, ...]
    rejected_subjects: tuple[tuple[str, str], ...] = ()  # (label as written, reason)
    synthetic: dict = field(default_factory=dict)

    def subject_dir(self, subject: str) -> Path:
        return self.root / subject


def load_study(root: str | Path) -> Study:
    """Read ``root/study.toml``; raise ``StudyError`` for a missing file, key or unsafe subject."""
    root = Path(root)
    path = root / "study.toml"
    if not root.is_dir():
        raise StudyError(f"{root}: not a study folder (no such directory)")
    if not path.is_file():
        raise StudyError(f"{path}: missing (a study folder needs study.toml naming its protocol)")
    table, _ = _read_toml(path, StudyError)
    study = table.get("study")
    if not isinstance(study, dict):
        raise StudyError(f"{path}:study: missing table [study]")
    unknown = set(study) - {"name", "protocol", "subjects"}
    if unknown:
        raise StudyError(f"{path}:study.{sorted(unknown)[0]}: unknown key")
    for key in ("protocol", "subjects"):
        if key not in study:
            raise StudyError(f"{path}:study.{key}: missing key")
    subjects = study["subjects"]
    if not isinstance(subjects, list) or not subjects:
        raise StudyError(f"{path}:study.subjects: must be a non-empty list of subject labels")
    accepted, rejected = [], []
    for i, s in enumerate(subjects):
        # Subject labels become folder names and report text: only BIDS-safe labels are accepted,
        # so no label can name a path outside the study folder. A bad label excludes that subject
        # (the runner reports it in qc.csv), not the whole study.
        if not isinstance(s, str) or not SUBJECT_RE.match(s):
            rejected.append(
                (
                    str(s),
                    f"{path}:study.subjects[{i}]: {str(s)!r} is not a subject label like 'sub-01' "
                    "(letters and digits after 'sub-'; no path separators)",
                )
            )
        elif s in accepted:
            raise StudyError(f"{path}:study.subjects[{i}]: duplicate subject label {s!r}")
        else:
            accepted.append(s)
    return Study(
        root=root.resolve(),
        name=str(study.get("name", root.name)),
        protocol_ref=str(study["protocol"]),
        subjects=tuple(accepted),
        rejected_subjects=tuple(rejected),
        synthetic=dict(table.get("synthetic", {})),
    )
