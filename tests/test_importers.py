"""Importers (XDF, NDI Track CSV, C3D, CSV), `exocompat import` and the common-clock sync.

Round trips: a synthetic one-subject study is exported with independent test-only writers (a
small XDF writer checked by pyxdf, the `c3d` package for C3D, the csv module for NDI and robot
CSV), imported back with `exocompat import --batch`, and run: its kinematics and EMG tables must
equal the original's within 1e-6 relative.
"""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.importers.common import detect_format, maps_by_format
from pipeline.importers.xdf import offset_residual_s, read_xdf
from pipeline.recording.reader import load_recording
from pipeline.runner.study import run_study
from pipeline.stages.sync import sync_common_clock
from tests.conftest import REPO

pyxdf = pytest.importorskip("pyxdf", reason="pyxdf not installed (extra 'import')")
MAPS = maps_by_format([])
COMPARED = (
    "kinematics.csv",
    "trajectories.csv",
    "emg_peaks.csv",
    "emg_profiles.csv",
    "emg_mvc.csv",
)


# -- a test-only XDF writer (XDF 1.0 chunks, little-endian) ----------------------------------


def _chunk(tag: int, content: bytes) -> bytes:
    body = struct.pack("<H", tag) + content
    return b"\x08" + struct.pack("<Q", len(body)) + body


def _info_xml(name, stype, channels, rate, fmt, units=None) -> bytes:
    units = units or ("",) * len(channels)
    labels = "".join(
        f"<channel><label>{c}</label>" + (f"<unit>{u}</unit>" if u else "") + "</channel>"
        for c, u in zip(channels, units, strict=True)
    )
    return (
        f"<?xml version='1.0'?><info><name>{name}</name><type>{stype}</type>"
        f"<channel_count>{len(channels)}</channel_count><nominal_srate>{rate!r}</nominal_srate>"
        f"<channel_format>{fmt}</channel_format><source_id>test-{name}</source_id>"
        f"<desc><channels>{labels}</channels></desc></info>"
    ).encode()


def write_xdf(path: Path, streams: list[dict]) -> None:
    """streams: name, type, channels, rate (0: irregular), format (double64, float32, int32,
    string), time_s (n,), data (n, c); optional units (one per channel) and clock
    [(time, offset)] measurements."""
    out = [b"XDF:", _chunk(1, b"<?xml version='1.0'?><info><version>1.0</version></info>")]
    for sid, s in enumerate(streams, start=1):
        head = _info_xml(
            s["name"], s["type"], s["channels"], s["rate"], s["format"], s.get("units")
        )
        out.append(_chunk(2, struct.pack("<I", sid) + head))
    for sid, s in enumerate(streams, start=1):
        t = np.asarray(s["time_s"], dtype=np.float64)
        for i0 in range(0, len(t), 500):
            rows = []
            for i in range(i0, min(i0 + 500, len(t))):
                if s["format"] == "string":
                    vals = b""
                    for cell in s["data"][i]:
                        raw = str(cell).encode()
                        vals += b"\x08" + struct.pack("<Q", len(raw)) + raw
                else:
                    dtype = {"double64": "<f8", "int32": "<i4"}.get(s["format"], "<f4")
                    vals = np.asarray(s["data"][i], dtype=dtype).tobytes()
                rows.append(b"\x08" + struct.pack("<d", t[i]) + vals)
            n = len(rows)
            out.append(
                _chunk(3, struct.pack("<I", sid) + b"\x04" + struct.pack("<I", n) + b"".join(rows))
            )
        for ct, cv in s.get("clock", []):
            out.append(_chunk(4, struct.pack("<Idd", sid, ct, cv)))
    for sid, s in enumerate(streams, start=1):
        foot = f"<?xml version='1.0'?><info><sample_count>{len(s['time_s'])}</sample_count></info>"
        out.append(_chunk(6, struct.pack("<I", sid) + foot.encode()))
    path.write_bytes(b"".join(out))


def _xdf_streams(rec, shift=None) -> list[dict]:
    """The recording's streams as XDF streams routed by type like the live LSL device.

    shift: topic -> function of device times giving the time written (default: unchanged)."""
    kinds = {
        "joints": "Joints",
        "pose": "Pose",
        "emg": "EMG",
        "digital": "Digital",
        "trigger": "Trigger",
    }
    out = []
    for topic, s in rec.streams.items():
        name = topic.rsplit("/", 1)[-1] if s.kind == "pose" else topic.strip("/").replace("/", "-")
        data = np.asarray(s.data, dtype=np.float64)
        time_s = s.time_s if shift is None else shift(topic, s.time_s)
        fmt = "float32" if s.kind == "emg" else "double64"
        rate = 0.0 if s.kind == "trigger" else float(s.nominal_rate_hz)
        out.append(
            dict(
                name=name,
                type=kinds[s.kind],
                channels=s.channels,
                rate=rate,
                format=fmt,
                time_s=time_s,
                data=data,
                units=s.units,
            )
        )
    return out


# -- small units ------------------------------------------------------------------------------


def test_test_xdf_writer_reads_back_with_pyxdf(tmp_path):
    t = 10.0 + np.arange(5) * 0.01
    data = np.arange(10.0).reshape(5, 2)
    write_xdf(
        tmp_path / "a.xdf",
        [
            dict(
                name="E",
                type="EMG",
                channels=("TD", "MD"),
                rate=100.0,
                format="double64",
                time_s=t,
                data=data,
            ),
            dict(
                name="M",
                type="Markers",
                channels=("m",),
                rate=0.0,
                format="string",
                time_s=t[:2],
                data=[["go"], ["stop"]],
            ),
        ],
    )
    streams, _ = pyxdf.load_xdf(str(tmp_path / "a.xdf"), dejitter_timestamps=False)
    by = {s["info"]["name"][0]: s for s in streams}
    assert np.array_equal(by["E"]["time_series"], data) and np.allclose(by["E"]["time_stamps"], t)
    assert [x[0] for x in by["M"]["time_series"]] == ["go", "stop"]


def test_format_from_content_not_extension(tmp_path):
    x = tmp_path / "session.dat"
    write_xdf(
        x,
        [
            dict(
                name="E",
                type="EMG",
                channels=("a",),
                rate=10.0,
                format="double64",
                time_s=[0.0],
                data=[[1.0]],
            )
        ],
    )
    ndi = tmp_path / "tools.txt"
    ndi.write_text("Port,Frame,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error\n1,1,OK,1,0,0,0,1,2,3,0.1\n")
    robot = tmp_path / "log.xdf"
    robot.write_text("time_s,theta1\n0,1\n")
    assert [detect_format(p) for p in (x, ndi, robot)] == ["xdf", "ndi-csv", "csv"]


def test_offset_residual_splits_at_clock_resets():
    t = np.arange(10.0)
    v = 0.5 + 1e-3 * t + np.array([1, -1] * 5) * 1e-4
    v[5:] += 1000.0  # a clock reset: a new segment, not a residual
    assert offset_residual_s(t, v, 1.0) == pytest.approx(1e-4, rel=0.05)
    assert offset_residual_s(t[:2], v[:2], 1.0) == 0.0


def test_common_clock_quality_from_residuals():
    t = np.arange(100) / 40.0
    exact = sync_common_clock(0.0, 0.0, t, 40.0)
    assert (exact.offset_s, exact.drift_ppm, exact.quality, exact.method) == (
        0.0,
        0.0,
        1.0,
        "common-clock",
    )
    half = sync_common_clock(0.003, 0.004, t, 100.0)  # 5 ms = half a 100 Hz sample interval
    assert half.residual_s == pytest.approx(0.005) and half.quality == pytest.approx(0.5)
    assert sync_common_clock(0.02, 0.0, t, 100.0).quality == 0.0


def test_ndi_csv_map_settings(tmp_path):
    """Ports or tool names to sensors, mm to m, missing states, unmapped tools, frame times."""
    from pipeline.importers.ndi_csv import read_ndi_csv

    src = tmp_path / "tools.csv"
    head = "Port,Tool Info,Frame,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error"
    src.write_text(
        f"{head},{head}\n"
        "1,probe,10,OK,1,0,0,0,100,200,300,0.12,7,other,10,OK,1,0,0,0,1,1,1,0.1\n"
        "1,probe,11,Missing,,,,,,,,,7,other,11,OK,1,0,0,0,1,1,1,0.1\n"
        "1,probe,12,Out of Volume,1,0,0,0,101,201,301,0.5,7,other,12,OK,1,0,0,0,1,1,1,0.1\n"
    )
    cfg = {**MAPS["ndi-csv"], "tools": {"probe": "UA"}}
    cfg["columns"] = {**cfg["columns"], "time": "", "tool": "Tool Info"}
    part = read_ndi_csv(src, cfg, ("SC", "UA", "AM"))
    (ua,) = part.topics
    assert ua.topic == "/aurora/UA" and ua.valid.tolist() == [True, False, False]
    assert ua.data[0].tolist() == [0.1, 0.2, 0.3, 1.0, 0.0, 0.0, 0.0, 0.12]  # m; error in mm
    assert np.allclose(ua.time_s, np.array([10, 11, 12]) / 40.0)  # frame / frame_rate_hz
    assert part.unmapped == ["tool 'other (port 7)': not in [ndi-csv.tools]"]
    metres = read_ndi_csv(src, {**cfg, "position_unit": "m"}, ("UA",))
    assert metres.topics[0].data[0, :3].tolist() == [100.0, 200.0, 300.0]


def test_csv_map_scale_rate_and_unmapped_columns(tmp_path):
    from pipeline.importers.csv_table import read_csv

    src = tmp_path / "log.csv"
    src.write_text("a_deg,b_deg,note\n90,180,x\n45,,y\n")
    cfg = {
        "path": tmp_path / "m.toml",
        "format": "csv",
        "topics": [
            {
                "topic": "/emg/raw",
                "kind": "emg",
                "device": "emg",
                "rate_hz": 4.0,
                "start_s": 2.0,
                "columns": {"TD": "a_deg", "MD": "b_deg"},
                "units": ["V", "V"],
                "scale": {"TD": 0.5},
            }
        ],
    }
    part = read_csv(src, cfg)
    (emg,) = part.topics
    assert emg.time_s.tolist() == [2.0, 2.25] and emg.units == ("V", "V")
    assert emg.data[0].tolist() == [45.0, 180.0] and emg.valid.tolist() == [True, False]
    assert part.unmapped == ["column 'note'"]


def test_c3d_events_become_markers_in_time_order():
    from pipeline.importers.c3d_file import _events

    event = {
        "TIMES": {"value": np.array([[0.0, 0.0, 1.0], [1.5, 0.5, 2.0]])},  # (minutes, seconds)
        "LABELS": {"value": ["Start", "Stop", "Late"]},
        "CONTEXTS": {"value": ["General", "General", "Right"]},
    }
    seconds, texts = _events({"EVENT": event})
    assert seconds.tolist() == [0.5, 1.5, 62.0]
    assert texts == ("General Stop", "General Start", "Right Late")
    assert _events({})[1] == ()


# -- the shared real XDF files -----------------------------------------------------------------


def test_real_xdf_minimal(real_data):
    part = read_xdf(real_data / "xdf" / "minimal.xdf", MAPS["xdf"])
    by = {t.topic: t for t in part.topics}
    eeg, mark = by["/lsl/SendDataC"], by["/markers/SendDataString"]
    assert eeg.data.shape == (9, 3)
    assert eeg.data[0].tolist() == [192, 255, 238] and eeg.data[-1].tolist() == [15, 25, 35]
    assert eeg.data[1:5, 0].tolist() == [12, 13, 14, 15]
    assert np.allclose(np.diff(eeg.time_s), 0.1)
    assert [x[0] for x in mark.data[1:5]] == ["Hello", "World", "from", "LSL"]
    assert len(mark.time_s) == 9
    assert any("SendDataC" in u for u in part.unmapped)  # EEG has no exocompat topic: listed


def test_real_xdf_clock_resets(real_data):
    part = read_xdf(real_data / "xdf" / "clock_resets.xdf", MAPS["xdf"])
    by = {t.topic: t for t in part.topics}
    eeg, mark = by["/lsl/BioSemi"], by["/markers/MyMarkerStream"]
    assert eeg.data.shape == (27815, 8) and len(mark.time_s) == 175
    assert eeg.data[0, :3] == pytest.approx([0.142, 0.463, 0.354], abs=1e-3)
    assert eeg.data[-1, :3] == pytest.approx([0.873, 0.064, 0.684], abs=1e-3)
    assert mark.data[0, 0] == "XXX" and mark.data[-1, 0] == "XXX"
    # clock reset handled: one increasing time line across the reset
    assert np.all(np.diff(eeg.time_s) > 0) and np.all(np.diff(mark.time_s) > 0)
    assert 0 < part.devices["lsl-BioSemi"]["clock_offset_residual_s"] < 1e-3


def test_real_xdf_empty_streams_reported_not_fatal(real_data):
    part = read_xdf(real_data / "xdf" / "empty_streams.xdf", MAPS["xdf"])
    by = {t.topic: t for t in part.topics}
    counter = by["/lsl/Data-stream--test-stream-0-counter"]
    assert counter.channels == ("ch:00",) and counter.data[:, 0].tolist() == list(range(10))
    assert by["/markers/ctrl"].data[0, 0] == '{"state": 2}'
    empty = [n for n in part.notes if "empty stream" in n]
    assert len(empty) == 2 and any("Empty data stream" in n for n in empty)


def test_real_xdf_import_command(real_data, tmp_path, capsys):
    src = real_data / "xdf" / "minimal.xdf"
    before = src.stat().st_mtime_ns
    argv = _import_argv(src, "cor", tmp_path / "s")
    assert main(argv + ["--allow-missing"]) == 0
    out = capsys.readouterr().out
    assert "unmapped: minimal.xdf: stream 'SendDataC'" in out
    rec = load_recording(tmp_path / "s" / "sub-01" / "sub-01_task-cor.mcap")
    assert rec.stream("/markers/SendDataString").data[1, 0] == "Hello"
    sources = rec.devices["lsl-SendDataC"]["sources"]
    assert sources[0]["file"] == "minimal.xdf" and len(sources[0]["sha256"]) == 64
    assert src.stat().st_mtime_ns == before
    # the same trial again: refused (raw recordings are never replaced); a second run kept apart
    assert main(argv + ["--allow-missing"]) == 1
    assert "exists" in capsys.readouterr().err
    assert main(argv + ["--allow-missing", "--run", "2"]) == 0
    assert (tmp_path / "s" / "sub-01" / "sub-01_task-cor_run-2.mcap").is_file()
    # without --allow-missing the topics the cor trial needs are missing: one line naming them
    assert main(argv + ["--run", "3"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "/aurora/UA" in err[0]


# -- bad sources: one line, exit 1 -------------------------------------------------------------


def _exact_xdf_map(root: Path) -> Path:
    """The default XDF map without de-jittering: the test writer's time stamps are exact."""
    text = (REPO / "pipeline/importers/maps" / "xdf-lsl.toml").read_text()
    path = root / "xdf-exact.toml"
    path.write_text(text.replace("dejitter = true", "dejitter = false"))
    return path


def _import_argv(src: Path, task: str, out: Path) -> list[str]:
    """``exocompat import SRC --subject sub-01 --task TASK --out OUT``."""
    return ["import", str(src), "--subject", "sub-01", "--task", task, "--out", str(out)]


def _one_line_error(argv, capsys, *needles):
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for n in needles:
        assert n in err[0]


def test_truncated_xdf(tmp_path, capsys):
    t = np.arange(200) / 100.0
    good = tmp_path / "good.xdf"
    write_xdf(
        good,
        [
            dict(
                name="E",
                type="EMG",
                channels=("TD",),
                rate=100.0,
                format="float32",
                time_s=t,
                data=t[:, None],
            )
        ],
    )
    bad = tmp_path / "bad.xdf"
    bad.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    argv = _import_argv(bad, "mvc-TD", tmp_path / "s")
    _one_line_error(argv, capsys, "bad.xdf", "XDF")


def test_csv_missing_column(tmp_path, capsys):
    src = tmp_path / "robot.csv"
    src.write_text("time_s,theta1,theta2\n0.0,0.1,0.2\n")
    argv = _import_argv(src, "cor", tmp_path / "s")
    _one_line_error(argv, capsys, "robot.csv", "missing column 'theta3'", "/robot/joints")


def test_c3d_without_analogs(tmp_path, capsys):
    c3d = pytest.importorskip("c3d")
    w = c3d.Writer(point_rate=100.0, analog_rate=0.0)
    w.set_point_labels(["M1"])
    w.set_analog_scales(np.ones(0))
    frames = [(np.zeros((1, 5), dtype=np.float32), np.zeros((0, 0), dtype=np.float32))] * 10
    w.add_frames(frames)
    src = tmp_path / "points.c3d"
    with open(src, "wb") as fh:
        w.write(fh)
    argv = _import_argv(src, "mvc-TD", tmp_path / "s")
    _one_line_error(argv, capsys, "points.c3d", "no analog channels")


def test_c3d_that_crashes_ezc3d_is_one_error_line(tmp_path, capsys):
    c3d = pytest.importorskip("c3d")
    w = c3d.Writer(point_rate=100.0, analog_rate=1000.0)  # ANALOG:SCALE left empty
    w.set_analog_labels(["TD", "MD"])
    w.add_frames([(np.zeros((0, 5)), np.ones((2, 10)))] * 20)
    src = tmp_path / "noscale.c3d"
    with open(src, "wb") as fh:
        w.write(fh)
    argv = _import_argv(src, "mvc-TD", tmp_path / "s")
    _one_line_error(argv, capsys, "noscale.c3d", "ezc3d crashed")


# -- round trips on a synthetic study ----------------------------------------------------------


def _run(study: Path, out: Path) -> dict[str, pd.DataFrame]:
    """The study's tables (no report: the comparison needs only the tables)."""
    run_study(study, out, jobs=2, report=False, use_cache=False, progress=None)
    return _tables(out)


def _tables(out: Path) -> dict[str, pd.DataFrame]:
    return {name: pd.read_csv(out / "tables" / name) for name in (*COMPARED, "sync.csv", "qc.csv")}


@pytest.fixture(scope="session")
def original(small_study, small_run):
    """The session's 1-subject synthetic study (tests/conftest.py) and its tables."""
    return small_study, _tables(small_run[0])


def _batch(root: Path, study: Path, trials: list[dict]) -> Path:
    lines = [f'[import]\nstudy = "{study}"\n']
    for t in trials:
        sources = ", ".join(f'"{s}"' for s in t["sources"])
        maps = ", ".join(f'"{m}"' for m in t.get("maps", []))
        lines.append(
            f'[[trial]]\nsubject = "{t["subject"]}"\ntask = "{t["task"]}"\n'
            f'condition = "{t["condition"]}"\nsources = [{sources}]\nmaps = [{maps}]\n'
        )
    path = root / "IMPORT.toml"
    path.write_text("\n".join(lines))
    return path


def _trials(study: Path):
    for rec_path in sorted((study / "sub-01").glob("*.mcap")):
        rec = load_recording(rec_path)
        yield rec_path, rec, {k: rec.trial[k] for k in ("subject", "task", "condition")}


def _assert_same_tables(got: dict, want: dict) -> None:
    for name in COMPARED:
        a, b = got[name], want[name]
        assert list(a.columns) == list(b.columns) and len(a) == len(b), name
        for col in b.columns:
            if pd.api.types.is_numeric_dtype(b[col]):
                np.testing.assert_allclose(
                    a[col], b[col], rtol=1e-6, atol=1e-12, err_msg=f"{name}:{col}"
                )
            else:
                assert a[col].equals(b[col]), f"{name}:{col}"


@pytest.mark.slow
def test_round_trip_xdf(original, tmp_path):
    study, want = original
    trials = []
    for rec_path, rec, trial in _trials(study):
        src = tmp_path / "raw" / rec_path.with_suffix(".xdf").name
        src.parent.mkdir(exist_ok=True)
        write_xdf(src, _xdf_streams(rec))
        trials.append({**trial, "sources": [str(src)]})
    batch = _batch(tmp_path, tmp_path / "imported", trials)
    assert main(["import", "--batch", str(batch), "--map", str(_exact_xdf_map(tmp_path))]) == 0
    got = _run(tmp_path / "imported", tmp_path / "out")
    _assert_same_tables(got, want)


def _write_ndi_csv(path: Path, rec) -> None:
    sensors = [t for t in rec.streams if t.startswith("/aurora/")]
    ports = {"SC": "1", "UA": "2", "AM": "3", "CAL": "4"}
    header = []
    for _ in sensors:
        header += [
            "Port",
            "Frame",
            "Timestamp",
            "State",
            "Q0",
            "Qx",
            "Qy",
            "Qz",
            "Tx",
            "Ty",
            "Tz",
            "Error",
        ]
    n = max(rec.stream(t).n_samples for t in sensors)
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for i in range(n):
            row = []
            for topic in sensors:
                s = rec.stream(topic)
                if i >= s.n_samples:
                    row += [""] * 12
                    continue
                qw, qx, qy, qz, err = (
                    repr(float(v)) if np.isfinite(v) else "" for v in s.data[i, 3:]
                )
                mm = [repr(float(v) * 1000.0) if np.isfinite(v) else "" for v in s.data[i, :3]]
                state = "OK" if s.valid[i] else "Missing"
                row += [
                    ports[topic.rsplit("/", 1)[1]],
                    str(i + 1),
                    repr(float(s.time_s[i])),
                    state,
                    qw,
                    qx,
                    qy,
                    qz,
                    *mm,
                    err,
                ]
            w.writerow(row)


def _write_robot_csv(root: Path, rec) -> list[Path]:
    out = []
    if "/robot/joints" in rec.streams:
        j = rec.stream("/robot/joints")
        out.append(root / "joints.csv")
        with open(out[-1], "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time_s", *j.channels, "controller_mode"])
            for i in range(j.n_samples):
                w.writerow([repr(float(j.time_s[i])), *(repr(float(v)) for v in j.data[i]), "free"])
    if "/robot/trigger" in rec.streams:
        t = rec.stream("/robot/trigger")
        out.append(root / "trigger.csv")
        with open(out[-1], "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(["time_s", "trigger_level"])
            for i in range(t.n_samples):
                w.writerow([repr(float(t.time_s[i])), int(t.data[i, 0])])
    return out


def _write_c3d(path: Path, rec) -> None:
    """EMG (and the digital input as a Trigger analog) with the c3d package, float analogs.

    100 Hz frames of 10 analog samples (a C3D frame count is 16-bit), one reference point; the
    last samples that do not fill a frame are left out, as an EMG-Analyzer export would."""
    c3d = pytest.importorskip("c3d")
    emg = rec.stream("/emg/raw")
    cols = [np.asarray(emg.data, dtype=np.float32).T]
    labels = [f"EMG{i + 1} {m}" for i, m in enumerate(emg.channels)]
    if "/emg/digital" in rec.streams:
        cols.append(np.asarray(rec.stream("/emg/digital").data, dtype=np.float32).T)
        labels.append("Trigger")
    analog = np.vstack(cols)
    per = 10
    point = np.array([[100.0, 200.0, 300.0, 0.0, 0.0]], dtype=np.float32)  # mm, residual 0
    w = c3d.Writer(point_rate=100.0, analog_rate=1000.0)
    w.set_point_labels(["REF"])
    w.set_analog_labels(labels)
    w.set_analog_scales(np.ones(len(labels)))  # ezc3d needs one scale and offset per channel
    w.set_analog_offsets(np.zeros(len(labels), dtype=np.int16))
    units, width = c3d.Writer.pack_labels(["V"] * len(labels))  # an EMG export states its unit
    w.analog_group.add_str("UNITS", "Analog units.", units, width, len(labels))
    n = analog.shape[1] // per * per
    w.add_frames([(point, analog[:, k : k + per]) for k in range(0, n, per)])
    with open(path, "wb") as fh:
        w.write(fh)


@pytest.mark.slow
def test_round_trip_three_sources(original, tmp_path):
    """NDI CSV (tracker) + C3D (EMG, trigger input) + robot CSV (joints, trigger): end to end."""
    study, want = original
    trials = []
    for rec_path, rec, trial in _trials(study):
        d = tmp_path / "raw" / rec_path.stem
        d.mkdir(parents=True)
        sources = []
        if any(t.startswith("/aurora/") for t in rec.streams):
            _write_ndi_csv(d / "tools.csv", rec)
            sources.append(d / "tools.csv")
        maps = []
        if "/emg/raw" in rec.streams:
            _write_c3d(d / "emg.c3d", rec)
            sources.append(d / "emg.c3d")
            # C3D has no time stamps: the map gives the EMG-clock time of the first sample
            t0 = repr(float(rec.stream("/emg/raw").time_s[0]))
            text = (REPO / "pipeline/importers/maps" / "bts-c3d.toml").read_text()
            (d / "c3d.toml").write_text(text.replace("# start_s = 0.0", f"start_s = {t0}"))
            maps.append(d / "c3d.toml")
        sources += _write_robot_csv(d, rec)
        trials.append({**trial, "sources": [str(p) for p in sources], "maps": maps})
    batch = _batch(tmp_path, tmp_path / "imported", trials)
    assert main(["import", "--batch", str(batch)]) == 0
    rec = load_recording(
        tmp_path / "imported" / "sub-01" / "sub-01_cond-locked_task-abd-frontal.mcap"
    )
    assert {s["format"] for d in rec.devices.values() for s in d["sources"]} == {
        "ndi-csv",
        "c3d",
        "csv",
    }
    assert not rec.stream("/aurora/AM").valid.all()  # the export's Missing rows stay missing
    got = _run(tmp_path / "imported", tmp_path / "out")
    _assert_same_tables(got, want)


@pytest.mark.slow
def test_common_clock_study(original, tmp_path):
    """XDF streams put on one clock (the generator's true offsets applied, as LabRecorder would)
    and a protocol whose links name common-clock: no trigger or abrupt movement is used."""
    study, want = original
    truth = pd.read_csv(study / "ground_truth" / "sync.csv")
    trials = []
    for rec_path, rec, trial in _trials(study):
        rows = truth[(truth.task == trial["task"]) & (truth.condition == trial["condition"])]

        def shift(topic, t, rows=rows):
            device = topic.strip("/").split("/")[0]
            row = rows[rows.target == device]
            if row.empty:
                return t
            r = row.iloc[0]
            return t + r.offset_s + r.drift_ppm * 1e-6 * (t - t[0])

        src = tmp_path / "raw" / rec_path.with_suffix(".xdf").name
        src.parent.mkdir(exist_ok=True)
        write_xdf(src, _xdf_streams(rec, shift))
        trials.append({**trial, "sources": [str(src)]})
    imported = tmp_path / "imported"
    assert main(["import", "--batch", str(_batch(tmp_path, imported, trials))]) == 0
    text = (REPO / "pipeline/kinds/shoulder/protocols/nesm-gamma.toml").read_text()
    text = text.replace('method = "trigger"', 'method = "common-clock"')
    text = text.replace('method = "abrupt-movement"', 'method = "common-clock"')
    text = text.replace(
        '"reference/', f'"{REPO}/pipeline/kinds/shoulder/protocols/reference/'
    ).replace('"devices/', f'"{REPO}/pipeline/kinds/shoulder/protocols/devices/')
    (imported / "protocol.toml").write_text(text)
    toml = (
        (imported / "study.toml")
        .read_text()
        .replace('protocol = "nesm-gamma"', 'protocol = "protocol.toml"')
    )
    (imported / "study.toml").write_text(toml)
    got = _run(imported, tmp_path / "out")
    sync = got["sync.csv"]
    assert len(sync) == len(want["sync.csv"]) and set(sync.method) == {"common-clock"}
    assert (sync.offset_s == 0).all() and (sync.quality == 1).all()
    # same trajectories as with the trigger and abrupt-movement sync, to within that sync's error
    a, b = got["kinematics.csv"], want["kinematics.csv"]
    num = [c for c in b.columns if pd.api.types.is_numeric_dtype(b[c])]
    assert len(a) == len(b)
    np.testing.assert_allclose(a[num], b[num], rtol=0.05, atol=0.5)
