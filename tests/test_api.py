"""The public Python API: lazy exports, Stream helpers, Cycles, HTML reprs, the logger and
``analyse_trial`` against the study runner's own tables."""

from __future__ import annotations

import logging
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import pipeline
from pipeline.config.study import Study
from pipeline.core.errors import StageError, UsageError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.tables import make_table
from pipeline.recording.types import Gap, Recording, Stream
from pipeline.results.tables import qc_row
from pipeline.runner.study import RunResult
from pipeline.stages import segment
from pipeline.stages.sync import SyncResult, to_reference_time

SCRIPT = "<script>alert(1)</script>"


def _stream(topic: str = "/aurora/UA", channels=("x", "y")) -> Stream:
    t = np.arange(10, dtype=np.float64) * 0.5 + 100.0  # 100.0 .. 104.5 s
    data = np.column_stack([t * 2, -t])
    valid = np.ones(10, bool)
    valid[3] = False
    gaps = (Gap(2, 1, 101.0, 101.5), Gap(7, 2, 103.5, 104.0))
    return Stream(topic, "pose", t, data, tuple(channels), ("m", "m"), 2.0, valid, gaps)


def test_import_is_lazy_and_exports_resolve():
    code = (
        "import sys, pipeline; "
        "print(sorted(m for m in ('pandas', 'pipeline.runner.study', 'pipeline.kinds.shoulder.one_trial') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]" and out.stderr == ""
    from pipeline.kinds.shoulder.one_trial import analyse_trial
    from pipeline.recording.reader import load_recording
    from pipeline.runner.study import run_study
    from pipeline.stages.cycles import Cycles

    assert pipeline.run_study is run_study and pipeline.analyse_trial is analyse_trial
    assert pipeline.load_recording is load_recording and pipeline.Cycles is Cycles
    assert set(pipeline.__all__) <= set(dir(pipeline))
    with pytest.raises(AttributeError, match="no_such_name"):
        pipeline.no_such_name  # noqa: B018


def test_stream_to_dataframe():
    s = _stream()
    df = s.to_dataframe()
    assert list(df.columns) == ["x", "y", "valid"] and df.index.name == "time_s"
    np.testing.assert_array_equal(df.index.to_numpy(), s.time_s)
    np.testing.assert_array_equal(df[["x", "y"]].to_numpy(), s.data)
    assert df["valid"].tolist() == s.valid.tolist()


def test_stream_crop_keeps_bounds_and_overlapping_gaps():
    s = _stream()
    c = s.crop(101.0, 103.0)
    np.testing.assert_array_equal(c.time_s, [101.0, 101.5, 102.0, 102.5, 103.0])
    np.testing.assert_array_equal(c.data, s.data[2:7])
    np.testing.assert_array_equal(c.valid, s.valid[2:7])
    assert c.gaps == s.gaps[:1] and c.channels == s.channels and c.topic == s.topic
    assert s.crop(103.8, 200.0).gaps == s.gaps[1:]
    assert s.crop(200.0, 300.0).n_samples == 0
    with pytest.raises(ValueError, match="before its start"):
        s.crop(3.0, 2.0)


def test_to_reference_clock_is_the_sync_convention():
    s = _stream()
    r = s.to_reference_clock(0.5, 100.0)
    # hand values: t + 0.5 + 100e-6 * (t - 100)
    np.testing.assert_allclose(r.time_s[[0, 2, 9]], [100.5, 101.5 + 1e-4, 105.0 + 4.5e-4])
    sync = SyncResult(0.5, 100.0, 1.0, "trigger", target_start_s=100.0)
    np.testing.assert_array_equal(r.time_s, to_reference_time(sync, s.time_s))
    assert r.gaps[1].t_start_s == pytest.approx(104.0 + 3.5e-4)
    assert r.gaps[1].t_end_s == pytest.approx(104.5 + 4e-4)
    np.testing.assert_array_equal(r.data, s.data)
    assert s.crop(0.0, 1.0).to_reference_clock(0.5, 100.0).n_samples == 0
    other = s.to_reference_clock(-2.0, 50.0, target_start_s=0.0)
    assert other.time_s[0] == pytest.approx(98.0 + 50e-6 * 100.0)


def test_cycles_from_signal_by_hand():
    t = np.linspace(0.0, 4.0, 401)
    sig = np.column_stack([t, t**2])
    c = pipeline.Cycles.from_signal(t, sig, [0.0, 1.0, 3.0], channels=("a", "b"), n_points=5)
    assert c.n_cycles == 2 and c.n_points == 5
    np.testing.assert_allclose(c.epochs[1, :, 0], [1.0, 1.5, 2.0, 2.5, 3.0])
    np.testing.assert_allclose(c.epochs[0, :, 1], np.linspace(0, 1, 5) ** 2, atol=1e-4)
    df = c.to_dataframe()
    assert list(df.columns) == [
        *("cycle", "point", "percent", "t_start_s", "t_end_s", "excluded", "a", "b")
    ]
    assert len(df) == 10 and df["percent"].iloc[4] == 100.0 and df["t_end_s"].iloc[9] == 3.0
    np.testing.assert_allclose(df.loc[df["cycle"] == 2, "a"], c.epochs[1, :, 0])
    with pytest.raises(ValueError, match="channel names"):
        pipeline.Cycles.from_signal(t, sig, [0.0, 1.0], n_points=5, channels=("a",))


def test_cycles_from_segmentation_match_the_stage():
    fs, period = 40.0, 2.5
    t = np.arange(0.0, 3.0 + 12 * period + 3.0, 1 / fs)
    a = np.clip(t - 3.0, 0.0, 12 * period)
    theta = 45.0 * (1 - np.cos(2 * np.pi * a / period))
    m = load_protocol("nesm-gamma").movement
    seg = segment.segment_repetitions(
        t,
        theta,
        period_s=period,
        n_expected=12,
        n_keep=10,
        boundary="min",
        prominence_fraction=m.prominence_fraction,
    )
    keep = np.ones(10, bool)
    keep[4] = False
    c = pipeline.Cycles.from_segmentation(seg, t, theta, n_points=m.cycle_points, keep=keep)
    np.testing.assert_array_equal(c.boundaries_s, seg.boundaries_s)
    direct = segment.cycle_stats(
        segment.time_normalise(t, theta, seg.boundaries_s, m.cycle_points), keep
    )
    np.testing.assert_array_equal(c.stats().mean[:, 0], direct.mean)
    assert c.stats().n_used == 9 and c.to_dataframe()["excluded"].sum() == 101
    np.testing.assert_allclose(c.boundaries_s, 3.0 + period * np.arange(2, 13), atol=1 / fs)


def test_html_reprs_escape_labels():
    s = _stream(topic=SCRIPT, channels=(SCRIPT, "y"))
    rec = Recording(
        Path(f"/x/{SCRIPT}.mcap"), {"trial": {"subject": SCRIPT}}, {SCRIPT: s}, False, 0, (SCRIPT,)
    )
    study = Study(Path(f"/x/{SCRIPT}"), SCRIPT, "nesm-gamma", ("sub-01",))
    qc = make_table("qc.csv", [qc_row("sub-01", "", "", "study", "error", "x", SCRIPT)])
    run = RunResult(study, load_protocol("nesm-gamma"), {"qc.csv": qc}, {}, 0, 0)
    for html, must in (
        (s._repr_html_(), "10 samples"),
        (rec._repr_html_(), "pose"),
        (run._repr_html_(), "1 qc error row"),
    ):
        assert "<script>" not in html and "&lt;script&gt;" in html and must in html


def test_analyse_trial_refuses_another_study_kind(tmp_path):
    with pytest.raises(UsageError, match="armswing-induction.toml: analyse_trial runs the nesm"):
        pipeline.analyse_trial(tmp_path / "absent.mcap", "armswing-induction")


def test_logger_is_silent_by_default():
    assert any(isinstance(h, logging.NullHandler) for h in logging.getLogger("exocompat").handlers)
    code = "import logging, pipeline; logging.getLogger('exocompat.analysis').debug('x')"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout == "" and out.stderr == ""


@pytest.fixture(scope="module")
def one_trial(paper_study):
    """sub-02's dependencies and its locked abd-frontal trial, analysed through the API."""
    protocol = load_protocol("nesm-gamma")
    d = paper_study / "sub-02"
    calib = pipeline.analyse_trial(pipeline.load_recording(d / "sub-02_task-calib.mcap"), protocol)
    gh = pipeline.analyse_trial(d / "sub-02_task-cor.mcap", protocol)
    mvc = {
        m: pipeline.analyse_trial(d / f"sub-02_task-mvc-{m}.mcap", protocol)
        for m in protocol.devices.emg.muscles
    }
    rec = pipeline.load_recording(d / "sub-02_cond-locked_task-abd-frontal.mcap")
    task = pipeline.analyse_trial(rec, protocol, calibration=calib, gh=gh, mvc=mvc)
    return protocol, rec, [calib, gh, *mvc.values(), task]


@pytest.mark.slow
def test_analyse_trial_rows_equal_the_study_tables(one_trial, paper_run):
    """Every row the API gives for sub-02's trials is the study runner's row, and vice versa."""
    _, result = paper_run
    _, _, results = one_trial
    trials = {(r.trial.task, r.trial.condition) for r in results}
    names = sorted({name for r in results for name in r.tables})
    assert {"calibration.csv", "emg_mvc.csv", "sync.csv", "cycles.csv", "emg_peaks.csv"} <= set(
        names
    )
    for name in names:
        mine = make_table(name, pd.concat([r.tables[name] for r in results if name in r.tables]))
        study = result.tables[name]
        # the run holds the per-cycle tables' labels as categoricals (docs/scale.md)
        cats = {c: t.categories.dtype for c, t in study.dtypes.items() if t == "category"}
        study = study.astype(cats)
        sel = study["subject"] == "sub-02"
        if "task" in study.columns:
            pairs = pd.Series(list(zip(study["task"], study["condition"], strict=True)))
            sel &= pairs.isin(trials)
        if name == "qc.csv":
            sel &= study["stage"] != "metrics"  # subject-level rows, not a trial's
        expect = make_table(name, study[sel])
        pd.testing.assert_frame_equal(mine, expect, check_dtype=False)


@pytest.mark.slow
def test_cycles_of_a_loaded_stream_from_the_trial_boundaries(one_trial):
    _, rec, results = one_trial
    task = results[-1]
    joints = rec.stream("/robot/joints")  # the robot is the reference clock of this trial
    pts = load_protocol("nesm-gamma").movement.cycle_points
    cycles = pipeline.Cycles.from_stream(joints, task.boundaries_s, n_points=pts, keep=task.keep)
    assert cycles.n_cycles == 10 and cycles.epochs.shape == (10, 101, len(joints.channels))
    # each cycle starts and ends at the rest pose: the limb angle's first and last points agree
    theta = np.rad2deg(task.payload.means.theta_rad)
    assert abs(theta[0] - theta[-1]) < 2.0


@pytest.mark.slow
def test_a_loaded_or_cropped_recording_is_analysed_without_its_file(one_trial, tmp_path):
    protocol, rec, results = one_trial
    calib, gh, task = results[0], results[1], results[-1]
    copy = tmp_path / rec.path.name
    shutil.copy(rec.path, copy)
    loaded = pipeline.load_recording(copy)
    copy.unlink()  # the analysis must use the arrays in memory
    again = pipeline.analyse_trial(loaded, protocol, calibration=calib, gh=gh, emg=False)
    for name in ("sync.csv", "cycles.csv", "trajectories.csv"):
        pd.testing.assert_frame_equal(again.tables[name], task.tables[name])
    first_5_s = replace(
        loaded, streams={t: s.crop(s.time_s[0], s.time_s[0] + 5.0) for t, s in rec.streams.items()}
    )
    # 5 s end before the sync movement does: the segmentation stage's error names the file
    with pytest.raises(StageError, match=f"{rec.path.name} limb angle: no usable samples"):
        pipeline.analyse_trial(first_5_s, protocol, calibration=calib, gh=gh, emg=False)
    with pytest.raises(UsageError, match="calibration= and gh="):
        pipeline.analyse_trial(rec, protocol)


@pytest.mark.slow
def test_each_stage_logs_parameters_and_results(one_trial, paper_study, caplog):
    protocol, rec, results = one_trial
    calib, gh, *mvc = results[:-1]
    d = paper_study / "sub-02"
    with caplog.at_level(logging.DEBUG, logger="exocompat"):
        pipeline.analyse_trial(d / "sub-02_task-calib.mcap", protocol)
        pipeline.analyse_trial(d / "sub-02_task-cor.mcap", protocol)
        pipeline.analyse_trial(d / "sub-02_task-mvc-AD.mcap", protocol)
        pipeline.analyse_trial(rec, protocol, calibration=calib, gh=gh, emg=False)
    assert {r.name for r in caplog.records} == {"exocompat.analysis"}
    assert {r.levelno for r in caplog.records} == {logging.DEBUG}
    text = caplog.text
    for needle in (
        "calibrate ",
        "static_window_s=",
        "n_used=",
        "ghfit ",
        "radius_m=",
        "mvc ",
        "AD MVC",
        "SyncSettings(",
        "robot->emg: SyncResult(offset_s=",
        "robot->aurora: SyncResult(offset_s=",
        "quality=",
        "-> 10 of 12 cycles",
    ):
        assert needle in text, needle
