"""pipeline.stats.rft against spm1d's own RFT threshold search: equal floats, not approximately."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

spm1d = pytest.importorskip("spm1d")

from spm1d.rft1d.prob import _approx_threshold, rft  # noqa: E402

from pipeline.stats import rft as fast  # noqa: E402
from pipeline.stats import spm  # noqa: E402

#: The SPM step's cases: paired SPM{t} on n - 1 df, two-tailed at α/2 (α 0.05 and its Šidák
#: and Bonferroni corrections for 3 comparisons); rm-ANOVA SPM{F} on (2, 2(n - 1)) df at α.
#: Resels from infinitely smooth (0: spm1d substitutes eps) to rough (Bonferroni binds at 101
#: nodes); no node count: no Bonferroni bound (spm1d's withBonf=False).
T_CASES = [
    (("T", (1, v)), 0.5 * a, (1, r), q)
    for v, a, r, q in itertools.product(
        (2, 7, 31.0), (0.05, 0.016952, 0.05 / 3), (0, 1.7, 12.9, 60.0), (101.0, None)
    )
]
F_CASES = [
    (("F", (2, v)), a, (1, r), q)
    for v, a, r, q in itertools.product((4, 14.0, 62), (0.05,), (0, 1.7, 12.9, 60.0), (101.0,))
]


def _spm1d_isf(stat: str, alpha: float, df, resels, nodes) -> float:
    dist = spm1d.rft1d.t if stat == "T" else spm1d.rft1d.f
    with_bonf = nodes is not None
    n = None if nodes is None else int(nodes)
    dfarg = df[1] if stat == "T" else df
    return dist.isf_resels(alpha, dfarg, resels, withBonf=with_bonf, nNodes=n)


def test_threshold_equals_spm1ds_exactly():
    """Every case's threshold is spm1d's float (==): same search, same objective values."""
    differ = []
    for (stat, df), alpha, resels, nodes in T_CASES + F_CASES:
        ref = _spm1d_isf(stat, alpha, df, resels, nodes)
        start = _approx_threshold(stat, alpha, df, resels, 1)
        got = fast.isf(stat, alpha, df, resels, nodes, start)
        if got != ref:
            differ.append((stat, df, alpha, resels, nodes, got, ref))
    assert not differ
    assert len(T_CASES) + len(F_CASES) == 84


@pytest.mark.parametrize(("stat", "df"), [("T", (1, 7)), ("T", (1, 2.0)), ("F", (2, 14))])
def test_objective_equals_spm1ds_rft_on_a_grid(stat, df):
    """P(max > u) == rft1d.prob.rft(1, 0, ...)[0] from below the support to far in the tail,
    where the one-node floor, the RFT value and the Bonferroni bound each decide."""
    u = np.concatenate(
        [[-3.0, -0.5, 0.0, 1e-12], np.linspace(0.01, 10.0, 300), np.geomspace(10.0, 1e4, 60)]
    )
    for resels, nodes in (((1, 0), 101.0), ((1, 8.3), 101.0), ((1, 80.0), 101.0), ((1, 5), None)):
        p_max = fast.field_max_p(stat, df, resels, nodes)
        got = np.array([p_max(x) for x in u])
        ref = np.array([rft(1, 0, stat, x, df, resels, 1, nodes)[0] for x in u])
        np.testing.assert_array_equal(got, ref)
        assert got.min() < 1e-3 and got.max() > 0.5  # the grid spans body and tail


def test_unsupported_statistics_and_degrees_of_freedom_are_refused():
    with pytest.raises(ValueError, match="statistic"):
        fast.field_max_p("X2", (1, 7), (1, 5), 101.0)
    with pytest.raises(ValueError, match="degrees of freedom"):
        fast.field_max_p("T", (1, 0), (1, 5), 101.0)


def _curves(seed: int, n: int = 9) -> np.ndarray:
    """(n, 3, 101) smooth curves with a condition effect in the third condition."""
    g = np.random.default_rng(seed)
    x = np.arange(101)
    kernel = np.exp(-0.5 * ((x[:, None] - x[None, :]) / 5.0) ** 2) / 5.0
    y = g.standard_normal((n, 3, 101)) @ kernel
    y[:, 2] += 2.0 * np.exp(-0.5 * ((x - 50) / 8.0) ** 2)
    return y


@pytest.fixture
def counted(monkeypatch):
    """Calls of pipeline.stats.rft.spm_isf, so that a test sees the SPM step use it."""
    calls = []
    real = fast.spm_isf

    def spy(*args):
        calls.append(args[0].STAT)
        return real(*args)

    monkeypatch.setattr(fast, "spm_isf", spy)
    return calls


SETTINGS = spm.SpmSettings(alpha=0.05, correction="sidak", permutations=100, seed=1)


def test_spm_step_threshold_and_cluster_p_equal_spm1ds(counted):
    """The SPM step's paired SPM{t} and SPM{F}: threshold, statistic, cluster endpoints and
    cluster p-values equal (==) spm1d's own inference, and the fast search was the one used."""
    y = _curves(5)
    a = spm.corrected_alpha(0.05, 3, "sidak")
    res = spm.paired_t(y[:, 0], y[:, 2], a, parametric=True, s=SETTINGS)
    ref = spm1d.stats.ttest_paired(y[:, 2], y[:, 0]).inference(a, two_tailed=True, interp=True)
    omni = spm.anova1rm(y, 0.05, parametric=True, s=SETTINGS)
    Y, A, S = spm._stack(y)
    ref_f = spm._one_response_per_cell(lambda: spm1d.stats.anova1rm(Y, A, S)).inference(0.05)
    assert counted == ["T", "F"]
    for got, want in ((res, ref), (omni, ref_f)):
        assert got.threshold == want.zstar
        assert len(got.clusters) == len(want.clusters) >= 1
        clusters = sorted(want.clusters, key=lambda c: c.endpoints[0])
        assert [c.p for c in got.clusters] == [c.P for c in clusters]
        assert [c.start_pct for c in got.clusters] == [
            spm._pct(c.endpoints[0], 101) for c in clusters
        ]
