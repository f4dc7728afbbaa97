"""Kinematic metrics against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.kinds.shoulder import metrics as m

N = 101
PHASE = np.linspace(0, 1, N)


def _traj(theta_deg_amp, gh_offset_mm, trunk_offset_mm):
    theta = np.deg2rad(theta_deg_amp / 2 * (1 - np.cos(2 * np.pi * PHASE)))
    gh = np.outer(np.sin(np.pi * PHASE), gh_offset_mm) * 1e-3
    trunk = np.outer(np.sin(np.pi * PHASE), trunk_offset_mm) * 1e-3
    return m.MeanTrajectories(theta, gh, trunk)


def test_rmse_and_rom_by_hand():
    np.testing.assert_allclose(m.rmse([1.0, 2.0, 3.0], [1.0, 2.0, 5.0]), np.sqrt(4 / 3))
    np.testing.assert_allclose(m.rmse(np.zeros((4, 3)), np.ones((4, 3)) * [1, 2, 3]), [1, 2, 3])
    assert m.rom([3.0, -1.0, 2.0]) == 4.0
    with pytest.raises(ValueError, match="NaN"):
        m.rmse([1.0, np.nan], [1.0, 2.0])
    with pytest.raises(ValueError, match="shapes"):
        m.rmse(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="NaN"):
        m.rom([1.0, np.nan])


def test_rows_for_a_hil_condition():
    base = _traj(90.0, [0, 0, 0], [0, 0, 0])
    trial = _traj(90.0, [0, 0, 20.0], [4.0, 0, 0])
    trial = m.MeanTrajectories(
        trial.theta_rad + np.deg2rad(2.0), trial.delta_gh_m, trial.delta_trunk_m
    )
    rows = m.kinematic_rows("sub-01", "abd-frontal", "locked", trial, base)
    got = {(r.metric, r.axis): (r.value, r.unit) for r in rows}
    assert len(rows) == 8
    assert got[("limb_angle_rmse", "")] == (pytest.approx(2.0), "deg")
    # RMS of 20*sin(pi*s) over 101 evenly spaced points of [0, 1]
    rms_sin = np.sqrt(np.mean(np.sin(np.pi * PHASE) ** 2))
    assert got[("gh_rmse", "z")] == (pytest.approx(20 * rms_sin), "mm")
    assert got[("gh_rmse", "x")] == (pytest.approx(0.0), "mm")
    assert got[("trunk_rmse", "x")] == (pytest.approx(4 * rms_sin), "mm")
    assert got[("limb_angle_rom", "")] == (pytest.approx(90.0), "deg")
    assert all(r.subject == "sub-01" and r.condition == "locked" for r in rows)


def test_baseline_rows_and_frame():
    base = _traj(80.0, [0, 0, 0], [0, 0, 0])
    rows = m.kinematic_rows("sub-02", "flex-sagittal", "baseline", base, None)
    assert [(r.metric, r.value) for r in rows] == [("limb_angle_rom", pytest.approx(80.0))]
    frame = m.rows_to_frame(rows)
    assert tuple(frame.columns) == m.KINEMATICS_COLUMNS
    assert frame.loc[0, "unit"] == "deg"
    with pytest.raises(ValueError, match="baseline"):
        m.kinematic_rows("sub-02", "flex-sagittal", "unlocked", base, None)
