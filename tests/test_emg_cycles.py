"""% MVC normalisation, cycle cutting, time normalisation and the top-5 % peak."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core.errors import StageError
from pipeline.stages.emg_cycles import (
    cycle_profiles,
    normalise_to_mvc,
    top_count,
    top_fraction_mean,
)

FS = 1000.0


def test_normalise_to_mvc():
    np.testing.assert_allclose(normalise_to_mvc(np.array([0.0, 1e-4, 2e-4]), 4e-4), [0, 25, 50])
    for bad in (0.0, -1.0, np.nan):
        with pytest.raises(StageError):
            normalise_to_mvc(np.ones(3), bad)


def test_top_count_rounds_up():
    assert top_count(100, 0.05) == 5
    assert top_count(101, 0.05) == 6  # ceil(5.05)
    assert top_count(300, 0.05) == 15  # 0.05 * 300 = 15.000000000000002 in floats
    assert top_count(10, 0.05) == 1
    assert top_count(1, 0.05) == 1
    assert top_count(7, 1.0) == 7


def test_top_fraction_mean_hand_computed():
    rng = np.random.default_rng(0)
    v = rng.permutation(np.arange(1.0, 101.0))
    assert top_fraction_mean(v, 0.05) == pytest.approx((96 + 97 + 98 + 99 + 100) / 5)
    v = rng.permutation(np.arange(1.0, 102.0))
    assert top_fraction_mean(v, 0.05) == pytest.approx((96 + 97 + 98 + 99 + 100 + 101) / 6)
    assert top_fraction_mean(np.array([3.0, 1.0, 2.0]), 0.05) == 3.0


def test_time_normalised_ramp_and_peak():
    t = np.arange(int(8 * FS)) / FS
    pct = 10.0 * t  # % MVC rising 10 %/s
    valid = np.ones_like(t, dtype=bool)
    bounds = [(1.0, 2.0), (2.2345, 4.4567)]
    out = cycle_profiles(t, pct, valid, bounds, "AD", points=101, top_fraction=0.05)
    assert out.profiles.shape == (2, 101)
    for prof, (t0, t1) in zip(out.profiles, bounds, strict=True):
        np.testing.assert_allclose(prof, 10.0 * (t0 + (t1 - t0) * np.arange(101) / 100), atol=1e-9)
    # cycle 1 holds samples t = 1.000 ... 2.000 (1001 of them): top ceil(50.05) = 51, i.e.
    # t = 1.950 ... 2.000, mean 10 * 1.975
    assert out.peaks[0] == pytest.approx(19.75, abs=1e-9)
    # cycle 2 holds t = 2.235 ... 4.456 (2222 samples): top ceil(111.1) = 112 -> 4.345 ... 4.456
    assert out.peaks[1] == pytest.approx(10.0 * (4.345 + 4.456) / 2, abs=1e-9)
    assert out.peak == pytest.approx(np.mean(out.peaks))
    assert out.qc == ()


def test_mean_sd_across_cycles_and_exclusions():
    t = np.arange(int(10 * FS)) / FS
    pct = np.zeros_like(t)
    levels = [10.0, 20.0, 40.0, 30.0]
    for k, level in enumerate(levels):  # constant level over [2k + 0.5, 2k + 2.5)
        pct[(t >= 2 * k + 0.5) & (t < 2 * k + 2.5)] = level
    valid = np.ones_like(t, dtype=bool)
    valid[5500:5600] = False  # invalid samples inside cycle 3 ([5, 6] s)
    bounds = [(1.0, 2.0), (3.0, 4.0), (5.0, 6.0), (7.0, 8.0), (9.5, 10.5)]
    out = cycle_profiles(t, pct, valid, bounds, "PD", points=101, top_fraction=0.05)
    np.testing.assert_array_equal(out.kept, [0, 1, 3])
    kept_levels = np.array([10.0, 20.0, 30.0])
    np.testing.assert_allclose(out.mean, np.full(101, kept_levels.mean()))
    np.testing.assert_allclose(out.sd, np.full(101, np.std(kept_levels, ddof=1)))
    np.testing.assert_allclose(out.peaks, kept_levels)
    assert out.peak == pytest.approx(20.0)
    msgs = [r["message"] for r in out.qc]
    assert [r["code"] for r in out.qc] == ["emg-cycle-excluded"] * 2
    assert all(r["severity"] == "error" and r["muscle"] == "PD" for r in out.qc)
    assert msgs[0].startswith("cycle 3 excluded:") and "gap or invalid" in msgs[0]
    assert msgs[1].startswith("cycle 5 excluded:") and "outside" in msgs[1]


def test_cycle_touching_gap_edge_is_excluded():
    # the sample just after t1 is needed for interpolation: if it is invalid the cycle goes
    t = np.arange(int(4 * FS)) / FS
    pct = np.ones_like(t)
    valid = np.ones_like(t, dtype=bool)
    valid[2001:] = False
    out = cycle_profiles(t, pct, valid, [(1.0, 2.0005)], "TD", points=101, top_fraction=0.05)
    assert len(out.kept) == 0 and np.isnan(out.peak) and np.isnan(out.mean).all()
    out = cycle_profiles(t, pct, valid, [(1.0, 1.9995)], "TD", points=101, top_fraction=0.05)
    np.testing.assert_array_equal(out.kept, [0])
    assert np.isnan(out.sd).all()  # one cycle: no SD
