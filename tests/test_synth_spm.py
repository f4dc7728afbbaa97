"""The generator's SPM ground truth (pipeline.kinds.shoulder.synth.windows, pipeline.kinds.shoulder.synth.curves) and the SPM
step's recovery of it."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.core.errors import ProtocolError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER as PAPER_WORDS
from pipeline.kinds.shoulder.synth.cohort import _write_windows
from pipeline.kinds.shoulder.synth.curves import truth_curves
from pipeline.kinds.shoulder.synth.windows import Window, cycle_phase_pct, load_windows
from pipeline.synth.spec import load_cohort_spec

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from spm import recovery, settings, true_windows  # noqa: E402

SPM = REPO / "pipeline/kinds/shoulder/cohorts/spm-cohort.toml"
PAPER = REPO / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
PROTOCOL = load_protocol("nesm-gamma")


def _windows(path: Path):
    p = PROTOCOL
    return load_windows(load_cohort_spec(path), p.tasks, p.conditions, p.devices.emg.muscles)


def test_window_profile_is_zero_outside_one_inside_half_at_the_edges():
    w = Window("abd-frontal", "delta_gh", "z", "", "locked", "unlocked", 0.008, 35, 65, 6)
    x = np.array([0, 31.9, 35, 38.1, 50, 61.9, 65, 68.1, 100, np.nan])
    np.testing.assert_allclose(w.weight(x), [0, 0, 0.5, 1, 1, 1, 0.5, 0, 0, 0], atol=1e-12)
    assert w.comparison == "unlocked-locked"


def test_cycle_phase():
    starts = np.array([10.0, 15.0, 21.0])
    np.testing.assert_allclose(
        cycle_phase_pct(np.array([9.0, 10.0, 12.5, 18.0, 21.0]), starts),
        [np.nan, 0.0, 50.0, 50.0, np.nan],
    )


@pytest.mark.parametrize(
    ("entry", "key"),
    [
        ('quantity = "emgs"', "spm_windows[0].quantity"),
        ("start_pct = 1.0\nedge_pct = 6.0\nend_pct = 50.0", "spm_windows[0]"),
        ("start_pct = 60.0\nend_pct = 50.0", "spm_windows[0].end_pct"),
        ('reference = "locked"', "spm_windows[0].reference"),
    ],
)
def test_bad_window_entries_name_file_and_key(tmp_path, entry, key):
    base = {
        "task": '"abd-frontal"', "quantity": '"delta_gh"', "axis": '"z"',
        "condition": '"locked"', "reference": '"unlocked"', "amplitude": "8.0",
        "start_pct": "35.0", "end_pct": "65.0", "edge_pct": "6.0",
    }  # fmt: skip
    for line in entry.splitlines():
        k, v = line.split(" = ")
        base[k] = v
    body = "\n".join(f"{k} = {v}" for k, v in base.items())
    spec = tmp_path / "c.toml"
    spec.write_text(f'extends = "{PAPER}"\n[[spm_windows]]\n{body}\n')
    with pytest.raises(ProtocolError, match=re.escape(f"c.toml:{key}")):
        _windows(spec)


def test_windows_add_exactly_their_profile_to_the_truth_curves(tmp_path):
    """The SPM cohort's curves minus the same cohort without windows: the windows, nothing else."""
    plain = tmp_path / "plain.toml"
    plain.write_text(f'extends = "{SPM}"\nspm_windows = []\n')
    tasks = ["abd-frontal", "flex-sagittal"]
    traj, emg = truth_curves(SPM, 2, 5, tasks=tasks)
    traj0, emg0 = truth_curves(plain, 2, 5, tasks=tasks)
    x = np.linspace(0, 100, PROTOCOL.movement.cycle_points)
    w_gh, w_ad = _windows(SPM)
    d = traj["mean"] - traj0["mean"]
    on = (traj.task == "abd-frontal") & (traj.condition == "locked")
    on &= (traj.quantity == "delta_gh") & (traj.axis == "z")
    assert np.abs(d[~on]).max() == 0.0
    for s in ("sub-01", "sub-02"):
        np.testing.assert_allclose(d[on & (traj.subject == s)], 8.0 * w_gh.weight(x), atol=1e-9)
    de = emg["mean_pct_mvc"] - emg0["mean_pct_mvc"]
    on_e = (emg.task == "flex-sagittal") & (emg.condition == "locked") & (emg.muscle == "AD")
    assert np.abs(de[~on_e]).max() == 0.0
    # the activation is sampled at 200 Hz and interpolated to the cycle points
    np.testing.assert_allclose(
        de[on_e & (emg.subject == "sub-01")], 15.0 * w_ad.weight(x), atol=0.01
    )


def test_spm_windows_csv_written_only_for_a_spec_with_windows(tmp_path):
    _write_windows(load_cohort_spec(PAPER), tmp_path)
    assert not (tmp_path / "spm_windows.csv").exists()
    _write_windows(load_cohort_spec(SPM), tmp_path)
    t = pd.read_csv(tmp_path / "spm_windows.csv", keep_default_na=False)
    assert list(t.comparison) == ["unlocked-locked", "unlocked-locked", "omnibus"]
    assert list(t.amplitude) == [8.0, 0.15, 0.15] and list(t.start_pct) == [35.0, 40.0, 40.0]


def test_spm_step_recovers_the_true_windows_from_truth_curves():
    from pipeline.stats.spm import spm_tables

    traj, emg = truth_curves(SPM, 8, 1, tasks=["abd-frontal", "flex-sagittal"])
    traj = traj[(traj.quantity == "delta_gh") & (traj.axis == "z")]
    emg = emg[emg.muscle == "AD"]
    clusters, _, _ = spm_tables(traj, emg, settings(), vocabulary=PAPER_WORDS)
    for r in recovery(clusters, true_windows(SPM)):
        assert r["iou"] >= 0.7, r
        assert r["start_err"] <= 5 and r["end_err"] <= 5, r
