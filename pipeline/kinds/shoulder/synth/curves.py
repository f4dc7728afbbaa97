"""The generator's noise-free mean cycles per subject, in the pipeline's table forms.

``truth_curves`` returns what ``trajectories.csv`` and ``emg_profiles.csv`` would hold without
any measurement error: for every subject, task and condition, the noise-free limb angle (deg),
ΔP_GH and ΔP_Trk (mm) averaged over the analysed true cycles (``pipeline.kinds.shoulder.synth.truth``), and
the muscles' activation profiles in % of MVC activation (the model's activation, not an EMG
envelope). No sensor is simulated, so a cohort's curves cost a fraction of a second per subject;
the benchmarks use them to run the SPM step over many seeds.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.config.layout import TrialId
from pipeline.kinds.shoulder.protocol import load as load_protocol
from pipeline.kinds.shoulder.synth import emg as emg_model
from pipeline.kinds.shoulder.synth import truth
from pipeline.kinds.shoulder.synth.motion import make_task_motion
from pipeline.kinds.shoulder.synth.subject import draw_subject
from pipeline.synth.seeds import rng
from pipeline.synth.spec import load_cohort_spec

EMG_GRID_HZ = 200.0  # time grid of the activation model: it is smooth (limb angle and speed)


def _normalised(t: np.ndarray, values: np.ndarray, cycles: np.ndarray, points: int) -> np.ndarray:
    """Mean over cycles (m, 2) of ``values`` (c, n) sampled at ``points`` phases: (c, points)."""
    u = np.linspace(0.0, 1.0, points)
    tq = (cycles[:, :1] + (cycles[:, 1:] - cycles[:, :1]) * u[None, :]).ravel()
    out = np.array([np.interp(tq, t, v) for v in values])
    return out.reshape(len(values), len(cycles), points).mean(axis=1)


def truth_curves(
    spec_path, n_subjects: int, seed: int, tasks=None
) -> tuple[pd.DataFrame, pd.DataFrame]:
    """(trajectories, emg_profiles) of the cohort's noise-free mean cycles (module docstring).

    ``tasks``: the tasks to compute (default: the protocol's); the others' draws are unaffected.
    """
    spec = load_cohort_spec(spec_path)
    p = load_protocol(spec.get("cohort", "protocol"))
    muscles, pts = p.devices.emg.muscles, p.movement.cycle_points
    traj, emg = [], []
    for index in range(n_subjects):
        subj = draw_subject(spec, p, seed, index)
        for task in tasks or p.tasks:
            for cond in p.conditions:
                name = TrialId(subj.label, task, cond).filename
                motion = make_task_motion(
                    spec, p, subj, task, cond, rng(seed, index, name, "motion")
                )
                cycles = truth.analysed_cycles(motion.cycles, p.movement.analysed_repetitions)
                mc = truth.mean_cycle(motion, cycles, pts)
                ident = {"subject": subj.label, "task": task, "condition": cond}
                curves = [("limb_angle", "", mc.theta_deg, "deg")]
                for q, d in (("delta_gh", mc.d_gh), ("delta_trunk", mc.d_trunk)):
                    curves += [(q, a, d[:, j], "mm") for j, a in enumerate("xyz")]
                for quantity, axis, values, unit in curves:
                    traj += [
                        {**ident, "quantity": quantity, "axis": axis, "point": k,
                         "mean": float(v), "unit": unit}
                        for k, v in enumerate(values)
                    ]  # fmt: skip
                t = np.arange(0.0, motion.t_end, 1.0 / EMG_GRID_HZ)
                peaks = subj.effects[(task, cond)].emg_peak
                act = emg_model.task_activation(spec, motion, muscles, peaks, t, 0.0)
                prof = 100.0 * _normalised(t, act, cycles, pts)
                emg += [
                    {**ident, "muscle": m, "point": k, "mean_pct_mvc": float(v)}
                    for m, row in zip(muscles, prof, strict=True)
                    for k, v in enumerate(row)
                ]
    return pd.DataFrame(traj), pd.DataFrame(emg)
