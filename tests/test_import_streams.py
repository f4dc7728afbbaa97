"""XDF streams by what the file says (every string channel, channel format, units, rates), and
the topics a trial needs from its protocol's sync links (issue 28, Deliver 3 and 8)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.importers.common import SourceError, maps_by_format
from pipeline.importers.xdf import read_xdf
from pipeline.layout import TrialId, required_topics
from pipeline.protocol import load_protocol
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


@pytest.mark.parametrize(("unit", "factor"), [("V", 1.0), ("mV", 1e-3), ("µV", 1e-6), ("uV", 1e-6)])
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


def test_nan_time_stamps_are_one_line(tmp_path, capsys):
    stamps = T.copy()
    stamps[7] = np.nan
    src = tmp_path / "nan.xdf"
    write_xdf(src, [{**_emg(), "time_s": stamps}])
    xmap = tmp_path / "exact.toml"
    text = (REPO / "protocols" / "import" / "xdf-lsl.toml").read_text()
    xmap.write_text(text.replace("dejitter = true", "dejitter = false"))
    argv = ["import", str(src), "--subject", "sub-01", "--task", "mvc-TD"]
    assert main([*argv, "--out", str(tmp_path / "s"), "--map", str(xmap)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nan.xdf" in err[0] and "1 of 50 time stamps" in err[0], err


# -- required topics follow the sync links ---------------------------------------------------


def _one_clock_protocol(root: Path) -> Path:
    """nesm-gamma with every sync link common-clock (one LSL clock)."""
    text = (REPO / "protocols" / "nesm-gamma.toml").read_text()
    text = text.replace('method = "trigger"', 'method = "common-clock"')
    text = text.replace('method = "abrupt-movement"', 'method = "common-clock"')
    text = text.replace('"reference/', f'"{REPO}/protocols/reference/')
    text = text.replace('"devices/', f'"{REPO}/protocols/devices/')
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
