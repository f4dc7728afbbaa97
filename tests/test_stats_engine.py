"""The paired tests of pipeline.stats._pingouin (scipy called directly) equal pingouin's, ==."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.stats import _pingouin as engine

pg = pytest.importorskip("pingouin")


def _samples() -> list[tuple[np.ndarray, np.ndarray]]:
    """Pairs of (first, second): normal, skewed, tied, with zero differences, with NaN pairs,
    of 3 to 51 subjects (every Wilcoxon method: exact, permutation, asymptotic)."""
    g = np.random.default_rng(8)
    out = []
    for n in (3, 5, 8, 14, 51):
        first = g.normal(20.0, 4.0, n)
        out.append((first, first + g.normal(1.0, 2.0, n)))
        out.append((first, first + g.exponential(2.0, n)))
        tied = first + np.round(g.normal(0.5, 1.0, n))  # ties and zeros of the differences
        out.append((first, tied))
    with_nan = g.normal(size=(2, 9))
    with_nan[0, 2] = with_nan[1, 6] = np.nan
    out.append((with_nan[0], with_nan[1]))
    return out


def test_paired_t_equals_pingouin():
    for first, second in _samples():
        got = engine.paired_t(first, second)
        ref = pg.ttest(second, first, paired=True)
        assert (got.statistic, got.p) == (float(ref["T"].iloc[0]), float(ref["p_val"].iloc[0]))


def test_paired_t_of_identical_samples_is_nan_as_pingouin():
    x = np.array([1.0, 2.0, 4.0])
    with pytest.warns(UserWarning, match="equals"):
        ref = pg.ttest(x, x.copy(), paired=True)
    got = engine.paired_t(x, x.copy())
    assert np.isnan(ref["T"].iloc[0]) and np.isnan(got.statistic) and np.isnan(got.p)


def test_wilcoxon_equals_pingouin_for_every_method():
    methods = set()
    for first, second in _samples():
        got = engine.wilcoxon(first, second)
        m = got.method
        kw = {"method": engine.sps.PermutationMethod(n_resamples=9999)} if m == "permutation" else {"method": m}  # fmt: skip
        ref = pg.wilcoxon(second, first, alternative="two-sided", zero_method="wilcox", **kw)
        assert (got.statistic, got.p) == (float(ref["W_val"].iloc[0]), float(ref["p_val"].iloc[0]))
        methods.add(m)
    assert methods == {"exact", "permutation", "asymptotic"}
