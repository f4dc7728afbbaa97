"""spm1d's random-field-theory critical threshold, bit for bit, without scipy.stats' overhead.

spm1d 0.4.55 (Pataky, Comput Methods Biomech Biomed Engin 2012) finds the critical threshold
``u`` of a 1-D SPM{t} or SPM{F} at ``alpha`` by Nelder-Mead (``scipy.optimize.fmin``, xtol
1e-9, from ``rft1d.prob._approx_threshold``) on ``(P(u) - alpha)²``, where ``P(u)`` is
``rft1d.prob.rft(1, 0, ...)``: the probability of the field maximum exceeding ``u`` by the
Euler characteristic densities of Worsley et al. (Hum Brain Mapp 1996), then Poisson clumping,
then the Bonferroni bound over the field's nodes and the one-node (0-D) floor. Each of the
search's ~65 evaluations goes through five frozen ``scipy.stats`` distribution calls (``t.sf``
twice, ``t.cdf``, ``poisson.cdf``): three quarters of the search's time is their argument
checking and broadcasting.

:func:`isf` runs the same ``fmin`` from the same start on an objective that does the same
floating-point operations in the same order, calling the ``scipy.special`` functions that
those distributions call (``t``: ``stdtr``; ``f``: ``fdtr``/``fdtrc``; ``poisson``: ``pdtr``,
as in scipy 1.17's ``_continuous_distns`` / ``_discrete_distns``) with their support rules, and
computing every term that does not depend on ``u`` once. The search therefore visits the same
points and returns the same float; tests/test_stats_rft.py asserts ``==`` against spm1d over a
grid of degrees of freedom, resels, nodes and α. Only what the SPM step uses is covered
(statistics ``T`` and ``F``, one field, spm12 flavour); anything else is left to spm1d.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from scipy import optimize, special

#: The statistics whose threshold :func:`isf` computes (spm1d's STAT labels).
STATISTICS = ("T", "F")
#: spm1d's constants (rft1d/prob.py), spelt the same way so that they are the same floats.
FOUR_LOG2 = 4 * math.log(2)
TWO_PI = 2 * math.pi
EPS = np.finfo(float).eps
#: scipy.stats returns numpy floats at the edges of the support too; so do these functions, so
#: that every later operation has the same operand types (and so the same results) as spm1d's.
_ZERO, _ONE, _NAN = np.float64(0.0), np.float64(1.0), np.float64(np.nan)


def _t_sf(x: float, v: float) -> float:
    """``scipy.stats.t.sf(x, v)`` for v > 0: 1 at -inf, 0 at +inf, NaN for NaN."""
    if math.isnan(x):
        return _NAN
    if x == -math.inf:
        return _ONE
    if x == math.inf:
        return _ZERO
    return special.stdtr(v, -x)


def _t_cdf(x: float, v: float) -> float:
    """``scipy.stats.t.cdf(x, v)`` for v > 0."""
    if math.isnan(x):
        return _NAN
    if x == -math.inf:
        return _ZERO
    if x == math.inf:
        return _ONE
    return special.stdtr(v, x)


def _f_sf(x: float, k: float, v: float) -> float:
    """``scipy.stats.f.sf(x, k, v)`` for k, v > 0: support (0, inf), 1 at or below 0."""
    if math.isnan(x):
        return _NAN
    if x <= 0.0:
        return _ONE
    if x == math.inf:
        return _ZERO
    return special.fdtrc(k, v, x)


def _f_cdf(x: float, k: float, v: float) -> float:
    """``scipy.stats.f.cdf(x, k, v)`` for k, v > 0."""
    if math.isnan(x):
        return _NAN
    if x <= 0.0:
        return _ZERO
    if x == math.inf:
        return _ONE
    return special.fdtr(k, v, x)


def _one_minus_poisson_cdf0(mu: float) -> float:
    """``1 - rft1d.prob.poisson_cdf(0, mu)``: no upcrossing at mean ``mu`` (0 for mu <= 0,
    as spm8); ``scipy.stats.poisson.cdf(0, mu)`` is ``pdtr(0, mu)`` clipped to [0, 1]."""
    if mu <= 0:
        return 1 - 0.0
    p = special.pdtr(0.0, mu)  # NaN mu: NaN, as scipy's bad-argument value
    if p < 0:
        p = _ZERO
    elif p > 1:
        p = _ONE
    return 1 - p


def _densities_t(df: Sequence[float]) -> tuple[Callable, Callable]:
    """(EC densities of u, one-node survival function of u) of SPM{t}: rft1d's
    ``ec_density_T`` and ``p_bonferroni``'s ``t.sf(u, df[1])``."""
    v = float(df[1])
    sf_df = df[1]
    c1 = FOUR_LOG2**0.5 / TWO_PI
    power = (1 - v) / 2

    def densities(z: float) -> tuple[float, float]:
        return 1 - _t_cdf(z, v), c1 * (1 + z**2 / v) ** power

    return densities, lambda z: _t_sf(z, sf_df)


def _densities_f(df: Sequence[float]) -> tuple[Callable, Callable]:
    """As :func:`_densities_t` for SPM{F}: rft1d's ``ec_density_F`` (which raises the numerator
    df to at least 1) and ``f.sf(u, df[0], df[1])`` (which takes it as given)."""
    k, v = map(float, df)
    k = max(k, 1.0)
    a = FOUR_LOG2 / TWO_PI
    b = special.gammaln(v / 2) + special.gammaln(k / 2)
    c1 = a**0.5 * np.exp(special.gammaln((v + k - 1) / 2) - b) * 2**0.5
    p1, p2 = 0.5 * (k - 1), -0.5 * (v + k - 2)
    sf_k, sf_v = df[0], df[1]

    def densities(z: float) -> tuple[float, float]:
        if z < 0:
            return 1, np.inf
        return 1 - _f_cdf(z, k, v), c1 * (k * z / v) ** p1 * (1 + k * z / v) ** p2

    return densities, lambda z: _f_sf(z, sf_k, sf_v)


def field_max_p(stat: str, df: Sequence[float], resels: Sequence[float], nodes: float | None):
    """``u -> rft1d.prob.rft(1, 0, stat, u, df, resels, 1, nodes)[0]`` (spm12): the corrected
    probability that the field's maximum exceeds ``u``.

    ``df``: (interest, error) degrees of freedom; ``resels``: (0-D, 1-D) resel counts;
    ``nodes``: the field's node count for the Bonferroni bound (None: no bound).
    """
    if stat not in STATISTICS:
        raise ValueError(f"statistic must be one of {STATISTICS}, not {stat!r}")
    if not all(float(d) > 0 for d in (df[1:] if stat == "T" else df)):  # scipy: NaN
        raise ValueError(f"degrees of freedom must be positive, not {tuple(df)}")
    densities, sf = (_densities_t if stat == "T" else _densities_f)(df)
    r0, r1 = (float(r) for r in np.asarray(resels, dtype=float))
    if resels[1] == 0:  # infinitely smooth: spm1d's stand-in for numerical stability
        r1 = EPS

    def p_max(u: float) -> float:
        z = float(u)
        e0, e1 = densities(z)
        ec = r0 * max(e0, EPS) + r1 * max(e1, EPS)  # spm1d: (R * EC).sum() of two terms
        p = _one_minus_poisson_cdf0((ec + EPS) * 1.0)
        one = sf(z)
        if nodes is not None:  # Bonferroni over the nodes, if less severe
            p = min(p, min(nodes * (one**1), 1))
        floor = min(1 * (one**1), 1)  # never below the one-node (0-D) p
        return floor if floor > p else p

    return p_max


def isf(
    stat: str,
    alpha: float,
    df: Sequence[float],
    resels: Sequence[float],
    nodes: float | None,
    start: float,
) -> float:
    """spm1d's critical threshold of one field at (one-tailed) ``alpha``: the same Nelder-Mead
    search as ``rft1d.prob.isf`` from ``start`` (its ``_approx_threshold``), so the same float.

    Arguments as :func:`field_max_p`.
    """
    p_max = field_max_p(stat, df, resels, nodes)
    return float(optimize.fmin(lambda x: (p_max(x[0]) - alpha) ** 2, start, xtol=1e-9, disp=0)[0])


def spm_isf(spm, a: float, with_bonf: bool) -> float:
    """Drop-in for spm1d's ``_SPM._isf(a, withBonf)`` of a 1-D SPM{t} or SPM{F} ``spm``
    (spm1d's own method for any other statistic)."""
    if spm.STAT not in STATISTICS or not all(float(d) > 0 for d in spm.df):
        return type(spm)._isf(spm, a, with_bonf)
    from spm1d.rft1d.prob import _approx_threshold  # spm1d's start point, so the same path

    df = (1, spm.df[1]) if spm.STAT == "T" else spm.df
    nodes = float(spm.Q) if with_bonf else None
    start = _approx_threshold(spm.STAT, a, df, tuple(spm.resels), 1)
    return isf(spm.STAT, a, df, tuple(spm.resels), nodes, start)
