"""CoR tracking: how closely the robot's shoulder centre of rotation follows the human GH centre.

The robot CoR is the O_GH point of the passive chain (Pan et al., IEEE TNSRE 2023, eq. 5 and
section II-E), from the P1-P4 encoders; P_GH is the tracker's GH centre in frame O (eq. 6-9).
Their difference e(t) = CoR(t) - P_GH(t) over the analysed cycles is the misalignment the
self-aligning chain exists to remove (docs/method.md, "CoR tracking"):

- static offset: the mean of e over the samples of the kept cycles, per axis (mm); its 3-D value
  is the length of that vector;
- dynamic error: e minus the static offset; its RMS and maximum absolute value per axis, and
  the RMS and maximum of its length (3-D), mm. With ``subtract_noise`` the RMS is corrected for
  white measurement noise: RMS² minus the noise variance estimated from the second differences
  of e (var(Δ²e) / 6, which a slow movement hardly reaches at the tracker's rate), floored at
  0; the maximum is never corrected and includes the noise;
- lag: the delay of the robot CoR behind P_GH by normalised cross-correlation with parabolic
  sub-sample refinement (``pipeline.stages.xcorr``), per axis and for the 3-D vector signal, s
  (> 0: the CoR follows). An axis (or the whole CoR) that moves less than a threshold has no
  lag: a frozen chain (passive joints held fixed) has nothing to correlate; nor has a peak at the
  edge of the searched range (the true lag lies beyond it).

Pure arrays in and out; the encoder gap policy follows the tracker's (``pipeline.stages.gaps``):
short gaps interpolated, cycles touching longer ones excluded.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.core.errors import StageError
from pipeline.stages.gaps import find_runs
from pipeline.stages.xcorr import cross_correlation

AXES = ("x", "y", "z")
QUANTITIES = ("static_offset", "dynamic_rms", "dynamic_max", "lag_s")


@dataclass(frozen=True)
class TrackingResult:
    """Tracking of one trial. Lengths in m, lag in s; ``*_xyz`` are (3,) per axis x, y, z.

    ``lag_xyz`` / ``lag_3d`` are NaN where the CoR does not move enough to correlate.
    """

    static_xyz: np.ndarray
    rms_xyz: np.ndarray
    rms_3d: float
    max_xyz: np.ndarray
    max_3d: float
    lag_xyz: np.ndarray
    lag_3d: float
    n_samples: int

    def rows(self) -> list[tuple[str, str, float, str]]:
        """(quantity, axis, value, unit) rows of cor_tracking.csv, mm and s; no row for a NaN lag."""
        out = []
        for q, xyz, d3 in (
            ("static_offset", self.static_xyz, float(np.linalg.norm(self.static_xyz))),
            ("dynamic_rms", self.rms_xyz, self.rms_3d),
            ("dynamic_max", self.max_xyz, self.max_3d),
        ):
            out += [(q, a, float(v) * 1e3, "mm") for a, v in zip(AXES, xyz, strict=True)]
            out.append((q, "3d", d3 * 1e3, "mm"))
        lags = [*zip(AXES, self.lag_xyz, strict=True), ("3d", self.lag_3d)]
        out += [("lag_s", a, float(v), "s") for a, v in lags if np.isfinite(v)]
        return out


def encoder_long_gaps(
    time_s: np.ndarray, valid: np.ndarray, rate_hz: float, max_fill_samples: int
) -> np.ndarray:
    """(k, 2) robot-clock intervals (s) of encoder gaps longer than ``max_fill_samples``.

    A gap is a run of flagged samples (``valid`` False) or a jump of the time stamps (lost
    blocks): ``time_s`` (n,) s, ``valid`` (n,) bool, ``rate_hz`` the nominal encoder rate.
    Intervals run from the last good sample before the gap to the first good one after it.
    """
    t = np.asarray(time_s, dtype=float)
    out = [
        (t[max(start - 1, 0)], t[min(stop, len(t) - 1)])
        for start, stop in find_runs(~np.asarray(valid, bool))
        if stop - start > max_fill_samples
    ]
    jumps = np.flatnonzero(np.diff(t) > (max_fill_samples + 1.5) / rate_hz)
    out += [(t[i], t[i + 1]) for i in jumps]
    return np.array(sorted(out), dtype=float).reshape(-1, 2)


def cor_on_samples(
    robot_t: np.ndarray, cor: np.ndarray, valid: np.ndarray, t_s: np.ndarray
) -> np.ndarray:
    """(m, 3) robot CoR at times ``t_s`` (m,) s, linear between the valid encoder samples.

    ``robot_t`` (n,) s and ``cor`` (n, 3) on the same (reference) clock; NaN outside the span of
    the valid samples.
    """
    ok = np.asarray(valid, bool) & np.all(np.isfinite(cor), axis=1)
    rt, rc = robot_t[ok], cor[ok]
    if len(rt) < 2:
        return np.full((len(t_s), 3), np.nan)
    return np.column_stack(
        [np.interp(t_s, rt, rc[:, k], left=np.nan, right=np.nan) for k in range(3)]
    )


def _cycle_mask(t_s: np.ndarray, cycles: np.ndarray) -> np.ndarray:
    """(m,) True for samples inside any [start, end) of ``cycles`` (k, 2) s."""
    mask = np.zeros(len(t_s), bool)
    for t0, t1 in cycles:
        mask |= (t_s >= t0) & (t_s < t1)
    return mask


def noise_variance(e: np.ndarray) -> np.ndarray:
    """(c,) variance of white noise in ``e`` (n, c) from second differences: var(Δ²e) / 6.

    For white noise of variance σ², Δ²e has variance 6σ²; a smooth signal adds almost nothing.
    """
    return np.var(np.diff(e, n=2, axis=0), axis=0) / 6.0


def _longest_run(keep: np.ndarray) -> tuple[int, int]:
    """[first, last) cycle indices of the longest run of consecutive kept cycles."""
    runs = find_runs(keep)
    lengths = runs[:, 1] - runs[:, 0]
    i = int(np.argmax(lengths))
    return int(runs[i, 0]), int(runs[i, 1])


def _lag(gh, cor, t_s, cycles, max_lag_s: float, min_sd_m: float, stream: str):
    """(3,) per-axis and 3-D lag (s) of ``cor`` behind ``gh`` over consecutive kept cycles."""
    inside = np.flatnonzero(_cycle_mask(t_s, cycles))
    start, stop = int(inside[0]), int(inside[-1]) + 1
    dt = (t_s[stop - 1] - t_s[start]) / (stop - 1 - start)
    max_lag = int(np.ceil(max_lag_s / dt))
    if start - max_lag < 0 or stop + max_lag > len(t_s):
        raise StageError(
            "cor-lag-window",
            f"{stream}: the analysed cycles leave less than the searched lag "
            f"({max_lag_s:g} s) of samples before or after them",
        )
    win = slice(start - max_lag, stop + max_lag)
    if not (np.all(np.isfinite(gh[win])) and np.all(np.isfinite(cor[win]))):
        raise StageError("cor-lag-gap", f"{stream}: samples missing around the analysed cycles")

    def lag(x, y) -> float:  # a peak at the edge of the searched range is no estimate
        r = cross_correlation(x, y, start, stop, max_lag, dt)
        return r.lag_s if abs(r.lag_s) < max_lag * dt - 1e-9 else np.nan

    moves = np.std(cor[start:stop], axis=0) >= min_sd_m
    lag_xyz = np.full(3, np.nan)
    for k in np.flatnonzero(moves):
        lag_xyz[k] = lag(gh[:, k], cor[:, k])
    total = np.sqrt(np.sum(np.var(cor[start:stop], axis=0))) >= min_sd_m
    return lag_xyz, float(lag(gh, cor) if total else np.nan)


def track(
    t_s: np.ndarray,
    cor_m: np.ndarray,
    gh_m: np.ndarray,
    cycles_s: np.ndarray,
    keep: np.ndarray,
    *,
    max_lag_s: float,
    lag_min_sd_m: float,
    subtract_noise: bool,
    stream: str = "cor tracking",
) -> TrackingResult:
    """CoR tracking of one trial on common sample times.

    Args:
        t_s: (m,) s, evenly spaced sample times (the tracker's, on the reference clock).
        cor_m: (m, 3) robot CoR in frame O, m. gh_m: (m, 3) P_GH in frame O, m.
        cycles_s: (k, 2) start, end of the analysed cycles, s. keep: (k,) bool, cycles to use.
        max_lag_s: largest lag searched, s (either sign).
        lag_min_sd_m: an axis whose CoR moves with an SD below this (m) gets no lag.
        subtract_noise: correct the dynamic RMS for white measurement noise (module docstring);
            the noise is estimated cycle by cycle, so no difference spans a cycle boundary.
        stream: named in errors.
    """
    keep = np.asarray(keep, bool)
    if not keep.any():
        raise StageError("cor-no-cycles", f"{stream}: no cycle left to compare")
    use = np.asarray(cycles_s, float)[keep]
    mask = _cycle_mask(t_s, use)
    e = cor_m[mask] - gh_m[mask]
    if len(e) == 0 or not np.all(np.isfinite(e)):
        raise StageError("cor-gap", f"{stream}: robot CoR or P_GH missing inside kept cycles")
    static = e.mean(axis=0)
    d = e - static
    norm = np.linalg.norm(d, axis=1)
    ms_xyz = np.mean(d**2, axis=0)
    if subtract_noise:
        per_cycle = [cor_m[m] - gh_m[m] for m in (_cycle_mask(t_s, c[None]) for c in use)]
        noise = np.mean([noise_variance(c) for c in per_cycle if len(c) > 2], axis=0)
        ms_xyz = np.maximum(ms_xyz - noise, 0.0)
    first, last = _longest_run(keep)
    lag_xyz, lag_3d = _lag(
        gh_m, cor_m, t_s, np.asarray(cycles_s, float)[first:last], max_lag_s, lag_min_sd_m, stream
    )
    return TrackingResult(
        static_xyz=static,
        rms_xyz=np.sqrt(ms_xyz),
        rms_3d=float(np.sqrt(ms_xyz.sum())),
        max_xyz=np.max(np.abs(d), axis=0),
        max_3d=float(np.max(norm)),
        lag_xyz=lag_xyz,
        lag_3d=lag_3d,
        n_samples=int(mask.sum()),
    )
