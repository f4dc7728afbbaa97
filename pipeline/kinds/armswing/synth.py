"""Synthetic bench of the arm-swing induction study: recordings plus ground truth.

For each trial (condition × motor frequency) the arm of the protocol is simulated from rest
(``dynamics.simulate``) under the motor profile: rest, ramp up, settle + analysed full cycles,
ramp down, rest. Two IMUs record it at the protocol's rate on their own clock (offset, drift, the
arm IMU sampling slightly after the motor IMU) with white orientation noise, as pose streams.
Ground truth (``STUDY/ground_truth/``) comes from the noise-free dense solution: ``xcorr.csv``
(lag from the phase of the fundamentals; r = ±fraction of the arm's variance in the fundamental,
the largest correlation any lag can give against a pure-sine motor), ``rom_torque.csv`` (mean
per-cycle range and per-cycle peak |τ| of the pendulum torque with the exact θ̈), plus the
clocks and plants. Same spec and seed give byte-identical files; no wall clock is read.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.core.atomic import write_csv, write_text
from pipeline.core.errors import UsageError
from pipeline.core.rotations import quat_multiply, quat_normalize
from pipeline.kinds.armswing.dynamics import ArmPlant, MotorProfile, simulate
from pipeline.kinds.armswing.pendulum import pendulum_torque
from pipeline.kinds.armswing.protocol import ArmswingProtocol, SwingTrial
from pipeline.kinds.armswing.protocol import load as load_protocol
from pipeline.recording.writer import RecordingWriter, trial_metadata
from pipeline.synth.seeds import rng
from pipeline.synth.spec import CohortSpec, load_cohort_spec
from pipeline.synth.study import prepare_out, write_study_toml

GENERATOR = "exocompat-synth-armswing/1"
KIND = "armswing-induction"


def is_armswing_spec(spec: CohortSpec) -> bool:
    """True when the spec's ``[cohort] kind`` names this generator."""
    return spec.get("cohort", "kind", default="") == KIND


@dataclass(frozen=True)
class TrialTruth:
    """What one simulated trial puts in the ground truth tables (one row each)."""

    xcorr: dict
    rom_torque: dict
    clock: dict
    plant: dict


def _plant(spec: CohortSpec, protocol: ArmswingProtocol, condition: str, g) -> ArmPlant:
    key = ("transmission", condition)
    k = spec.num(*key, "cable_stiffness_nm_per_rad")
    k *= float(np.exp(g.normal(0.0, spec.num("session", "stiffness_sd_fraction"))))
    return ArmPlant(
        mass_kg=protocol.arm.mass_kg,
        com_distance_m=protocol.arm.com_distance_m,
        inertia_kgm2=protocol.arm.inertia_kgm2,
        cable_stiffness_nm_per_rad=k,
        cable_damping_nms_per_rad=spec.num(*key, "cable_damping_nms_per_rad"),
        ratio=spec.num(*key, "ratio"),
        joint_damping_nms_per_rad=spec.num(*key, "joint_damping_nms_per_rad"),
    )


def _motor(spec: CohortSpec, protocol: ArmswingProtocol, f: float) -> MotorProfile:
    ramp = int(spec.num("timing", "ramp_cycles"))
    full = int(spec.num("timing", "settle_cycles")) + protocol.induction.cycles
    t_on = spec.num("timing", "rest_s")
    duration = t_on + (2 * ramp + full) / f + spec.num("timing", "tail_s")
    return MotorProfile(np.radians(protocol.induction.amplitude_deg), f, t_on, ramp, full, duration)


def _random_orientation(g) -> np.ndarray:
    q = g.normal(size=4)
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def _axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions (n, 4) of rotations by ``angle`` (n,) rad about unit ``axis`` (3,) or (n, 3)."""
    h = 0.5 * angle[:, None]
    return np.concatenate([np.cos(h), np.sin(h) * np.broadcast_to(axis, (h.shape[0], 3))], axis=1)


def _rotvec_quat(v: np.ndarray) -> np.ndarray:
    """Quaternions (n, 4) of rotation vectors v (n, 3) rad."""
    angle = np.linalg.norm(v, axis=1)
    axis = np.divide(v, angle[:, None], out=np.zeros_like(v), where=angle[:, None] > 0)
    return _axis_angle(axis, angle)


def imu_quaternions(
    q_rest: np.ndarray, axis_sensor, angle: np.ndarray, noise_rad: float, g
) -> np.ndarray:
    """Orientation (n, 4) of an IMU turned by ``angle`` (n,) rad about its sensor-frame axis
    from ``q_rest``, with white rotation noise (rad per axis) applied in the sensor frame."""
    from pipeline.core.rotations import quat_rotate

    axis_ref = quat_rotate(q_rest, np.asarray(axis_sensor, dtype=float))
    q = quat_multiply(_axis_angle(axis_ref, angle), q_rest[None, :])
    noise = _rotvec_quat(g.normal(0.0, noise_rad, size=(angle.shape[0], 3)))
    return quat_normalize(quat_multiply(q, noise))


def _pose_block(q: np.ndarray) -> np.ndarray:
    """Pose-stream data (n, 8): zero position, quaternion, error 0."""
    n = q.shape[0]
    return np.concatenate([np.zeros((n, 3)), q, np.zeros((n, 1))], axis=1)


def truth_of(sim, motor: MotorProfile, n_cycles: int, arm_sense: int, plant: ArmPlant) -> dict:
    """Lag (s), r, ROM (deg) and peak torque (N·m) from a noise-free simulation."""
    period = motor.period_s
    t1 = motor.t_full_end_s
    t0 = t1 - n_cycles * period
    w = (sim.t_s >= t0) & (sim.t_s < t1)
    t, phi, th, acc = sim.t_s[w], sim.motor_rad[w], sim.arm_rad[w], sim.arm_acc_rad_s2[w]
    e = np.exp(-2j * np.pi * motor.frequency_hz * t)
    c_motor, c_arm = np.sum(phi * e), np.sum(th * e)
    lag = float(np.angle(c_motor / c_arm) / (2 * np.pi * motor.frequency_hz))
    amp1 = 2 * np.abs(c_arm) / t.shape[0]  # amplitude of the arm's fundamental
    r = arm_sense * float((amp1 / np.sqrt(2)) / np.std(th))
    tau = pendulum_torque(th, acc, plant.inertia_kgm2, plant.mass_kg, plant.com_distance_m)
    k = np.floor((t - t0) / period).astype(int)
    roms = [np.ptp(th[k == j]) for j in range(n_cycles)]
    peaks = [np.max(np.abs(tau[k == j])) for j in range(n_cycles)]
    return {
        "lag_s": lag,
        "r": r,
        "rom_deg": float(np.degrees(np.mean(roms))),
        "peak_torque_nm": float(np.mean(peaks)),
    }


def simulate_trial(
    spec: CohortSpec, protocol: ArmswingProtocol, seed: int, index: int, trial: SwingTrial
):
    """Simulate one trial: (streams for the writer, TrialTruth)."""
    name = f"cond-{trial.condition}_task-{trial.task}"
    plant = _plant(spec, protocol, trial.condition, rng(seed, index, name, "plant"))
    motor = _motor(spec, protocol, trial.frequency_hz)
    sim = simulate(
        plant,
        motor,
        spec.num("simulation", "truth_rate_hz"),
        rtol=spec.num("simulation", "rtol"),
        atol=spec.num("simulation", "atol"),
    )
    imu = protocol.devices.imu
    g_clock = rng(seed, index, name, "clock")
    lo, hi = spec.vec("imu", "clock_offset_s", n=2)
    offset = float(g_clock.uniform(lo, hi))
    drift_ppm = float(g_clock.normal(0.0, spec.num("imu", "clock_drift_ppm_sd")))
    skew = spec.num("imu", "arm_skew_s")
    n = int(np.floor((motor.duration_s - skew) * imu.rate_hz))
    k = np.arange(n)
    t_dev_motor = offset + k / imu.rate_hz
    t_dev_arm = t_dev_motor + skew
    scale = 1.0 + drift_ppm * 1e-6

    def true_time(t_dev):
        return (t_dev - offset) / scale

    noise = np.radians(spec.num("imu", "angle_noise_deg"))
    g_mount = rng(seed, index, name, "mount")
    q_rest_motor, q_rest_arm = _random_orientation(g_mount), _random_orientation(g_mount)
    phi, _ = motor.angle(true_time(t_dev_motor))
    theta = sim.sol(true_time(t_dev_arm))[0]
    g_noise = rng(seed, index, name, "noise")
    q_motor = imu_quaternions(q_rest_motor, imu.motor_axis, phi, noise, g_noise)
    q_arm = imu_quaternions(q_rest_arm, imu.arm_axis, imu.arm_sense * theta, noise, g_noise)
    streams = {
        imu.arm_topic: (t_dev_arm, _pose_block(q_arm)),
        imu.motor_topic: (t_dev_motor, _pose_block(q_motor)),
    }
    tr = truth_of(sim, motor, protocol.induction.cycles, imu.arm_sense, plant)
    key = {
        "subject": trial.subject,
        "condition": trial.condition,
        "frequency_hz": trial.frequency_hz,
    }
    truth = TrialTruth(
        xcorr={**key, "r": tr["r"], "lag_s": tr["lag_s"]},
        rom_torque={**key, "rom_deg": tr["rom_deg"], "peak_torque_nm": tr["peak_torque_nm"]},
        clock={**key, "offset_s": offset, "drift_ppm": drift_ppm, "arm_skew_s": skew},
        plant={
            **key,
            "cable_stiffness_nm_per_rad": plant.cable_stiffness_nm_per_rad,
            "cable_damping_nms_per_rad": plant.cable_damping_nms_per_rad,
            "ratio": plant.ratio,
            "joint_damping_nms_per_rad": plant.joint_damping_nms_per_rad,
            "analysed_start_s": motor.t_full_end_s - protocol.induction.cycles * motor.period_s,
            "analysed_end_s": motor.t_full_end_s,
        },
    )
    return streams, truth


def write_recording(path: Path, protocol: ArmswingProtocol, trial: SwingTrial, streams) -> None:
    """One MCAP trial: the two IMU pose streams on the IMU clock."""
    imu = protocol.devices.imu
    meta = trial_metadata(trial, 1, protocol, synthetic="true", generator=GENERATOR)
    devices = {
        "imu": {
            "model": imu.model,
            "serial": "SYNTH-IMU-0001",
            "nominal_rate_hz": imu.rate_hz,
            "channels": [imu.arm_topic, imu.motor_topic],
            "units": ["m; quaternion; 1", "m; quaternion; 1"],
        }
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    with RecordingWriter(path, trial=meta, devices=devices) as w:
        for topic in streams:
            w.add_stream(topic, kind="pose", nominal_rate_hz=imu.rate_hz)
        # host receive time: the true time of the sample (>= 0), so log times are sane
        w.write_streams(
            {
                topic: {"time_s": t, "data": d, "host_time_s": t - t[0] + 0.01}
                for topic, (t, d) in streams.items()
            }
        )


TRUTH_KEYS = ["subject", "condition", "frequency_hz"]


def generate_bench(
    spec_path: str | Path,
    n_subjects: int,
    seed: int,
    out: str | Path,
    *,
    force: bool = False,
    progress: Callable[[str], None] = lambda s: None,
) -> dict[str, pd.DataFrame]:
    """Write the bench study folder (recordings, study.toml, ground truth); return the truth."""
    spec = load_cohort_spec(spec_path)
    if n_subjects < 1:
        raise UsageError(f"--subjects must be >= 1, got {n_subjects}")
    protocol = load_protocol(spec.get("cohort", "protocol"))
    if protocol.protocol.kind != KIND:
        raise UsageError(f"{spec.path}:cohort.protocol: {protocol.name} is not a {KIND} protocol")
    out = Path(out)
    prepare_out(out, force)
    rows: dict[str, list] = {"xcorr": [], "rom_torque": [], "imu_clock": [], "plant": []}
    subjects = [f"sub-{i + 1:02d}" for i in range(n_subjects)]
    for index, subject in enumerate(subjects):
        for trial in protocol.trials(subject):
            streams, truth = simulate_trial(spec, protocol, seed, index, trial)
            write_recording(trial.path(out), protocol, trial, streams)
            rows["xcorr"].append(truth.xcorr)
            rows["rom_torque"].append(truth.rom_torque)
            rows["imu_clock"].append(truth.clock)
            rows["plant"].append(truth.plant)
            progress(f"{subject} {trial.condition} {trial.task}")
    frames = {
        k: pd.DataFrame(v).sort_values(TRUTH_KEYS, kind="mergesort").reset_index(drop=True)
        for k, v in rows.items()
    }
    for k, df in frames.items():
        write_csv(out / "ground_truth" / f"{k}.csv", df)
    write_text(out / "ground_truth" / "README.md", TRUTH_README)
    write_study_toml(out, spec, subjects, seed, GENERATOR)
    return frames


TRUTH_README = """\
# Ground truth of a synthetic arm-swing bench

Written by `exocompat synth` (pipeline/kinds/armswing/synth.py) from the noise-free simulation of the
passive arm (1 kHz grid), over the analysed window: the last `induction.cycles` full-amplitude
motor cycles. Rows: one per subject (bench session), condition and motor frequency.

- `xcorr.csv` (subject, condition, frequency_hz, r, lag_s): lag_s = phase of the arm's
  fundamental behind the motor's, divided by 2π f (s, > 0: the arm follows the motor). The motor
  angle is a pure sine, so the cross-correlation peaks exactly there; r = arm_sense × the
  fraction (amplitude ratio) of the arm's RMS in its fundamental, the largest |r| any lag gives.
- `rom_torque.csv` (subject, condition, frequency_hz, rom_deg, peak_torque_nm): rom_deg = mean
  over the analysed cycles of each cycle's range of the arm angle; peak_torque_nm = mean over the
  cycles of each cycle's max |I θ̈ + m g l sin θ| with the exact θ̈ of the equation of motion.
- `imu_clock.csv`: the IMU clock, t_dev = offset_s + (1 + drift_ppm·1e-6) t_true; the arm IMU
  samples arm_skew_s after the motor IMU.
- `plant.csv`: the transmission of each trial and the analysed window in true time (s).
"""
