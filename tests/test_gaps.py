"""Dropout filling and long-gap exclusion."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError
from pipeline.stages import gaps


def _stream(n=40):
    t = np.arange(n) * 0.025
    p = np.column_stack([t, 2 * t, -t])  # linear in time: linear fill is exact
    ang = 1.5 * t  # constant rate about z: slerp is exact
    q = np.column_stack([np.cos(ang / 2), 0 * t, 0 * t, np.sin(ang / 2)])
    return t, p, q


def test_find_runs():
    runs = gaps.find_runs([1, 1, 0, 0, 1, 0, 1, 1, 1])
    np.testing.assert_array_equal(runs, [[0, 2], [4, 5], [6, 9]])
    assert gaps.find_runs([0, 0]).shape == (0, 2)


def test_short_gaps_filled_exactly_long_ones_reported():
    t, p, q = _stream()
    valid = np.ones(40, bool)
    valid[5:10] = False  # 5 samples: filled
    valid[14] = False  # 1 sample: filled
    valid[20:26] = False  # 6 samples: too long
    valid[38:] = False  # at the end: nothing to interpolate towards
    pm, qm = p.copy(), q.copy()
    pm[~valid] = 0.0  # garbage under the flag
    qm[~valid] = [0.0, 1, 0, 0]
    res = gaps.fill_gaps(t, pm, qm, valid, max_gap_samples=5)
    assert res.n_filled_gaps == 2 and res.n_filled_samples == 6
    short = np.zeros(40, bool)
    short[5:10] = short[14] = True
    np.testing.assert_array_equal(res.filled, short)
    np.testing.assert_allclose(res.position[short], p[short], atol=1e-12)
    np.testing.assert_allclose(res.quaternion[short], q[short], atol=1e-12)
    assert np.all(np.isnan(res.position[20:26])) and np.all(np.isnan(res.quaternion[38:]))
    np.testing.assert_allclose(res.long_gaps_s, [[t[20], t[25]], [t[38], t[39]]])
    assert res.valid.sum() == 40 - 6 - 2
    # nothing outside the gaps was touched
    np.testing.assert_array_equal(res.position[:5], p[:5])


def test_slerp_fill_takes_the_short_arc_across_a_sign_flip():
    t, p, q = _stream(10)
    q[6:] *= -1  # same rotations, opposite sign after the gap
    valid = np.ones(10, bool)
    valid[3:6] = False
    res = gaps.fill_gaps(t, p, q, valid, max_gap_samples=5)
    assert np.all(rot.relative_angle(res.quaternion[3:6], q[3:6]) < 1e-9)


def test_cycles_touching_long_gaps_are_excluded():
    bounds = np.array([0.0, 2.5, 5.0, 7.5, 10.0])
    g = np.array([[2.6, 2.8], [7.5, 7.6]])  # inside cycle 1; on the boundary of cycles 2 and 3
    np.testing.assert_array_equal(gaps.cycles_touching_gaps(bounds, g), [False, True, True, True])
    np.testing.assert_array_equal(gaps.keep_cycles(bounds, g[:1], min_cycles=3), [1, 0, 1, 1])
    assert not gaps.cycles_touching_gaps(bounds, np.empty((0, 2))).any()


def test_long_dropout_error():
    bounds = np.arange(0, 27.5, 2.5)  # 10 cycles
    g = np.array([[1.0, 6.0], [13.0, 14.0]])  # touches cycles 0, 1, 2 and 5
    with pytest.raises(StageError) as err:
        gaps.keep_cycles(bounds, g, min_cycles=8, stream="UA")
    assert err.value.code == "tracker-dropout"
    assert "4 of 10 cycles" in str(err.value) and "6 left, need 8" in str(err.value)
