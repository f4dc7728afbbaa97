"""Noise-free movement of one trial on the true (robot) clock: limb angle, GH centre, trunk.

Task trials (Pan et al. 2023, III-D; protocol [movement]): the arm holds the zero pose, makes the abrupt
sync movement (a brief Gaussian jerk of the limb angle) inside the protocol's sync-event window,
returns to the zero pose, then performs ``repetitions`` back-and-forth repetitions of about
``repetition_s`` each. Between turning points the limb angle follows a half cosine, so it is
smooth and its turning points (the true cycle boundaries) are known exactly.

Limb angle θ_lb (deg) and zero poses follow eq. 10-12 with the NESM-γ DH zero configuration:
- abd-frontal: θ_lb = elevation in the frontal plane; zero pose = arm lateral, horizontal (90°);
- flex-sagittal: θ_lb = elevation in the sagittal plane; zero pose = arm forward, horizontal (90°);
- flex-horizontal: θ_lb = azimuth of the horizontal arm from +x (lateral) towards +y; zero pose =
  arm lateral (0°); horizontal flexion brings the arm forward.
A cycle starts and ends at the turning point at the zero-pose end (maxima of θ_lb for abd-frontal
and flex-sagittal, minima for flex-horizontal).

Shoulder complex: the GH centre moves with the excursion x = (θ_lb - zero) / (far_nominal - zero)
as ``gain * amp * x**exponent`` per axis (scapulohumeral rhythm: z falls as the arm is lowered;
protraction: y grows as the arm comes forward in horizontal flexion); the trunk (SC sensor) moves
by ``trunk * x`` and yaws by ``yaw * x``. Conditions change gain, trunk and range (subject.py).
In HIL trials both also deviate from the pattern on the axes the task does not drive: a far-end
term (in ``gh_disp`` / ``trunk_disp``) and a mid-range ``bulge * 4 x (1 - x)`` (x clipped at 0).
A cohort spec's ``[[spm_windows]]`` add displacements confined to a window of the cycle
(``pipeline.kinds.shoulder.synth.windows``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.synth import windows
from pipeline.kinds.shoulder.synth.subject import Subject, TaskEffects
from pipeline.synth.geometry import rot
from pipeline.synth.spec import CohortSpec

TASK_AXIS = {"abd-frontal": "y", "flex-sagittal": "x", "flex-horizontal": "z"}


@dataclass(frozen=True)
class TaskMotion:
    """Analytic movement of one task trial; evaluate with ``state(t)`` (t on the true clock, s)."""

    task: str
    zero_deg: float
    far_nominal_deg: float
    turn_t: np.ndarray  # (2R+1,) turning-point times, s (even indices: zero-pose end)
    turn_deg: np.ndarray  # (2R+1,) limb angle at the turning points, deg
    t_event: float  # centre of the sync jerk, s (NaN: no sync movement)
    jerk_deg: float
    jerk_sd_s: float
    t_end: float
    gh_zero: np.ndarray  # (3,) m
    trunk_zero: np.ndarray  # (3,) m
    gh_disp: np.ndarray  # (3,) gain * amp, m
    gh_exponent: np.ndarray  # (3,)
    trunk_disp: np.ndarray  # (3,) m
    yaw_rad: float
    scapula_ratio: float
    gh_bulge: np.ndarray  # (3,) mid-range deviation of the GH centre, m
    trunk_bulge: np.ndarray  # (3,) mid-range deviation of the trunk, m
    windows: tuple = ()  # windowed condition differences (pipeline.kinds.shoulder.synth.windows.Window)

    @property
    def cycles(self) -> np.ndarray:
        """(R, 2) true cycle boundaries [t_start, t_end], s."""
        t = self.turn_t[::2]
        return np.stack([t[:-1], t[1:]], axis=1)

    def limb_angle_deg(self, t, jerk: bool = True) -> np.ndarray:
        """θ_lb (deg) at true times ``t`` (n,); ``jerk=False`` leaves out the sync movement."""
        t = np.asarray(t, dtype=float)
        tt, vv = self.turn_t, self.turn_deg
        k = np.clip(np.searchsorted(tt, t, side="right") - 1, 0, len(tt) - 2)
        s = np.clip((t - tt[k]) / (tt[k + 1] - tt[k]), 0.0, 1.0)
        theta = vv[k] + (vv[k + 1] - vv[k]) * (1.0 - np.cos(np.pi * s)) / 2.0
        if jerk and np.isfinite(self.t_event):
            sign = -1.0 if self.zero_deg > self.far_nominal_deg else 1.0
            theta = theta + sign * self.jerk_deg * np.exp(
                -0.5 * ((t - self.t_event) / self.jerk_sd_s) ** 2
            )
        return theta

    def excursion(self, theta_deg) -> np.ndarray:
        return (np.asarray(theta_deg) - self.zero_deg) / (self.far_nominal_deg - self.zero_deg)

    def state(self, t) -> dict:
        """Noise-free state at times ``t`` (n,): limb angle (deg), GH and trunk positions (n, 3) m,
        trunk yaw (n,) rad, humerus and scapula orientations (n, 3, 3)."""
        theta = self.limb_angle_deg(t)
        x = self.excursion(theta)
        xc = np.clip(x, 0.0, None)
        bulge = (4.0 * xc * (1.0 - xc))[:, None]
        gh = self.gh_zero + self.gh_disp * xc[:, None] ** self.gh_exponent + self.gh_bulge * bulge
        trunk = self.trunk_zero + self.trunk_disp * x[:, None] + self.trunk_bulge * bulge
        if self.windows:
            starts = self.turn_t[::2]
            gh = gh + windows.displacement(self.windows, "delta_gh", t, starts)
            trunk = trunk + windows.displacement(self.windows, "delta_trunk", t, starts)
        yaw = self.yaw_rad * x
        delta = np.radians(theta - self.zero_deg)
        axis = TASK_AXIS[self.task]
        if self.task == "abd-frontal":
            arm = rot("y", -delta)  # lowering the lateral arm: positive rotation about +y
        elif self.task == "flex-sagittal":
            arm = rot("x", delta) @ rot("z", np.pi / 2)
        else:
            arm = rot("z", delta)
        scap = rot("z", yaw) @ rot(axis, -self.scapula_ratio * delta)
        return {"theta_deg": theta, "gh": gh, "trunk": trunk, "yaw": yaw, "arm": arm, "scap": scap}


def make_task_motion(
    spec: CohortSpec,
    protocol: Protocol,
    subject: Subject,
    task: str,
    condition: str,
    g: np.random.Generator,
    *,
    sync_event: bool = True,
) -> TaskMotion:
    """Draw one trial's movement (repetition jitter, event time) from ``g``."""
    m = protocol.movement
    m_muscles = protocol.devices.emg.muscles
    tk = ("tasks", task)
    fx: TaskEffects = subject.effects[(task, condition)]
    zero = spec.num(*tk, "zero_deg")
    far_nom = spec.num(*tk, "far_deg")
    toward_far = 1.0 if far_nom > zero else -1.0
    tm = "timing"
    lo, hi = spec.vec(tm, "event_after_hold_s", n=2)
    t_event = m.zero_pose_window_s[1] + g.uniform(lo, hi)
    t0 = spec.num(tm, "reps_start_s")
    reps = m.repetitions
    periods = m.repetition_s * (1.0 + g.normal(0, spec.num(tm, "period_sd"), reps))
    out_frac = 0.5 + g.normal(0, spec.num(tm, "phase_sd"), reps)
    far = fx.far_deg + g.normal(0, spec.num(*tk, "rep_far_sd_deg"), reps)
    near = zero + toward_far * np.abs(g.normal(0, spec.num(*tk, "rep_near_sd_deg"), reps + 1))
    near[0] = zero
    turn_t = [t0]
    turn_v = [near[0]]
    for k in range(reps):
        turn_t += [turn_t[-1] + periods[k] * out_frac[k], turn_t[-1] + periods[k]]
        turn_v += [far[k], near[k + 1]]
    trial_amp = 1.0 + g.normal(0, spec.num(*tk, "trial_sd"), 3)
    return TaskMotion(
        task=task,
        zero_deg=zero,
        far_nominal_deg=far_nom,
        turn_t=np.array(turn_t),
        turn_deg=np.array(turn_v),
        t_event=float(t_event) if sync_event else float("nan"),
        jerk_deg=spec.num(tm, "jerk_deg"),
        jerk_sd_s=spec.num(tm, "jerk_sd_s"),
        t_end=float(turn_t[-1] + spec.num(tm, "tail_s")),
        gh_zero=subject.gh_zero,
        trunk_zero=subject.gh_zero + subject.sc_offset,
        gh_disp=(fx.gh_gain * fx.gh_amp_m + fx.gh_far_dev_m) * trial_amp,
        gh_exponent=spec.vec(*tk, "gh_exponent", n=3),
        trunk_disp=fx.trunk_m,
        yaw_rad=float(np.radians(spec.num(*tk, "yaw_deg"))),
        scapula_ratio=spec.num(*tk, "scapula_ratio"),
        gh_bulge=fx.gh_bulge_m,
        trunk_bulge=fx.trunk_bulge_m,
        windows=tuple(
            w
            for w in windows.load_windows(spec, protocol.tasks, protocol.conditions, m_muscles)
            if w.task == task and w.condition == condition
        ),
    )


@dataclass(frozen=True)
class CorMotion:
    """The CoR trial: the extended arm sweeps an eighth of a sphere (lateral-forward-down octant)
    with vertical and horizontal back-and-forth movements (Pan et al. 2023 III-C-4, Fig. 7c)."""

    t_end: float
    gh_zero: np.ndarray
    trunk_zero: np.ndarray
    gh_rise_m: float
    azimuth_deg: tuple[float, float, float]  # centre, half-range, period s
    elevation_deg: tuple[float, float, float]

    def state(self, t) -> dict:
        t = np.asarray(t, dtype=float)
        ac, ah, ap = self.azimuth_deg
        ec, eh, ep = self.elevation_deg
        phi = np.radians(ac + ah * np.sin(2 * np.pi * t / ap))
        elev = np.radians(ec + eh * np.sin(2 * np.pi * t / ep + 0.7))
        arm = rot("z", phi) @ rot("y", np.pi / 2 - elev)
        gh = self.gh_zero + np.outer((elev / (np.pi / 2)) ** 1.5 - 1.0, [0, 0, self.gh_rise_m])
        trunk = np.broadcast_to(self.trunk_zero, gh.shape)
        scap = rot("y", -0.3 * (np.pi / 2 - elev))
        return {"gh": gh, "trunk": trunk, "yaw": np.zeros_like(t), "arm": arm, "scap": scap}


def make_cor_motion(spec: CohortSpec, subject: Subject, g: np.random.Generator) -> CorMotion:
    c = ("cor",)
    return CorMotion(
        t_end=spec.num(*c, "duration_s"),
        gh_zero=subject.gh_zero,
        trunk_zero=subject.gh_zero + subject.sc_offset,
        gh_rise_m=spec.num(*c, "gh_rise_mm") / 1000,
        azimuth_deg=tuple(spec.vec(*c, "azimuth_deg", n=3) * [1, 1, 1 + g.normal(0, 0.03)]),
        elevation_deg=tuple(spec.vec(*c, "elevation_deg", n=3) * [1, 1, 1 + g.normal(0, 0.03)]),
    )
