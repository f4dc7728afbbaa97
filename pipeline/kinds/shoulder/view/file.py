"""Write a trial's view as an MCAP file of Foxglove schemas (``exocompat view``).

Log times are the trial's reference clock (robot with the robot, EMG without), in ns, moved
by a whole number of seconds when the clock has negative times (MCAP times are unsigned); the
shift is in the file's ``exocompat.view`` metadata and in ``/view/info``. The file is written
to a temporary name beside the target and renamed when complete (``pipeline.core.atomic``).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pipeline.core.atomic import atomic_path
from pipeline.kinds.shoulder.view import channels as ch
from pipeline.kinds.shoulder.view.publish import ViewChannels, sdk
from pipeline.kinds.shoulder.view.series import ViewSeries, delta_from_cycle_start


def time_shift_s(series: ViewSeries) -> float:
    """Whole seconds added to every reference-clock time so that none is negative."""
    times = [
        a
        for a in (series.robot_t, series.tracker_t, series.theta_t, series.emg_t, series.trigger_t)
        if len(a)
    ]
    first = min(float(np.min(a)) for a in times)
    return float(math.ceil(-first)) if first < 0 else 0.0


def cycle_numbers(t: np.ndarray, bounds_s: np.ndarray, first_cycle: int) -> np.ndarray:
    """(n,) analysed cycle number of each time (``first_cycle`` for the first), 0 outside."""
    k = np.searchsorted(bounds_s, t, side="right")
    inside = (k >= 1) & (k < len(bounds_s))
    return np.where(inside, k - 1 + first_cycle, 0)


def info(series: ViewSeries, shift_s: float, source: dict[str, str]) -> dict[str, str]:
    """What the file shows: the trial, its clock, the time shift and where values came from."""
    t = series.trial
    return {
        "subject": t.subject,
        "task": t.task,
        "condition": t.condition,
        "clock": series.clock,
        "time_shift_s": repr(shift_s),
        "gh_center_am_m": json.dumps([float(v) for v in series.gh.center_m]),
        "gh_radius_m": repr(float(series.gh.radius_m)),
        "T_S_O": json.dumps(np.asarray(series.calibration.T_S_O).tolist()),
        "robot_model": series.model.name if series.model is not None else "",
        "robot_frames": json.dumps(list(series.model.frames) if series.model is not None else []),
        **{f"source_{k}": v for k, v in source.items()},
    }


def publish_series(view: ViewChannels, series: ViewSeries, shift_s: float, first_cycle: int):
    """Log every message of ``series`` on ``view``'s channels (log times: reference + shift)."""
    to_ns = np.vectorize(lambda t: ch.ns(t, shift_s), otypes=[np.int64])
    t0 = min(float(a[0]) for a in (series.robot_t, series.tracker_t, series.theta_t) if len(a))
    t0_ns = ch.ns(t0, shift_s)
    robot = series.model is not None
    if robot:
        view.robot_joints(series.model, t0_ns)
        view.robot_frames(series.model, to_ns(series.robot_t), series.q, series.cor_m)
    view.marker_scene(t0_ns, series.gh.radius_m, series.trunk_sensor, robot)
    trk_ns = to_ns(series.tracker_t)
    base = series.model.base_frame if robot else "O"
    view.tracker_frames(
        trk_ns,
        base,
        series.calibration.T_S_O,
        series.poses_s,
        series.acromion_sensor,
        series.gh.center_m,
    )
    ua = series.origins_m[series.arm_sensor]
    for k, t in enumerate(trk_ns):
        view.upper_arm(int(t), base, series.p_gh_m[k], ua[k])
    cycles = cycle_numbers(series.theta_t, series.bounds_s, first_cycle)
    excluded = np.zeros(len(cycles), bool)
    inside = cycles > 0
    excluded[inside] = series.excluded[cycles[inside] - first_cycle]
    for t, th, c, e in zip(series.theta_t, series.theta_rad, cycles, excluded, strict=True):
        view.plot(
            ch.TOPIC_THETA, ch.ns(t, shift_s), t, deg=np.rad2deg(th), cycle=c, excluded=int(e)
        )
    trunk = series.origins_m[series.trunk_sensor]
    for topic, p in ((ch.TOPIC_DELTA_GH, series.p_gh_m), (ch.TOPIC_DELTA_TRK, trunk)):
        d = delta_from_cycle_start(series.tracker_t, p, series.bounds_s) * 1e3
        for t, t_ns, v in zip(series.tracker_t, trk_ns, d, strict=True):
            if np.all(np.isfinite(v)):
                view.plot(topic, t_ns, t, x_mm=v[0], y_mm=v[1], z_mm=v[2])
    if robot:
        for t, t_ns, e in zip(series.tracker_t, trk_ns, series.cor_error_m * 1e3, strict=True):
            if np.all(np.isfinite(e)):
                view.plot(
                    ch.TOPIC_COR_ERROR, t_ns, t, x_mm=e[0], y_mm=e[1], z_mm=e[2],
                    norm_mm=np.linalg.norm(e),
                )  # fmt: skip
    muscles = list(series.emg_pct)
    for k, (t, t_ns) in enumerate(zip(series.emg_t, to_ns(series.emg_t), strict=True)):
        values = {m: series.emg_pct[m][k] for m in muscles}
        if any(np.isfinite(v) for v in values.values()):
            view.plot(ch.TOPIC_EMG, t_ns, t, **values)
    for t, level in zip(series.trigger_t, series.trigger_level, strict=True):
        view.plot(ch.TOPIC_TRIGGER, ch.ns(t, shift_s), t, level=level)
    for i, a in enumerate(series.bounds_s[:-1]):
        n = first_cycle + i
        if series.excluded[i]:
            view.message(ch.ns(a, shift_s), f"cycle {n} starts (excluded: dropout)", "Warning")
        else:
            view.message(ch.ns(a, shift_s), f"cycle {n} starts")
    view.message(ch.ns(series.bounds_s[-1], shift_s), "last analysed cycle ends")


def write_view(
    series: ViewSeries, out: Path, *, first_cycle: int, source: dict[str, str]
) -> dict[str, str]:
    """Write ``series`` to ``out`` (MCAP, atomically); return the file's info metadata."""
    fox = sdk()
    shift = time_shift_s(series)
    meta = info(series, shift, source)
    with atomic_path(out) as tmp:
        ctx = fox.Context()
        writer = fox.open_mcap(str(tmp), allow_overwrite=True, context=ctx)
        try:
            view = ViewChannels(ctx, list(series.emg_pct))
            t_info = ch.ns(float(series.theta_t[0]), shift)
            view.info.log(meta, log_time=t_info)
            publish_series(view, series, shift, first_cycle)
            writer.write_metadata("exocompat.view", meta)
        finally:
            writer.close()
    return meta
