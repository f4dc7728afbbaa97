"""What a view of one task trial shows, on the trial's reference clock: the analysis' own series.

Everything comes from the pipeline's stages as the study runs them (``analysis.task_series``,
``analysis.robot_cor``, the analysis' EMG envelope, ``normalise_to_mvc``,
``cor_tracking.cor_on_samples``):
the view draws what the analysis used, and computes nothing of its own but differences for the
Plot panel.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.config.layout import TrialId
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.recording.types import Recording
from pipeline.robot.model import DeviceModel, cached_device_model
from pipeline.stages import cor_tracking
from pipeline.stages.calibrate import TrackerCalibration
from pipeline.stages.emg_cycles import normalise_to_mvc
from pipeline.stages.ghfit import SphereFit

#: Highest rate (Hz) at which the EMG envelopes are published: the envelope is a moving average
#: of a tenth of a second, so 100 Hz keeps its shape, and the file stays small.
EMG_VIEW_RATE_HZ = 100.0


@dataclass(frozen=True)
class ViewSeries:
    """One task trial as the view shows it; times (s) on the reference clock (``clock``).

    model: the robot's device model, or None without the robot (baseline).
    robot_t: (n,) robot sample times; q: (n, n_joints) joint values (rad, m), model order,
        NaN where an encoder is missing; cor_m: (n, 3) the passive chain's centre of rotation
        (O_GH) in O, m.
    tracker_t: (m,) tracker sample times; poses_s: sensor -> ((m, 3) m, (m, 4)) in S;
        origins_m: sensor -> (m, 3) in O, m; p_gh_m: (m, 3) GH centre in O, m.
    cor_error_m: (m, 3) CoR - P_GH at the tracker samples (NaN outside the robot's samples).
    theta_t, theta_rad: the limb angle. bounds_s, excluded: the cycles.
    emg_t: (k,) envelope times; emg_pct: muscle -> (k,) envelope, % MVC (NaN: invalid).
    trigger_t, trigger_level: the sync trigger's level changes.
    """

    trial: TrialId
    clock: str
    calibration: TrackerCalibration
    gh: SphereFit
    model: DeviceModel | None
    robot_t: np.ndarray
    q: np.ndarray
    cor_m: np.ndarray
    tracker_t: np.ndarray
    poses_s: dict[str, tuple[np.ndarray, np.ndarray]]
    origins_m: dict[str, np.ndarray]
    p_gh_m: np.ndarray
    cor_error_m: np.ndarray
    theta_t: np.ndarray
    theta_rad: np.ndarray
    bounds_s: np.ndarray
    excluded: np.ndarray
    emg_t: np.ndarray
    emg_pct: dict[str, np.ndarray]
    trigger_t: np.ndarray
    trigger_level: np.ndarray
    trunk_sensor: str
    arm_sensor: str
    acromion_sensor: str


def joint_matrix(model: DeviceModel, joints) -> np.ndarray:
    """(n, n_joints) q in model order from a robot joint stream (its channels named as joints)."""
    return np.column_stack([joints.column(name) for name in model.joint_names])


def delta_from_cycle_start(t: np.ndarray, p: np.ndarray, bounds_s: np.ndarray) -> np.ndarray:
    """(m, 3) ``p(t) - p(start of the cycle holding t)``, NaN outside the cycles.

    Averaged over the cycles, this is the ΔP trajectory of the analysis (the mean cycle minus its
    first point); the start value is ``p`` interpolated linearly at the boundary time.
    """
    out = np.full_like(p, np.nan)
    for t0, t1 in zip(bounds_s[:-1], bounds_s[1:], strict=True):
        inside = (t >= t0) & (t < t1)
        start = np.array([np.interp(t0, t, p[:, j]) for j in range(p.shape[1])])
        out[inside] = p[inside] - start
    return out


def level_changes(t: np.ndarray, level: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The samples where a digital level differs from the previous one (the first included)."""
    keep = np.ones(len(level), bool)
    keep[1:] = level[1:] != level[:-1]
    return t[keep], level[keep]


def view_series(
    rec: Recording,
    trial: TrialId,
    protocol: Protocol,
    calib: TrackerCalibration,
    gh: SphereFit,
    mvc_v: dict[str, float],
) -> ViewSeries:
    """The view of task trial ``rec`` with the subject's calibration, GH fit and MVCs (V)."""
    s = analysis.task_series(rec, trial, protocol, calib, gh)
    a, r = protocol.devices.aurora, protocol.devices.robot
    model = None
    robot_t, q, cor = np.empty(0), np.empty((0, 0)), np.empty((0, 3))
    cor_err = np.full_like(s.p_gh_m, np.nan)
    if s.joints is not None:
        model = cached_device_model(str(protocol.robot_model_path))
        robot_t, q = s.joints.time_s, joint_matrix(model, s.joints)
        cor = analysis.robot_cor(model, s.joints.column, protocol)
        cor_s = cor_tracking.cor_on_samples(robot_t, cor, s.joints.valid, s.tracker_t)
        cor_err = cor_s - s.p_gh_m
        trig = rec.stream(r.trigger_topic)
        trig_t, trig_level = trig.time_s, trig.data[:, 0]
    else:
        dig = rec.stream(protocol.devices.emg.digital_topic)  # on the EMG clock = reference
        trig_t, trig_level = level_changes(s.emg_t, dig.data[:, 0])
    env = analysis._envelope(s.emg, protocol)
    step = max(1, int(np.ceil(s.emg.nominal_rate_hz / EMG_VIEW_RATE_HZ)))
    emg_pct = {}
    for i, muscle in enumerate(s.emg.channels):
        if muscle in mvc_v:
            pct = normalise_to_mvc(env.envelope[:, i], mvc_v[muscle])
            emg_pct[muscle] = np.where(env.valid, pct, np.nan)[::step]
    return ViewSeries(
        trial=trial,
        clock=s.clock,
        calibration=calib,
        gh=gh,
        model=model,
        robot_t=robot_t,
        q=q,
        cor_m=cor,
        tracker_t=s.tracker_t,
        poses_s=s.poses_s,
        origins_m=s.origins_m,
        p_gh_m=s.p_gh_m,
        cor_error_m=cor_err,
        theta_t=s.theta_t,
        theta_rad=s.theta_rad,
        bounds_s=s.bounds_s,
        excluded=s.excluded,
        emg_t=s.emg_t[::step],
        emg_pct=emg_pct,
        trigger_t=np.asarray(trig_t, float),
        trigger_level=np.asarray(trig_level, float),
        trunk_sensor=a.trunk_sensor,
        arm_sensor=a.arm_sensor,
        acromion_sensor=a.acromion_sensor,
    )
