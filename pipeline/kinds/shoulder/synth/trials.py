"""Build the streams and the ground truth of one trial (no file I/O here).

A ``TrialData`` holds the recording's streams as arrays ready for ``RecordingWriter.write_streams``
and the truth pieces the cohort collects. With ``sensors=False`` only what the truth needs is
computed (motion, clean EMG), which is the fast truth-only path; the random streams are keyed by
purpose (``seeds.rng``), so the truth is identical either way.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.config.layout import TrialId
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.synth import emg as emg_model
from pipeline.kinds.shoulder.synth import robot, tracker, truth
from pipeline.kinds.shoulder.synth.cor_tracking import chain_cor, draw_tracking
from pipeline.kinds.shoulder.synth.motion import make_cor_motion, make_task_motion
from pipeline.kinds.shoulder.synth.subject import Subject
from pipeline.recording.writer import DEFAULT_BLOCK_S
from pipeline.robot.model import cached_device_model
from pipeline.stages.cor_tracking import track
from pipeline.synth.clocks import ROBOT_CLOCK, DeviceClock, regular_times, relation
from pipeline.synth.seeds import rng
from pipeline.synth.spec import CohortSpec

HOST_OFFSET_S = 10.0  # host receive time = true time + this + a fixed latency (log times >= 0)
HOST_LATENCY_S = 0.003


@dataclass
class TrialData:
    trial: TrialId
    streams: dict = field(default_factory=dict)  # topic -> {kind, channels, units, rate, arrays}
    sync_rows: list = field(default_factory=list)
    cycle_rows: list = field(default_factory=list)
    fault_rows: list = field(default_factory=list)
    trajectory: dict | None = None
    mean_cycle: truth.MeanCycle | None = None
    emg_peaks: dict = field(default_factory=dict)  # muscle -> % MVC
    mvc: dict = field(default_factory=dict)  # muscle -> V
    motion: object = None  # the trial's TaskMotion / CorMotion (noise-free model)
    cor_tracking_rows: list = field(default_factory=list)  # HIL trials: cor_tracking.csv truth


@dataclass(frozen=True)
class Context:
    spec: CohortSpec
    protocol: Protocol
    seed: int
    subject: Subject
    faults: tuple[dict, ...]  # this subject's fault entries

    def faults_for(self, trial: TrialId, kind: str) -> list[dict]:
        key = trial.filename.removeprefix(f"{trial.subject}_").removesuffix(".mcap")
        return [f for f in self.faults if f.get("trial") == key and f.get("kind") == kind]


def _host(t_true: np.ndarray) -> np.ndarray:
    return t_true + HOST_OFFSET_S + HOST_LATENCY_S


def _draw_clock(ctx: Context, g: np.random.Generator, section: str) -> DeviceClock:
    s = ctx.spec
    start = g.uniform(-1, 1) * s.num("timing", "start_jitter_s")
    offset = g.uniform(-1, 1) * s.num(section, "offset_max_s")
    drift = g.uniform(-1, 1) * s.num(section, "drift_max_ppm")
    # The stream's first sample is at true time ``start``: t0_dev + offset = start.
    return DeviceClock(t0_dev=float(start - offset), offset_s=float(offset), drift_ppm=float(drift))


def _samples(clock: DeviceClock, rate: float, t_end_true: float):
    """Device and true times of a stream sampled regularly on ``clock`` until ``t_end_true``."""
    t_first = float(clock.to_true(clock.t0_dev))
    n = int(np.floor((t_end_true - t_first) * rate)) + 1
    t_dev = regular_times(clock.t0_dev, rate, n)
    return t_dev, clock.to_true(t_dev)


def _sync_row(trial: TrialId, reference: str, target: str, method: str, ref, tgt, quality=1.0):
    offset, drift = relation(ref, tgt)
    return {
        "subject": trial.subject,
        "task": trial.task,
        "condition": trial.condition,
        "reference": reference,
        "target": target,
        "method": method,
        "offset_s": offset,
        "drift_ppm": drift,
        "quality": quality,
    }


def _fault_row(trial: TrialId, kind: str, target: str = "", start=np.nan, end=np.nan, detail=""):
    return {
        "subject": trial.subject,
        "trial": trial.filename,
        "kind": kind,
        "target": target,
        "start_s": float(start),
        "end_s": float(end),
        "detail": detail,
    }


# -- sensors -------------------------------------------------------------------------------------


def _aurora_streams(ctx: Context, td: TrialData, motion, clock: DeviceClock, t_end: float, g):
    a = ctx.protocol.devices.aurora
    t_dev, t_true = _samples(clock, a.rate_hz, t_end)
    poses = tracker.sensor_poses_o(ctx.subject, motion.state(t_true))
    for name in a.sensors:
        R_s, p_s = tracker.to_s(ctx.subject, *poses[name])
        data, valid = _measure(ctx, R_s, p_s, g)
        for f in ctx.faults_for(td.trial, "tracker-dropout"):
            if f.get("sensor", a.arm_sensor) != name:
                continue
            i0 = int(round(float(f.get("start_s", 20.0)) * a.rate_hz))
            k = int(f.get("samples", 12))
            valid[i0 : i0 + k] = False
            data[i0 : i0 + k] = np.nan
            td.fault_rows.append(
                _fault_row(
                    td.trial,
                    "tracker-dropout",
                    name,
                    t_dev[i0],
                    t_dev[min(i0 + k, len(t_dev)) - 1],
                    f"{k} samples missing (aurora clock)",
                )
            )
        _pose_stream(td, name, t_dev, t_true, data, valid, a.rate_hz)
    return t_dev, t_true


def _measure(ctx: Context, R_s, p_s, g):
    s = ctx.spec
    return tracker.measure(
        R_s,
        p_s,
        g,
        position_noise_m=s.num("tracker", "position_noise_m"),
        orientation_noise_deg=s.num("tracker", "orientation_noise_deg"),
        error_mm=s.num("tracker", "error_mm"),
        dropout_rate=s.num("tracker", "dropout_rate"),
        dropout_max=int(s.num("tracker", "dropout_max_samples")),
    )


def _pose_stream(td: TrialData, name, t_dev, t_true, data, valid, rate):
    td.streams[f"/aurora/{name}"] = {
        "kind": "pose",
        "rate": rate,
        "time_s": t_dev,
        "data": data,
        "valid": valid,
        "host_time_s": _host(t_true),
    }


def _emg_recorded(ctx: Context, td: TrialData, clean, t_dev, speed_norm, g) -> np.ndarray:
    s, e = ctx.spec, ctx.protocol.devices.emg
    x = emg_model.contaminate(s, clean, t_dev, speed_norm, g, e.rate_hz)
    for f in ctx.faults_for(td.trial, "emg-detached"):
        i = e.muscles.index(f["muscle"])
        x[i] = g.normal(0.0, 2e-7, t_dev.size)
        td.fault_rows.append(_fault_row(td.trial, "emg-detached", f["muscle"], t_dev[0], t_dev[-1]))
    for f in ctx.faults_for(td.trial, "emg-saturation"):
        i = e.muscles.index(f["muscle"])
        gain = float(f.get("gain", 12.0))
        x[i] *= gain
        td.fault_rows.append(
            _fault_row(
                td.trial,
                "emg-saturation",
                f["muscle"],
                t_dev[0],
                t_dev[-1],
                f"gain x{gain:g}, clipped at +-{e.adc_limit_v:g} V",
            )
        )
    return emg_model.adc(x, e.adc_limit_v, s.num("emg", "lsb_v"))


def _emg_streams(td: TrialData, t_dev, t_true, samples, levels, muscles):
    host = _host(t_true)
    td.streams["/emg/raw"] = {
        "kind": "emg",
        "channels": tuple(muscles),
        "units": ("V",) * len(muscles),
        "rate": 1.0 / (t_dev[1] - t_dev[0]) if t_dev.size > 1 else 1000.0,
        "time_s": t_dev,
        "data": samples,
        "host_time_s": host,
    }
    td.streams["/emg/digital"] = {
        "kind": "digital",
        "channels": ("trigger",),
        "units": ("1",),
        "time_s": t_dev,
        "data": levels[:, None],
        "host_time_s": host,
    }


def _drop_emg_blocks(ctx: Context, td: TrialData, t_dev: np.ndarray) -> None:
    """Fault: the EMG system loses the blocks covering ``start_s`` .. ``start_s + duration_s``
    (from the stream's first sample) on both of its topics, as a wireless link would."""
    for f in ctx.faults_for(td.trial, "emg-dropped-blocks"):
        start, duration = float(f["start_s"]), float(f.get("duration_s", 0.3))
        first, last = int(start / DEFAULT_BLOCK_S), int((start + duration) / DEFAULT_BLOCK_S)
        blocks = tuple(range(first, last + 1))
        for topic in ("/emg/raw", "/emg/digital"):
            td.streams[topic]["drop_blocks"] = blocks
        td.fault_rows.append(
            _fault_row(
                td.trial,
                "emg-dropped-blocks",
                "emg",
                t_dev[0] + first * DEFAULT_BLOCK_S,
                t_dev[0] + (last + 1) * DEFAULT_BLOCK_S,
                f"{len(blocks)} blocks lost",
            )
        )


# -- trials --------------------------------------------------------------------------------------


def task_trial(ctx: Context, task: str, condition: str, *, sensors: bool = True) -> TrialData:
    """One task trial (any condition), with its truth."""
    p, s, subj = ctx.protocol, ctx.spec, ctx.subject
    trial = TrialId(subj.label, task, condition)
    td = TrialData(trial)
    name = trial.filename
    hil = condition in p.robot_conditions
    no_event = bool(ctx.faults_for(trial, "missing-sync-event"))
    motion = make_task_motion(
        s,
        p,
        subj,
        task,
        condition,
        rng(ctx.seed, subj.index, name, "motion"),
        sync_event=not no_event,
    )
    if no_event:
        td.fault_rows.append(
            _fault_row(trial, "missing-sync-event", "aurora", detail="no abrupt movement")
        )
    cycles = motion.cycles
    analysed = truth.analysed_cycles(cycles, p.movement.analysed_repetitions)
    td.motion = motion
    td.mean_cycle = truth.mean_cycle(motion, analysed, p.movement.cycle_points)
    gc = rng(ctx.seed, subj.index, name, "clock")
    aurora_clock = _draw_clock(ctx, gc, "tracker")
    emg_clock = _draw_clock(ctx, gc, "emg")
    t_end = motion.t_end
    # EMG: clean signal (truth) and recording.
    e = p.devices.emg
    t_emg, t_emg_true = _samples(emg_clock, e.rate_hz, t_end + gc.uniform(0, 0.2))
    fx = subj.effects[(task, condition)]
    act = emg_model.task_activation(
        s, motion, e.muscles, fx.emg_peak, t_emg_true, p.sync.electromechanical_delay_s
    )
    carrier = emg_model.carrier(
        rng(ctx.seed, subj.index, name, "emg-carrier"),
        len(e.muscles),
        t_emg.size,
        s.vec("emg", "carrier_band_hz", n=2),
        e.rate_hz,
    )
    clean = subj.emg_gain_v[:, None] * act * carrier
    env = truth.envelope(t_emg, clean.T, e.rate_hz, p.emg)
    cycles_emg = emg_clock.from_true(analysed)
    td.emg_peaks = {
        m: truth.trial_peak(t_emg, env[:, i], 1.0, cycles_emg, p.emg.peak_top_fraction)
        for i, m in enumerate(e.muscles)
    }  # % of 1 V: divided by the MVC later
    cyc_emg = emg_clock.from_true(cycles)
    cyc_aur = aurora_clock.from_true(cycles)
    first = len(cycles) - p.movement.analysed_repetitions
    for k, (t0, t1) in enumerate(cycles):
        td.cycle_rows.append(
            {
                "subject": subj.label,
                "task": task,
                "condition": condition,
                "cycle": k + 1,
                "analysed": k >= first,
                "t_start_s": t0,
                "t_end_s": t1,
                "t_far_s": motion.turn_t[2 * k + 1],
                "t_start_emg_s": cyc_emg[k, 0],
                "t_end_emg_s": cyc_emg[k, 1],
                "t_start_aurora_s": cyc_aur[k, 0],
                "t_end_aurora_s": cyc_aur[k, 1],
            }
        )
    t_traj = np.arange(0.0, t_end, 1.0 / p.devices.robot.rate_hz)
    st = motion.state(t_traj)
    td.trajectory = {
        "t_s": t_traj,
        "limb_angle_deg": st["theta_deg"],
        "p_gh_mm": st["gh"] * 1000,
        "p_trk_mm": st["trunk"] * 1000,
        "cycles_s": cycles,
        "t_event_s": np.array(motion.t_event),
    }
    if hil:
        td.sync_rows.append(_sync_row(trial, "robot", "emg", "trigger", ROBOT_CLOCK, emg_clock))
        td.sync_rows.append(
            _sync_row(trial, "robot", "aurora", "abrupt-movement", ROBOT_CLOCK, aurora_clock)
        )
        td.cor_tracking_rows = _cor_truth(ctx, trial, motion, condition == "locked", analysed)
    else:
        td.sync_rows.append(
            _sync_row(trial, "emg", "aurora", "abrupt-movement", emg_clock, aurora_clock)
        )
    if not sensors:
        return td
    g = rng(ctx.seed, subj.index, name, "sensors")
    speed = np.gradient(motion.limb_angle_deg(t_emg_true), t_emg_true)
    speed_norm = speed / max(float(np.max(np.abs(speed))), 1e-9)
    samples = _emg_recorded(ctx, td, clean, t_emg, speed_norm, g)
    levels = np.zeros(t_emg.size, dtype=np.int64)
    if hil:
        pulse = s.num("robot", "trigger_pulse_s")
        margin = s.num("robot", "trigger_margin_s")
        edges = np.array([margin, margin + pulse, t_end - margin - pulse, t_end - margin])
        for r, f in edges.reshape(2, 2):
            levels[(t_emg_true >= r) & (t_emg_true < f)] = 1
        td.streams["/robot/trigger"] = {
            "kind": "trigger",
            "time_s": edges,
            "data": np.array([[1], [0], [1], [0]]),
            "host_time_s": _host(edges),
        }
        _robot_stream(ctx, td, motion, task, condition == "locked")
    _emg_streams(td, t_emg, t_emg_true, samples, levels, e.muscles)
    _drop_emg_blocks(ctx, td, t_emg)
    _aurora_streams(ctx, td, motion, aurora_clock, t_end + gc.uniform(0, 0.2), g)
    return td


def _robot_cor(ctx: Context, motion):
    """Robot sample times (s), the noise-free state there and the chain's O_GH (n, 3) m."""
    r = ctx.protocol.devices.robot
    n = int(np.floor(motion.t_end * r.rate_hz)) + 1
    t = regular_times(0.0, r.rate_hz, n)
    st = motion.state(t)
    model = draw_tracking(ctx.spec, ctx.seed, ctx.subject.index)
    return t, st, chain_cor(model, t, st["gh"])


def _cor_truth(ctx: Context, trial: TrialId, motion, locked: bool, analysed) -> list[dict]:
    """cor_tracking.csv truth rows: the stage on the noise-free CoR and GH (robot clock)."""
    t, st, cor = _robot_cor(ctx, motion)
    if locked:
        cor = np.broadcast_to(cor[:1], cor.shape)
    c = ctx.protocol.cor_tracking
    res = track(
        t,
        cor,
        st["gh"],
        analysed,
        np.ones(len(analysed), bool),
        max_lag_s=c.max_lag_s,
        lag_min_sd_m=c.lag_min_sd_mm / 1000,
        subtract_noise=False,  # noise-free: nothing to subtract
        stream=f"{trial.filename} truth",
    )
    ident = {"subject": trial.subject, "task": trial.task, "condition": trial.condition}
    return [{**ident, "quantity": q, "axis": a, "value": v, "unit": u} for q, a, v, u in res.rows()]


def _robot_stream(ctx: Context, td: TrialData, motion, task: str, locked: bool):
    p, s = ctx.protocol, ctx.spec
    r = p.devices.robot
    t, st, cor = _robot_cor(ctx, motion)
    q = robot.encoders(
        cached_device_model(str(p.robot_model_path)),
        task,
        locked,
        st["theta_deg"],
        cor,
        st["yaw"],
        ctx.subject.p7_m,
        joints=r.joints,
        units=r.units,
        counts_per_rev=s.num("robot", "encoder_counts_per_rev"),
        slider_res_m=s.num("robot", "slider_resolution_m"),
        elbow=int(s.num("robot", "elbow")),
    )
    td.streams["/robot/joints"] = {
        "kind": "joints",
        "rate": r.rate_hz,
        "time_s": t,
        "data": q,
        "host_time_s": _host(t),
    }


def calib_trial(ctx: Context) -> TrialData:
    """CAL sensor static at the end B of the calibration link (robot at its zero pose)."""
    p, s, subj = ctx.protocol, ctx.spec, ctx.subject
    td = TrialData(TrialId(subj.label, "calib"))
    name = td.trial.filename
    gc = rng(ctx.seed, subj.index, name, "clock")
    clock = _draw_clock(ctx, gc, "tracker")
    a = p.devices.aurora
    t_dev, t_true = _samples(clock, a.rate_hz, s.num("calib", "duration_s"))
    T_B_O = np.array(p.calibration.T_B_O)
    T_B_S = np.linalg.inv(subj.T_S_O) @ T_B_O
    n = t_dev.size
    data, valid = _measure(
        ctx,
        np.broadcast_to(T_B_S[:3, :3], (n, 3, 3)),
        np.broadcast_to(T_B_S[:3, 3], (n, 3)),
        rng(ctx.seed, subj.index, name, "sensors"),
    )
    _pose_stream(td, a.calibration_sensor, t_dev, t_true, data, valid, a.rate_hz)
    return td


def cor_trial(ctx: Context) -> TrialData:
    """Extended arm sweeping an eighth of a sphere around the GH centre."""
    s, subj = ctx.spec, ctx.subject
    td = TrialData(TrialId(subj.label, "cor"))
    name = td.trial.filename
    motion = make_cor_motion(s, subj, rng(ctx.seed, subj.index, name, "motion"))
    td.motion = motion
    clock = _draw_clock(ctx, rng(ctx.seed, subj.index, name, "clock"), "tracker")
    _aurora_streams(
        ctx, td, motion, clock, motion.t_end, rng(ctx.seed, subj.index, name, "sensors")
    )
    return td


def mvc_trial(ctx: Context, muscle: str, *, sensors: bool = True) -> TrialData:
    """Three contractions of the tested muscle (protocol [mvc]), EMG only."""
    p, s, subj = ctx.protocol, ctx.spec, ctx.subject
    td = TrialData(TrialId(subj.label, f"mvc-{muscle}"))
    name = td.trial.filename
    e, mv = p.devices.emg, p.mvc
    lead = s.num("timing", "mvc_lead_s")
    windows = [
        (
            lead + k * (mv.contraction_s + mv.rest_s),
            lead + k * (mv.contraction_s + mv.rest_s) + mv.contraction_s,
        )
        for k in range(mv.contractions)
    ]
    t_end = windows[-1][1] + mv.rest_s
    clock = _draw_clock(ctx, rng(ctx.seed, subj.index, name, "clock"), "emg")
    t_dev, t_true = _samples(clock, e.rate_hz, t_end)
    gm = rng(ctx.seed, subj.index, name, "motion")
    act = emg_model.mvc_activation(s, e.muscles.index(muscle), len(e.muscles), t_true, windows, gm)
    carrier = emg_model.carrier(
        rng(ctx.seed, subj.index, name, "emg-carrier"),
        len(e.muscles),
        t_dev.size,
        s.vec("emg", "carrier_band_hz", n=2),
        e.rate_hz,
    )
    clean = subj.emg_gain_v[:, None] * act * carrier
    i = e.muscles.index(muscle)
    env = truth.envelope(t_dev, clean[i][:, None], e.rate_hz, p.emg)[:, 0]
    windows_dev = clock.from_true(np.array(windows))
    td.mvc = {muscle: truth.mvc_value(t_dev, env, windows_dev)}
    if not sensors:
        return td
    g = rng(ctx.seed, subj.index, name, "sensors")
    samples = _emg_recorded(ctx, td, clean, t_dev, None, g)
    _emg_streams(td, t_dev, t_true, samples, np.zeros(t_dev.size, dtype=np.int64), e.muscles)
    return td


def calibration_rows(ctx: Context) -> list[dict]:
    """calibration.csv truth of one subject."""
    subj, p = ctx.subject, ctx.protocol
    T_B_S = np.linalg.inv(subj.T_S_O) @ np.array(p.calibration.T_B_O)
    angle = np.degrees(np.arccos(np.clip((np.trace(T_B_S[:3, :3]) - 1) / 2, -1, 1)))
    vals = [
        ("gh_center_x", subj.p_gh_am[0] * 1000, "mm"),
        ("gh_center_y", subj.p_gh_am[1] * 1000, "mm"),
        ("gh_center_z", subj.p_gh_am[2] * 1000, "mm"),
        ("gh_radius", subj.gh_radius_m * 1000, "mm"),
        ("cor_residual_rms", 0.0, "mm"),
        ("calib_position_x", T_B_S[0, 3] * 1000, "mm"),
        ("calib_position_y", T_B_S[1, 3] * 1000, "mm"),
        ("calib_position_z", T_B_S[2, 3] * 1000, "mm"),
        ("calib_rotation_deg", angle, "deg"),
    ]
    return [
        {"subject": subj.label, "quantity": q, "value": float(v), "unit": u} for q, v, u in vals
    ]
