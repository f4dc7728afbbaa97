"""``exocompat import FILE --list`` and ``--write-map``: the listing of a C3D written with the
`c3d` package, the starting map accepted unchanged (values equal ezc3d), the maps for the other
formats valid TOML the map loader accepts, and the one-line refusals."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.importers.common import load_map
from pipeline.importers.listing import SourceChannel, SourceStream
from pipeline.importers.map_writer import starting_map
from pipeline.recording.reader import load_recording
from tests.hostile.test_import_c3d import write_c3d

ezc3d = pytest.importorskip("ezc3d")

LABELS = ["EMG1 TD", "EMG2 MD", "Fx1", "Spare"]
UNITS = ("mV", "V", "N", "")


@pytest.fixture
def source(tmp_path):
    path = tmp_path / "emg.c3d"
    write_c3d(path, labels=LABELS, units=UNITS)
    return path


def test_list_prints_channels_units_rates_and_samples(source, capsys):
    assert main(["import", str(source), "--list"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == f"{source}: c3d, 2 stream(s)"
    assert "  POINT [points] 1 channel(s), 100 Hz, 50 sample(s)" in out
    assert "  ANALOG [analog] 4 channel(s), 1000 Hz, 500 sample(s)" in out
    assert ["    EMG1 TD (mV)", "    EMG2 MD (V)", "    Fx1 (N)", "    Spare"] == out[-4:]


def test_written_map_imports_unchanged_with_values_equal_to_ezc3d(source, tmp_path, capsys):
    mapfile = tmp_path / "map.toml"
    assert main(["import", str(source), "--write-map", str(mapfile)]) == 0
    text = mapfile.read_text(encoding="utf-8")
    assert 'TD = "EMG1 TD"' in text and 'MD = "EMG2 MD"' in text  # matched by name
    assert '# AD = ""' in text and '# "Spare" = "V"' in text
    for label in LABELS:
        assert f"# {label}" in text or f"#     {label}" in text  # every channel named
    cfg = load_map(mapfile)
    assert cfg["analogs"] is True and cfg["labels"] == {"TD": "EMG1 TD", "MD": "EMG2 MD"}
    argv = ["import", str(source), "--map", str(mapfile), "--subject", "sub-01", "--task", "mvc-TD"]
    assert main([*argv, "--out", str(tmp_path / "s"), "--allow-missing"]) == 0
    rec = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-mvc-TD.mcap")
    ref = ezc3d.c3d(str(source))["data"]["analogs"][0]
    emg = rec.stream("/emg/raw")
    assert emg.channels == ("TD", "MD") and emg.nominal_rate_hz == 1000.0
    np.testing.assert_array_equal(emg.data[:, 0], np.float32(ref[0] * 1e-3))  # mV -> V
    np.testing.assert_array_equal(emg.data[:, 1], np.float32(ref[1]))
    rest = rec.stream("/c3d/analogs")
    assert rest.channels == ("Fx1", "Spare") and rest.units == ("N", "")  # never called V
    np.testing.assert_array_equal(rest.data, np.float32(ref[2:].T))
    np.testing.assert_allclose(rec.stream("/c3d/REF").data[0], [0.1, 0.2, 0.3], rtol=1e-6)


def test_write_map_never_replaces_a_file_unasked(source, tmp_path, capsys):
    mapfile = tmp_path / "map.toml"
    mapfile.write_text("mine")
    assert main(["import", str(source), "--write-map", str(mapfile)]) == 2
    assert "exists (use --force" in capsys.readouterr().err and mapfile.read_text() == "mine"
    assert main(["import", str(source), "--write-map", str(mapfile), "--force"]) == 0
    assert load_map(mapfile)["format"] == "c3d"


def test_list_of_a_cut_file_is_one_line(source, capsys):
    source.write_bytes(source.read_bytes()[:3000])
    assert main(["import", str(source), "--list"]) == 1
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "emg.c3d" in err and "truncated" in err


STREAMS = [
    SourceStream(
        'EMG "A"', "EMG", (SourceChannel("TD", "uV"), SourceChannel('x"y', "")), 2000.0, 10
    ),
    SourceStream("Port 0x01: probe s/n:123", "tool", (SourceChannel("Tx", "mm"),), 40.0, 5),
]


@pytest.mark.parametrize("fmt", ["xdf", "ndi-csv", "csv"])
def test_maps_of_the_other_formats_load(fmt, tmp_path):
    text = starting_map("src", fmt, STREAMS, ("TD",), ("SC",))
    tomllib.loads(text)
    path = tmp_path / "m.toml"
    path.write_text(text, encoding="utf-8")
    assert load_map(path)["format"] == fmt
    assert 'x"y' in text and "Port 0x01: probe s/n:123" in text  # every channel named


def test_map_states_a_channel_unit_for_every_analog(source, tmp_path):
    from pipeline.importers.c3d import read_c3d
    from pipeline.importers.common import maps_by_format

    cfg = {**maps_by_format([])["c3d"], "analogs": True, "trigger_label": ""}
    cfg["units"] = {"Spare": "uV", "EMG2 MD": "mV"}
    part = read_c3d(source, cfg, ("TD", "MD"))
    ref = ezc3d.c3d(str(source))["data"]["analogs"][0]
    emg, rest = (t for t in part.topics if t.topic in ("/emg/raw", "/c3d/analogs"))
    np.testing.assert_array_equal(emg.data[:, 1], np.float32(ref[1] * 1e-3))  # stated mV
    assert rest.channels == ("Fx1", "Spare") and rest.units == ("N", "V")
    np.testing.assert_array_equal(rest.data[:, 1], np.float32(ref[3] * 1e-6))


def _written(src, tmp_path, *extra) -> str:
    mapfile = tmp_path / "written.toml"
    assert main(["import", str(src), "--write-map", str(mapfile), *extra]) == 0
    return str(mapfile)


def _imported(src, mapfile, tmp_path, capsys):
    capsys.readouterr()
    argv = ["import", str(src), "--map", mapfile, "--subject", "sub-01", "--task", "cor"]
    assert main([*argv, "--out", str(tmp_path / "s"), "--allow-missing"]) == 0
    out = capsys.readouterr().out
    return load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap"), out


def test_xdf_written_map_sets_type_and_skip_from_the_file(tmp_path, capsys):
    """An EEG-typed stream whose labels are protocol muscles gets type = "EMG" (µV -> V), an
    EMG stream in counts gets skip = true (the import would refuse it without a scale), a Pose
    stream in mm is skipped; the map imports unchanged, the values equal what was written."""
    pytest.importorskip("pyxdf")
    from pipeline.recording.schema import POSE_CHANNELS
    from tests.test_importers import write_xdf

    t = 5.0 + np.arange(40) / 100.0
    emg = np.column_stack([np.sin(t), np.cos(t)]) * 100.0
    common = dict(rate=100.0, format="float32", time_s=t)
    src = tmp_path / "s.xdf"
    write_xdf(
        src,
        [
            dict(
                name="Amp", type="EEG", channels=("TD", "MD"), data=emg, units=("µV",) * 2, **common
            ),
            dict(
                name="Raw",
                type="EMG",
                channels=("a", "b"),
                data=emg,
                units=("counts",) * 2,
                **common,
            ),
            dict(
                name="Probe",
                type="Pose",
                channels=POSE_CHANNELS,
                data=np.ones((40, 8)),
                units=("mm",) * 8,
                **common,
            ),
        ],
    )
    mapfile = _written(src, tmp_path)
    cfg = load_map(mapfile)
    assert cfg["streams"] == {
        "Amp": {"type": "EMG"},
        "Raw": {"skip": True},
        "Probe": {"skip": True},
    }
    rec, out = _imported(src, mapfile, tmp_path, capsys)
    assert set(rec.streams) == {"/emg/raw"}
    got = rec.stream("/emg/raw")
    assert got.channels == ("TD", "MD") and got.units == ("V", "V")
    np.testing.assert_allclose(got.data, np.float32(emg) * 1e-6, rtol=1e-6)
    assert "stream 'Raw'" in out and "skipped by the map file" in out


def test_ndi_written_map_names_every_tool_and_the_header_row(tmp_path, capsys):
    """An NDI Track export after a 2-line preamble: header_row = 3, every tool in
    [ndi-csv.tools] (ports 1, 2 by the ready map's sensors, port 10 commented out); imported
    unchanged, each mapped tool's positions equal the file's (mm -> m)."""
    from tests.test_import_streams import _ndi_track_csv

    src = tmp_path / "track.csv"
    truth = _ndi_track_csv(src)
    src.write_text("NDI Track export\nDate:,2021-02-02\n" + src.read_text())
    mapfile = _written(src, tmp_path, "--format", "ndi-csv")
    text = open(mapfile, encoding="utf-8").read()
    cfg = load_map(mapfile)
    assert cfg["header_row"] == 3 and cfg["tools"] == {"1": "SC", "2": "UA"}
    assert '# "10" = ""' in text and "Port 0x0A: spare s/n:1" in text
    rec, out = _imported(src, mapfile, tmp_path, capsys)
    assert set(rec.streams) == {"/aurora/SC", "/aurora/UA"}
    for topic, rows in zip(("/aurora/SC", "/aurora/UA"), list(truth.values())[:2], strict=True):
        got = rec.stream(topic)
        ok = [r[1] for r in rows]
        assert got.valid.tolist() == ok
        want = np.array([[p / 1e3 for p in r[2][:3]] for r in rows])
        np.testing.assert_allclose(got.data[ok, :3], want[ok], rtol=1e-6)
    assert "Port 0x0A: spare s/n:1" in out


@pytest.mark.parametrize(
    "text, header, units",
    [
        ("EMG1,EMG2\nV,V\n1,2\n3,4\n5,6\n", ["EMG1", "EMG2"], ["V", "V"]),
        ("time,TD\ns,mV\n0,2\n0.5,4\n1,6\n", ["time", "TD"], ["s", "mV"]),
        ("device,robot\nrate,100\ntime_s,level\n0.5,1\n0.7,0\n0.9,1\n", ["time_s", "level"], None),
    ],
)
def test_csv_describe_tells_a_units_row_from_the_header(text, header, units, tmp_path):
    """A units row as wide as the header, right above the data, is the units (was: taken as
    the header, the names lost); key-value preamble rows as wide as the header are not."""
    from pipeline.importers.csv_table import describe

    src = tmp_path / "t.csv"
    src.write_text(text)
    (s,) = describe(src)
    assert [c.label for c in s.channels] == header and s.n_samples == 3
    assert [c.unit for c in s.channels] == (units or ["", ""])
    assert s.units_row == (2 if units else None)
