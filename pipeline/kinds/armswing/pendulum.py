"""Filtered derivatives of a sampled angle and the one-DOF pendulum torque (Bloom et al. IV-A).

τ = I θ̈ + m g l sin θ, θ from the arm hanging (rad), I about the shoulder axis (kg·m²),
l the distance of the centre of mass from it (m). θ̈ comes from the measured angle by either
a zero-lag Butterworth low-pass then central differences, or a Savitzky-Golay second derivative.
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, savgol_filter, sosfiltfilt

G_M_S2 = 9.81


def lowpass(x: np.ndarray, rate_hz: float, cutoff_hz: float, order: int) -> np.ndarray:
    """Zero-lag Butterworth low-pass (forward-backward, so the magnitude is squared)."""
    sos = butter(order, cutoff_hz, btype="low", fs=rate_hz, output="sos")
    return sosfiltfilt(sos, x)


def derivatives(
    theta: np.ndarray,
    rate_hz: float,
    *,
    method: str,
    cutoff_hz: float,
    order: int,
    window: int,
    polyorder: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed θ (rad), θ̇ (rad/s) and θ̈ (rad/s²), each (n,), from θ (n,) sampled at rate_hz.

    method "butterworth": θ low-passed at cutoff_hz, then second-order central differences
    (np.gradient); "savgol": Savitzky-Golay fits of ``polyorder`` over ``window`` samples.
    """
    dt = 1.0 / rate_hz
    if method == "butterworth":
        smooth = lowpass(theta, rate_hz, cutoff_hz, order)
        vel = np.gradient(smooth, dt)
        acc = np.gradient(vel, dt)
        return smooth, vel, acc
    if method == "savgol":
        kw = {"window_length": window, "polyorder": polyorder, "delta": dt, "mode": "interp"}
        return (
            savgol_filter(theta, deriv=0, **kw),
            savgol_filter(theta, deriv=1, **kw),
            savgol_filter(theta, deriv=2, **kw),
        )
    raise ValueError(f"unknown derivative method {method!r} (butterworth or savgol)")


def pendulum_torque(
    theta: np.ndarray, acc: np.ndarray, inertia_kgm2: float, mass_kg: float, com_m: float
) -> np.ndarray:
    """τ (n,) N·m = I θ̈ + m g l sin θ for θ (n,) rad and θ̈ (n,) rad/s²."""
    return inertia_kgm2 * acc + mass_kg * G_M_S2 * com_m * np.sin(theta)
