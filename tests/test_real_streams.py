"""Every XDF, NDI and EMG file of the shared real-data folder (issue 28, Deliver 1): it imports
with values equal to an independent reader (pyxdf, pandas, numpy), or gives one line naming the
file and the reason. Skipped with the reason when the folder is absent."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.recording.reader import load_recording
from tests.conftest import REAL_DATA

pyxdf = pytest.importorskip("pyxdf", reason="pyxdf not installed (extra 'xdf')")
XDF_FILES = ("minimal.xdf", "clock_resets.xdf", "empty_streams.xdf", "twochannel_string_marker.xdf")


def _need(*parts: str) -> Path:
    path = REAL_DATA.joinpath(*parts)
    if not path.is_file():
        pytest.skip(f"real-data file {path} not found (shared/real-data absent beside the repo)")
    return path


def _import(src: Path, out: Path, *extra: str) -> list[str]:
    return ["import", str(src), "--subject", "sub-01", "--task", "cor", "--out", str(out), *extra]


def _one_line(capsys, *needles: str) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for n in needles:
        assert n in err[0], err[0]
    return err[0]


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in name)


def _written_map(src: Path, root: Path) -> list[str]:
    """``--map M`` for the starting map ``--write-map`` writes of ``src``, used unchanged."""
    mapfile = root / "written.toml"
    assert main(["import", str(src), "--write-map", str(mapfile)]) == 0
    return ["--map", str(mapfile)]


@pytest.mark.parametrize("written", [False, True], ids=["ready-map", "written-map"])
@pytest.mark.parametrize("name", XDF_FILES)
def test_real_xdf_equals_pyxdf(name, written, tmp_path):
    """Imported with the ready map, or with the starting map ``--write-map`` wrote for the
    file, unchanged (de-jittered): every non-empty stream's values and time stamps equal
    pyxdf's; every string channel is a marker topic; double64 and int32 stay float64; the
    rates pyxdf fits and the stamps as recorded are in the devices metadata."""
    src = _need("xdf", name)
    given = _written_map(src, tmp_path) if written else []
    assert main(_import(src, tmp_path / "s", "--allow-missing", *given)) == 0
    rec = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap")
    want, _ = pyxdf.load_xdf(str(src), dejitter_timestamps=True)
    raw, _ = pyxdf.load_xdf(str(src), dejitter_timestamps=False)
    raw = {s["info"]["name"][0]: s for s in raw}
    for s in want:
        info = s["info"]
        sname, fmt = info["name"][0], info["channel_format"][0]
        n = int(info["channel_count"][0])
        if len(s["time_stamps"]) == 0:
            assert not any(_safe(sname) in t for t in rec.streams), sname
            continue
        if fmt == "string":
            topics = (
                [f"/markers/{_safe(sname)}"]
                if n == 1
                else [f"/markers/{_safe(sname)}-ch{j + 1}" for j in range(n)]
            )
            for j, topic in enumerate(topics):
                got = rec.stream(topic)
                assert list(got.data[:, 0]) == [row[j] for row in s["time_series"]]
                np.testing.assert_array_equal(got.time_s, s["time_stamps"])
            continue
        got = rec.stream(f"/lsl/{_safe(sname)}")
        assert got.data.dtype == (np.float64 if fmt in ("double64", "int32") else np.float32)
        np.testing.assert_array_equal(got.data, np.asarray(s["time_series"], dtype=got.data.dtype))
        np.testing.assert_array_equal(got.time_s, s["time_stamps"])
        dev = rec.devices[f"lsl-{_safe(sname)}"]["lsl_streams"][sname]
        assert dev["dejittered_rate_hz"] == pytest.approx(info["effective_srate"])
        stamps = raw[sname]["time_stamps"]
        if len(stamps) > 1:
            measured = (len(stamps) - 1) / (stamps[-1] - stamps[0])
            assert dev["measured_rate_hz"] == pytest.approx(measured, rel=1e-12)


def test_real_xdf_readme_values():
    """The values xdf/README.md lists, through describe() and the importer."""
    from pipeline.importers.common import maps_by_format
    from pipeline.importers.xdf import describe, read_xdf

    src = _need("xdf", "minimal.xdf")
    streams = {s.name: s for s in describe(src)}
    assert streams["SendDataC"].n_samples == 9 and streams["SendDataC"].rate_hz == 10.0
    assert streams["SendDataC"].notes[0] == "channel format int16"
    assert streams["SendDataString"].kind == "markers"
    part = read_xdf(src, maps_by_format([])["xdf"])
    by = {t.topic: t for t in part.topics}
    assert by["/lsl/SendDataC"].data[0].tolist() == [192, 255, 238]
    assert by["/lsl/SendDataC"].data[-1].tolist() == [15, 25, 35]
    texts = list(by["/markers/SendDataString"].data[1:5, 0])
    assert texts == ["Hello", "World", "from", "LSL"]
    two = {s.name: s for s in describe(_need("xdf", "twochannel_string_marker.xdf"))}
    assert len(two["SendMarker"].channels) == 2 and len(two["SendDataC"].channels) == 64
    empty = {s.name: s for s in describe(_need("xdf", "empty_streams.xdf"))}
    assert empty["Empty data stream: test stream 0 counter"].notes[-1] == "empty stream"
    assert empty["Data stream: test stream 0 counter"].channels[0].label == "ch:00"


def test_real_ndi_combinedapi_preamble_is_one_line(tmp_path, capsys):
    """A 4-line preamble, then Xa..qza per sensor (no port, state or error column): not an NDI
    Track/ToolBox export. Detected (past the preamble) as a generic CSV, the robot map finds no
    topic in it, which is an error even with --allow-missing (was: "unknown format", and with
    --format csv exit 0 and an empty recording); as ndi-csv it has no port column."""
    src = _need("ndi", "aurora-4-sensors-combinedapi-preamble.csv")
    assert main(_import(src, tmp_path / "a")) == 1
    _one_line(capsys, src.name, "no topic found")
    assert main(_import(src, tmp_path / "b", "--format", "csv", "--allow-missing")) == 1
    _one_line(capsys, src.name, "no topic found")
    assert main(_import(src, tmp_path / "c", "--format", "ndi-csv")) == 1
    _one_line(capsys, src.name, "no 'Port' column")
    assert not list((tmp_path).rglob("*.mcap"))


def test_real_ndi_combinedapi_header_is_found(tmp_path):
    """describe() skips the preamble: the header is line 5, 33 columns, 157 data rows."""
    from pipeline.importers.csv_table import describe

    src = _need("ndi", "aurora-4-sensors-combinedapi-preamble.csv")
    (stream,) = describe(src)
    want = pd.read_csv(src, skiprows=4, skipinitialspace=True)
    assert [c.label for c in stream.channels] == [c.strip() for c in want.columns if c.strip()]
    assert stream.n_samples == len(want) and stream.notes == ("header on line 5",)


def _emg_map(root: Path, column: str, rate: float, time_column: str = "") -> Path:
    path = root / "emg.toml"
    time = f'time_column = "{time_column}"\n' if time_column else "start_s = 0.0\n"
    path.write_text(
        '[map]\nformat = "csv"\n\n[[csv.topics]]\ntopic = "/emg/raw"\nkind = "emg"\n'
        f'device = "emg"\nrate_hz = {rate}\n{time}units = ["V"]\n'
        f'[csv.topics.columns]\nBB = "{column}"\n'
    )
    return path


def test_real_emg_kineticstoolkit_equals_pandas(tmp_path):
    src = _need("emg", "kineticstoolkit-biceps-brachii-1926hz.csv")
    emap = _emg_map(tmp_path, "BicepsBrachiiR", 1926.0, "Time")
    assert main(_import(src, tmp_path / "s", "--allow-missing", "--map", str(emap))) == 0
    got = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap").stream("/emg/raw")
    want = pd.read_csv(src)
    np.testing.assert_array_equal(got.data[:, 0], want["BicepsBrachiiR"].to_numpy())
    np.testing.assert_array_equal(got.time_s, want["Time"].to_numpy())
    assert got.data.dtype == np.float64 and len(want) == got.data.shape[0]


def test_real_emg_pyomeca_units_row_is_one_line(tmp_path, capsys):
    """Vicon/Delsys: device and rate rows, groups, names, then a units row: the header is found
    (line 4), and without ``units_row`` the units row is refused by line, not read as data."""
    src = _need("emg", "pyomeca-shoulder-analogs-2000hz.csv")
    emap = _emg_map(tmp_path, "EMG1", 2000.0)
    assert main(_import(src, tmp_path / "s", "--allow-missing", "--map", str(emap))) == 1
    _one_line(capsys, src.name, "line 5: 'V' is not a number")


def test_real_emg_pyomeca_with_its_units_row_equals_pandas(tmp_path):
    """With ``units_row = 5`` (the units come from the file: V) every EMG column imports,
    equal to pandas reading the same file with the preamble and units rows skipped."""
    src = _need("emg", "pyomeca-shoulder-analogs-2000hz.csv")
    want = pd.read_csv(src, skiprows=[0, 1, 2, 4])
    emg = [c for c in want.columns if c.startswith("EMG")]
    columns = "".join(f'{c} = "{c}"\n' for c in emg)
    emap = tmp_path / "vicon.toml"
    emap.write_text(
        '[map]\nformat = "csv"\n\n[csv]\nunits_row = 5\n\n[[csv.topics]]\ntopic = "/emg/raw"\n'
        f'kind = "emg"\ndevice = "emg"\nrate_hz = 2000.0\nstart_s = 0.0\n'
        f"[csv.topics.columns]\n{columns}"
    )
    assert main(_import(src, tmp_path / "s", "--allow-missing", "--map", str(emap))) == 0
    got = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap").stream("/emg/raw")
    assert got.channels == tuple(emg) and got.units == ("V",) * len(emg)
    np.testing.assert_array_equal(got.data, want[emg].to_numpy(dtype=np.float64))
    np.testing.assert_allclose(np.diff(got.time_s), 1 / 2000.0, rtol=1e-9)
    from pipeline.importers.csv_table import describe

    (listed,) = describe(src)  # what --list shows: the header, its units row, the data rows
    assert [c.label for c in listed.channels] == list(want.columns)
    assert {c.unit for c in listed.channels if c.label in emg} == {"V"}
    assert listed.n_samples == len(want)
    assert listed.notes == (
        "header on line 4",
        "units on line 5 (units_row)",
        "rate 2000 Hz from line 2",
    )
    assert (listed.header_row, listed.units_row, listed.rate_hz) == (4, 5, 2000.0)


def test_real_emg_pyomeca_written_map_imports_unchanged_equal_to_pandas(tmp_path, capsys):
    """``--write-map`` finds the header (line 4), the units row (line 5) and the rate the
    Vicon export states (line 2, 2000 Hz); its three voltage groups (1..6, EMG1..16, IM
    EMG1..16) import unchanged as /csv/<group> topics in V equal to pandas; Frame and Sub
    Frame (no unit) are commented out and listed as unmapped."""
    src = _need("emg", "pyomeca-shoulder-analogs-2000hz.csv")
    given = _written_map(src, tmp_path)
    assert main(_import(src, tmp_path / "s", "--allow-missing", *given)) == 0
    assert (
        "unmapped: pyomeca-shoulder-analogs-2000hz.csv: column 'Frame'" in capsys.readouterr().out
    )
    rec = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap")
    want = pd.read_csv(src, skiprows=[0, 1, 2, 4])
    groups = {
        "/csv/1-6": [str(j) for j in range(1, 7)],
        "/csv/EMG": [f"EMG{j}" for j in range(1, 17)],
        "/csv/IM-EMG": [f"IM EMG{j}" for j in range(1, 17)],
    }
    assert set(rec.streams) == set(groups)
    for topic, columns in groups.items():
        got = rec.stream(topic)
        assert got.channels == tuple(columns) and got.units == ("V",) * len(columns)
        np.testing.assert_array_equal(got.data, want[columns].to_numpy(dtype=np.float64))
        np.testing.assert_allclose(got.time_s, np.arange(len(want)) / 2000.0, rtol=1e-12)


def test_real_emg_kineticstoolkit_written_map_names_the_unit_in_one_line(tmp_path, capsys):
    """The file states no unit: the written map's one topic (times from its Time column, rate
    measured from it) is refused in one line naming the unit; with the unit given (one line
    added) it imports equal to pandas."""
    src = _need("emg", "kineticstoolkit-biceps-brachii-1926hz.csv")
    given = _written_map(src, tmp_path)
    capsys.readouterr()
    assert main(_import(src, tmp_path / "s", "--allow-missing", *given)) == 1
    _one_line(capsys, src.name, "BicepsBrachiiR", "unit 'not given'")
    mapfile = Path(given[1])
    text = mapfile.read_text(encoding="utf-8")
    mapfile.write_text(text.replace('kind = "emg"\n', 'kind = "emg"\nunits = ["V"]\n', 1))
    assert main(_import(src, tmp_path / "s", "--allow-missing", *given)) == 0
    got = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap").stream(
        "/csv/BicepsBrachiiR"
    )
    want = pd.read_csv(src)
    np.testing.assert_array_equal(got.data[:, 0], want["BicepsBrachiiR"].to_numpy())
    np.testing.assert_array_equal(got.time_s, want["Time"].to_numpy())
    rate = (len(want) - 1) / (want["Time"].iloc[-1] - want["Time"].iloc[0])
    assert got.nominal_rate_hz == pytest.approx(rate, rel=1e-12)


def test_real_ndi_combinedapi_written_map_is_one_line(tmp_path, capsys):
    """Positions in mm and quaternions with no unit, no rate and no error column: the written
    map (header_row 5) loads, and its import is refused in one line naming the first column's
    missing unit; nothing is written."""
    src = _need("ndi", "aurora-4-sensors-combinedapi-preamble.csv")
    given = _written_map(src, tmp_path)
    assert "header_row = 5" in Path(given[1]).read_text(encoding="utf-8")
    capsys.readouterr()
    assert main(_import(src, tmp_path / "s", "--allow-missing", *given)) == 1
    _one_line(capsys, src.name, "unit 'not given'")
    assert not list(tmp_path.rglob("*.mcap"))


def test_real_emg_biosppy_counts_is_one_line(tmp_path, capsys):
    """'#' header lines and 12-bit counts in one unnamed column: no mapped column, no topic."""
    src = _need("emg", "biosppy-emg-bursts-1000hz.txt")
    emap = _emg_map(tmp_path, "EMG", 1000.0)
    argv = _import(src, tmp_path / "s", "--allow-missing", "--map", str(emap), "--format", "csv")
    assert main(argv) == 1
    _one_line(capsys, src.name, "no topic found")
    from pipeline.importers.csv_table import describe

    (stream,) = describe(src)
    want = np.loadtxt(src, comments="#")
    assert stream.n_samples == want.size and stream.notes == (
        "no header row: columns are numbered",
    )
