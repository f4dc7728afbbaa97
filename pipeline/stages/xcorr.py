"""Normalised cross-correlation between two equally sampled signals, with sub-sample lag.

Shared by the arm-swing analysis (motor vs arm angle) and the CoR tracking stage
(robot CoR vs P_GH, ``pipeline.stages.cor_tracking``); the abrupt-movement sync
(``pipeline.stages.sync``) refines its lag with the same ``parabolic_vertex``.

Convention: ``r(L)`` is the Pearson correlation of x[k] with y[k + L] over a fixed window of x.
Multi-channel signals ``(n, c)`` are correlated as one vector signal: the sums of products and
squares run over all channels (each channel centred on its own mean), so a channel weighs in
proportion to its variance.
The lag reported is the L (in s) of the extremum of largest |r|; **lag > 0 means y follows x**
(y(t) ≈ ±x(t − lag)). The sign of r is kept: two angles measured in opposite senses give r < 0,
as in Bloom et al. Table II. The extremum is refined with a parabola through the three samples
around it (vertex of the parabola for both the lag and r).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class XcorrResult:
    """r: correlation at the refined lag (signed); lag_s: s, > 0 when y follows x.

    lags_s, r_curve: (2·max_lag+1,) the sampled correlation function.
    """

    r: float
    lag_s: float
    lags_s: np.ndarray
    r_curve: np.ndarray


def parabolic_vertex(y_minus: float, y0: float, y_plus: float) -> tuple[float, float]:
    """Offset δ in (-1, 1) samples and value of the vertex of the parabola through
    (−1, y_minus), (0, y0), (1, y_plus). A flat triple gives (0, y0)."""
    denom = y_minus - 2.0 * y0 + y_plus
    if denom == 0.0:
        return 0.0, y0
    delta = 0.5 * (y_minus - y_plus) / denom
    delta = float(np.clip(delta, -1.0, 1.0))
    return delta, y0 - 0.25 * (y_minus - y_plus) * delta


def cross_correlation(
    x: np.ndarray, y: np.ndarray, start: int, stop: int, max_lag: int, dt_s: float
) -> XcorrResult:
    """Correlate x[start:stop] with y[start+L : stop+L] for L in [−max_lag, max_lag].

    x, y: (n,) or (n, c) on the same sample times (dt_s apart); the window plus the lags must
    fit inside [0, n). Each lag uses its own means and standard deviations (Pearson r).
    """
    n = x.shape[0]
    if start - max_lag < 0 or stop + max_lag > n or stop - start < 3:
        raise ValueError(f"window [{start}, {stop}) ± {max_lag} does not fit in {n} samples")
    xw = x[start:stop] - x[start:stop].mean(axis=0)
    sx = np.sqrt(np.sum(xw * xw))
    lags = np.arange(-max_lag, max_lag + 1)
    r = np.empty(lags.shape[0])
    for i, lag in enumerate(lags):
        yw = y[start + lag : stop + lag]
        yw = yw - yw.mean(axis=0)
        r[i] = np.sum(xw * yw) / (sx * np.sqrt(np.sum(yw * yw)))
    i = int(np.argmax(np.abs(r)))
    if 0 < i < r.shape[0] - 1:
        delta, peak = parabolic_vertex(r[i - 1], r[i], r[i + 1])
    else:  # extremum at the edge of the searched range: no refinement
        delta, peak = 0.0, r[i]
    return XcorrResult(float(peak), float((lags[i] + delta) * dt_s), lags * dt_s, r)
