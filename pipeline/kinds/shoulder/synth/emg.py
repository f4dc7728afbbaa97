"""Surface EMG model: band-limited noise carriers modulated by muscle activation, plus mains,
motion artefact and the amplifier's range and resolution.

``clean`` = gain (V RMS at full activation) x activation x unit-RMS carrier. The carrier is white
Gaussian noise through a Butterworth band-pass ([emg] carrier_band_hz); it is drawn from its own
random stream, so the same realisation exists with and without contamination (ground truth is
computed on ``clean``). ``recorded`` = clean + 50 Hz mains + low-frequency motion artefact, then
clipped at ± adc_limit_v (protocol) and quantised to ``lsb_v``.
"""

from __future__ import annotations

from functools import cache

import numpy as np
from scipy.signal import butter, sosfilt

from pipeline.kinds.shoulder.synth import windows
from pipeline.synth.spec import CohortSpec


@cache
def _carrier_filter(low_hz: float, high_hz: float, rate_hz: float):
    sos = butter(2, [low_hz, high_hz], btype="bandpass", output="sos", fs=rate_hz)
    impulse = np.zeros(int(rate_hz * 4))
    impulse[0] = 1.0
    gain = float(np.sqrt(np.sum(sosfilt(sos, impulse) ** 2)))
    return sos, gain


def carrier(g: np.random.Generator, n_channels: int, n: int, band_hz, rate_hz: float):
    """``(n_channels, n)`` band-limited Gaussian noise of unit (expected) RMS."""
    sos, gain = _carrier_filter(float(band_hz[0]), float(band_hz[1]), float(rate_hz))
    warm = int(rate_hz * 0.5)  # drop the filter's start-up transient
    white = g.standard_normal((n_channels, n + warm))
    return sosfilt(sos, white, axis=-1)[:, warm:] / gain


def smooth_step(t: np.ndarray, t_on: float, t_off: float, ramp_s: float) -> np.ndarray:
    """0 -> 1 -> 0 with half-cosine ramps of ``ramp_s`` centred on t_on and t_off."""
    up = np.clip((t - t_on) / ramp_s + 0.5, 0, 1)
    down = np.clip((t_off - t) / ramp_s + 0.5, 0, 1)
    return (1 - np.cos(np.pi * np.minimum(up, down))) / 2


def task_activation(spec: CohortSpec, motion, muscles, peaks, t_true: np.ndarray, emd_s: float):
    """``(n_muscles, n)`` activation (fraction of MVC activation) during a task trial.

    Shape per muscle: (1 - κ) load + κ dyn, with load = sin(θ_lb) (abd-frontal, flex-sagittal:
    gravity torque of the arm) or 1 (flex-horizontal: the arm is held horizontal) and dyn = the
    positive part of (direction x limb angular speed) relative to its maximum (concentric phase
    of the muscle). The shape is scaled to 1 at its maximum over the repetitions, times the peak.
    A burst at the sync movement precedes it by the electromechanical delay.
    """
    theta = motion.limb_angle_deg(t_true)
    reps = (t_true >= motion.turn_t[0]) & (t_true <= motion.turn_t[-1])
    # Angular speed of the repetitions only (the sync jerk would dominate the reference speed).
    smooth = motion.limb_angle_deg(t_true, jerk=False)
    speed = np.gradient(smooth, t_true)
    v_ref = max(float(np.max(np.abs(speed[reps]))), 1e-9)
    if motion.task == "flex-horizontal":
        load = np.ones_like(theta)
    else:
        load = np.sin(np.radians(np.clip(theta, 0.0, 180.0)))
    rest = spec.num("emg", "rest_activation")
    out = np.empty((len(muscles), t_true.size))
    for i, m in enumerate(muscles):
        kappa, direction = spec.vec("emg", "shape", motion.task, m, n=2)
        dyn = np.clip(direction * speed / v_ref, 0.0, 1.0)
        shape = (1 - kappa) * load + kappa * dyn
        shape = shape / max(float(np.max(shape[reps])), 1e-9)
        out[i] = rest + peaks[i] * shape
    if motion.windows:
        out += windows.activation(motion.windows, muscles, t_true, motion.turn_t[::2])
    if np.isfinite(motion.t_event):
        burst = spec.num("emg", "sync_burst")
        out += burst * np.exp(-0.5 * ((t_true - (motion.t_event - emd_s)) / 0.04) ** 2)
    return out


def mvc_activation(spec: CohortSpec, muscle_index: int, n_muscles: int, t_true, windows, g):
    """``(n_muscles, n)`` activation of an MVC trial: the tested muscle at about 1 during each
    window (t_on, t_off), the others co-contracting."""
    rest = spec.num("emg", "rest_activation")
    ramp = spec.num("emg", "mvc_ramp_s")
    co = spec.num("emg", "mvc_coactivation")
    out = np.full((n_muscles, t_true.size), rest)
    for t_on, t_off in windows:
        level = 1.0 - 0.08 * g.random()
        step = smooth_step(t_true, t_on, t_off, ramp)
        tremor = 1.0 + 0.05 * np.sin(2 * np.pi * (8 + 2 * g.random()) * t_true)
        for i in range(n_muscles):
            scale = level if i == muscle_index else co * (0.5 + g.random())
            out[i] += scale * step * tremor
    return out


def contaminate(
    spec: CohortSpec,
    clean: np.ndarray,
    t_dev: np.ndarray,
    speed_norm: np.ndarray | None,
    g: np.random.Generator,
    rate_hz: float,
) -> np.ndarray:
    """Add mains and motion artefact to ``clean`` (n_muscles, n), V."""
    c, n = clean.shape
    lo, hi = spec.vec("emg", "mains_v", n=2)
    amp = g.uniform(lo, hi, (c, 1))
    phase = g.uniform(0, 2 * np.pi, (c, 1))
    f = spec.num("emg", "mains_hz")
    out = clean + amp * np.sin(2 * np.pi * f * t_dev[None, :] + phase)
    art = spec.num("emg", "artefact_v")
    wander = carrier(g, c, n, (0.2, 3.0), rate_hz) * art
    out += wander
    if speed_norm is not None:
        out += g.choice([-1.0, 1.0], (c, 1)) * art * 2 * speed_norm[None, :]
    return out


def adc(x: np.ndarray, limit_v: float, lsb_v: float) -> np.ndarray:
    """Quantise to ``lsb_v`` and clip to ± ``limit_v``; float32 ``(n, c)`` sample-major."""
    q = np.clip(np.round(x / lsb_v) * lsb_v, -limit_v, limit_v)
    return np.ascontiguousarray(q.T, dtype=np.float32)
