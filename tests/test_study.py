"""End to end: generate small cohorts, run the study, compare every table with the ground truth.

Bounds are issue 4's and issue 5's accuracy targets.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.runner.study import run_study

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from accuracy import compare  # noqa: E402
from cor_tracking import compare as compare_cor_tracking  # noqa: E402

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper(paper_study, paper_run):
    """The session's 3-subject paper cohort and its run (tests/conftest.py)."""
    out, result = paper_run
    return paper_study, out, result


@pytest.fixture
def no_pdf(monkeypatch):
    """CLI runs whose test reads only the tables and the HTML: skip rendering the PDF (the
    report test checks it on the shared run)."""
    monkeypatch.setattr("pipeline.reporting.builder.print_pdf", lambda html: None)
    monkeypatch.setattr("pipeline.reporting.builder.finish_pdf", lambda layout, figures: b"%PDF-")


def test_sync_against_truth(paper):
    study, out, _ = paper
    s = compare(study, out)["sync.csv"]
    assert len(s) == 3 * 9 + 3 * 6  # one aurora link per task trial, one emg link per HIL trial
    err_ms = s["error"].abs() * 1e3
    trig = s["method_result"] == "trigger"
    robot = (s["method_result"] == "abrupt-movement") & (s["reference"] == "robot")
    assert err_ms[trig].max() <= 1.0
    assert err_ms[robot].median() <= 5.0 and err_ms[robot].max() <= 12.5
    assert err_ms[~trig].median() <= 5.0 and err_ms[~trig].max() <= 12.5
    assert (s.loc[trig, "drift_ppm_result"] - s.loc[trig, "drift_ppm_truth"]).abs().max() < 20


@pytest.mark.slow
def test_cor_tracking_against_truth_stats_and_report(paper):
    """Issue 19 targets: static offset 0.5 mm, dynamic RMS 0.3 mm, lag 5 ms of the truth."""
    study, out, _ = paper
    m = compare_cor_tracking(study, out)
    assert m["value_result"].notna().all() and m["value_truth"].notna().all()
    assert len(m) > 3 * 6 * 12  # 12 mm rows per HIL trial, plus the lags of moving axes
    err = m.groupby("quantity")["error"].agg(lambda e: e.abs().max())
    assert err["static_offset"] <= 0.5 and err["dynamic_rms"] <= 0.3 and err["lag_s"] <= 5.0
    assert set(m.loc[m["quantity"] == "lag_s", "condition"]) == {"unlocked"}
    stats = pd.read_csv(out / "tables" / "stats_cor_tracking.csv")
    assert set(stats["quantity"]) == {"static_offset", "dynamic_rms", "dynamic_max"}
    assert len(stats) == 3 * 3 * 4 and (stats["n"] == 3).all()
    rms = stats[(stats["quantity"] == "dynamic_rms") & (stats["axis"] == "3d")]
    assert (rms["median_locked"] > 2 * rms["median_unlocked"]).all()
    html = (out / "report.html").read_text("utf-8")
    figure = re.search(r'<figure id="fig-11">(.*?)</figure>', html, re.S).group(1)
    assert "data:image/svg+xml;base64," in figure
    table = html[html.find('id="table-cor-tracking"') :]
    assert "dynamic_rms" in table[: table.find("</table>")]


def test_calibration_against_truth(paper):
    study, out, _ = paper
    c = compare(study, out)["calibration.csv"].set_index(["subject", "quantity"])["error"].abs()
    q = c.index.get_level_values("quantity")
    assert c[q.str.startswith("calib_position")].max() <= 0.5  # mm
    assert c[q == "calib_rotation_deg"].max() <= 0.2
    assert c[q.str.startswith("gh_center")].max() <= 2.0
    assert c[q == "gh_radius"].max() <= 1.0


def test_kinematics_against_truth(paper):
    study, out, result = paper
    k = compare(study, out)["kinematics.csv"]
    truth = pd.read_csv(study / "ground_truth" / "kinematics.csv")
    assert len(k) == len(truth)  # every metric recovered
    mm = k["unit_result"] == "mm"
    assert k.loc[mm, "error"].abs().max() <= 1.0
    assert k.loc[~mm, "error"].abs().max() <= 0.5
    assert result.n_errors == 0


def test_emg_against_truth(paper):
    study, out, _ = paper
    m = compare(study, out)
    assert m["emg_mvc.csv"]["rel_error"].abs().max() <= 0.02
    peaks = m["emg_peaks.csv"]
    assert len(peaks) == 3 * 9 * 5
    assert peaks["rel_error"].abs().max() <= 0.03


def test_tables_written_and_deterministic(paper, tmp_path):
    study, out, _ = paper
    again = tmp_path / "again"
    run_study(study, again, jobs=1, use_cache=False, report=False)
    for table in sorted((out / "tables").glob("*.csv")):
        assert table.read_bytes() == (again / "tables" / table.name).read_bytes(), table.name
    stats = pd.read_csv(out / "tables" / "stats_emg.csv")
    assert set(stats["comparison"]) == {
        "omnibus",
        "baseline-unlocked",
        "baseline-locked",
        "unlocked-locked",
    }


def test_cache_hit_and_partial_recompute(paper, tmp_path):
    study, _, _ = paper
    copy = tmp_path / "study"
    shutil.copytree(study, copy)
    first = run_study(copy, tmp_path / "out", jobs=1, report=False)
    assert first.cache_hits == 0
    second = run_study(copy, tmp_path / "out", jobs=1, report=False)
    assert second.cache_misses == 0 and second.cache_hits == first.cache_misses
    # Replace one task recording by another valid file: only that trial is recomputed.
    target = copy / "sub-02" / "sub-02_cond-locked_task-abd-frontal.mcap"
    target.write_bytes(target.read_bytes())
    target.touch()
    third = run_study(copy, tmp_path / "out", jobs=1, report=False)
    assert third.cache_misses == 0  # same bytes: same hash, nothing recomputed
    calib = copy / "sub-02" / "sub-02_task-calib.mcap"
    other = study / "sub-03" / "sub-03_task-calib.mcap"
    calib.unlink()
    shutil.copy(other, calib)
    fourth = run_study(copy, tmp_path / "out", jobs=1, report=False)
    # sub-02's calib changed: it and its 9 task trials are recomputed (the calib trial then
    # fails its metadata check, so its dependants are excluded rather than computed).
    assert fourth.cache_misses == 1
    assert fourth.cache_hits == first.cache_misses - 10
    qc = fourth.tables["qc.csv"]
    assert "metadata-mismatch" in set(qc["code"])


def test_faults_each_give_their_qc_row_and_the_rest_completes(faults_run):
    out, code = faults_run  # `exocompat run` on the session's faulty cohort (tests/conftest.py)
    assert code == 1  # some trials or cycles were excluded
    qc = pd.read_csv(out / "tables" / "qc.csv", keep_default_na=False)
    codes = set(qc["code"])
    for expected in (
        "missing-trial",  # a missing trial
        "recording-recovered",  # a truncated file, read up to its last complete chunk
        "sync-event-missing",  # no abrupt movement
        "emg-detached",  # a flat channel
        "emg-saturation",  # clipping at the ADC limit
        "cycle-excluded-dropout",  # a tracker dropout longer than 5 samples
        "emg-dropped-blocks",  # EMG blocks lost: reported ...
        "emg-cycle-excluded",  # ... and the cycle they fall in excluded for every muscle
    ):
        assert expected in codes, expected
    peaks = pd.read_csv(out / "tables" / "emg_peaks.csv")
    # the detached PD channel of sub-01 unlocked abd-frontal is excluded, the other muscles kept
    trial = peaks[
        (peaks.subject == "sub-01")
        & (peaks.task == "abd-frontal")
        & (peaks.condition == "unlocked")
    ]
    assert set(trial["muscle"]) == {"TD", "MD", "AD", "PM"}
    # sub-02 and sub-03 have no faults: all their trials produced metrics
    kin = pd.read_csv(out / "tables" / "kinematics.csv", keep_default_na=False)
    for subject in ("sub-02", "sub-03"):
        assert len(kin[kin.subject == subject]) == 3 * (1 + 1 + 1) + 3 * 2 * 7, subject
    assert np.isfinite(kin["value"]).all()


def _rewrite_with_protocol(src: Path, dst: Path, protocol_name: str) -> None:
    """Copy a recording, changing only the protocol its metadata names."""
    from pipeline.recording.reader import load_recording
    from pipeline.recording.writer import RecordingWriter

    rec = load_recording(src)
    trial = {**rec.trial, "protocol": protocol_name}
    fixed = {"joints", "pose", "trigger"}  # kinds whose channel names the schema fixes
    with RecordingWriter(dst, trial=trial, devices=rec.devices, overwrite=True) as w:
        for topic, s in rec.streams.items():
            w.add_stream(
                topic,
                kind=s.kind,
                channels=None if s.kind in fixed else s.channels,
                units=None if s.kind in fixed else s.units,
                nominal_rate_hz=s.nominal_rate_hz,
            )
            w.write_stream(topic, s.time_s, s.data, s.valid)


def test_bad_input_study_completes_and_writes_only_out(paper, tmp_path, no_pdf):
    study, paper_out, _ = paper
    copy = tmp_path / "study"
    shutil.copytree(study, copy)
    toml = (copy / "study.toml").read_text()
    toml = toml.replace(
        'subjects = ["sub-01"', 'subjects = ["<script>alert(1)</script>", "../outside", "sub-01"'
    )
    (copy / "study.toml").write_text(toml)
    (copy / "sub-02" / "sub-02_cond-baseline_task-flex-sagittal.mcap").unlink()  # missing trial
    other = copy / "sub-03" / "sub-03_cond-unlocked_task-abd-frontal.mcap"
    _rewrite_with_protocol(other, other, "some-other-protocol")
    out = tmp_path / "out"
    # the session run's trial results: only the trials this test changed are computed
    shutil.copytree(paper_out / "cache" / "store", out / "cache" / "store", copy_function=os.link)

    def outside_out():
        return sorted(
            (p, p.stat().st_size, p.stat().st_mtime_ns)
            for p in tmp_path.rglob("*")
            if out not in p.parents and p != out
        )

    before = outside_out()
    code = main(["run", str(copy), "--out", str(out), "--jobs", "2", "--quiet"])
    assert code == 1
    assert outside_out() == before  # nothing written outside OUT, no recording changed
    qc = pd.read_csv(out / "tables" / "qc.csv", keep_default_na=False)
    assert (qc["code"] == "bad-subject-label").sum() == 2
    assert "protocol-mismatch" in set(qc["code"]) and "missing-trial" in set(qc["code"])
    html = (out / "report.html").read_text()
    assert "<script>alert(1)</script>" not in html and "&lt;script&gt;alert(1)" in html
    assert len(pd.read_csv(out / "tables" / "kinematics.csv")) > 0


def test_report_end_to_end(paper):
    from pypdf import PdfReader

    study, out, _ = paper
    html = (out / "report.html").read_text()
    for section in ("Summary", "Methods", "Figures", "Tables", "Quality control", "Provenance"):
        assert section in html, section
    assert html.count("data:image/svg+xml;base64,") >= 4
    text = " ".join(page.extract_text() for page in PdfReader(out / "report.pdf").pages)
    assert "Butterworth" in text and "Wilcoxon" in text
    # provenance: every input's sha256 in manifest.json, which the report links
    inputs = json.loads((out / "manifest.json").read_text())["inputs"]
    assert set(_hashes(study)) <= set(inputs.values()) and '<a href="manifest.json">' in html


def _hashes(study: Path):
    import hashlib

    for f in sorted(study.glob("sub-*/*.mcap")):
        yield hashlib.sha256(f.read_bytes()).hexdigest()


def test_cycles_and_limb_angle_against_truth(paper):
    """Boundaries within 50 ms of the truth, the right count; mean limb-angle cycle error."""
    study, out, _ = paper
    gt = study / "ground_truth"
    truth = pd.read_csv(gt / "cycles.csv")
    truth = truth[truth["analysed"]]
    found = pd.read_csv(out / "tables" / "cycles.csv")
    keys = ["subject", "task", "condition", "cycle"]
    m = truth.merge(found, on=keys, suffixes=("_truth", ""))
    assert len(m) == len(found) == 3 * 9 * 10  # 10 analysed cycles in every trial
    on_emg = m["clock"] == "emg"
    for col in ("start", "end"):
        ref = np.where(on_emg, m[f"t_{col}_emg_s"], m[f"t_{col}_s_truth"])
        assert np.abs(m[f"t_{col}_s"] - ref).max() <= 0.050
    traj = pd.read_csv(out / "tables" / "trajectories.csv", keep_default_na=False)
    theta = traj[traj["quantity"] == "limb_angle"]
    worst = {"tracker": 0.0, "encoders": 0.0}
    for (subject, task, condition), g in theta.groupby(["subject", "task", "condition"]):
        npz = np.load(gt / "trajectories" / f"{subject}_cond-{condition}_task-{task}.npz")
        cycles = npz["cycles_s"][-10:]
        grid = [np.linspace(a, b, 101) for a, b in cycles]
        true_mean = np.mean([np.interp(x, npz["t_s"], npz["limb_angle_deg"]) for x in grid], 0)
        err = float(np.sqrt(np.mean((g.sort_values("point")["mean"].to_numpy() - true_mean) ** 2)))
        source = "tracker" if condition == "baseline" else "encoders"
        worst[source] = max(worst[source], err)
    assert worst["tracker"] <= 1.0 and worst["encoders"] <= 0.2, worst


def test_a_defect_on_one_trial_is_contained(paper, tmp_path, monkeypatch):
    """An unexpected exception (a bug) on one trial: an internal-error qc row and errors.log,
    not a crashed study."""
    from pipeline.kinds.shoulder import trial as analysis

    study, _, _ = paper
    real = analysis.analyse_task

    def flaky(path, trial, *args, **kwargs):
        if trial.label == "sub-02 locked flex-sagittal":
            raise ZeroDivisionError("simulated defect")
        return real(path, trial, *args, **kwargs)

    monkeypatch.setattr(analysis, "analyse_task", flaky)
    out = tmp_path / "out"
    result = run_study(study, out, jobs=1, use_cache=False, report=False)
    qc = result.tables["qc.csv"]
    bad = qc[qc["code"] == "internal-error"]
    assert len(bad) == 1 and "ZeroDivisionError: simulated defect" in bad.iloc[0]["message"]
    assert "simulated defect" in (out / "tables" / "errors.log").read_text()
    kin = result.tables["kinematics.csv"]
    assert len(kin[kin["subject"] == "sub-03"]) == 3 * 3 + 3 * 2 * 7  # others unaffected


def test_spm_tables_equal_direct_spm1d_calls_on_the_runs_curves(paper):
    """The run's SPM tables against spm1d called on the run's own trajectories / EMG profiles."""
    spm1d = pytest.importorskip("spm1d")
    _, out, result = paper
    read = lambda n: pd.read_csv(out / "tables" / n, keep_default_na=False, na_values=[""])  # noqa: E731
    clusters, curves = read("spm_clusters.csv"), read("spm_curves.csv")
    st = result.protocol.statistics
    traj = read("trajectories.csv")
    sel = traj[(traj.task == "abd-frontal") & (traj.quantity == "delta_gh") & (traj.axis == "z")]
    y = {c: sel[sel.condition == c].pivot(index="subject", columns="point", values="mean").to_numpy()
         for c in ("unlocked", "locked")}  # fmt: skip
    ref = spm1d.stats.nonparam.ttest_paired(y["locked"][:, 1:], y["unlocked"][:, 1:])
    mine = curves[(curves.task == "abd-frontal") & (curves.quantity == "delta_gh")
                  & (curves.axis == "z") & (curves.comparison == "unlocked-locked")]  # fmt: skip
    np.testing.assert_allclose(mine.statistic.to_numpy()[1:], ref.z, atol=1e-10)
    assert np.isnan(mine.statistic.iloc[0])
    # 3 subjects: 8 sign flips cannot reach the corrected alpha: no threshold, one empty row
    row = clusters[(clusters.task == "abd-frontal") & (clusters.quantity == "delta_gh")
                   & (clusters.axis == "z") & (clusters.comparison == "unlocked-locked")]  # fmt: skip
    assert len(row) == 1 and np.isnan(row.threshold.iloc[0]) and np.isnan(row.cluster.iloc[0])
    # EMG omnibus: permutation rm-ANOVA with the protocol's seed and count
    emg = read("emg_profiles.csv")
    e = emg[(emg.task == "abd-frontal") & (emg.muscle == "MD")]
    Y = np.stack([e[e.condition == c].pivot(index="subject", columns="point",
                  values="mean_pct_mvc").to_numpy() for c in ("baseline", "unlocked", "locked")],
                 axis=1)  # fmt: skip
    n = Y.shape[0]
    ref = spm1d.stats.nonparam.anova1rm(
        Y.reshape(n * 3, -1), np.tile(np.arange(3), n), np.repeat(np.arange(n), 3)
    )
    np.random.seed(st.spm.seed)  # noqa: NPY002
    ref.permuter.build_pdf(st.spm.permutations)
    zstar = np.percentile(ref.permuter.Z, 100 * (1 - st.alpha), method="midpoint")
    mine = curves[(curves.task == "abd-frontal") & (curves.muscle == "MD")
                  & (curves.comparison == "omnibus")]  # fmt: skip
    np.testing.assert_allclose(mine.statistic.to_numpy(), ref.z, atol=1e-10)
    omni = clusters[(clusters.task == "abd-frontal") & (clusters.muscle == "MD")
                    & (clusters.comparison == "omnibus")]  # fmt: skip
    assert omni.threshold.iloc[0] == pytest.approx(zstar, abs=1e-8)
    assert (omni.test == "snpm-anova1rm").all() and (omni.n_subjects == 3).all()


def test_spm_disabled_writes_no_spm_tables_and_the_same_other_tables(paper, tmp_path):
    """``statistics.spm.enabled = false``: no SPM step (spm_*.csv and its group_curves.csv);
    every other table byte-identical."""
    from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR

    study, out, _ = paper
    protocols = tmp_path / "protocols"
    shutil.copytree(PROTOCOLS_DIR, protocols)
    toml = protocols / "nesm-gamma.toml"
    toml.write_text(toml.read_text().replace("enabled = true", "enabled = false", 1))
    copy = tmp_path / "study"
    shutil.copytree(study, copy)
    st = copy / "study.toml"
    st.write_text(st.read_text().replace('protocol = "nesm-gamma"', f'protocol = "{toml}"'))
    off = tmp_path / "out"
    run_study(copy, off, jobs=2, report=False)
    names = sorted(p.name for p in (out / "tables").glob("*.csv"))
    assert {"spm_clusters.csv", "spm_curves.csv", "group_curves.csv"} <= set(names)
    for name in names:
        if name.startswith("spm_") or name == "group_curves.csv":
            assert not (off / "tables" / name).exists()
        else:
            assert (off / "tables" / name).read_bytes() == (out / "tables" / name).read_bytes()
