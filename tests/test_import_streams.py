"""XDF streams by what the file says (every string channel, channel format, units, rates), and
the topics a trial needs from its protocol's sync links (issue 28, Deliver 3 and 8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.config.layout import TrialId
from pipeline.importers.common import SourceError, maps_by_format
from pipeline.importers.xdf import read_xdf
from pipeline.kinds import load_protocol
from pipeline.kinds.trials import required_topics
from pipeline.recording.reader import load_recording
from pipeline.recording.writer import RecordingWriter
from tests.conftest import REPO
from tests.test_importers import write_xdf

pytest.importorskip("pyxdf", reason="pyxdf not installed (extra 'xdf')")
MAPS = maps_by_format([])
EXACT = {**MAPS["xdf"], "dejitter": False}  # the test writer's stamps are exact
T = 5.0 + np.arange(50) / 100.0  # 100 Hz, 0.5 s


def _emg(fmt="float32", units=("V", "V"), data=None, name="E", stype="EMG") -> dict:
    data = np.column_stack([np.sin(T), np.cos(T)]) if data is None else data
    return dict(
        name=name,
        type=stype,
        channels=("TD", "MD"),
        rate=100.0,
        format=fmt,
        time_s=T,
        data=data,
        units=units,
    )


def _one(tmp_path: Path, streams: list[dict], cfg=EXACT):
    src = tmp_path / "s.xdf"
    write_xdf(src, streams)
    return read_xdf(src, cfg, ("TD", "MD"))


def test_string_stream_keeps_every_channel(tmp_path):
    texts = [[f"Marker {i}A", f"Marker {i}B"] for i in range(3)]
    marker = dict(
        name="SendMarker",
        type="Markers",
        channels=("a", "b"),
        rate=0.0,
        format="string",
        time_s=T[:3],
        data=texts,
    )
    part = _one(tmp_path, [marker])
    by = {t.topic: t for t in part.topics}
    assert set(by) == {"/markers/SendMarker-a", "/markers/SendMarker-b"}
    assert list(by["/markers/SendMarker-a"].data[:, 0]) == [r[0] for r in texts]
    assert list(by["/markers/SendMarker-b"].data[:, 0]) == [r[1] for r in texts]


def _write(tmp_path: Path, part) -> Path:
    from pipeline.importers.common import write_trial

    out = tmp_path / "sub-01_task-mvc-TD.mcap"
    info = dict(subject="sub-01", task="mvc-TD", condition="", run="1")
    info |= dict(protocol="nesm-gamma", protocol_version="1.0", imported="true")
    write_trial(out, info, [part], ())
    return out


def test_double64_and_int32_are_stored_as_float64(tmp_path):
    # 1 + 1e-12 and 2**24 + 1 are exact in float64 and rounded by float32
    fine = np.column_stack([1.0 + 1e-12 * np.arange(50), np.full(50, 0.1)])
    counts = np.column_stack([np.arange(50) + 2**24 + 1, np.arange(50)])
    part = _one(
        tmp_path,
        [
            _emg("double64", data=fine),
            _emg("int32", units=("", ""), data=counts, name="N", stype="Counter"),
        ],
    )
    assert {t.topic: t.sample_format for t in part.topics} == {
        "/emg/raw": "float64",
        "/lsl/N": "float64",
    }
    rec = load_recording(_write(tmp_path, part))
    assert rec.stream("/emg/raw").data.dtype == np.float64
    np.testing.assert_array_equal(rec.stream("/emg/raw").data, fine)
    np.testing.assert_array_equal(rec.stream("/lsl/N").data, counts)


def test_float32_recordings_are_unchanged_and_unknown_formats_refused(tmp_path):
    """A float32 EMG channel carries no sample_format key (files stay byte-identical to
    format 1); a sample_format this reader does not know is not read as float32."""
    with RecordingWriter(tmp_path / "a.mcap", trial=_trial(), devices=_devices()) as w:
        w.add_stream("/emg/raw", kind="emg", channels=("TD",), units=("V",), nominal_rate_hz=100)
        w.write_stream("/emg/raw", T, np.sin(T)[:, None])
    rec = load_recording(tmp_path / "a.mcap")
    assert rec.stream("/emg/raw").data.dtype == np.float32
    with pytest.raises(ValueError, match="float64 is for emg only"):
        with RecordingWriter(tmp_path / "b.mcap", trial=_trial(), devices=_devices()) as w:
            w.add_stream("/aurora/SC", kind="pose", nominal_rate_hz=40, sample_format="float64")


def _trial() -> dict:
    return dict(
        subject="sub-01",
        task="mvc-TD",
        condition="",
        run="1",
        protocol="nesm-gamma",
        protocol_version="1.0",
    )


def _devices() -> dict:
    return {"emg": dict(model="m", serial="s", nominal_rate_hz=100.0, channels=[], units=[])}


@pytest.mark.parametrize(
    ("unit", "factor"),
    [("V", 1.0), ("mV", 1e-3), ("µV", 1e-6), ("uV", 1e-6), ("microvolts", 1e-6)],
)
def test_emg_units_are_scaled_to_volts(tmp_path, unit, factor):
    part = _one(tmp_path, [_emg(units=(unit, unit))])
    (topic,) = part.topics
    want = np.column_stack([np.sin(T), np.cos(T)]).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(topic.data, want * factor, rtol=1e-15)
    assert topic.units == ("V", "V")


@pytest.mark.parametrize("unit", ["counts", "", "N"])
def test_emg_in_counts_or_no_unit_is_refused_unless_the_map_scales_it(tmp_path, unit):
    with pytest.raises(SourceError, match=f"unit is {unit or 'not given'!r}"):
        _one(tmp_path, [_emg(units=(unit, unit))])
    cfg = {**EXACT, "streams": {"E": {"scale": 2.5e-7}}}
    (topic,) = _one(tmp_path, [_emg(units=(unit, unit))], cfg).topics
    want = np.column_stack([np.sin(T), np.cos(T)]).astype(np.float32).astype(np.float64)
    np.testing.assert_allclose(topic.data, want * 2.5e-7, rtol=1e-15)


def test_pose_stream_in_another_unit_is_refused(tmp_path):
    pose = dict(
        name="UA",
        type="Pose",
        channels=("x", "y", "z", "qw", "qx", "qy", "qz", "error"),
        units=("mm", "mm", "mm", "1", "1", "1", "1", "mm"),
        rate=40.0,
        format="double64",
        time_s=T,
        data=np.tile([1.0, 2, 3, 1, 0, 0, 0, 0.1], (50, 1)),
    )
    with pytest.raises(SourceError, match="routed to /aurora/UA in m, m, m"):
        _one(tmp_path, [pose])


def test_dejittered_and_measured_rates_are_recorded(tmp_path):
    jitter = T + np.random.default_rng(1).normal(0, 1e-4, T.size)
    stamps = T[0] + np.arange(T.size) / 98.0  # the device really runs at 98 Hz
    stamps = stamps + (jitter - T)
    src = tmp_path / "s.xdf"
    write_xdf(src, [{**_emg(), "time_s": stamps}])
    rec = load_recording(_write(tmp_path, read_xdf(src, MAPS["xdf"], ("TD", "MD"))))
    dev = rec.devices["emg"]
    rates = dev["lsl_streams"]["E"]
    assert rates["nominal_rate_hz"] == dev["nominal_rate_hz"] == 100.0
    assert rates["measured_rate_hz"] == pytest.approx((T.size - 1) / (stamps[-1] - stamps[0]))
    assert rates["dejittered_rate_hz"] == pytest.approx(98.0, rel=2e-3)
    assert rates["channel_format"] == "float32"


# -- required topics follow the sync links ---------------------------------------------------


def _one_clock_protocol(root: Path) -> Path:
    """nesm-gamma with every sync link common-clock (one LSL clock)."""
    text = (REPO / "pipeline/kinds/shoulder/protocols/nesm-gamma.toml").read_text()
    text = text.replace('method = "trigger"', 'method = "common-clock"')
    text = text.replace('method = "abrupt-movement"', 'method = "common-clock"')
    text = text.replace('"reference/', f'"{REPO}/pipeline/kinds/shoulder/protocols/reference/')
    text = text.replace('"devices/', f'"{REPO}/pipeline/kinds/shoulder/protocols/devices/')
    path = root / "protocol.toml"
    path.write_text(text)
    return path


def test_common_clock_needs_no_trigger_topics(tmp_path):
    locked = TrialId("sub-01", "abd-frontal", "locked")
    wired = required_topics(load_protocol("nesm-gamma"), locked)
    one_clock = required_topics(load_protocol(_one_clock_protocol(tmp_path)), locked)
    assert {"/robot/trigger", "/emg/digital"} <= set(wired)
    assert set(wired) - set(one_clock) == {"/robot/trigger", "/emg/digital"}
    assert "/robot/joints" in one_clock


def _one_clock_trial_xdf(path: Path) -> None:
    """Every stream a locked trial reads except the wired trigger and digital input."""
    pose = ("x", "y", "z", "qw", "qx", "qy", "qz", "error")
    streams = [
        dict(
            name=s,
            type="Pose",
            channels=pose,
            rate=40.0,
            format="double64",
            time_s=T,
            data=np.tile([0.1, 0.2, 0.3, 1, 0, 0, 0, 0.1], (50, 1)),
        )
        for s in ("SC", "UA", "AM")
    ]
    joints = ("theta1", "theta2", "theta3", "theta4", "p1", "theta_p2", "theta_p3")
    streams.append(
        dict(
            name="robot",
            type="Joints",
            channels=(*joints, "theta_p4", "p7"),
            rate=100.0,
            format="double64",
            time_s=T,
            data=np.zeros((50, 9)),
        )
    )
    muscles = load_protocol("nesm-gamma").devices.emg.muscles
    streams.append(
        dict(
            name="emg",
            type="EMG",
            channels=muscles,
            units=("V",) * len(muscles),
            rate=100.0,
            format="float32",
            time_s=T,
            data=np.zeros((50, len(muscles))),
        )
    )
    write_xdf(path, streams)


def test_one_clock_study_imports_without_allow_missing(tmp_path, capsys):
    src = tmp_path / "locked.xdf"
    _one_clock_trial_xdf(src)
    argv = ["import", str(src), "--subject", "sub-01", "--task", "abd-frontal"]
    argv += ["--condition", "locked"]
    # the reference protocol's trigger link needs the trigger topics: one line naming them
    assert main([*argv, "--out", str(tmp_path / "wired")]) == 1
    err = capsys.readouterr().err
    assert "/robot/trigger" in err and "/emg/digital" in err
    study = tmp_path / "one-clock"
    study.mkdir()
    _one_clock_protocol(study)
    (study / "study.toml").write_text(
        '[study]\nname = "one-clock"\nprotocol = "protocol.toml"\nsubjects = ["sub-01"]\n'
    )
    assert main([*argv, "--out", str(study)]) == 0
    rec = load_recording(study / "sub-01" / "sub-01_cond-locked_task-abd-frontal.mcap")
    assert "/robot/trigger" not in rec.streams and "/robot/joints" in rec.streams


# -- NDI Track's own layout ------------------------------------------------------------------

SENTINEL_TEXT = "-3.697314E28"


def _ndi_track_csv(path: Path) -> dict:
    """An NDI Track export built from the layout's facts: Tools, then per tool ``Port 0x0N:
    <tool> s/n:<serial>``, Frame, Time [sec], Face, State, Q0..Qz, Tx..Tz, Error, Markers and per
    marker State, Tx, Ty, Tz; three tools side by side, two markers each; frames 2 and 3 of the
    second tool are Missing / Too Few Markers with the sentinel in every numeric cell.
    Returns {tool cell: [(time, ok, (tx, ty, tz mm, q0, qx, qy, qz, error))]} as written."""
    tools = ["Port 0x01: 8700339 s/n:3A1B", "Port 0x02: probe s/n:77F0", "Port 0x0A: spare s/n:1"]
    group = ["Frame", "Time [sec]", "Face", "State", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz"]
    group += ["Error", "Markers"] + ["State", "Tx", "Ty", "Tz"] * 2
    header = ["Tools"] + [c for tool in tools for c in [tool, *group]]
    truth: dict[str, list] = {t: [] for t in tools}
    lines = [",".join(header)]
    for frame in range(1, 6):
        row = [str(len(tools))]
        for k, tool in enumerate(tools):
            t = 10.0 + frame * 0.025
            bad = k == 1 and frame in (2, 3)
            state = ("Missing" if frame == 2 else "Too Few Markers") if bad else "OK"
            pose = (100.0 + frame, -50.5 * (k + 1), 250.25, 0.5, 0.5, -0.5, 0.5, 0.13 + k / 100)
            nums = [SENTINEL_TEXT] * 8 if bad else [repr(v) for v in (*pose[3:7], *pose[:3])]
            if not bad:
                nums.append(repr(pose[7]))
            markers = ["OK", "1.5", "2.5", "3.5", "OK", SENTINEL_TEXT, "0", "0"]
            row += [tool, str(frame), repr(t), "0", state, *nums, "2", *markers]
            truth[tool].append((t, not bad, pose))
        lines.append(",".join(row))
    path.write_text("\n".join(lines) + "\n")
    return truth


def test_ndi_track_layout_every_tool_and_the_sentinel(tmp_path):
    from pipeline.importers.ndi_csv import read_ndi_csv

    src = tmp_path / "track.csv"
    truth = _ndi_track_csv(src)
    cfg = {**maps_by_format([])["ndi-csv"], "tools": {"8700339": "SC", "2": "UA"}}
    part = read_ndi_csv(src, cfg, ("SC", "UA", "AM"))
    by = {t.topic: t for t in part.topics}
    assert set(by) == {"/aurora/SC", "/aurora/UA"}
    for topic, tool in (("/aurora/SC", 0), ("/aurora/UA", 1)):
        rows = truth[list(truth)[tool]]
        got = by[topic]
        assert got.time_s.tolist() == [r[0] for r in rows]
        assert got.valid.tolist() == [r[1] for r in rows]
        for i, (_, ok, pose) in enumerate(rows):
            if ok:
                want = [pose[0] / 1e3, pose[1] / 1e3, pose[2] / 1e3, *pose[3:]]
                np.testing.assert_allclose(got.data[i], want, rtol=1e-15)
            else:  # the sentinel is never a position
                assert np.isnan(got.data[i, :7]).all()
    assert np.nanmax(np.abs(by["/aurora/UA"].data)) < 1.0
    assert part.unmapped == ["tool 'Port 0x0A: spare s/n:1': not in [ndi-csv.tools]"]
    assert part.devices["aurora"]["tools"] == {
        "Port 0x01: 8700339 s/n:3A1B": "SC",
        "Port 0x02: probe s/n:77F0": "UA",
    }


def test_ndi_sentinel_in_an_ok_row_is_missing(tmp_path):
    """ToolBox layout, state OK but a sentinel in one position cell: missing, not -3.7e25 m."""
    from pipeline.importers.ndi_csv import read_ndi_csv

    src = tmp_path / "tools.csv"
    src.write_text(
        "Port,Frame,Timestamp,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error\n"
        "1,1,0.0,OK,1,0,0,0,10,20,30,0.1\n"
        f"1,2,0.025,OK,1,0,0,0,{SENTINEL_TEXT},20,30,0.1\n"
    )
    (sc,) = read_ndi_csv(src, maps_by_format([])["ndi-csv"], ("SC",)).topics
    assert sc.valid.tolist() == [True, False] and np.isnan(sc.data[1, 0])


def test_ndi_describe_lists_every_tool(tmp_path):
    from pipeline.importers.ndi_csv import describe

    src = tmp_path / "track.csv"
    truth = _ndi_track_csv(src)
    streams = describe(src)
    assert [s.name for s in streams] == list(truth)
    assert [s.n_samples for s in streams] == [5, 5, 5]
    assert streams[1].notes == ("2 of 5 frames missing (state or sentinel)",)
    assert [c.label for c in streams[0].channels][:3] == ["x", "y", "z"]
    assert streams[0].channels[0].unit == "mm" and streams[0].rate_hz == 40.0


def test_ndi_csv_after_a_preamble_is_detected_and_read(tmp_path):
    from pipeline.importers.common import detect_format
    from pipeline.importers.ndi_csv import read_ndi_csv

    src = tmp_path / "tools.csv"
    src.write_text(
        "NDI ToolBox export\nDate:,2021-02-02\n\n"
        "Port,Frame,Timestamp,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error\n"
        "1,1,0.0,OK,1,0,0,0,10,20,30,0.1\n1,2,0.025,OK,1,0,0,0,11,21,31,0.1\n"
    )
    assert detect_format(src) == "ndi-csv"
    cfg = maps_by_format([])["ndi-csv"]
    (sc,) = read_ndi_csv(src, cfg, ("SC",)).topics
    assert sc.data[:, 0].tolist() == [0.01, 0.011] and sc.time_s.tolist() == [0.0, 0.025]
    assert read_ndi_csv(src, {**cfg, "header_row": 4}, ("SC",)).topics[0].data.shape == (2, 8)
    with pytest.raises(SourceError, match="no 'Port' column"):
        read_ndi_csv(src, {**cfg, "header_row": 2}, ("SC",))


def test_csv_header_row_past_a_preamble(tmp_path):
    from pipeline.importers.csv_table import read_csv

    src = tmp_path / "log.csv"
    src.write_text("device,robot\nrate,100\ntime_s,trigger_level\n0.5,1\n0.7,0\n")
    cfg = maps_by_format([])["csv"]
    (trig,) = read_csv(src, cfg).topics
    assert trig.topic == "/robot/trigger" and trig.time_s.tolist() == [0.5, 0.7]
    assert trig.data[:, 0].tolist() == [1.0, 0.0]
    with pytest.raises(SourceError, match="line 3: 'trigger_level' is not a number"):
        read_csv(src, {**cfg, "header_row": 1, "topics": [_first_column_topic("robot")]})


def _first_column_topic(column: str) -> dict:
    return dict(
        topic="/x/emg", kind="emg", rate_hz=100.0, start_s=0.0, columns={"a": column}, units=["V"]
    )


def test_csv_emg_units_row_scales_to_volts_or_refuses(tmp_path):
    from pipeline.importers.csv_table import read_csv

    src = tmp_path / "vicon.csv"
    src.write_text("Devices\n2000\nFrame,EMG1,EMG2\n,mV,V\n1,2.5,0.5\n2,-1.5,0.25\n")
    spec = dict(topic="/emg/raw", kind="emg", rate_hz=2000.0, start_s=0.0)
    spec["columns"] = {"TD": "EMG1", "MD": "EMG2"}
    cfg = {**maps_by_format([])["csv"], "topics": [spec], "units_row": 4}
    (emg,) = read_csv(src, cfg).topics
    assert emg.units == ("V", "V")
    assert emg.data.tolist() == [[2.5e-3, 0.5], [-1.5e-3, 0.25]]
    src.write_text("Frame,EMG1,EMG2\n,counts,V\n1,2,0.5\n")
    with pytest.raises(SourceError, match="EMG channel TD: unit 'counts'"):
        read_csv(src, {**cfg, "units_row": 2})
    with pytest.raises(SourceError, match="EMG channel TD: unit 'not given'"):
        read_csv(src, {**cfg, "units_row": 2, "topics": [{**spec, "columns": {"TD": "Frame"}}]})


def test_xdf_describe_lists_streams_channels_units_and_rates(tmp_path):
    from pipeline.importers.xdf import describe

    src = tmp_path / "s.xdf"
    stamps = T[0] + np.arange(T.size) / 98.0
    marker = dict(
        name="M",
        type="Markers",
        channels=("a", "b"),
        rate=0.0,
        format="string",
        time_s=T[:2],
        data=[["x", "y"], ["z", "w"]],
    )
    write_xdf(src, [{**_emg("double64", units=("mV", "µV")), "time_s": stamps}, marker])
    emg, markers = describe(src)
    assert (emg.name, emg.kind, emg.rate_hz, emg.n_samples) == ("E", "EMG", 100.0, 50)
    assert [(c.label, c.unit) for c in emg.channels] == [("TD", "mV"), ("MD", "µV")]
    assert emg.notes == ("channel format double64", f"measured rate {98.0:.6g} Hz")
    assert (markers.kind, markers.rate_hz, markers.n_samples) == ("markers", None, 2)
    assert [c.label for c in markers.channels] == ["a", "b"]


def test_csv_describe_finds_the_header_past_a_preamble(tmp_path):
    from pipeline.importers.csv_table import describe

    src = tmp_path / "log.csv"
    src.write_text("Test Date:\nday, month\n2, 2\n\nSample:,Xa,Ya\n1,0,0\n2,1.5,2\n3,0,0\n")
    (stream,) = describe(src)
    assert [c.label for c in stream.channels] == ["Sample:", "Xa", "Ya"]
    assert (stream.kind, stream.rate_hz, stream.n_samples) == ("columns", None, 3)
    assert stream.notes == ("header on line 5",)
    plain = tmp_path / "plain.csv"
    plain.write_text("time_s,theta1\n0,1\n0.01,2\n0.02,3\n")
    (stream,) = describe(plain)
    assert [c.label for c in stream.channels] == ["time_s", "theta1"] and stream.notes == ()


def test_float64_blocks_decode_the_same_by_the_message_class(tmp_path):
    """The vectorised reader and the compiled protobuf class agree on samples_f64 blocks."""
    from pipeline.recording import blocks
    from pipeline.recording.mcapscan import read_bytes, scan_file
    from pipeline.recording.schema import EMG_FLOAT64

    d = np.column_stack([1 + 1e-12 * np.arange(300), np.arange(300) + 2**24 + 1.0])
    path = tmp_path / "f64.mcap"
    with RecordingWriter(path, trial=_trial(), devices=_devices()) as w:
        w.add_stream(
            "/emg/raw",
            kind="emg",
            channels=("TD", "MD"),
            units=("V", "V"),
            nominal_rate_hz=100,
            sample_format="float64",
        )
        w.write_stream("/emg/raw", np.arange(300) / 100, d)
    np.testing.assert_array_equal(load_recording(path).stream("/emg/raw").data, d)
    scan = scan_file(path, read_bytes(path))
    (ch,) = scan.channels.values()
    assert ch.metadata["sample_format"] == "float64"
    starts, stops = scan.messages[ch.id]
    groups = [
        blocks._decode_one(bytes(scan.data[a:b]), EMG_FLOAT64, 2)
        for a, b in zip(starts, stops, strict=True)
    ]
    np.testing.assert_array_equal(np.concatenate([g.data[0] for g in groups]), d)


def test_ndi_track_row_with_fewer_tools_is_read_by_its_port_cells(tmp_path):
    """Tools = 1 in a row: the second tool's group starts where the first one's did, and tool 1
    has one marker, tool 2 two, so the row is not the header's layout cut short. Each group is
    read where its port cell is, under that tool."""
    from pipeline.importers.ndi_csv import read_ndi_csv

    one = ["Frame", "Time [sec]", "Face", "State", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz"]
    one += ["Error", "Markers"]
    a, b = "Port 0x01: a s/n:1", "Port 0x02: b s/n:2"
    header = [
        "Tools",
        a,
        *one,
        "State",
        "Tx",
        "Ty",
        "Tz",
        b,
        *one,
        *["State", "Tx", "Ty", "Tz"] * 2,
    ]

    def group(tool, frame, x, markers):
        pose = ["1", "0", "0", "0", x, "0", "0", "0.1"]
        return [tool, str(frame), f"{frame / 40}", "0", "OK", *pose, str(markers)]

    rows = [
        ["2", *group(a, 1, "10", 1), "OK", "1", "1", "1"]
        + [*group(b, 1, "20", 2), *["OK", "1", "1", "1"] * 2],
        ["1", *group(b, 2, "21", 2), *["OK", "1", "1", "1"] * 2],
    ]
    assert len(rows[0]) == len(header)
    src = tmp_path / "track.csv"
    src.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    cfg = {**maps_by_format([])["ndi-csv"], "tools": {"a": "SC", "b": "UA"}}
    by = {t.topic: t for t in read_ndi_csv(src, cfg, ("SC", "UA")).topics}
    assert by["/aurora/SC"].data[:, 0].tolist() == [0.01]
    assert by["/aurora/UA"].data[:, 0].tolist() == [0.02, 0.021]
    assert by["/aurora/UA"].time_s.tolist() == [1 / 40, 2 / 40]
