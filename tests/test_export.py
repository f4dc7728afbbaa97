"""exocompat export: BIDS (official validator, and the way back), OpenSim, C3D (two readers).

One 3-subject study of the test cohort (every fault kind on sub-01: tracker dropouts, lost EMG
blocks, a truncated file, a missing trial) is generated, analysed and exported once per module.
"""

from __future__ import annotations

import gzip
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.config.layout import TrialId
from pipeline.core.errors import RecordingError, UsageError
from pipeline.export.bids import bids_label, export_bids
from pipeline.export.source import open_study
from pipeline.importers.bids import import_bids_dataset, import_trial
from pipeline.kinds.shoulder.export.series import GH_MARKER, frame_grid, resample, study_series
from pipeline.recording.reader import load_recording
from pipeline.runner.study import run_study

REPO = Path(__file__).resolve().parents[1]
VALIDATOR = shutil.which("bids-validator-deno") or str(
    Path(__file__).resolve().parents[1] / ".venv/bin/bids-validator-deno"
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def study(tmp_path_factory, faults_study, faults_run):
    """A folder of this module's outputs with ``study`` and ``out``: links to the session's
    faulty 3-subject cohort and its run (tests/conftest.py), which the exports only read."""
    root = tmp_path_factory.mktemp("export")
    (root / "study").symlink_to(faults_study, target_is_directory=True)
    (root / "out").symlink_to(faults_run[0], target_is_directory=True)
    return root


@pytest.fixture(scope="module")
def bids(study):
    result = export_bids(study / "study", study / "bids", study / "out")
    return study / "bids", result


@pytest.fixture(scope="module")
def series(study):
    """Every task trial's calibrated series, computed once."""
    return {s.trial: s for s in study_series(open_study(study / "study"))}


def _tables(folder: Path, study_root: Path) -> dict[str, pd.DataFrame]:
    """The run's tables; qc messages name files by their path inside the study folder."""
    out = {}
    for csv in sorted((folder / "tables").glob("*.csv")):
        text = csv.read_text().replace(str(study_root.resolve()), "STUDY")
        out[csv.name] = text
    return out


# ---------------------------------------------------------------------------------------------
# BIDS


def test_bids_label_mapping():
    assert bids_label("abd-frontal") == "abdfrontal"
    assert bids_label("mvc-TD") == "mvcTD"


def test_bids_export_validates_with_zero_errors(bids):
    root, result = bids
    assert result.written == 47 and result.skipped == ()  # 48 trials less the missing one
    done = subprocess.run(
        [VALIDATOR, str(root), "--format", "json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    report = json.loads(done.stdout)
    issues = report["issues"]["issues"]
    errors = [i for i in issues if i["severity"] == "error"]
    assert errors == []
    assert done.returncode == 0
    summary = report["summary"]
    assert sorted(summary["modalities"]) == ["emg", "motion"]
    assert sorted(summary["subjects"]) == ["01", "02", "03"]


def test_bids_layout_and_tables(bids, study):
    root, _ = bids
    sub = root / "sub-02"
    stem = "sub-02_task-abdfrontal_tracksys-aurora_acq-locked"
    channels = pd.read_csv(sub / "motion" / f"{stem}_channels.tsv", sep="\t")
    assert channels["type"].iloc[0] == "LATENCY"
    assert set(channels["type"]) == {"LATENCY", "POS", "ORNT", "MISC"}
    motion = pd.read_csv(sub / "motion" / f"{stem}_motion.tsv", sep="\t", header=None)
    assert motion.shape[1] == len(channels)  # one column per channel
    emg = json.loads((sub / "emg" / "sub-02_task-abdfrontal_acq-locked_emg.json").read_text())
    assert emg["PowerLineFrequency"] == open_study(study / "study").protocol.emg.notch_hz == 50.0
    sidecar = json.loads((sub / "motion" / f"{stem}_motion.json").read_text())
    assert sidecar["SamplingFrequency"] == 40.0 and sidecar["TrackingSystemName"] == "NDI Aurora"
    robot = pd.read_csv(
        sub / "motion" / "sub-02_task-abdfrontal_tracksys-robot_acq-locked_channels.tsv", sep="\t"
    )
    assert (robot.loc[robot["units"] == "rad", "type"] == "JNTANG").all()
    # Motion values are the recording's: device times and positions exactly.
    rec = load_recording(study / "study/sub-02/sub-02_cond-locked_task-abd-frontal.mcap")
    ua = rec.stream("/aurora/UA")
    col = channels.index[channels["name"] == "UA_x"][0]
    np.testing.assert_array_equal(motion[0].to_numpy(), ua.time_s)
    x = np.where(ua.valid, ua.column("x"), np.nan)
    np.testing.assert_array_equal(motion[col].to_numpy(), x)
    # participants, scans, README mapping, derivatives
    participants = pd.read_csv(root / "participants.tsv", sep="\t")
    assert list(participants["participant_id"]) == ["sub-01", "sub-02", "sub-03"]
    scans = pd.read_csv(sub / "sub-02_scans.tsv", sep="\t")
    assert all((sub / f).is_file() for f in scans["filename"])
    assert "`abd-frontal` -> `task-abdfrontal`" in (root / "README.md").read_text()
    assert "`unlocked` -> `acq-unlocked`" in (root / "README.md").read_text()
    desc = json.loads((root / "derivatives/exocompat/dataset_description.json").read_text())
    assert desc["DatasetType"] == "derivative"
    for csv in (study / "out/tables").glob("*.csv"):
        assert (root / "derivatives/exocompat/tables" / csv.name).read_bytes() == csv.read_bytes()


def test_bids_events_hold_sync_and_cycles(bids, study):
    """One events file per recording, its onsets from that recording's first sample."""
    root, _ = bids
    sub = root / "sub-02"
    robot_ev = pd.read_csv(
        sub / "motion/sub-02_task-abdfrontal_tracksys-robot_acq-locked_events.tsv", sep="\t"
    )
    emg_ev = pd.read_csv(sub / "emg/sub-02_task-abdfrontal_acq-locked_events.tsv", sep="\t")
    assert not (sub / "sub-02_task-abdfrontal_acq-locked_events.tsv").exists()
    assert set(robot_ev["clock"]) == {"robot"} and set(emg_ev["clock"]) == {"emg"}
    cycles = pd.read_csv(study / "out/tables/cycles.csv", keep_default_na=False)
    mine = cycles[
        (cycles.subject == "sub-02")
        & (cycles.task == "abd-frontal")
        & (cycles.condition == "locked")
    ]
    events = robot_ev if set(mine.clock) == {"robot"} else emg_ev
    starts = events[events.trial_type.str.endswith("_start")]
    np.testing.assert_array_equal(np.sort(starts["time_s"]), np.sort(mine["t_start_s"]))
    rec = load_recording(study / "study/sub-02/sub-02_cond-locked_task-abd-frontal.mcap")
    trig = rec.stream("/robot/trigger")
    robot = robot_ev[robot_ev.trial_type == "sync_trigger_robot"]
    np.testing.assert_array_equal(robot["time_s"], trig.time_s)
    np.testing.assert_allclose(robot["onset"], trig.time_s - rec.stream("/robot/joints").time_s[0])
    digital = rec.stream("/emg/digital")
    rises = digital.time_s[np.flatnonzero(np.diff(digital.data[:, 0]) > 0) + 1]
    emg = emg_ev[(emg_ev.trial_type == "sync_trigger_emg") & (emg_ev.value == 1)]
    np.testing.assert_array_equal(emg["time_s"], rises)
    np.testing.assert_allclose(emg["onset"], rises - rec.stream("/emg/raw").time_s[0])


def test_bids_emg_edf_matches_the_recording(bids, study):
    """The EDF holds exactly the recorded samples (no padding), within one 16-bit quantum."""
    root, _ = bids
    raw = (root / "sub-02/emg/sub-02_task-mvcTD_emg.edf").read_bytes()
    ns = int(raw[252:256])
    assert raw[:8] == b"0       " and int(raw[184:192]) == 256 * (ns + 1)
    labels = [raw[256 + 16 * i : 272 + 16 * i].decode().strip() for i in range(ns)]
    assert labels == ["TD", "MD", "AD", "PD", "PM", "trigger"]
    n_records, per = int(raw[236:244]), int(raw[256 + ns * 216 : 256 + ns * 216 + 8])
    data = np.frombuffer(raw[256 * (ns + 1) :], dtype="<i2").reshape(n_records, ns, per)
    td = data[:, 0, :].ravel()
    emg = load_recording(study / "study/sub-02/sub-02_task-mvc-TD.mcap").stream("/emg/raw")
    assert td.size == emg.n_samples  # every record full of recorded samples
    lo, hi = (
        float(raw[256 + ns * 104 : 256 + ns * 104 + 8]),
        float(raw[256 + ns * 112 : 256 + ns * 112 + 8]),
    )
    quantum = (hi - lo) / 65535
    decoded = (td.astype(float) + 32768) * quantum + lo
    assert np.max(np.abs(decoded - emg.column("TD"))) <= quantum / 2 + 1e-12
    lossless = pd.read_csv(
        root / "sourcedata/sub-02/sub-02_task-mvcTD_emg.tsv.gz", sep="\t", compression="gzip"
    )
    np.testing.assert_array_equal(lossless["raw_TD"].to_numpy(np.float32), emg.column("TD"))


def test_emg_with_lost_blocks_gets_no_edf_and_a_note(bids):
    root, result = bids
    stem = "sub-01/emg/sub-01_task-flexsagittal_acq-baseline"
    assert not (root / f"{stem}_emg.edf").exists() and not (root / f"{stem}_emg.json").exists()
    assert (root / "sourcedata/sub-01/sub-01_task-flexsagittal_acq-baseline_emg.tsv.gz").is_file()
    assert [n for n in result.notes if "lost block" in n and "flexsagittal_acq-baseline" in n]


def test_mne_bids_places_the_emg_events_on_the_trigger_edges(bids, study):
    """read_raw_bids: the EMG at its rate, and each sync event's annotation on the EDF sample
    where the recorded trigger input changes level."""
    mne_bids = pytest.importorskip("mne_bids")
    root, _ = bids
    path = mne_bids.BIDSPath(
        subject="02", task="abdfrontal", acquisition="locked", datatype="emg", suffix="emg",
        extension=".edf", root=root,
    )  # fmt: skip
    raw = mne_bids.read_raw_bids(path, verbose="error")
    rec = load_recording(study / "study/sub-02/sub-02_cond-locked_task-abd-frontal.mcap")
    emg, digital = rec.stream("/emg/raw"), rec.stream("/emg/digital")
    assert raw.info["sfreq"] == emg.nominal_rate_hz and raw.n_times == emg.n_samples
    sync = [a for a in raw.annotations if a["description"].startswith("sync_trigger_emg")]
    edges = np.flatnonzero(np.diff(digital.data[:, 0]) != 0) + 1
    assert len(sync) == edges.size > 0
    trig = raw.get_data(picks=["trigger"])[0]
    for a, i in zip(sync, edges, strict=True):
        k = int(round(a["onset"] * raw.info["sfreq"]))
        assert k == i and trig[k] != trig[k - 1]
        assert a["description"].endswith(f"/{int(digital.data[i, 0])}")
    cycles = [a for a in raw.annotations if a["description"].startswith("cycle_")]
    table = pd.read_csv(study / "out/tables/cycles.csv", keep_default_na=False)
    mine = table[(table.subject == "sub-02") & (table.task == "abd-frontal")]
    mine = mine[(mine.condition == "locked") & (mine.clock == "emg")]
    starts = sorted(a["onset"] for a in cycles if "_start" in a["description"])
    np.testing.assert_allclose(starts, np.sort(mine.t_start_s) - emg.time_s[0], atol=1e-9)


def test_pybids_indexes_every_recording(bids, study):
    bids_layout = pytest.importorskip("bids")
    root, result = bids
    layout = bids_layout.BIDSLayout(root)
    assert layout.get_subjects() == ["01", "02", "03"]
    edfs = layout.get(suffix="emg", extension=".edf")
    motion = layout.get(suffix="motion", extension=".tsv")
    n_emg = len(list((root / "sourcedata").rglob("*_emg.tsv.gz")))  # every EMG recording
    assert len(edfs) == n_emg - len(result.notes) > 30  # but those kept out of EDF
    assert len(motion) > len(edfs)
    meta = edfs[0].get_metadata()
    assert meta["SamplingFrequency"] == 1000.0 and meta["PowerLineFrequency"] == 50.0


def test_bids_export_imported_again_gives_the_same_tables(bids, study):
    root, _ = bids
    again = study / "again"
    assert main(["import", "--format", "bids", str(root), "--out", str(again)]) == 0
    assert len(list(again.rglob("*.mcap"))) == 47
    original = load_recording(study / "study/sub-01/sub-01_cond-baseline_task-flex-sagittal.mcap")
    rebuilt = load_recording(again / "sub-01/sub-01_cond-baseline_task-flex-sagittal.mcap")
    assert original.stream("/emg/raw").gaps  # the trial with lost EMG blocks
    for topic, s in original.streams.items():
        r = rebuilt.streams[topic]
        assert r.gaps == s.gaps and r.channels == s.channels and r.data.dtype == s.data.dtype
        np.testing.assert_array_equal(r.time_s, s.time_s)
        np.testing.assert_array_equal(r.valid, s.valid)
        np.testing.assert_array_equal(r.data, s.data)
    cut = load_recording(again / "sub-01/sub-01_cond-unlocked_task-flex-horizontal.mcap")
    assert cut.recovered
    run_study(again, study / "again-out", jobs=2, report=False)
    assert _tables(study / "again-out", again) == _tables(study / "out", study / "study")


def test_import_refuses_a_non_export_a_full_folder_and_a_bad_description(tmp_path, bids):
    with pytest.raises(UsageError, match="not a BIDS dataset"):
        import_bids_dataset(tmp_path, tmp_path / "x")
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "a").write_text("")
    with pytest.raises(UsageError, match="must be new or empty"):
        import_bids_dataset(bids[0], tmp_path / "full")
    bad = tmp_path / "bad_recording.json"
    bad.write_text('{"metadata": {}}')
    with pytest.raises(RecordingError, match="bad_recording.json: malformed recording description"):
        import_trial(bids[0], bad, tmp_path / "study")


# ---------------------------------------------------------------------------------------------
# Calibrated series (shared by OpenSim and C3D)


def test_series_reuse_the_analysis(series, study):
    """The exported series are the analysis' own: cycles equal cycles.csv, P_GH its trajectory."""
    assert len(series) == 26  # 27 task trials less the missing one
    left_out = [s for s in series.values() if s.series is None]
    assert [s.trial for s in left_out] == [TrialId("sub-01", "flex-horizontal", "baseline")]
    cycles = pd.read_csv(study / "out/tables/cycles.csv", keep_default_na=False)
    s = series[TrialId("sub-02", "abd-frontal", "locked")].series
    mine = cycles[
        (cycles.subject == "sub-02")
        & (cycles.task == "abd-frontal")
        & (cycles.condition == "locked")
    ]
    np.testing.assert_array_equal(s.bounds_s[:-1], mine["t_start_s"])
    assert s.clock == "robot" and s.joints is not None
    assert np.array_equal(s.theta_t, s.joints.time_s)


def test_resample_and_grid():
    t = np.array([0.0, 1.0, 2.0, 3.0])
    grid = frame_grid(t, 2.0)
    np.testing.assert_array_equal(grid, [0, 0.5, 1, 1.5, 2, 2.5, 3])
    v = np.array([0.0, 2.0, np.nan, 6.0])
    out = resample(t, v, grid)[:, 0]
    np.testing.assert_array_equal(out[:3], [0, 1, 2])
    assert np.isnan(out[3:6]).all() and out[6] == 6.0


# ---------------------------------------------------------------------------------------------
# OpenSim


@pytest.fixture(scope="module")
def osim():
    osim = pytest.importorskip("opensim")
    osim.Logger.removeFileSink()  # else OpenSim writes opensim.log into the working directory
    return osim


@pytest.fixture(scope="module")
def opensim_out(study):
    assert main(["export", str(study / "study"), "--to", "opensim", str(study / "osim")]) == 1
    return study / "osim"


def test_opensim_reads_every_trc_and_mot(osim, opensim_out):
    trcs, mots = sorted(opensim_out.rglob("*.trc")), sorted(opensim_out.rglob("*.mot"))
    assert len(trcs) == len(mots) == 25
    for trc, mot in zip(trcs, mots, strict=True):
        table = osim.TimeSeriesTableVec3(str(trc))
        storage = osim.Storage(str(mot))
        assert table.getNumRows() > 1000 and storage.getSize() > 1000
        assert table.getTableMetaDataAsString("Units") == "mm" and storage.isInDegrees()


def _trc_values(osim, path: Path) -> tuple[list[str], np.ndarray, np.ndarray]:
    table = osim.TimeSeriesTableVec3(str(path))
    labels = list(table.getColumnLabels())
    flat = table.flatten()
    values = flat.getMatrix().to_numpy().reshape(table.getNumRows(), len(labels), 3)
    return labels, np.asarray(table.getIndependentColumn()), values


def test_opensim_values_round_trip(osim, opensim_out, series):
    trial = TrialId("sub-01", "abd-frontal", "baseline")  # with a long UA dropout
    s = series[trial].series
    labels, time, values = _trc_values(osim, opensim_out / "sub-01" / f"{_stem(trial)}.trc")
    assert labels == ["SC", "UA", "AM", GH_MARKER]
    grid = frame_grid(s.tracker_t, 40.0)
    np.testing.assert_allclose(time, grid, rtol=0, atol=1e-12)
    expect = resample(s.tracker_t, s.p_gh_m, grid) * 1e3
    np.testing.assert_allclose(values[:, 3], expect, rtol=1e-12, equal_nan=True)
    ua = resample(s.tracker_t, s.origins_m["UA"], grid) * 1e3
    assert np.isnan(ua).any()  # the dropout is missing in the file, as in the series
    np.testing.assert_allclose(values[:, 1], ua, rtol=1e-12, equal_nan=True)

    locked = TrialId("sub-02", "flex-sagittal", "locked")
    sl = series[locked].series
    storage = osim.Storage(str(opensim_out / "sub-02" / f"{_stem(locked)}.mot"))
    names = [storage.getColumnLabels().get(i) for i in range(storage.getColumnLabels().getSize())]
    assert names == ["time", "limb_angle", *[c for c in sl.joints.channels if c[0] == "t"]]
    for name, expect in (
        ("limb_angle", np.rad2deg(sl.theta_rad)),
        ("theta_p2", np.rad2deg(sl.joints.column("theta_p2"))),
    ):
        col = osim.ArrayDouble()
        storage.getDataColumn(name, col)
        got = np.array([col.get(i) for i in range(col.getSize())])
        np.testing.assert_allclose(got, expect, rtol=1e-12)


def _stem(trial: TrialId) -> str:
    return Path(trial.filename).stem


# ---------------------------------------------------------------------------------------------
# C3D


@pytest.fixture(scope="module")
def c3d_out(study):
    assert main(["export", str(study / "study"), "--to", "c3d", str(study / "c3d")]) == 1
    return study / "c3d"


def test_c3d_read_by_ezc3d_and_c3d(c3d_out, series):
    ezc3d = pytest.importorskip("ezc3d")
    c3d = pytest.importorskip("c3d")
    files = sorted(c3d_out.rglob("*.c3d"))
    assert len(files) == 25
    trial = TrialId("sub-02", "abd-frontal", "unlocked")
    s = series[trial].series
    path = c3d_out / "sub-02" / f"{_stem(trial)}.c3d"
    frames = frame_grid(s.tracker_t, 40.0)
    gh_mm = resample(s.tracker_t, s.p_gh_m, frames) * 1e3

    e = ezc3d.c3d(str(path))
    assert e["parameters"]["POINT"]["LABELS"]["value"] == ["SC", "UA", "AM", GH_MARKER]
    assert e["parameters"]["ANALOG"]["LABELS"]["value"] == list(s.emg.channels)
    np.testing.assert_allclose(e["data"]["points"][:3, 3, :].T, gh_mm, rtol=1e-6)
    analogs = e["data"]["analogs"][0]
    assert analogs.shape == (5, frames.size * 25)
    times = np.asarray(e["parameters"]["EVENT"]["TIMES"]["value"])[1]
    labels = e["parameters"]["EVENT"]["LABELS"]["value"]
    starts = times[np.array(labels) == "cycle_start"]
    np.testing.assert_allclose(starts, s.bounds_s[:-1] - frames[0], atol=1e-5)

    with open(path, "rb") as handle:
        reader = c3d.Reader(handle)
        assert [x.strip() for x in reader.point_labels] == ["SC", "UA", "AM", GH_MARKER]
        assert reader.point_rate == 40.0 and reader.analog_rate == 1000.0
        got = np.array([pts[3, :3] for _, pts, _ in reader.read_frames()])
    np.testing.assert_allclose(got, gh_mm, rtol=1e-6)
    # The EMG analogs are the recorded EMG, resampled: at a sample time both agree.
    k = 25 * 200
    t_k = frames[0] + k / 1000.0
    j = np.argmin(np.abs(s.emg_t - t_k))
    direct = np.interp(t_k, s.emg_t[j - 1 : j + 2], s.emg.column("MD")[j - 1 : j + 2])
    assert analogs[1, k] == pytest.approx(direct, rel=1e-6)


# ---------------------------------------------------------------------------------------------
# Command


def test_export_command_errors(tmp_path, study, capsys):
    assert main(["export", str(tmp_path / "none"), "--to", "bids", str(tmp_path / "b")]) == 2
    assert "not a study folder" in capsys.readouterr().err
    inside = study / "study" / "bids"
    assert main(["export", str(study / "study"), "--to", "bids", str(inside)]) == 2
    assert "must not be inside the study folder" in capsys.readouterr().err
    args = ["export", str(study / "study"), "--to", "opensim", str(tmp_path / "o")]
    assert main([*args, "--results", str(study / "out")]) == 2
    assert "--results is used by --to bids only" in capsys.readouterr().err


def test_lossless_emg_copy_is_gzip(bids):
    root, _ = bids
    path = root / "sourcedata/sub-03/sub-03_task-mvcPM_emg.tsv.gz"
    with gzip.open(path, "rt") as handle:
        assert handle.readline().startswith("time_s\traw_TD")


def test_an_unreadable_trial_is_left_out_and_the_rest_exported(tmp_path, study, capsys):
    part = tmp_path / "part"
    (part / "sub-02").mkdir(parents=True)
    (part / "study.toml").write_text(
        '[study]\nname = "part"\nprotocol = "nesm-gamma"\nsubjects = ["sub-02"]\n'
    )
    shutil.copy(study / "study/sub-02/sub-02_task-calib.mcap", part / "sub-02")
    (part / "sub-02/sub-02_task-cor.mcap").write_bytes(b"not an mcap file")
    assert main(["export", str(part), "--to", "bids", str(tmp_path / "b")]) == 1
    err = capsys.readouterr().err
    assert "sub-02 cor: left out:" in err and "sub-02_task-cor.mcap" in err
    assert (tmp_path / "b/sub-02/motion/sub-02_task-calib_tracksys-aurora_motion.tsv").is_file()
    assert not list((tmp_path / "b").rglob("*task-cor*"))
