"""Analysis of one arm-swing trial: angles, steady cycles, cross-correlation, ROM, torque.

1. Each IMU's swing angle about its protocol axis, relative to its mean orientation in the rest
   window (arm hanging, motor still); samples flagged invalid are dropped.
2. The arm angle is interpolated (cubic spline) onto the motor IMU's sample times, so a skew
   between the two sensors' sampling instants does not bias the lag.
3. Steady cycles: the last ``induction.cycles`` full-amplitude motor cycles (``cycles``).
4. Cross-correlation of motor and arm angle over those cycles (``xcorr``): r keeps the sign
   (the arm IMU measures the opposite sense: r < 0 as in Bloom et al.), lag > 0 = arm follows motor.
5. θ = arm_sense × arm angle (the arm's flexion sense, rad from hanging); θ, θ̈ filtered
   (``pendulum.derivatives``); ROM = mean over cycles of each cycle's range of the filtered θ;
   peak torque = mean over cycles of each cycle's max |I θ̈ + m g l sin θ|.
6. The first ``TRACE_CYCLES`` analysed cycles of both angles are kept for the report's figure
   (``swing_traces_table``: swing_traces.csv).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.interpolate import CubicSpline

from pipeline.core.errors import StageError
from pipeline.kinds.armswing.angles import rest_orientation, swing_angle
from pipeline.kinds.armswing.cycles import steady_cycles
from pipeline.kinds.armswing.pendulum import derivatives, pendulum_torque
from pipeline.kinds.armswing.protocol import ArmswingProtocol, SwingTrial
from pipeline.kinds.armswing.tables import SWING_TRACES
from pipeline.recording.reader import load_recording
from pipeline.recording.types import Stream
from pipeline.results.tables import qc_row
from pipeline.stages.xcorr import cross_correlation

TRACE_CYCLES = 3  # cycles of motor and arm angle kept for the report's Fig. 9 analogue
#: swing_traces.csv (docs/results-tables.md): the first TRACE_CYCLES analysed cycles per trial.
SWING_TRACES_COLUMNS = SWING_TRACES.columns


@dataclass(frozen=True)
class TrialResult:
    """One trial's results (angles in deg, torque N·m, lag s) and a short trace for the figure.

    trace_t_s, trace_motor_deg, trace_arm_deg: (k,) from the analysed window's start, the arm
    in the sense its IMU measures (as Bloom et al. Fig. 9 plots it).
    """

    trial: SwingTrial
    r: float
    lag_s: float
    rom_deg: float
    peak_torque_nm: float
    motor_frequency_hz: float
    n_cycles: int
    trace_t_s: np.ndarray
    trace_motor_deg: np.ndarray
    trace_arm_deg: np.ndarray
    qc: tuple[dict, ...] = ()

    def keys(self) -> dict:
        """The key columns of this trial's rows: subject, condition, frequency_hz (text)."""
        t = self.trial
        return {
            "subject": t.subject,
            "condition": t.condition,
            "frequency_hz": f"{t.frequency_hz:.2f}",
        }

    def xcorr_row(self) -> dict:
        return {**self.keys(), "r": self.r, "lag_s": self.lag_s}

    def rom_torque_row(self) -> dict:
        return {**self.keys(), "rom_deg": self.rom_deg, "peak_torque_nm": self.peak_torque_nm}


def sort_trial_rows(frame: pd.DataFrame, *more: str) -> pd.DataFrame:
    """``frame`` sorted by subject, condition, frequency (as a number), then ``more`` columns."""
    order = frame.assign(_f=frame["frequency_hz"].astype(float))
    order = order.sort_values(["subject", "condition", "_f", *more], kind="mergesort")
    return order.drop(columns="_f").reset_index(drop=True)


def trace_rows(result: TrialResult) -> list[dict]:
    """The rows of swing_traces.csv of one trial: its trace, one row per motor IMU sample."""
    keys = result.keys()
    return [
        {**keys, "t_s": float(ts), "motor_deg": float(m), "arm_deg": float(a)}
        for ts, m, a in zip(
            result.trace_t_s, result.trace_motor_deg, result.trace_arm_deg, strict=True
        )
    ]


def swing_traces_table(results: list[TrialResult]) -> pd.DataFrame:
    """swing_traces.csv: every trial's trace, sorted by subject, condition, frequency, time.

    Columns ``SWING_TRACES_COLUMNS``: t_s from the analysed window's start (s); motor_deg and
    arm_deg as each IMU measures them (deg), as Bloom et al. Fig. 9 plots them.
    """
    rows = [row for r in results for row in trace_rows(r)]
    return sort_trial_rows(pd.DataFrame(rows, columns=list(SWING_TRACES_COLUMNS)), "t_s")


def _imu_angle(
    path: Path, stream: Stream, axis, rest_window_s, max_invalid: float
) -> tuple[np.ndarray, np.ndarray]:
    """(time_s, angle_rad) of the valid samples of one IMU pose stream."""
    valid = stream.valid & np.all(np.isfinite(stream.data[:, 3:7]), axis=1)
    if stream.n_samples == 0 or 1.0 - valid.mean() > max_invalid:
        frac = 1.0 if stream.n_samples == 0 else 1.0 - valid.mean()
        raise StageError(
            "imu-invalid",
            f"{path} [{stream.topic}]: {100 * frac:.1f} % of samples invalid "
            f"(limit {100 * max_invalid:.1f} %, analysis.max_invalid_fraction)",
        )
    t = stream.time_s[valid]
    q = stream.data[valid, 3:7]
    rel = t - stream.time_s[0]
    rest = (rel >= rest_window_s[0]) & (rel <= rest_window_s[1])
    if rest.sum() < 3:
        raise StageError(
            "no-rest-window",
            f"{path} [{stream.topic}]: fewer than 3 valid samples in the rest window "
            f"{list(rest_window_s)} s (analysis.rest_window_s)",
        )
    return t, swing_angle(q, rest_orientation(q[rest]), axis)


def analyse_arrays(
    trial: SwingTrial,
    protocol: ArmswingProtocol,
    t_motor: np.ndarray,
    motor_rad: np.ndarray,
    t_arm: np.ndarray,
    arm_rad: np.ndarray,
    *,
    label: str = "",
) -> TrialResult:
    """The analysis on angle arrays (s, rad): motor and arm (as the arm IMU measures it)."""
    a, imu = protocol.analysis, protocol.devices.imu
    qc: list[dict] = []
    rate = imu.rate_hz
    # The motor clock defines the grid; arm samples are interpolated onto it.
    inside = (t_motor >= t_arm[0]) & (t_motor <= t_arm[-1])
    t, motor = t_motor[inside], motor_rad[inside]
    arm = CubicSpline(t_arm, arm_rad)(t)
    dt = float(np.median(np.diff(t)))
    if abs(dt * rate - 1.0) > 0.01:
        qc.append(
            qc_row(
                trial.subject,
                trial.task,
                trial.condition,
                "armswing",
                "warning",
                "rate-mismatch",
                f"{label}: motor IMU period {dt:.5f} s vs nominal 1/{rate} Hz",
            )
        )
    amplitude = np.radians(protocol.induction.amplitude_deg)
    n_cyc = protocol.induction.cycles
    bounds = steady_cycles(t, motor, amplitude, a.min_cycle_amplitude_fraction, n_cyc)
    f_meas = n_cyc / (bounds[-1] - bounds[0])
    if abs(f_meas / trial.frequency_hz - 1.0) > a.max_frequency_error:
        qc.append(
            qc_row(
                trial.subject,
                trial.task,
                trial.condition,
                "armswing",
                "warning",
                "frequency-mismatch",
                f"{label}: motor at {f_meas:.3f} Hz, trial named {trial.frequency_hz:.2f} Hz",
            )
        )
    i0 = int(np.searchsorted(t, bounds[0]))
    i1 = int(np.searchsorted(t, bounds[-1]))
    max_lag = int(np.ceil(a.max_lag_s / dt))
    if i0 - max_lag < 0 or i1 + max_lag > t.shape[0]:
        raise StageError(
            "window-too-short",
            f"{label}: the analysed cycles ± {a.max_lag_s} s (analysis.max_lag_s) exceed the recording",
        )
    xc = cross_correlation(motor, arm, i0, i1, max_lag, dt)

    theta = imu.arm_sense * arm
    smooth, _, acc = derivatives(
        theta,
        1.0 / dt,
        method=a.derivative,
        cutoff_hz=a.lowpass_hz,
        order=a.lowpass_order,
        window=a.savgol_window,
        polyorder=a.savgol_polyorder,
    )
    arm_p = protocol.arm
    tau = pendulum_torque(smooth, acc, arm_p.inertia_kgm2, arm_p.mass_kg, arm_p.com_distance_m)
    cycle = np.searchsorted(bounds, t, side="right") - 1
    roms, peaks = [], []
    for j in range(n_cyc):
        sel = cycle == j
        roms.append(np.ptp(smooth[sel]))
        peaks.append(np.max(np.abs(tau[sel])))
    tr = (t >= bounds[0]) & (t < bounds[min(TRACE_CYCLES, n_cyc)])
    return TrialResult(
        trial=trial,
        r=xc.r,
        lag_s=xc.lag_s,
        rom_deg=float(np.degrees(np.mean(roms))),
        peak_torque_nm=float(np.mean(peaks)),
        motor_frequency_hz=float(f_meas),
        n_cycles=n_cyc,
        trace_t_s=t[tr] - bounds[0],
        trace_motor_deg=np.degrees(motor[tr]),
        trace_arm_deg=np.degrees(arm[tr]),
        qc=tuple(qc),
    )


def analyse_trial(path: Path, trial: SwingTrial, protocol: ArmswingProtocol) -> TrialResult:
    """Read one trial's recording and analyse it; StageError/RecordingError for a bad trial."""
    rec = load_recording(path)
    imu = protocol.devices.imu
    a = protocol.analysis
    t_m, motor = _imu_angle(
        path, rec.stream(imu.motor_topic), imu.motor_axis, a.rest_window_s, a.max_invalid_fraction
    )
    t_a, arm = _imu_angle(
        path, rec.stream(imu.arm_topic), imu.arm_axis, a.rest_window_s, a.max_invalid_fraction
    )
    result = analyse_arrays(trial, protocol, t_m, motor, t_a, arm, label=str(path))
    extra = [
        qc_row(
            trial.subject,
            trial.task,
            trial.condition,
            "recording",
            "warning",
            "recording-problem",
            f"{path}: {p}",
        )
        for p in rec.problems
    ]
    if rec.recovered:
        extra.append(
            qc_row(
                trial.subject,
                trial.task,
                trial.condition,
                "recording",
                "warning",
                "recovered",
                f"{path}: unfinished file, {rec.recovered_messages} messages read",
            )
        )
    if extra:
        from dataclasses import replace

        result = replace(result, qc=result.qc + tuple(extra))
    return result
