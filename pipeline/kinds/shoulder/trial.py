"""Per-trial analyses of the reference protocol: the stages composed on one loaded recording.

Each ``analyse_*`` function reads one recording (the only file access here, through
``pipeline.recording``), runs the stages with the protocol's parameters and returns an
``Outcome``: table rows (docs/results-tables.md) plus the payload later trials of the subject need
(the tracker calibration, the GH centre, the MVC, the mean cycle trajectories).

Clocks: in a trial with the robot every stream is mapped onto the robot clock; without it, onto
the EMG clock (docs/results-tables.md, sync vocabulary). Cycle boundaries are found on that clock and
used unchanged for tracker and EMG data mapped onto it.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pipeline.config.layout import TrialId
from pipeline.core.errors import StageError
from pipeline.kinds.shoulder import metrics
from pipeline.kinds.shoulder.passive import gh_point
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.statistics.cor_tracking import compare_cor_tracking
from pipeline.kinds.shoulder.statistics.emg import compare_emg, emg_changes
from pipeline.kinds.shoulder.statistics.kinematic import compare_kinematics
from pipeline.kinds.shoulder.statistics.vocabulary import vocabulary
from pipeline.recording.reader import load_recording
from pipeline.recording.types import Recording, Stream
from pipeline.results.tables import qc_row
from pipeline.robot.model import cached_device_model
from pipeline.stages import angles, calibrate, cor_tracking, gaps, ghfit, segment, sync
from pipeline.stages.emg_cycles import cycle_profiles, normalise_to_mvc
from pipeline.stages.emg_filters import emg_envelope
from pipeline.stages.emg_mvc import MvcResult, mvc_from_trial
from pipeline.stages.emg_qc import channel_qc, check_gaps, check_peak_vs_mvc, is_usable
from pipeline.stats.descriptives import group_descriptives
from pipeline.stats.group_curves import group_curves
from pipeline.stats.representative import median_distance_scores
from pipeline.stats.spm import SpmSettings, spm_tables

__all__ = ["MvcResult", "Outcome", "TaskSummary"]

log = logging.getLogger("exocompat.analysis")  # debug: each stage's parameters and results

POSITION = slice(0, 3)
QUATERNION = slice(3, 7)


@dataclass(frozen=True)
class Outcome:
    """Rows for the results tables (table name -> rows) and the payload dependents need."""

    rows: dict[str, list[dict]]
    payload: Any


@dataclass(frozen=True)
class TaskSummary:
    """One task trial, reduced: mean cycle trajectories and how many cycles made them."""

    trial: TrialId
    means: metrics.MeanTrajectories
    n_cycles: int


@dataclass
class _Rows:
    """Collects rows of one trial; qc rows carry the trial's identity."""

    trial: TrialId
    tables: dict[str, list[dict]] = field(default_factory=dict)

    def add(self, table: str, **row) -> None:
        self.tables.setdefault(table, []).append(row)

    def qc(self, stage: str, severity: str, code: str, message: str) -> None:
        t = self.trial
        self.tables.setdefault("qc.csv", []).append(
            qc_row(t.subject, t.task, t.condition, stage, severity, code, message)
        )

    def qc_records(self, records: list[dict], stage: str) -> None:
        for r in records:
            muscle = r.get("muscle") or ""
            prefix = f"{muscle}: " if muscle else ""
            self.qc(r.get("stage", stage), r["severity"], r["code"], prefix + r["message"])


def _source_path(source: Path | Recording) -> Path:
    """The file of a recording given by path or already loaded."""
    return source.path if isinstance(source, Recording) else Path(source)


def _open(source: Path | Recording, trial: TrialId, protocol: Protocol) -> Recording:
    """Load a recording (unless given loaded) and check that its metadata belongs to this trial
    and protocol, that no chunk was lost and that its streams run at the protocol's rates."""
    rec = source if isinstance(source, Recording) else load_recording(source)
    path = rec.path
    if rec.corrupt_chunks:
        offsets = ", ".join(str(b) for b in rec.corrupt_chunks)
        raise StageError(
            "recording-corrupt-chunk",
            f"{path}: chunk(s) at byte {offsets} fail decompression or their CRC; their "
            "messages are lost; trial excluded",
        )
    check_rates(rec, protocol)
    meta = rec.trial
    if meta.get("protocol", "") != protocol.name:
        raise StageError(
            "protocol-mismatch",
            f"{path}: recorded under protocol {meta.get('protocol')!r}, study uses "
            f"{protocol.name!r}; trial excluded",
        )
    for key in ("subject", "task", "condition"):
        if meta.get(key, "") != getattr(trial, key):
            raise StageError(
                "metadata-mismatch",
                f"{path}: metadata trial.{key} is {meta.get(key)!r}, the file name says "
                f"{getattr(trial, key)!r}; trial excluded",
            )
    return rec


def _rate_device(topic: str, protocol: Protocol) -> str | None:
    """The protocol device whose ``rate_hz`` a topic the analysis reads must run at, or None
    for other topics (an importer's extra /c3d/<point> or marker topics are not checked)."""
    d = protocol.devices
    if topic.startswith(d.aurora.topic_prefix):
        return "aurora"
    return {
        d.robot.joints_topic: "robot",
        d.emg.raw_topic: "emg",
        d.emg.digital_topic: "emg",
    }.get(topic)


def check_rates(rec: Recording, protocol: Protocol) -> None:
    """``StageError("stream-rate-mismatch")`` when a stream's measured rate (1 / median sample
    interval, Hz, robust to dropped blocks) is off its device's ``rate_hz`` by more than
    ``gaps.rate_tolerance_pct``."""
    tolerance = protocol.gaps.rate_tolerance_pct / 100.0
    for topic, stream in sorted(rec.streams.items()):
        device = _rate_device(topic, protocol)
        if device is None or stream.n_samples < 2:
            continue
        nominal = getattr(protocol.devices, device).rate_hz
        step = float(np.median(np.diff(stream.time_s)))
        measured = 1.0 / step if step > 0 else float("inf")
        if not abs(measured / nominal - 1.0) <= tolerance:
            raise StageError(
                "stream-rate-mismatch",
                f"{rec.path} [{topic}]: measured rate {measured:.6g} Hz, the protocol's "
                f"devices.{device}.rate_hz is {nominal:g} Hz (tolerance "
                f"{protocol.gaps.rate_tolerance_pct:g} %); trial excluded",
            )


def _window(stream: Stream, window_s: tuple[float, float]) -> np.ndarray:
    """(n,) bool: samples within ``window_s`` (s) of the stream's first sample."""
    rel = stream.time_s - stream.time_s[0]
    return (rel >= window_s[0]) & (rel <= window_s[1])


def _sensor(rec: Recording, protocol: Protocol, name: str) -> Stream:
    return rec.stream(protocol.devices.aurora.topic(name))


def _trial_id(rec: Recording) -> TrialId:
    m = rec.trial
    return TrialId(m.get("subject", ""), m.get("task", ""), m.get("condition", ""))


# ---------------------------------------------------------------------------------------------
# Subject-level trials


def analyse_calib(source: Path | Recording, protocol: Protocol) -> Outcome:
    """T_B^S from the CAL sensor's static window (eq. 6-7); calibration.csv rows."""
    path = _source_path(source)
    trial = TrialId(path.name.split("_")[0], "calib")
    rec = _open(source, trial, protocol)
    cal = _sensor(rec, protocol, protocol.devices.aurora.calibration_sensor)
    c = protocol.calibration
    mask = _window(cal, c.static_window_s)
    static = calibrate.average_static_pose(
        cal.data[mask, POSITION],
        cal.data[mask, QUATERNION],
        cal.valid[mask],
        max_position_dev_m=c.max_position_dev_m,
        max_angle_dev_deg=c.max_angle_dev_deg,
        min_inlier_fraction=c.min_inlier_fraction,
        stream=f"{path} [{cal.topic}]",
    )
    result = calibrate.calibrate_tracker(static, c.T_B_O)
    log.debug("calibrate %s: %s -> %s", path, c, static)
    rows = _Rows(trial)
    for quantity, (value, unit) in result.quantities().items():
        rows.add(
            "calibration.csv", subject=trial.subject, quantity=quantity, value=value, unit=unit
        )
    if static.n_rejected:
        rows.qc(
            "calibrate",
            "info",
            "calib-outliers",
            f"{static.n_rejected} of {static.n_used + static.n_rejected} CAL samples rejected",
        )
    return Outcome(rows.tables, result)


def analyse_cor(source: Path | Recording, protocol: Protocol) -> Outcome:
    """P_GH in the AM frame by a sphere fit of the UA positions (eq. 8-9); calibration rows."""
    path = _source_path(source)
    trial = TrialId(path.name.split("_")[0], "cor")
    rec = _open(source, trial, protocol)
    a = protocol.devices.aurora
    am, ua = _sensor(rec, protocol, a.acromion_sensor), _sensor(rec, protocol, a.arm_sensor)
    n = min(am.n_samples, ua.n_samples)
    both = am.valid[:n] & ua.valid[:n]
    points = ghfit.ua_in_am(am.data[:n, POSITION], am.data[:n, QUATERNION], ua.data[:n, POSITION])
    g = protocol.gh_fit
    fit = ghfit.fit_sphere(
        points[both],
        min_span_deg=g.min_span_deg,
        min_minor_span_deg=g.min_minor_span_deg,
        refine=g.refine,
    )
    log.debug("ghfit %s: %s -> %s", path, g, fit)
    rows = _Rows(trial)
    values = {
        "gh_center_x": fit.center_m[0] * 1e3,
        "gh_center_y": fit.center_m[1] * 1e3,
        "gh_center_z": fit.center_m[2] * 1e3,
        "gh_radius": fit.radius_m * 1e3,
        "cor_residual_rms": fit.residual_rms_m * 1e3,
    }
    for quantity, value in values.items():
        rows.add(
            "calibration.csv",
            subject=trial.subject,
            quantity=quantity,
            value=float(value),
            unit="mm",
        )
    rows.qc(
        "ghfit",
        "info",
        "cor-span",
        f"sweep span {fit.span_deg[0]:.1f} x {fit.span_deg[1]:.1f} deg from the fitted centre, "
        f"{fit.n_points} samples, residual RMS {fit.residual_rms_m * 1e3:.2f} mm",
    )
    return Outcome(rows.tables, fit)


def _envelope(emg: Stream, protocol: Protocol, columns: list[int] | None = None):
    data = emg.data if columns is None else emg.data[:, columns]
    return emg_envelope(emg.time_s, data, emg.nominal_rate_hz, protocol.emg, emg.gaps, emg.valid)


def _channel_qc(rows: _Rows, emg: Stream, env, muscles: tuple[str, ...], protocol: Protocol):
    """QC of each EMG channel; returns the muscles usable in this trial."""
    usable = []
    for i, muscle in enumerate(muscles):
        records = channel_qc(
            emg.data[:, i],
            env.filtered[:, i],
            env.valid,
            emg.nominal_rate_hz,
            muscle,
            protocol.devices.emg.adc_limit_v,
            protocol.emg.notch_hz,
            protocol.emg.bandpass_hz,
            protocol.emg_qc,
        )
        rows.qc_records(records, "emg")
        if is_usable(records):
            usable.append(muscle)
    duration_s = float(emg.time_s[-1] - emg.time_s[0]) if emg.n_samples else 0.0
    gap_records = check_gaps(emg.gaps, duration_s, protocol.emg_qc)
    rows.qc_records(gap_records, "emg")
    return usable if is_usable(gap_records) else []  # too much lost: no muscle of this trial


def analyse_mvc(source: Path | Recording, protocol: Protocol, muscle: str) -> Outcome:
    """MVC of one muscle: global envelope maximum over its detected contractions (V)."""
    path = _source_path(source)
    subject = path.name.split("_")[0]
    trial = TrialId(subject, f"mvc-{muscle}")
    rec = _open(source, trial, protocol)
    emg = rec.stream(protocol.devices.emg.raw_topic)
    col = emg.channels.index(muscle) if muscle in emg.channels else None
    if col is None:
        raise StageError("emg-channel-missing", f"{path} [{emg.topic}]: no channel {muscle!r}")
    env = _envelope(emg, protocol, [col])
    rows = _Rows(trial)
    single = Stream(
        emg.topic,
        emg.kind,
        emg.time_s,
        emg.data[:, [col]],
        (muscle,),
        emg.units[:1],
        emg.nominal_rate_hz,
        emg.valid,
        emg.gaps,
    )
    if not _channel_qc(rows, single, env, (muscle,), protocol):
        raise StageError("emg-channel-unusable", f"{path}: MVC channel {muscle} unusable")
    result = mvc_from_trial(
        emg.time_s,
        env.envelope[:, 0],
        env.valid,
        emg.nominal_rate_hz,
        muscle,
        protocol.mvc.contraction_settings(),
    )
    log.debug("mvc %s: %s; %s MVC %.6g V", path, protocol.mvc, muscle, result.mvc_v)
    rows.qc_records(result.qc, "emg")
    rows.add("emg_mvc.csv", subject=subject, muscle=muscle, mvc_v=float(result.mvc_v))
    return Outcome(rows.tables, result)


# ---------------------------------------------------------------------------------------------
# Task trials


@dataclass(frozen=True)
class _Tracker:
    """The tracker's sensors after gap filling, on the tracker clock."""

    time_s: np.ndarray
    position: dict[str, np.ndarray]
    quaternion: dict[str, np.ndarray]
    long_gaps_s: np.ndarray  # (k, 2) tracker-clock intervals of unfilled dropouts


def _tracker(rec: Recording, protocol: Protocol, rows: _Rows) -> _Tracker:
    a = protocol.devices.aurora
    base = _sensor(rec, protocol, a.arm_sensor)
    position, quaternion, long_gaps = {}, {}, []
    for name in a.sensors:
        s = _sensor(rec, protocol, name)
        if s.n_samples != base.n_samples or not np.array_equal(s.time_s, base.time_s):
            raise StageError(
                "tracker-clock", f"{rec.path} [{s.topic}]: samples not aligned with {base.topic}"
            )
        fill = gaps.fill_gaps(
            s.time_s,
            s.data[:, POSITION],
            s.data[:, QUATERNION],
            s.valid,
            max_gap_samples=protocol.gaps.max_fill_samples,
        )
        if fill.n_filled_gaps:
            rows.qc(
                "gaps",
                "info",
                "tracker-gap-filled",
                f"{s.topic}: {fill.n_filled_gaps} dropout(s), {fill.n_filled_samples} samples "
                f"filled (<= {protocol.gaps.max_fill_samples} samples each)",
            )
        if len(fill.long_gaps_s):
            rows.qc(
                "gaps",
                "warning",
                "tracker-long-gap",
                f"{s.topic}: {len(fill.long_gaps_s)} dropout(s) longer than "
                f"{protocol.gaps.max_fill_samples} samples; cycles touching them excluded",
            )
            long_gaps.append(fill.long_gaps_s)
        position[name], quaternion[name] = fill.position, fill.quaternion
    lg = np.concatenate(long_gaps) if long_gaps else np.empty((0, 2))
    return _Tracker(base.time_s, position, quaternion, lg)


def _trigger_qc(rows: _Rows, trig: Stream, joints: Stream) -> None:
    """A sync ``warning`` row when the robot's trigger events cannot all be true edges.

    Events are in sequence order: their device times must increase, their levels alternate
    (rising, falling, ...), and every event must fall within the robot's own samples.
    """
    t, level = trig.time_s, trig.data[:, 0]
    found = []
    if np.any(np.diff(t) <= 0):
        found.append("times do not increase (reversed or repeated events)")
    if np.any(np.diff(level) == 0):
        found.append("two successive events have the same level")
    if len(t) and (t.min() < joints.time_s[0] or t.max() > joints.time_s[-1]):
        found.append("events outside the robot's recorded time span")
    if found:
        rows.qc(
            "sync",
            "warning",
            "sync-trigger-suspect",
            f"{trig.topic}: {'; '.join(found)}; rising edges used once each, in time order",
        )


def _encoders(path: Path, joints: Stream, protocol: Protocol, rows: _Rows) -> gaps.LinearFill:
    """Robot encoder samples with missing or non-finite values filled by the tracker's gap
    policy (``gaps.max_fill_samples``); qc rows as for tracker dropouts."""
    fill = gaps.fill_linear(
        joints.time_s, joints.data, joints.valid, max_gap_samples=protocol.gaps.max_fill_samples
    )
    usable = np.isfinite(fill.values).any(axis=0)
    empty = [c for c, ok in zip(joints.channels, usable, strict=True) if not ok]
    if empty:
        raise StageError(
            "robot-encoder-missing",
            f"{path} [{joints.topic}]: no finite sample of {', '.join(empty)}; trial excluded",
        )
    if fill.n_filled_gaps:
        rows.qc(
            "gaps",
            "info",
            "robot-gap-filled",
            f"{joints.topic}: {fill.n_filled_gaps} missing or non-finite encoder run(s), "
            f"{fill.n_filled_samples} samples filled (<= {protocol.gaps.max_fill_samples} "
            "samples each)",
        )
    if len(fill.long_gaps_s):
        rows.qc(
            "gaps",
            "warning",
            "robot-long-gap",
            f"{joints.topic}: {len(fill.long_gaps_s)} missing or non-finite encoder run(s) "
            f"longer than {protocol.gaps.max_fill_samples} samples; cycles touching them "
            "excluded",
        )
    return fill


def _sync_row(rows: _Rows, reference: str, target: str, res: sync.SyncResult) -> None:
    t = rows.trial
    log.debug("sync %s %s->%s: %s", t.label, reference, target, res)
    rows.add(
        "sync.csv",
        subject=t.subject,
        task=t.task,
        condition=t.condition,
        reference=reference,
        target=target,
        method=res.method,
        offset_s=res.offset_s,
        drift_ppm=res.drift_ppm,
        quality=res.quality,
    )


def _abrupt(protocol: Protocol, ref_t, ref_sig, tgt_t, tgt_sig, *, delay_s: float, smooth_s):
    s = protocol.sync
    search = protocol.movement.sync_event_window_s
    return sync.sync_abrupt_movement(
        ref_t,
        ref_sig,
        tgt_t,
        tgt_sig,
        search_s=search,
        grid_hz=s.grid_hz,
        smooth_s=smooth_s,
        window_s=s.window_s,
        max_lag_s=s.max_lag_s,
        delay_s=delay_s,
        min_snr=s.min_snr,
        ambiguity_ratio=s.ambiguity_ratio,
        separation_s=s.separation_s,
        min_correlation=s.min_correlation,
    )


def _common_clock(rec: Recording, link, target: Stream) -> sync.SyncResult:
    """The ``common-clock`` link: both devices' clock-offset residuals from the devices metadata."""
    devices = rec.devices
    residual = []
    for name in (link.reference, link.target):
        value = devices.get(name, {}).get("clock_offset_residual_s")
        if value is None:
            raise StageError(
                "sync-common-clock",
                f"{rec.path}: device {name!r} has no clock_offset_residual_s; the common-clock "
                "method needs streams recorded on one clock (e.g. an XDF import)",
            )
        residual.append(float(value))
    return sync.sync_common_clock(*residual, target.time_s, target.nominal_rate_hz)


def _burst_signal(raw: Stream, protocol: Protocol) -> tuple[np.ndarray, np.ndarray]:
    """Times (s) and values of the EMG event signal over the stretch the sync search can reach
    (the event window, the correlation window and the largest lag, plus 1 s of filter
    settling), whether or not the whole trial's envelope is computed."""
    s = protocol.sync
    reach = protocol.movement.sync_event_window_s[1] + s.window_s + s.max_lag_s + 1.0
    n = min(int(np.searchsorted(raw.time_s, raw.time_s[0] + reach)) + 1, raw.n_samples)
    end = raw.time_s[n - 1]
    part = Stream(
        raw.topic,
        raw.kind,
        raw.time_s[:n],
        raw.data[:n],
        raw.channels,
        raw.units,
        raw.nominal_rate_hz,
        raw.valid[:n],
        tuple(g for g in raw.gaps if g.t_start_s < end),
    )
    return part.time_s, _emg_burst(_envelope(part, protocol))


def _emg_burst(env) -> np.ndarray:
    """Event signal of the EMG: the envelopes summed over channels, each divided by its median.

    Dividing by each channel's median gives every muscle the same weight relative to its own
    resting level, so a loud channel's noise does not drown the others' burst. NaN counts as 0.
    """
    level = np.nanmedian(env.envelope, axis=0)
    level = np.where(np.isfinite(level) & (level > 0), level, 1.0)
    return np.nansum(env.envelope / level, axis=1)


@dataclass(frozen=True)
class _Clocks:
    """A task trial's limb angle and stream times, all on the reference clock (s)."""

    ref_t0: float  # first sample of the reference stream
    theta_t: np.ndarray  # (n,) times of the limb angle
    theta: np.ndarray  # (n,) limb angle, rad
    trk_t: np.ndarray  # (m,) tracker sample times
    trk_sync: sync.SyncResult
    emg_t: np.ndarray  # (k,) EMG sample times
    encoder_gaps_s: np.ndarray = field(default_factory=lambda: np.empty((0, 2)))  # (k, 2) s


def analyse_task(
    source: Path | Recording,
    trial: TrialId,
    protocol: Protocol,
    calib: calibrate.TrackerCalibration,
    gh: ghfit.SphereFit,
    mvc: dict[str, MvcResult],
    *,
    emg: bool = True,
) -> Outcome:
    """One task trial: sync, P_GH, P_Trk and limb angle, cycles, EMG profiles and peaks.

    ``emg=False`` runs the kinematic stages only (where the tracker is synchronised on the EMG
    burst, i.e. without the robot, the envelope is computed over the sync window only).
    """
    path = _source_path(source)
    rec = _open(source, trial, protocol)
    rows = _Rows(trial)
    if rec.recovered:
        rows.qc(
            "load",
            "warning",
            "recording-recovered",
            f"{path}: not closed cleanly; {rec.recovered_messages} messages recovered",
        )
    tracker = _tracker(rec, protocol, rows)
    raw = rec.stream(protocol.devices.emg.raw_topic)
    env = _envelope(raw, protocol) if emg else None
    clocks = _task_clocks(rec, trial, protocol, tracker, raw, rows)
    means, bounds, keep, p_gh = _task_kinematics(path, protocol, calib, gh, tracker, clocks, rows)
    if trial.condition in protocol.robot_conditions:
        _task_cor_tracking(rows, rec, protocol, p_gh, clocks.trk_t, bounds, keep)
    if emg:
        _task_emg(rows, protocol, raw, env, clocks.emg_t, bounds, mvc)
    return Outcome(rows.tables, TaskSummary(trial, means, int(keep.sum())))


@dataclass(frozen=True)
class TaskSeries:
    """A task trial's kinematics and EMG on its reference clock (s), for export.

    clock: "robot" or "emg", the reference clock. tracker_t: (m,) tracker sample times.
    origins_m: sensor name -> (m, 3) sensor origin in frame O (m), gap-filled, NaN in long gaps.
    p_gh_m: (m, 3) GH centre in O (m). theta_t, theta_rad: (n,) limb-angle times and values.
    joints: the robot joint stream (robot clock = reference clock) or None without the robot.
    emg_t: (k,) EMG sample times; emg: the raw EMG stream (V).
    bounds_s: (c + 1,) cycle boundaries; excluded: (c,) cycles left out of the analysis.
    poses_s: sensor name -> ((m, 3) position m, (m, 4) quaternion) in the tracker frame S, the
        gap-filled samples the analysis maps to O (NaN in long gaps).
    """

    clock: str
    tracker_t: np.ndarray
    origins_m: dict[str, np.ndarray]
    p_gh_m: np.ndarray
    theta_t: np.ndarray
    theta_rad: np.ndarray
    joints: Stream | None
    emg_t: np.ndarray
    emg: Stream
    bounds_s: np.ndarray
    excluded: np.ndarray
    poses_s: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)


def task_series(
    path: Path,
    trial: TrialId,
    protocol: Protocol,
    calib: calibrate.TrackerCalibration,
    gh: ghfit.SphereFit,
) -> TaskSeries:
    """The time series ``analyse_task`` computes on the way to its tables (same stages)."""
    rec = _open(path, trial, protocol)
    rows = _Rows(trial)
    tracker = _tracker(rec, protocol, rows)
    raw = rec.stream(protocol.devices.emg.raw_topic)
    clocks = _task_clocks(rec, trial, protocol, tracker, raw, rows)
    _, bounds, keep, _ = _task_kinematics(path, protocol, calib, gh, tracker, clocks, rows)
    a = protocol.devices.aurora
    origins = {
        name: calibrate.poses_to_frame_o(
            calib.T_S_O, tracker.position[name], tracker.quaternion[name]
        )[0]
        for name in a.sensors
    }
    p_gh = ghfit.gh_trajectory(
        calib.T_S_O,
        tracker.position[a.acromion_sensor],
        tracker.quaternion[a.acromion_sensor],
        gh.center_m,
    )
    robot = trial.condition in protocol.robot_conditions
    return TaskSeries(
        clock="robot" if robot else "emg",
        tracker_t=clocks.trk_t,
        origins_m=origins,
        p_gh_m=p_gh,
        theta_t=clocks.theta_t,
        theta_rad=clocks.theta,
        joints=rec.stream(protocol.devices.robot.joints_topic) if robot else None,
        emg_t=clocks.emg_t,
        emg=raw,
        bounds_s=bounds,
        excluded=~keep,
        poses_s={n: (tracker.position[n], tracker.quaternion[n]) for n in a.sensors},
    )


def _task_clocks(
    rec: Recording,
    trial: TrialId,
    protocol: Protocol,
    tracker: _Tracker,
    raw: Stream,
    rows: _Rows,
) -> _Clocks:
    """Sync every stream onto the reference clock (robot if worn, else EMG); the limb angle."""
    a, m = protocol.devices.aurora, protocol.movement
    ua_speed = sync.angular_speed(tracker.time_s, tracker.quaternion[a.arm_sensor])
    links = {link.target: link for link in protocol.sync.links_for(trial.condition)}
    log.debug("sync %s: %s", trial.label, protocol.sync)
    if trial.condition in protocol.robot_conditions:
        joints = rec.stream(protocol.devices.robot.joints_topic)
        encoders = _encoders(rec.path, joints, protocol, rows)
        if links["emg"].method == "common-clock":
            emg_sync = _common_clock(rec, links["emg"], raw)
        else:
            trig = rec.stream(protocol.devices.robot.trigger_topic)
            _trigger_qc(rows, trig, joints)
            digital = rec.stream(protocol.devices.emg.digital_topic)
            emg_sync = sync.sync_trigger(
                # a repeated event is one edge
                np.unique(trig.time_s[trig.data[:, 0] >= protocol.sync.trigger_threshold]),
                digital.time_s,
                digital.data[:, 0],
                threshold=protocol.sync.trigger_threshold,
                pair_tolerance_s=protocol.sync.pair_tolerance_s,
            )
        _sync_row(rows, "robot", "emg", emg_sync)
        cols = [joints.channels.index(j) for j in protocol.devices.robot.sync_joints]
        if links["aurora"].method == "common-clock":
            trk_sync = _common_clock(rec, links["aurora"], _sensor(rec, protocol, a.arm_sensor))
        else:
            trk_sync = _abrupt(
                protocol,
                joints.time_s,
                sync.joint_speed(joints.time_s, encoders.values[:, cols]),
                tracker.time_s,
                ua_speed,
                delay_s=0.0,
                smooth_s=protocol.sync.smooth_s,
            )
        _sync_row(rows, "robot", "aurora", trk_sync)
        enc = {
            symbol: encoders.values[:, joints.channels.index(c)]
            for symbol, c in zip(
                angles.ENCODER_ANGLES, protocol.devices.robot.limb_angle_joints, strict=True
            )
        }
        theta = angles.limb_angle_from_encoders(trial.task, **enc)
        trk_t = sync.to_reference_time(trk_sync, tracker.time_s)
        return _Clocks(
            joints.time_s[0],
            joints.time_s,
            theta,
            trk_t,
            trk_sync,
            sync.to_reference_time(emg_sync, raw.time_s),
            encoders.long_gaps_s,
        )
    if links["aurora"].method == "common-clock":
        trk_sync = _common_clock(rec, links["aurora"], _sensor(rec, protocol, a.arm_sensor))
    else:
        burst_t, burst = _burst_signal(raw, protocol)
        trk_sync = _abrupt(
            protocol,
            burst_t,
            burst,
            tracker.time_s,
            ua_speed,
            delay_s=protocol.sync.electromechanical_delay_s,
            smooth_s=protocol.sync.emg_smooth_s,
        )
    _sync_row(rows, "emg", "aurora", trk_sync)
    ua = _sensor(rec, protocol, a.arm_sensor)
    q0 = angles.zero_pose(
        tracker.quaternion[a.arm_sensor][_window(ua, m.zero_pose_window_s)],
        max_angle_dev_deg=m.zero_pose_max_angle_dev_deg,
        stream=f"{rec.path} [{ua.topic}]",
    )
    theta = angles.limb_angle_from_tracker(trial.task, tracker.quaternion[a.arm_sensor], q0)
    trk_t = sync.to_reference_time(trk_sync, tracker.time_s)
    return _Clocks(raw.time_s[0], trk_t, theta, trk_t, trk_sync, raw.time_s)


def _task_kinematics(path, protocol, calib, gh, tracker: _Tracker, clocks: _Clocks, rows: _Rows):
    """P_GH and P_Trk in frame O (eq. 6-7), cycles, mean trajectories; trajectories.csv rows."""
    a, m = protocol.devices.aurora, protocol.movement
    p_gh = ghfit.gh_trajectory(
        calib.T_S_O,
        tracker.position[a.acromion_sensor],
        tracker.quaternion[a.acromion_sensor],
        gh.center_m,
    )
    p_trk, _ = calibrate.poses_to_frame_o(
        calib.T_S_O, tracker.position[a.trunk_sensor], tracker.quaternion[a.trunk_sensor]
    )
    theta_t, theta, trk_t = clocks.theta_t, clocks.theta, clocks.trk_t
    seg = segment.segment_repetitions(
        theta_t,
        theta,
        period_s=m.repetition_s,
        n_expected=m.repetitions,
        n_keep=m.analysed_repetitions,
        boundary=_boundary_kind(theta_t, theta, m),
        prominence_fraction=m.prominence_fraction,
        start_s=clocks.ref_t0 + m.sync_event_window_s[1],
        stream=f"{path} limb angle",
    )
    bounds = seg.boundaries_s
    log.debug("segment %s: %s -> %d of %d cycles", path, m, seg.n_cycles, len(seg.peak_times_s))
    long_gaps = (
        sync.to_reference_time(clocks.trk_sync, tracker.long_gaps_s)
        if len(tracker.long_gaps_s)
        else tracker.long_gaps_s
    )
    what = "tracker"
    if len(clocks.encoder_gaps_s):  # encoders are on the reference clock already
        long_gaps = np.concatenate([long_gaps, clocks.encoder_gaps_s])
        what = "tracker or encoder"
    keep = gaps.keep_cycles(
        bounds, long_gaps, min_cycles=protocol.gaps.min_cycles, stream=f"{path} {what}"
    )
    n_excl = int((~keep).sum())
    if n_excl:
        rows.qc(
            "segment",
            "error",
            "cycle-excluded-dropout",
            f"{n_excl} of {len(keep)} cycles excluded: they touch a {what} dropout",
        )
    clock = "robot" if rows.trial.condition in protocol.robot_conditions else "emg"
    t = rows.trial
    for i, (t0, t1) in enumerate(zip(bounds[:-1], bounds[1:], strict=True)):
        rows.add(
            "cycles.csv",
            subject=t.subject,
            task=t.task,
            condition=t.condition,
            cycle=m.repetitions - m.analysed_repetitions + i + 1,
            clock=clock,
            t_start_s=float(t0),
            t_end_s=float(t1),
            excluded=bool(not keep[i]),
        )
    pts = m.cycle_points
    th = segment.cycle_stats(segment.time_normalise(theta_t, theta, bounds, pts), keep)
    gh_c = segment.cycle_stats(segment.time_normalise(trk_t, p_gh, bounds, pts), keep)
    tr_c = segment.cycle_stats(segment.time_normalise(trk_t, p_trk, bounds, pts), keep)
    means = metrics.MeanTrajectories(
        theta_rad=th.mean,
        delta_gh_m=segment.delta_trajectory(gh_c.mean),
        delta_trunk_m=segment.delta_trajectory(tr_c.mean),
    )
    _trajectory_rows(
        rows, "limb_angle", [""], np.rad2deg(th.mean)[:, None], np.rad2deg(th.sd)[:, None], "deg"
    )
    _trajectory_rows(rows, "delta_gh", ["x", "y", "z"], means.delta_gh_m * 1e3, gh_c.sd * 1e3, "mm")
    _trajectory_rows(
        rows, "delta_trunk", ["x", "y", "z"], means.delta_trunk_m * 1e3, tr_c.sd * 1e3, "mm"
    )
    return means, bounds, keep, p_gh


def robot_cor(model, column, protocol: Protocol) -> np.ndarray:
    """(n, 3) the robot's centre of rotation O_GH in O (m, eq. 5) from the passive encoders
    the protocol names; ``column(name)`` gives a joint's (n,) samples (rad)."""
    passive = protocol.devices.robot.passive_joints
    return gh_point(model, np.column_stack([column(j) for j in passive]))


def _task_cor_tracking(rows: _Rows, rec: Recording, protocol: Protocol, p_gh, trk_t, bounds, keep):
    """Robot CoR (passive encoders, eq. 5) against P_GH on the tracker samples: cor_tracking.csv
    rows and the CoR's mean cycle (trajectories.csv ``delta_cor``, from GH's first point).

    A fault here (encoder gaps over too many cycles, say) becomes a qc error for the CoR
    tracking of this trial only; its other results stand.
    """
    joints = rec.stream(protocol.devices.robot.joints_topic)
    model = cached_device_model(str(protocol.robot_model_path))
    cor = robot_cor(model, joints.column, protocol)
    long_gaps = cor_tracking.encoder_long_gaps(
        joints.time_s, joints.valid, joints.nominal_rate_hz, protocol.gaps.max_fill_samples
    )
    use = keep & ~gaps.cycles_touching_gaps(bounds, long_gaps)
    c, t = protocol.cor_tracking, rows.trial
    try:
        if use.sum() < protocol.gaps.min_cycles:
            raise StageError(
                "cor-encoder-gap",
                f"{rec.path} [{joints.topic}]: {int(use.sum())} cycles free of tracker and encoder "
                f"gaps, need {protocol.gaps.min_cycles}; CoR tracking not computed",
            )
        cor_s = cor_tracking.cor_on_samples(joints.time_s, cor, joints.valid, trk_t)
        res = cor_tracking.track(
            trk_t,
            cor_s,
            p_gh,
            np.column_stack([bounds[:-1], bounds[1:]]),
            use,
            max_lag_s=c.max_lag_s,
            lag_min_sd_m=c.lag_min_sd_mm / 1000,
            subtract_noise=c.subtract_noise,
            stream=f"{rec.path} CoR tracking",
        )
        pts = protocol.movement.cycle_points
        cor_c = segment.cycle_stats(segment.time_normalise(trk_t, cor_s, bounds, pts), use)
        gh_c = segment.cycle_stats(segment.time_normalise(trk_t, p_gh, bounds, pts), use)
    except StageError as exc:
        rows.qc("cor_tracking", "error", exc.code, str(exc))
        return
    ident = {"subject": t.subject, "task": t.task, "condition": t.condition}
    for quantity, axis, value, unit in res.rows():
        rows.add("cor_tracking.csv", **ident, quantity=quantity, axis=axis, value=value, unit=unit)
    # Same origin as delta_gh (the GH mean cycle's first point): the static offset shows.
    delta_cor = (cor_c.mean - gh_c.mean[0]) * 1e3
    _trajectory_rows(rows, "delta_cor", ["x", "y", "z"], delta_cor, cor_c.sd * 1e3, "mm")


def _task_emg(rows: _Rows, protocol: Protocol, raw: Stream, env, emg_t, bounds, mvc) -> None:
    """EMG in % MVC cut with the kinematic cycle boundaries: profiles and peaks per muscle."""
    trial, pts = rows.trial, protocol.movement.cycle_points
    usable = _channel_qc(rows, raw, env, tuple(raw.channels), protocol)
    cycles = np.column_stack([bounds[:-1], bounds[1:]])  # (n_cycles, 2) start, end on ref clock
    for i, muscle in enumerate(raw.channels):
        if muscle not in usable:
            continue
        if muscle not in mvc:
            rows.qc("emg", "error", "emg-no-mvc", f"{muscle}: no MVC for this subject; excluded")
            continue
        pct = normalise_to_mvc(env.envelope[:, i], mvc[muscle].mvc_v)
        prof = cycle_profiles(
            emg_t, pct, env.valid, cycles, muscle, pts, protocol.emg.peak_top_fraction
        )
        rows.qc_records(prof.qc, "emg")
        if not np.isfinite(prof.peak):
            continue
        rows.qc_records(check_peak_vs_mvc(prof.peak, muscle, protocol.emg_qc), "emg")
        ident = {"subject": trial.subject, "task": trial.task, "condition": trial.condition}
        rows.add("emg_peaks.csv", **ident, muscle=muscle, peak_pct_mvc=float(prof.peak))
        for k in range(pts):
            rows.add(
                "emg_profiles.csv",
                **ident,
                muscle=muscle,
                point=k,
                mean_pct_mvc=float(prof.mean[k]),
                sd_pct_mvc=float(prof.sd[k]),
            )


def _boundary_kind(time_s: np.ndarray, theta: np.ndarray, m) -> str:
    """``min`` or ``max``: the limb-angle turning point at which cycles start and end.

    With ``cycle_boundary = "zero-pose"`` cycles run between the turning points at the zero-pose
    end of the movement: the extremum closer to the angle held in the zero-pose window.
    """
    if m.cycle_boundary != "zero-pose":
        return m.cycle_boundary
    rel = time_s - time_s[0]
    hold = (rel >= m.zero_pose_window_s[0]) & (rel <= m.zero_pose_window_s[1])
    zero = np.nanmedian(theta[hold])
    return "max" if abs(np.nanmax(theta) - zero) < abs(zero - np.nanmin(theta)) else "min"


def _trajectory_rows(rows: _Rows, quantity: str, axes, mean, sd, unit: str) -> None:
    t = rows.trial
    for j, axis in enumerate(axes):
        for k in range(mean.shape[0]):
            rows.add(
                "trajectories.csv",
                subject=t.subject,
                task=t.task,
                condition=t.condition,
                quantity=quantity,
                axis=axis,
                point=k,
                mean=float(mean[k, j]),
                sd=float(sd[k, j]),
                unit=unit,
            )


# ---------------------------------------------------------------------------------------------
# Subject and cohort


def subject_metrics(
    subject: str, summaries: dict[tuple[str, str], TaskSummary], protocol: Protocol
) -> Outcome:
    """kinematics.csv rows of one subject: RMSE of each HIL condition vs baseline, ROM."""
    out = _Rows(TrialId(subject, ""))
    for task in protocol.tasks:
        baseline = summaries.get((task, "baseline"))
        for condition in protocol.conditions:
            summary = summaries.get((task, condition))
            if summary is None:
                continue
            if condition != "baseline" and baseline is None:
                out.tables.setdefault("qc.csv", []).append(
                    qc_row(
                        subject,
                        task,
                        condition,
                        "metrics",
                        "warning",
                        "no-baseline",
                        "no baseline trial: RMSE against baseline not computed (ROM only)",
                    )
                )
                rom_deg = float(np.rad2deg(metrics.rom(summary.means.theta_rad)))
                rows = [
                    metrics.KinematicRow(
                        subject, task, condition, "limb_angle_rom", "", rom_deg, "deg"
                    )
                ]
            else:
                rows = metrics.kinematic_rows(
                    subject, task, condition, summary.means, baseline.means if baseline else None
                )
            for r in rows:
                out.add("kinematics.csv", **asdict(r))
    return Outcome(out.tables, None)


def cohort_statistics(
    tables: dict[str, pd.DataFrame], protocol: Protocol
) -> tuple[dict[str, pd.DataFrame], list[dict]]:
    """stats_kinematics.csv, stats_emg.csv, emg_changes.csv, stats_cor_tracking.csv,
    descriptives.csv and representative.csv from the per-subject tables, plus qc rows."""
    st, words = protocol.statistics, vocabulary(protocol)
    kin, qc_k = compare_kinematics(
        tables["kinematics.csv"], alpha=st.alpha, normality=st.kinematic_normality, vocabulary=words
    )
    emg, qc_e = compare_emg(
        tables["emg_peaks.csv"],
        alpha=st.alpha,
        adjust=st.adjust,
        normality=st.emg_normality,
        vocabulary=words,
    )
    cor, qc_c = compare_cor_tracking(
        tables["cor_tracking.csv"],
        alpha=st.alpha,
        normality=st.kinematic_normality,
        vocabulary=words,
    )
    changes = emg_changes(tables["emg_peaks.csv"], words)
    out = {
        "stats_kinematics.csv": kin,
        "stats_emg.csv": emg,
        "emg_changes.csv": changes,
        "stats_cor_tracking.csv": cor,
        "descriptives.csv": group_descriptives(
            tables["kinematics.csv"],
            tables["emg_peaks.csv"],
            tables["cor_tracking.csv"],
            vocabulary=words,
        ),
        "representative.csv": median_distance_scores(tables["kinematics.csv"]),
    }
    return out, [*qc_k, *qc_e, *qc_c]


def cohort_spm(
    tables: dict[str, pd.DataFrame], protocol: Protocol, map_fn: Callable = map
) -> tuple[dict[str, pd.DataFrame], list[dict]]:
    """spm_clusters.csv, spm_curves.csv and group_curves.csv (the mean ± SD bands the SPM
    figures draw) from the mean-cycle tables, plus qc rows; ``map_fn`` runs the families
    (``pipeline.stats.spm.spm_tables``)."""
    st = protocol.statistics
    settings = SpmSettings(st.alpha, st.spm.correction, st.spm.permutations, st.spm.seed)
    words = vocabulary(protocol)
    clusters, curves, qc = spm_tables(
        tables["trajectories.csv"], tables["emg_profiles.csv"], settings, map_fn, vocabulary=words
    )
    bands = group_curves(tables["trajectories.csv"], tables["emg_profiles.csv"], words)
    return {"spm_clusters.csv": clusters, "spm_curves.csv": curves, "group_curves.csv": bands}, qc
