"""One synthetic subject: anthropometry, sensor placement, field-generator pose, effect sizes.

Everything a subject keeps across trials is drawn here from the subject's own random streams
(``seeds.rng`` keyed by seed, subject index and purpose), so the same (seed, subject index) always
gives the same person. Lengths in m, angles in rad unless a name says ``_deg``; displacement
amplitudes in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import ProtocolError
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.synth.geometry import rot, small_rotation, transform
from pipeline.synth.seeds import rng
from pipeline.synth.spec import CohortSpec

AXES = ("x", "y", "z")


@dataclass(frozen=True)
class TaskEffects:
    """Per subject, task and condition: how the movement and the shoulder behave.

    far_deg: far turning point of the limb angle, deg. gh_amp_m: (3,) natural GH displacement at
    the nominal far end (baseline pattern), m. gh_gain: (3,) fraction of that displacement the GH
    centre makes in this condition. trunk_m: (3,) trunk displacement at the nominal far end in this
    condition, m. emg_peak: (n_muscles,) peak activation (fraction of MVC activation).
    gh_far_dev_m: (3,) deviation of the GH centre added at the nominal far end, m (the trunk's is
    included in trunk_m). gh_bulge_m, trunk_bulge_m: (3,) mid-range deviations (value of the
    ``4 x (1 - x)`` term at x = 1/2), m. The deviations are zero in baseline (``_deviations``).
    """

    far_deg: float
    gh_amp_m: np.ndarray
    gh_gain: np.ndarray
    trunk_m: np.ndarray
    emg_peak: np.ndarray
    gh_far_dev_m: np.ndarray
    gh_bulge_m: np.ndarray
    trunk_bulge_m: np.ndarray


@dataclass(frozen=True)
class Subject:
    """A synthetic subject (frame O, m, rad)."""

    label: str
    index: int
    height_m: float
    upper_arm_m: float
    gh_zero: np.ndarray  # (3,) GH centre at the zero pose, frame O
    sc_offset: np.ndarray  # (3,) SC sensor - GH centre at the zero pose, frame O
    am_offset: np.ndarray  # (3,) AM sensor - GH centre at the zero pose, frame O
    ua_in_arm: np.ndarray  # (3,) UA sensor in the humerus frame (x along the humerus)
    mount_sc: np.ndarray  # (3, 3) sensor orientation on its segment at the zero pose
    mount_ua: np.ndarray
    mount_am: np.ndarray
    T_S_O: np.ndarray  # (4, 4) field-generator frame S in frame O
    p7_m: float
    emg_gain_v: np.ndarray  # (n_muscles,) RMS of the EMG at full (MVC) activation, V
    effects: dict  # (task, condition) -> TaskEffects

    @property
    def gh_radius_m(self) -> float:
        """Distance GH centre - UA sensor: the radius of the CoR sphere."""
        return float(np.linalg.norm(self.ua_in_arm))

    @property
    def p_gh_am(self) -> np.ndarray:
        """(3,) GH centre in the AM sensor frame (constant), m."""
        return self.mount_am.T @ (-self.am_offset)


def _mount(g: np.random.Generator, sd_deg: float) -> np.ndarray:
    return small_rotation(g.normal(0.0, np.radians(sd_deg), 3))


def draw_subject(spec: CohortSpec, protocol: Protocol, seed: int, index: int) -> Subject:
    """Draw subject ``index`` (0-based; label sub-01 for 0) of the cohort."""
    g = rng(seed, index, "subject")
    label = f"sub-{index + 1:02d}"
    h_mean, h_sd = spec.vec("anthropometry", "height_cm", n=2)
    height = float(np.clip(g.normal(h_mean, h_sd), h_mean - 3 * h_sd, h_mean + 3 * h_sd)) / 100
    upper_arm = height * spec.num("anthropometry", "upper_arm_ratio")
    frac = spec.num("anthropometry", "ua_sensor_fraction") + g.normal(
        0.0, spec.num("anthropometry", "ua_sensor_fraction_sd")
    )
    ua = np.array([frac * upper_arm, 0.0, spec.num("anthropometry", "ua_sensor_offset_m")])
    pl = "placement"
    gh_zero = spec.vec(pl, "gh_zero_m", n=3) + g.normal(0, spec.num(pl, "gh_zero_sd_m"), 3)
    sc = spec.vec(pl, "sc_from_gh_m", n=3) + g.normal(0, spec.num(pl, "offset_sd_m"), 3)
    am = spec.vec(pl, "am_from_gh_m", n=3) + g.normal(0, spec.num(pl, "offset_sd_m"), 3) * 0.3
    msd = spec.num(pl, "mount_sd_deg")
    mount_sc, mount_ua, mount_am = _mount(g, msd), _mount(g, msd), _mount(g, msd)
    fg = "field_generator"
    fg_pos = spec.vec(fg, "position_m", n=3) + g.normal(0, spec.num(fg, "position_sd_m"), 3)
    yaw = np.radians(spec.num(fg, "yaw_deg") + g.normal(0, spec.num(fg, "yaw_sd_deg")))
    tilt = g.normal(0, np.radians(spec.num(fg, "tilt_sd_deg")), 2)
    R_fg = rot("z", yaw) @ rot("x", tilt[0]) @ rot("y", tilt[1])
    lo, hi = spec.vec("robot", "p7_m", n=2)
    p7 = float(g.uniform(lo, hi))
    muscles = protocol.devices.emg.muscles
    glo, ghi = spec.vec("emg", "gain_v", n=2)
    emg_gain = g.uniform(glo, ghi, len(muscles))
    effects = _draw_effects(spec, protocol, g, seed, index)
    return Subject(
        label=label,
        index=index,
        height_m=height,
        upper_arm_m=upper_arm,
        gh_zero=gh_zero,
        sc_offset=sc,
        am_offset=am,
        ua_in_arm=ua,
        mount_sc=mount_sc,
        mount_ua=mount_ua,
        mount_am=mount_am,
        T_S_O=transform(R_fg, fg_pos),
        p7_m=p7,
        emg_gain_v=emg_gain,
        effects=effects,
    )


def _deviations(
    spec: CohortSpec, task: str, shared: np.ndarray, own: np.ndarray
) -> dict[str, np.ndarray]:
    """Random deviations of one HIL trial from the natural pattern, m (each (3,)).

    Wearing the robot perturbs the axes a task does not drive: per axis, a far-end term (added to
    the displacement at the nominal far end) and a mid-range term (``bulge``), each normal with
    the task's sd ``hil_gh_dev_sd_mm`` / ``hil_trunk_dev_sd_mm``. A fraction ``hil_dev_shared``
    of the variance is the subject's own (``shared``: the same standard draws (4, 3) in both HIL
    conditions), the rest is drawn per condition (``own``). Both HIL conditions therefore draw
    from the same distribution: these RMSE components do not differ systematically between them.
    """
    tk = ("tasks", task)
    sd_gh = spec.vec(*tk, "hil_gh_dev_sd_mm", n=3, default=[0.0, 0.0, 0.0]) / 1000
    sd_trk = spec.vec(*tk, "hil_trunk_dev_sd_mm", n=3, default=[0.0, 0.0, 0.0]) / 1000
    rho = spec.num(*tk, "hil_dev_shared", default=0.0)
    if not 0.0 <= rho <= 1.0:
        raise ProtocolError(f"{spec.path}:tasks.{task}.hil_dev_shared: must be in [0, 1]")
    z = np.sqrt(rho) * shared + np.sqrt(1.0 - rho) * own
    return {
        "gh_far": sd_gh * z[0],
        "gh_bulge": sd_gh * z[1],
        "trunk_far": sd_trk * z[2],
        "trunk_bulge": sd_trk * z[3],
    }


def _emg_sd(spec: CohortSpec, task: str, condition: str, muscle: str) -> float:
    """Log-normal sd of one condition's own random effect on a muscle's peak (``[emg.spread]``)."""
    base = spec.num("emg", "spread", task, "condition_sd")
    return spec.num("emg", "spread", task, condition, muscle, default=base)


def _draw_effects(
    spec: CohortSpec, protocol: Protocol, g: np.random.Generator, seed: int, index: int
) -> dict:
    """Per task and condition effects (``TaskEffects``).

    The draws from ``g`` keep their historical order (the paper cohort's values are tuned on that
    realisation); the HIL deviations and the baseline / shared-HIL EMG effects come from their own
    named streams, so adding them moved nothing else.
    """
    muscles = protocol.devices.emg.muscles
    n_m = len(muscles)
    emg_subject_sd = spec.num("emg", "subject_sd")
    out = {}
    for task in protocol.tasks:
        tk = ("tasks", task)
        far_base = spec.num(*tk, "far_deg") + g.normal(0, spec.num(*tk, "far_sd_deg"))
        amp_scale = 1.0 + g.normal(0, spec.num(*tk, "amp_sd"), 3)
        gh_amp = spec.vec(*tk, "gh_mm", n=3) / 1000 * amp_scale
        trunk_nat = spec.vec(*tk, "trunk_mm", n=3) / 1000 * (1.0 + g.normal(0, 0.2, 3))
        peak0 = np.array([spec.num("emg", "peak", task, m) for m in muscles])
        peak_subject = peak0 * np.exp(g.normal(0, emg_subject_sd, n_m))
        toward_zero = 1.0 if spec.num(*tk, "zero_deg") > spec.num(*tk, "far_deg") else -1.0
        # EMG: peak = subject's peak x cohort change x exp(own effect + shared HIL effect).
        ge = rng(seed, index, "subject", "emg-effects", task)
        z_base = ge.standard_normal(n_m)
        hil_effect = spec.num("emg", "spread", task, "hil_sd") * ge.standard_normal(n_m)
        dev_shared = rng(seed, index, "subject", "deviation", task).standard_normal((4, 3))
        for cond in protocol.conditions:
            sd = np.array([_emg_sd(spec, task, cond, m) for m in muscles])
            if cond == "baseline":
                gain, extra, rom = np.ones(3), np.zeros(3), 0.0
                mult = np.exp(sd * z_base)
                dev = dict.fromkeys(("gh_far", "gh_bulge", "trunk_far", "trunk_bulge"), np.zeros(3))
            else:
                ck = ("conditions", cond, task)
                gain = spec.vec(*ck, "gh_gain", n=3) + g.normal(0, spec.num(*ck, "gh_gain_sd"), 3)
                extra = (
                    spec.vec(*ck, "trunk_extra_mm", n=3)
                    / 1000
                    * (1.0 + g.normal(0, spec.num(*ck, "trunk_extra_sd"), 3))
                )
                rom = spec.num(*ck, "rom_change_deg") + g.normal(0, spec.num(*ck, "rom_sd_deg"))
                change = np.array(
                    [spec.num("emg", "change", task, cond, m, default=1.0) for m in muscles]
                )
                # The condition's own EMG effect takes the draw this position always had in g.
                mult = change * np.exp(sd * g.standard_normal(n_m) + hil_effect)
                own = rng(seed, index, "subject", "deviation", task, cond).standard_normal((4, 3))
                dev = _deviations(spec, task, dev_shared, own)
            # rom_change_deg < 0 reduces the range: the far end moves towards the zero pose.
            far = far_base - toward_zero * rom
            out[(task, cond)] = TaskEffects(
                far_deg=float(far),
                gh_amp_m=gh_amp,
                gh_gain=gain,
                trunk_m=trunk_nat + extra + dev["trunk_far"],
                emg_peak=peak_subject * mult,
                gh_far_dev_m=dev["gh_far"],
                gh_bulge_m=dev["gh_bulge"],
                trunk_bulge_m=dev["trunk_bulge"],
            )
    return out
