"""The synthetic generator obeys its own model (issue 3): chain, eq. 12, sphere, EMG, sync,
determinism, faults and the paper cohort's true group medians (Pan et al. 2023 section IV)."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.signal import welch
from scipy.stats import ttest_rel
from statsmodels.stats.anova import AnovaRM

from pipeline.core.errors import ProtocolError, UsageError
from pipeline.core.rotations import quat_to_matrix
from pipeline.kinds import load_protocol
from pipeline.kinds import resolve_cohort_path as cohort_path
from pipeline.kinds.shoulder.synth import trials
from pipeline.kinds.shoulder.synth.cohort import (
    emg_median_changes,
    generate_study,
    group_medians,
    truth_tables,
)
from pipeline.kinds.shoulder.synth.cor_tracking import chain_cor, draw_tracking
from pipeline.kinds.shoulder.synth.subject import draw_subject
from pipeline.recording.reader import load_recording
from pipeline.robot.fk import forward_kinematics
from pipeline.robot.model import cached_device_model as device_model
from pipeline.synth.spec import load_cohort_spec

ROOT = Path(__file__).resolve().parent.parent
PAPER = ROOT / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
TEST = ROOT / "pipeline/kinds/shoulder/cohorts/test-cohort.toml"


@cache
def ctx(seed: int = 1, index: int = 0) -> trials.Context:
    spec = load_cohort_spec(PAPER)
    p = load_protocol("nesm-gamma")
    return trials.Context(spec, p, seed, draw_subject(spec, p, seed, index), ())


@cache
def paper_truth() -> dict[str, pd.DataFrame]:
    """Truth tables of the paper cohort, 8 subjects, seed 1 (the tuned realisation)."""
    return truth_tables(PAPER, 8, 1, jobs=2)


@cache
def task(task: str, condition: str) -> trials.TrialData:
    return trials.task_trial(ctx(), task, condition)


def _joints(td):
    st = td.streams["/robot/joints"]
    names = ctx().protocol.devices.robot.joints
    return st["time_s"], {n: st["data"][:, i] for i, n in enumerate(names)}, st["data"]


@pytest.mark.parametrize("name", ["abd-frontal", "flex-horizontal"])
def test_unlocked_chain_puts_robot_gh_on_true_gh(name):
    td = task(name, "unlocked")
    t, _, q = _joints(td)
    model = device_model(str(ctx().protocol.robot_model_path))
    gh_robot = forward_kinematics(model, q, upto="O_GH")[:, :3, 3]
    # the chain follows GH through the cohort's tracking model (offset, deadband, lag)
    tracking = draw_tracking(ctx().spec, ctx().seed, ctx().subject.index)
    gh_true = chain_cor(tracking, t, td.motion.state(t)["gh"])
    assert np.max(np.linalg.norm(gh_robot - gh_true, axis=1)) < 1e-4  # 0.1 mm


def test_locked_chain_is_frozen_and_gh_moves_away():
    td = task("abd-frontal", "locked")
    t, j, q = _joints(td)
    for n in ("p1", "theta_p2", "theta_p3", "theta_p4"):
        assert np.ptp(j[n]) == 0.0
    gh_true = td.motion.state(t)["gh"]
    assert np.ptp(gh_true[:, 2]) > 0.003  # the human GH still moves a few mm


@pytest.mark.parametrize("name", ["abd-frontal", "flex-sagittal", "flex-horizontal"])
@pytest.mark.parametrize("condition", ["unlocked", "locked"])
def test_eq12_on_encoders_gives_true_limb_angle(name, condition):
    td = task(name, condition)
    t, j, _ = _joints(td)
    if name == "abd-frontal":
        theta = np.pi / 2 - j["theta1"]
    elif name == "flex-sagittal":
        theta = np.pi / 2 - j["theta2"]
    else:
        theta = np.pi / 2 - j["theta2"] + j["theta_p2"] + j["theta_p3"] + j["theta_p4"]
    step = 2 * np.pi / ctx().spec.num("robot", "encoder_counts_per_rev")
    err = np.degrees(theta) - td.motion.limb_angle_deg(t)
    assert np.max(np.abs(err)) <= np.degrees(2.0 * step) + 1e-9


def test_cor_trial_ua_in_am_frame_lies_on_true_sphere():
    c = ctx()
    td = trials.cor_trial(c)
    ua, am = td.streams["/aurora/UA"], td.streams["/aurora/AM"]
    ok = ua["valid"] & am["valid"]
    R_am = quat_to_matrix(am["data"][ok, 3:7])
    p = np.einsum("nji,nj->ni", R_am, ua["data"][ok, :3] - am["data"][ok, :3])
    # Independent algebraic sphere fit: |p|^2 = 2 c.p + (r^2 - |c|^2).
    A = np.column_stack([2 * p, np.ones(len(p))])
    sol, *_ = np.linalg.lstsq(A, (p**2).sum(axis=1), rcond=None)
    centre = sol[:3]
    radius = np.sqrt(sol[3] + centre @ centre)
    assert np.linalg.norm(centre - c.subject.p_gh_am) < 2e-3
    assert abs(radius - c.subject.gh_radius_m) < 1e-3
    d = np.linalg.norm(p - c.subject.p_gh_am, axis=1) - c.subject.gh_radius_m
    assert abs(np.mean(d)) < 3e-4 and np.sqrt(np.mean(d**2)) < 2e-3  # tracker noise only


def test_calibration_sensor_pose_is_T_B_S():
    c = ctx()
    td = trials.calib_trial(c)
    cal = td.streams["/aurora/CAL"]
    ok = cal["valid"]
    T_B_S = np.linalg.inv(c.subject.T_S_O) @ np.array(c.protocol.calibration.T_B_O)
    assert np.allclose(np.mean(cal["data"][ok, :3], axis=0), T_B_S[:3, 3], atol=3e-4)
    R = quat_to_matrix(cal["data"][ok, 3:7]).mean(axis=0)
    assert np.allclose(R, T_B_S[:3, :3], atol=2e-3)


def test_emg_spectrum_has_mains_line_and_power_in_band():
    td = task("abd-frontal", "baseline")
    x = td.streams["/emg/raw"]["data"].astype(float)
    f, pxx = welch(x, fs=1000.0, nperseg=8000, axis=0)  # 0.125 Hz bins
    for ch in range(x.shape[1]):
        line = pxx[np.abs(f - 50.0) < 0.1, ch].max()
        neighbours = np.median(pxx[(np.abs(f - 50.0) > 3) & (np.abs(f - 50.0) < 10), ch])
        assert line > 10 * neighbours
        # The carrier (muscle signal) lies in 20-450 Hz; motion artefact below 10 Hz and mains
        # are the contamination the chain removes.
        emg = (f > 10) & (np.abs(f - 50.0) > 1.0)
        band = emg & (f >= 20) & (f <= 450)
        assert pxx[band, ch].sum() / pxx[emg, ch].sum() > 0.9


def test_trigger_edges_on_emg_clock_match_sync_truth():
    td = task("flex-sagittal", "unlocked")
    edges = td.streams["/robot/trigger"]["time_s"]
    t_emg = td.streams["/emg/raw"]["time_s"]
    lev = td.streams["/emg/digital"]["data"][:, 0]
    seen = t_emg[np.flatnonzero(np.diff(lev) != 0) + 1]
    row = next(r for r in td.sync_rows if r["target"] == "emg")
    t0 = t_emg[0]
    mapped = seen + row["offset_s"] + row["drift_ppm"] * 1e-6 * (seen - t0)
    assert len(seen) == 4
    assert np.all((mapped - edges >= -1e-9) & (mapped - edges < 1e-3 + 1e-9))


def test_sync_jerk_inside_protocol_window_of_every_stream():
    c = ctx()
    lo, hi = c.protocol.movement.sync_event_window_s
    td = task("abd-frontal", "locked")
    t_event = td.motion.t_event
    for topic in ("/robot/joints", "/aurora/UA", "/emg/raw"):
        t = td.streams[topic]["time_s"]
        row = {"/robot/joints": None, "/aurora/UA": "aurora", "/emg/raw": "emg"}[topic]
        t_first_true = (
            t[0]
            if row is None
            else t[0] + next(r["offset_s"] for r in td.sync_rows if r["target"] == row)
        )
        assert lo + 0.3 < t_event - t_first_true < hi - 0.3


@pytest.mark.slow
def test_paper_cohort_true_group_medians_match_seed_000():
    frames = paper_truth()
    med = group_medians(frames).set_index(["task", "metric", "axis", "condition"])["value"]
    targets = {  # Pan et al. 2023 section IV-A
        ("abd-frontal", "gh_rmse", "z"): (6.8, 19.9),
        ("flex-sagittal", "gh_rmse", "y"): (8.5, 30.3),
        ("flex-horizontal", "gh_rmse", "y"): (17.4, 50.7),
        ("abd-frontal", "trunk_rmse", "z"): (1.3, 3.2),
        ("flex-sagittal", "trunk_rmse", "y"): (4.2, 12.1),
        ("flex-horizontal", "trunk_rmse", "y"): (5.0, 23.5),
        ("abd-frontal", "limb_angle_rmse", ""): (4.35, 5.45),
    }
    for (t, m, a), (unl, loc) in targets.items():
        assert med[(t, m, a, "unlocked")] == pytest.approx(unl, rel=0.1), (t, m, a)
        assert med[(t, m, a, "locked")] == pytest.approx(loc, rel=0.1), (t, m, a)
    for t in ("flex-sagittal", "flex-horizontal"):
        for a in "xz":
            assert med[(t, "gh_rmse", a, "unlocked")] < 10 and med[(t, "gh_rmse", a, "locked")] < 10
    ch = emg_median_changes(frames).set_index(["task", "muscle"])
    paper = {  # Pan et al. 2023 section IV-B, percent changes of the medians
        ("abd-frontal", "PD", "unlocked_vs_baseline"): 62.8,
        ("abd-frontal", "MD", "unlocked_vs_baseline"): 29.3,
        ("abd-frontal", "TD", "locked_vs_unlocked"): 52.8,
        ("abd-frontal", "TD", "locked_vs_baseline"): 45.6,
        ("abd-frontal", "MD", "locked_vs_baseline"): 36.6,
        ("abd-frontal", "PD", "locked_vs_baseline"): 62.4,
        ("flex-horizontal", "PD", "unlocked_vs_baseline"): 86.2,
        ("flex-horizontal", "PD", "locked_vs_baseline"): 105.1,
        ("flex-horizontal", "MD", "locked_vs_unlocked"): 30.0,
        ("flex-horizontal", "PD", "locked_vs_unlocked"): 10.0,
    }
    for (t, m, comp), v in paper.items():
        tol = 0.1 * v if v > 20 else 2.0
        assert abs(ch.loc[(t, m), comp] - v) <= tol, (t, m, comp, ch.loc[(t, m), comp])
    # IV-B reports no difference for flex-sagittal (its test is below); with a within-subject
    # spread of about 15 % the medians of 8 subjects still move by up to about 20 %.
    sag = ch.loc["flex-sagittal"]
    assert np.all(np.abs(sag[["unlocked_vs_baseline", "locked_vs_baseline"]].to_numpy()) < 20)


def _wide(table: pd.DataFrame, keys: dict, value: str) -> pd.DataFrame:
    sel = table
    for k, v in keys.items():
        sel = sel[sel[k] == v]
    return sel.pivot(index="subject", columns="condition", values=value)


@pytest.mark.parametrize("name", ["flex-sagittal", "flex-horizontal"])
@pytest.mark.slow
def test_paper_cohort_flexion_xz_rmse_small_and_similar_in_hil_conditions(name):
    # Seed 000 IV-A: the x and z components of the ΔP_GH and ΔP_Trk RMSE are "similar and below
    # 10 mm" in both HIL conditions; only y differs (K4-K7).
    k = paper_truth()["kinematics"]
    for metric, lo in (("gh_rmse", 1.0), ("trunk_rmse", 0.3)):
        for axis in "xz":
            w = _wide(k, {"task": name, "metric": metric, "axis": axis}, "value")
            hil = w[["unlocked", "locked"]].to_numpy()
            assert np.all(hil < 10.0), (metric, axis)
            assert np.all(np.median(hil, axis=0) > lo), (metric, axis)  # a few mm, not ~0
            assert np.std(hil[:, 1] - hil[:, 0]) > 0.1 * lo  # subject-to-subject spread
            assert ttest_rel(w["locked"], w["unlocked"]).pvalue >= 0.05, (metric, axis)
    # Baseline is the natural pattern; the HIL deviations leave the driven axis (y) alone.
    c = ctx()
    assert np.all(c.subject.effects[(name, "baseline")].gh_bulge_m == 0.0)
    for cond in ("unlocked", "locked"):
        fx = c.subject.effects[(name, cond)]
        assert fx.gh_bulge_m[1] == 0.0 and fx.gh_far_dev_m[1] == 0.0
        assert np.all(np.abs(fx.gh_bulge_m[[0, 2]]) > 0.0)


@pytest.mark.slow
def test_paper_cohort_emg_effects_vary_within_subjects_as_iv_b_reports():
    e = paper_truth()["emg_peaks"]
    muscles = ctx().protocol.devices.emg.muscles

    def wide(t, m):
        return _wide(e, {"task": t, "muscle": m}, "peak_pct_mvc")

    # flex-sagittal: no difference between conditions (repeated-measures ANOVA, statsmodels).
    for m in muscles:
        sel = e[(e["task"] == "flex-sagittal") & (e["muscle"] == m)]
        res = AnovaRM(sel, "peak_pct_mvc", "subject", within=["condition"]).fit()
        assert res.anova_table["Pr > F"].iloc[0] >= 0.05, m
    # flex-horizontal PD vs baseline: +86 % (p = 0.0051) and +105 % (p = 0.0025), Bonferroni x3.
    pd_fh = wide("flex-horizontal", "PD")
    for cond in ("unlocked", "locked"):
        t = ttest_rel(pd_fh[cond], pd_fh["baseline"])
        assert t.statistic > 0 and 3 * t.pvalue < 0.01, cond
    # abd-frontal MD unlocked vs baseline: +29 % but p = 0.1075, not significant.
    md = wide("abd-frontal", "MD")
    assert 3 * ttest_rel(md["unlocked"], md["baseline"]).pvalue >= 0.05
    # The change is a random effect around the cohort's, not the same factor for everyone.
    ratio = np.log(md["unlocked"] / md["baseline"])
    assert np.std(ratio, ddof=1) > 0.15


def _files(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.mark.slow
def test_generation_is_deterministic_and_faults_are_injected(tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    generate_study(TEST, 1, 3, a, jobs=1)
    generate_study(TEST, 1, 3, b, jobs=1)
    fa, fb = _files(a), _files(b)
    assert fa.keys() == fb.keys()
    assert all(fa[k] == fb[k] for k in fa)
    # Study folder contents.
    sub = a / "sub-01"
    assert not (sub / "sub-01_cond-locked_task-flex-sagittal.mcap").exists()  # missing-trial
    assert len(list(sub.glob("*.mcap"))) == 2 + 5 + 9 - 1
    faults = pd.read_csv(a / "ground_truth" / "faults.csv")
    assert set(faults["kind"]) == {
        "tracker-dropout",
        "emg-detached",
        "emg-saturation",
        "emg-dropped-blocks",
        "missing-trial",
        "truncated-file",
        "missing-sync-event",
    }
    dropped = load_recording(sub / "sub-01_cond-baseline_task-flex-sagittal.mcap")
    for topic in ("/emg/raw", "/emg/digital"):
        assert [g.missing_blocks for g in dropped.stream(topic).gaps] == [3]
    rec = load_recording(sub / "sub-01_cond-baseline_task-abd-frontal.mcap")
    valid = rec.stream("/aurora/UA").valid
    runs = np.diff(np.flatnonzero(np.diff(np.concatenate([[1], valid.astype(int), [1]]))))[::2]
    assert runs.max() >= 12
    emg = rec.stream("/emg/raw")
    assert emg.data.dtype == np.float32 and emg.data.shape[1] == 5
    sat = load_recording(sub / "sub-01_cond-locked_task-abd-frontal.mcap").stream("/emg/raw")
    limit = load_protocol("nesm-gamma").devices.emg.adc_limit_v
    assert np.sum(np.abs(sat.column("MD")) >= np.float32(limit)) > 10
    flat = load_recording(sub / "sub-01_cond-unlocked_task-abd-frontal.mcap").stream("/emg/raw")
    assert np.std(flat.column("PD")) < 1e-6
    # Ground-truth tables and refusal to overwrite.
    for name in ("sync", "calibration", "kinematics", "emg_peaks", "emg_mvc", "cycles"):
        assert (a / "ground_truth" / f"{name}.csv").stat().st_size > 0
    with pytest.raises(UsageError):
        generate_study(TEST, 1, 3, a, jobs=1)
    other = tmp_path / "other"
    other.mkdir()
    (other / "keep.txt").write_text("x")
    with pytest.raises(UsageError):
        generate_study(TEST, 1, 3, other, jobs=1, force=True)


def test_study_toml_keeps_a_cohort_name_with_quotes_and_backslashes(tmp_path):
    """The study.toml of a generated study reads back with the cohort's name and every value
    as written, whatever characters the name holds (an f-string broke on '"')."""
    import tomllib

    from pipeline.synth.study import write_study_toml
    from tests.conftest import PAPER_COHORT

    name = 'Pan "NESM" \\ cohort\tß'
    text = PAPER_COHORT.read_text(encoding="utf-8")
    old = load_cohort_spec(PAPER_COHORT).name
    spec_path = tmp_path / "cohort.toml"
    spec_path.write_text(text.replace(f'"{old}"', _toml_string(name), 1), encoding="utf-8")
    spec = load_cohort_spec(spec_path)
    assert spec.name == name
    write_study_toml(tmp_path, spec, ["sub-01", "sub-02"], 7, "exocompat synth")
    table = tomllib.loads((tmp_path / "study.toml").read_text(encoding="utf-8"))
    assert table["study"] == {
        "name": name,
        "protocol": spec.get("cohort", "protocol"),
        "subjects": ["sub-01", "sub-02"],
    }
    assert table["synthetic"]["seed"] == 7 and table["synthetic"]["cohort_sha256"] == spec.sha256


def _toml_string(text: str) -> str:
    """``text`` as a TOML basic string (JSON's escapes are TOML's)."""
    import json

    return json.dumps(text, ensure_ascii=False)


@pytest.mark.parametrize(
    "name", sorted(p.stem for p in Path(cohort_path("paper-cohort")).parent.glob("*.toml"))
)
def test_every_shipped_cohort_spec_passes_the_key_check(name):
    """``exocompat synth --cohort NAME`` checks the spec's keys against the paper cohort's; each
    shipped spec passes (the SPM cohorts' ``[[spm_windows]]`` is checked by its own module)."""
    from pipeline.kinds.shoulder.kind import COHORT_FREE_FORM, COHORTS_DIR
    from pipeline.synth.spec import check_known_keys

    check_known_keys(
        load_cohort_spec(cohort_path(name)), COHORTS_DIR / "paper-cohort.toml", COHORT_FREE_FORM
    )


def test_a_misspelt_cohort_key_is_refused_beside_free_form_ones(tmp_path):
    from pipeline.kinds.shoulder.kind import COHORT_FREE_FORM, COHORTS_DIR
    from pipeline.synth.spec import check_known_keys

    source = cohort_path("spm-cohort")
    text = source.read_text().replace(
        '"paper-cohort.toml"', f'"{source.parent / "paper-cohort.toml"}"'
    )
    text = text.replace("[cohort]", "[cohort]\nseedz = 1", 1)
    spec = tmp_path / "typo.toml"
    spec.write_text(text)
    with pytest.raises(ProtocolError, match="typo.toml:cohort.seedz: unknown key"):
        check_known_keys(
            load_cohort_spec(spec), COHORTS_DIR / "paper-cohort.toml", COHORT_FREE_FORM
        )
