"""BIDS datasets from other software (``../shared/real-data/bids/``): import them, export them.

Each data file either imports with values equal to an independent reader (MNE's
``read_raw_edf`` for EDF, pandas for motion TSV) or gives one line naming the file and the
reason. A real EMG trial imported this way is exported again, checked by the BIDS validator and
read back by mne-bids; its EDF holds the recording's samples one for one.
"""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.recording.reader import load_recording

REPO = Path(__file__).resolve().parents[1]
VALIDATOR = shutil.which("bids-validator-deno") or str(REPO / ".venv/bin/bids-validator-deno")
EMG_FILES = {
    "emg_CustomBipolar": "sub-01/emg/sub-01_task-holdWeight_emg.edf",
    "emg_TwoWristbands": "sub-01/emg/sub-01_task-typing_emg.edf",
}


@pytest.fixture
def bids(real_data) -> Path:
    return real_data / "bids"


#: Each dataset's task, mapped onto a task of the study's protocol (labels follow its rule).
TASKS = {"emg_CustomBipolar": "holdWeight", "emg_TwoWristbands": "typing"}


def _map(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "map.toml"
    path.write_text(f'[map]\nformat = "bids"\n\n[bids]\n{text}\n')
    return path


def _import(src: Path, out: Path, *extra: str) -> int:
    return main(["import", "--format", "bids", str(src), "--out", str(out), *map(str, extra)])


@pytest.mark.parametrize("name", sorted(EMG_FILES))
def test_units_that_disagree_are_one_line_then_the_map_decides(name, bids, tmp_path, capsys):
    """channels.tsv says V, the EDF header uV: refused in one line until the map says which."""
    assert _import(bids / name, tmp_path / "a", "--allow-missing") == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "channels.tsv gives 'V', the EDF header 'uV'" in err[0]
    assert "Traceback" not in "\n".join(err) and not (tmp_path / "a").exists()


@pytest.mark.parametrize("name", sorted(EMG_FILES))
@pytest.mark.parametrize("units", ["edf", "channels"])
def test_real_emg_equals_mne(name, units, bids, tmp_path):
    mne = pytest.importorskip("mne")
    src = bids / name
    assert (
        _import(
            src,
            tmp_path / "s",
            "--allow-missing",
            "--map",
            _map(tmp_path, f'emg_units = "{units}"\n[bids.tasks]\n{TASKS[name]} = "mvc-TD"'),
        )
        == 0
    )
    (mcap,) = (tmp_path / "s").rglob("*.mcap")
    emg = load_recording(mcap).stream("/emg/raw")
    raw = mne.io.read_raw_edf(src / EMG_FILES[name], preload=True, verbose="error")
    expect = raw.get_data() * (1e6 if units == "channels" else 1.0)  # channels.tsv: V, not uV
    assert emg.channels == tuple(raw.ch_names) and emg.units == ("V",) * len(raw.ch_names)
    assert emg.nominal_rate_hz == raw.info["sfreq"]
    np.testing.assert_array_equal(emg.data, expect.T.astype(np.float32))
    np.testing.assert_allclose(emg.time_s, raw.times, rtol=0, atol=1e-12)


def test_multimodal_motion_imports_and_broken_edfs_are_one_line_each(bids, tmp_path, capsys):
    mne = pytest.importorskip("mne")
    src = bids / "emg_Multimodal"
    tasks = _map(tmp_path, '[bids.tasks]\npullstand = "calib"')
    assert _import(src, tmp_path / "s", "--allow-missing", "--map", tasks) == 1  # two not imported
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line]
    eeg, emg = (
        src / "sub-01/eeg/sub-01_task-pullstand_eeg.edf",
        src / "sub-01/emg/sub-01_task-pullstand_emg.edf",
    )
    assert any(str(eeg) in line and "not imported (eeg data" in line for line in lines)
    assert any(str(emg) in line and "not a readable EDF header" in line for line in lines)
    assert len(lines) == 2 and "Traceback" not in err
    with pytest.raises(ValueError):  # MNE cannot read it either: the header is one byte short
        mne.io.read_raw_edf(emg, preload=True, verbose="error")
    rec = load_recording(tmp_path / "s/sub-01/sub-01_task-calib.mcap")
    stem = src / "sub-01/motion/sub-01_task-pullstand_tracksys-mocap"
    table = pd.read_csv(f"{stem}_motion.tsv", sep="\t", header=None).to_numpy()
    channels = pd.read_csv(f"{stem}_channels.tsv", sep="\t")
    for point in ("sacrum", "head"):
        s = rec.stream(f"/motion/mocap/{point}")
        cols = np.flatnonzero(channels["tracked_point"] == point)
        assert s.channels == ("x", "y", "z") and s.units == ("m", "m", "m")
        np.testing.assert_array_equal(s.data, (table[:, cols] * 1e-3).astype(np.float32))
        np.testing.assert_allclose(s.time_s, np.arange(len(table)) / 256.0, rtol=0, atol=1e-12)
    assert rec.devices["mocap"]["nominal_rate_hz"] == 256.0
    events = pd.read_csv(src / "sub-01/sub-01_task-pullstand_events.tsv", sep="\t")
    markers = rec.stream("/markers/bids-events")
    np.testing.assert_array_equal(markers.time_s, np.sort(events["onset"].to_numpy()))
    assert markers.data[0, 0] == f"{events.trial_type[0]} {events.value[0]}"


def test_a_bad_map_is_one_line(bids, tmp_path, capsys):
    path = tmp_path / "map.toml"
    path.write_text(
        '[map]\nformat = "bids"\n[bids]\nemg_units = "both"\nentities = {age = "{sub}"}\n'
    )
    assert _import(bids / "emg_TwoWristbands", tmp_path / "s", "--map", str(path)) == 1
    err = capsys.readouterr().err
    assert "bids.entities: unknown key(s) age" in err and 'bids.emg_units: must be "edf"' in err
    assert len(err.strip().splitlines()) == 1


# ---------------------------------------------------------------------------------------------
# A real trial exported again


@pytest.fixture(scope="module")
def real_export(tmp_path_factory):
    """A real EMG recording (TwoWristbands, 32 channels at 2 kHz) imported as sub-01's mvc-TD
    trial, and its BIDS export."""
    from conftest import REAL_DATA

    if not REAL_DATA.is_dir():
        pytest.skip(f"real-data folder not found at {REAL_DATA}")
    root = tmp_path_factory.mktemp("real-export")
    path = _map(root, 'emg_units = "channels"\n[bids.tasks]\ntyping = "mvc-TD"')
    src = REAL_DATA / "bids/emg_TwoWristbands"
    assert _import(src, root / "study", "--allow-missing", "--map", str(path)) == 0
    assert main(["export", str(root / "study"), "--to", "bids", str(root / "bids")]) == 0
    return root


@pytest.mark.slow
def test_real_trial_export_validates(real_export):
    done = subprocess.run(
        [VALIDATOR, str(real_export / "bids"), "--format", "json"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    issues = json.loads(done.stdout)["issues"]["issues"]
    assert [i for i in issues if i["severity"] == "error"] == [] and done.returncode == 0


def test_real_trial_edf_holds_the_recording_sample_for_sample(real_export):
    mne = pytest.importorskip("mne")
    mne_bids = pytest.importorskip("mne_bids")
    rec = load_recording(real_export / "study/sub-01/sub-01_task-mvc-TD.mcap")
    emg = rec.stream("/emg/raw")
    assert not list((real_export / "bids").rglob("*events*"))  # no events: no events.json
    path = mne_bids.BIDSPath(
        subject="01", task="mvcTD", datatype="emg", suffix="emg", extension=".edf",
        root=real_export / "bids",
    )  # fmt: skip
    raw = mne_bids.read_raw_bids(path, verbose="error")
    data = raw.get_data(picks=list(emg.channels))
    assert raw.n_times == emg.n_samples and raw.info["sfreq"] == emg.nominal_rate_hz
    edf = (real_export / "bids/sub-01/emg/sub-01_task-mvcTD_emg.edf").read_bytes()
    ns = int(edf[252:256])
    lo = np.array([float(edf[256 + ns * 104 + 8 * i : 264 + ns * 104 + 8 * i]) for i in range(ns)])
    hi = np.array([float(edf[256 + ns * 112 + 8 * i : 264 + ns * 112 + 8 * i]) for i in range(ns)])
    quantum = (hi - lo) / 65535
    assert np.all(lo <= emg.data.min(axis=0)) and np.all(hi >= emg.data.max(axis=0))  # no clip
    err = np.abs(data.T - emg.data)
    assert np.all(err <= quantum / 2 * (1 + 1e-9))  # each sample its own, within half a step
    direct = mne.io.read_raw_edf(path.fpath, preload=True, verbose="error").get_data()
    np.testing.assert_array_equal(direct, raw.get_data())


def test_bdf_24_bit_samples_equal_mne(tmp_path):
    """The reader's BDF path (24-bit samples) on a hand-made file, against MNE's read_raw_bdf."""
    mne = pytest.importorskip("mne")
    from pipeline.importers.bids_generic import EDF_GAIN, read_edf

    digital = np.array([-(2**23), -1, 0, 1, 2**23 - 1, 12345], dtype=np.int64)
    fields = [("EMG1", 16), ("", 80), ("uV", 8), ("-1000", 8), ("1000", 8), (str(-(2**23)), 8),
              (str(2**23 - 1), 8), ("", 80), ("6", 8), ("", 32)]  # fmt: skip
    head = (b"\xffBIOSEMI" + b" " * 160 + b"01.01.8500.00.00" + b"512     " + b"24BIT".ljust(44)
            + b"1       " + b"1       " + b"1   ")  # fmt: skip
    head += b"".join(text.ljust(w).encode() for text, w in fields)
    body = (digital & 0xFFFFFF).astype("<u4").view(np.uint8).reshape(-1, 4)[:, :3].tobytes()
    path = tmp_path / "x.bdf"
    path.write_bytes(head + body)
    (sig,) = read_edf(path)
    raw = mne.io.read_raw_bdf(path, preload=True, verbose="error")
    assert sig.rate_hz == raw.info["sfreq"] == 6.0
    np.testing.assert_array_equal(sig.values * EDF_GAIN[sig.unit], raw.get_data()[0])


def test_a_real_xdf_trial_survives_export_and_import(real_data, tmp_path, capsys):
    """LabRecorder's minimal.xdf (an int16 LSL stream and a string marker stream, topics no
    BIDS datatype holds) goes to sourcedata, with a note, and comes back exactly."""
    study, bids = tmp_path / "study", tmp_path / "bids"
    xdf = real_data / "xdf/minimal.xdf"
    assert main(["import", str(xdf), "--subject", "sub-01", "--task", "mvc-TD",
                 "--out", str(study), "--allow-missing"]) == 0  # fmt: skip
    assert main(["export", str(study), "--to", "bids", str(bids)]) == 0
    assert "no stream fits a BIDS datatype; kept in sourcedata only" in capsys.readouterr().err
    assert not (bids / "participants.tsv").exists() and not (bids / "sub-01").exists()
    assert _import(bids, tmp_path / "again") == 0
    name = "sub-01/sub-01_task-mvc-TD.mcap"
    a, b = load_recording(study / name), load_recording(tmp_path / "again" / name)
    assert sorted(a.streams) == sorted(b.streams) == ["/lsl/SendDataC", "/markers/SendDataString"]
    for topic, s in a.streams.items():
        r = b.streams[topic]
        assert r.data.dtype == s.data.dtype and r.channels == s.channels
        np.testing.assert_array_equal(r.time_s, s.time_s)
        np.testing.assert_array_equal(r.data, s.data)
