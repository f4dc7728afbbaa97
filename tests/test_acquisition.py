"""Acquisition core: block cutting, the recorder, sim and replay devices, crash and Ctrl-C.

The reference for simulated trials is the generator itself (``pipeline.kinds.shoulder.synth.trials``): a trial
recorded from ``--devices sim`` must hold exactly its arrays. The reference for replay is the
original file as ``load_recording`` reads it.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.acquisition.cutter import BlockCutter
from pipeline.acquisition.device import (
    Block,
    Device,
    DeviceConnectionError,
    DeviceInfo,
    StreamInfo,
)
from pipeline.acquisition.recorder import Recorder
from pipeline.cli import main
from pipeline.config.layout import TrialId
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.sim import expected_streams
from pipeline.recording import load_recording
from pipeline.recording import sample as rec_sample

REPO = Path(__file__).resolve().parents[1]
PROTOCOL = load_protocol("nesm-gamma")
TRIAL_META = {
    "subject": "sub-09",
    "condition": "",
    "task": "calib",
    "run": "1",
    "protocol": "nesm-gamma",
    "protocol_version": "1.0.0",
}


def _same_stream(got, want_time, want_data, want_valid):
    assert got.time_s.tobytes() == np.asarray(want_time, np.float64).tobytes()
    assert got.data.shape == np.asarray(want_data).shape
    assert got.data.tobytes() == np.asarray(want_data, got.data.dtype).tobytes()
    assert np.array_equal(got.valid, want_valid)


# -- block cutter ----------------------------------------------------------------------------


def test_cutter_fills_missing_counters_and_skips_lost_blocks():
    c = BlockCutter("/x", 1, rate_hz=10.0, block_samples=3)
    t = np.array([0, 1, 2, 4, 5, 5, 12]) / 10.0
    vals = np.array([[0.0], [1], [2], [4], [5], [55], [12]])
    blocks = c.add([0, 1, 2, 4, 5, 5, 12], t, vals, host_time_s=1.0)
    # counters 0-2 -> block 0 (complete); 3-5 -> block 1 (3 missing, 5 repeated);
    # block 2 (6-8) and 3 (9-11) never arrive; 12 opens block 4.
    assert [b.sequence for b in blocks] == [0, 1]
    assert blocks[0].valid is None and blocks[0].data[:, 0].tolist() == [0, 1, 2]
    b1 = blocks[1]
    assert b1.valid.tolist() == [False, True, True]
    assert np.isnan(b1.data[0, 0]) and b1.data[1:, 0].tolist() == [4, 5]
    assert b1.time_s[0] == 0.0 + 3 * 0.1  # nominal time of the missing counter
    assert c.duplicates == 1
    tail = c.flush(2.0)
    assert len(tail) == 1 and tail[0].sequence == 4 and tail[0].data[:, 0].tolist() == [12]


# -- recorder with a scripted device ---------------------------------------------------------


class ScriptedPose(Device):
    """Releases prepared pose blocks one per read (sequence numbers as given)."""

    name = "aurora"

    def __init__(self, blocks):
        super().__init__()
        self._todo = list(blocks)

    def _open(self):
        s = StreamInfo(
            "/aurora/CAL",
            "pose",
            ("x", "y", "z", "qw", "qx", "qy", "qz", "error"),
            ("m", "m", "m", "1", "1", "1", "1", "mm"),
            40.0,
        )
        return DeviceInfo("aurora", "scripted", "S-1", 40.0, (s,))

    def read(self, timeout_s):
        if not self._todo:
            return []
        t, seq = self._todo.pop(0)
        data = np.tile(np.array([0.1, 0.2, 0.3, 1, 0, 0, 0, 0.5]), (len(t), 1))
        return [Block("/aurora/CAL", np.asarray(t), data, None, time.monotonic(), seq)]

    @property
    def finished(self):
        return not self._todo


def test_recorder_keeps_device_sequence_numbers_as_gaps(tmp_path):
    blocks = [(np.arange(4) / 40, 0), (4 + np.arange(4) / 40, 1), (12 + np.arange(4) / 40, 3)]
    path = tmp_path / "t.mcap"
    res = Recorder(path, [ScriptedPose(blocks)], trial=TRIAL_META).run(handle_sigint=False)
    assert res.finished and not res.interrupted
    assert res.devices[0].dropped == 1 and res.devices[0].samples == 12
    rec = load_recording(path)
    st = rec.stream("/aurora/CAL")
    assert st.n_samples == 12 and len(st.gaps) == 1
    assert st.gaps[0].after_sequence == 1 and st.gaps[0].missing_blocks == 1
    assert rec.devices["aurora"]["serial"] == "S-1"
    assert rec.trial["task"] == "calib"


def test_recorder_refuses_to_replace_a_recording(tmp_path):
    path = tmp_path / "t.mcap"
    path.write_bytes(b"x")
    with pytest.raises(Exception, match="never replaced"):
        Recorder(path, [ScriptedPose([])], trial=TRIAL_META).run(handle_sigint=False)
    assert path.read_bytes() == b"x"


# -- sim: the generator's streams, live ------------------------------------------------------


@pytest.mark.slow
def test_record_sim_gives_the_generator_streams(tmp_path, capsys):
    trial = TrialId("sub-02", "abd-frontal", "locked")
    args = ["record", "--protocol", "nesm-gamma", "--subject", "sub-02", "--condition", "locked"]
    args += ["--task", "abd-frontal", "--devices", "sim", "--speed", "40", "--out", str(tmp_path)]
    assert main(args) == 0
    err = capsys.readouterr().err
    assert "0 dropped block(s)" in err
    rec = load_recording(trial.path(tmp_path))
    assert not rec.recovered and not rec.problems
    want = expected_streams(PROTOCOL, trial, seed=1)
    sensors = [f"/aurora/{s}" for s in PROTOCOL.devices.aurora.sensors]
    topics = {"/robot/joints", "/robot/trigger", "/emg/raw", "/emg/digital", *sensors}
    assert set(rec.streams) == set(want) == topics
    for topic, w in want.items():
        _same_stream(rec.stream(topic), w["time_s"], w["data"], w["valid"])
    d = PROTOCOL.devices
    assert rec.stream("/robot/joints").nominal_rate_hz == d.robot.rate_hz
    assert rec.stream("/aurora/UA").nominal_rate_hz == d.aurora.rate_hz
    assert rec.stream("/emg/raw").nominal_rate_hz == d.emg.rate_hz
    assert rec.stream("/emg/raw").channels == d.emg.muscles
    meta = rec.trial
    assert (meta["subject"], meta["condition"], meta["task"]) == ("sub-02", "locked", "abd-frontal")
    assert (meta["protocol"], meta["protocol_version"]) == (PROTOCOL.name, PROTOCOL.version)
    assert meta["synthetic"] == "true"
    assert set(rec.devices) == {"robot", "aurora", "emg"}
    assert rec.devices["emg"]["channels"] == list(d.emg.muscles)
    assert (tmp_path / "study.toml").read_text().count('"sub-02"') == 1


@pytest.mark.slow
def test_record_sim_calib_and_mvc_trials(tmp_path):
    for task in ("calib", "mvc-TD"):
        args = ["record", "--protocol", "nesm-gamma", "--subject", "sub-01", "--task", task]
        args += ["--devices", "sim", "--speed", "60", "--out", str(tmp_path), "--quiet"]
        assert main(args) == 0
        trial = TrialId("sub-01", task)
        rec = load_recording(trial.path(tmp_path))
        want = expected_streams(PROTOCOL, trial, seed=1)
        assert set(rec.streams) == set(want)
        for topic, w in want.items():
            _same_stream(rec.stream(topic), w["time_s"], w["data"], w["valid"])
    assert 'subjects = ["sub-01"]' in (tmp_path / "study.toml").read_text()


def test_sim_rejects_a_condition_on_a_calib_trial(tmp_path, capsys):
    args = ["record", "--protocol", "nesm-gamma", "--subject", "sub-01", "--task", "calib"]
    args += ["--condition", "locked", "--devices", "sim", "--out", str(tmp_path)]
    assert main(args) == 2
    assert "belongs to no condition" in capsys.readouterr().err


# -- replay: re-recording is bit-exact ---------------------------------------------------------


def _write_sample(path: Path, duration_s: float, drop_emg=()) -> None:
    """The recording package's example trial, with host receive times 0.1 s after each sample
    (its device clocks start far apart; the log times must not)."""
    from pipeline.recording.writer import RecordingWriter

    arrays = rec_sample.streams(duration_s=duration_s, seed=3)
    with RecordingWriter(path, trial=rec_sample.TRIAL, devices=rec_sample.devices()) as w:
        for topic, st in arrays.items():
            w.add_stream(
                topic,
                kind=st["kind"],
                channels=st.get("channels"),
                units=st.get("units"),
                nominal_rate_hz=st.get("nominal_rate_hz"),
            )
        w.write_streams(
            {
                topic: {
                    "time_s": st["time_s"],
                    "data": st["data"],
                    "valid": st.get("valid"),
                    "host_time_s": st["time_s"] - st["time_s"][0] + 0.1,
                    "drop_blocks": drop_emg if topic == "/emg/raw" else (),
                }
                for topic, st in arrays.items()
            }
        )


@pytest.mark.slow
def test_rerecording_a_replay_gives_the_same_samples_and_times(tmp_path):
    src = tmp_path / "orig.mcap"
    _write_sample(src, 4.0, drop_emg=[5, 6])  # a gap the replay must reproduce
    out = tmp_path / "study"
    args = ["record", "--protocol", "nesm-gamma", "--subject", "sub-01", "--condition", "unlocked"]
    args += ["--task", "abd-frontal", "--devices", f"replay:{src}", "--speed", "50"]
    args += ["--out", str(out), "--quiet"]
    assert main(args) == 1  # the original's dropped blocks are reported again
    a = load_recording(src)
    b = load_recording(TrialId("sub-01", "abd-frontal", "unlocked").path(out))
    assert set(a.streams) == set(b.streams)
    for topic, sa in a.streams.items():
        sb = b.stream(topic)
        _same_stream(sb, sa.time_s, sa.data, sa.valid)
        assert sb.gaps == sa.gaps and sb.n_messages == sa.n_messages
        assert sb.channels == sa.channels and sb.nominal_rate_hz == sa.nominal_rate_hz
    assert len(b.stream("/emg/raw").gaps) == 1
    assert b.devices["emg"]["serial"] == a.devices["emg"]["serial"]


@pytest.mark.slow
def test_replay_command_prints_progress(tmp_path):
    src = tmp_path / "orig.mcap"
    _write_sample(src, 2.0)
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "replay", str(src), "--speed", "20"],
        capture_output=True,
        text=True,
        cwd=REPO,
        timeout=60,
    )
    assert proc.returncode == 0, proc.stderr
    done = [ln for ln in proc.stderr.splitlines() if ln.startswith("replay: done")]
    assert done and "/emg/raw 2000/2000 (100 %)" in done[0]


@pytest.mark.slow
def test_replay_to_a_foxglove_server(tmp_path):
    pytest.importorskip("foxglove", reason="foxglove-sdk not installed")
    src = tmp_path / "orig.mcap"
    _write_sample(src, 1.0)
    args = ["replay", str(src), "--speed", "20", "--foxglove", "--port", "0", "--quiet"]
    assert main(args) == 0


# -- crash and Ctrl-C ------------------------------------------------------------------------


def _start_recorder(out: Path, speed: str) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "pipeline.cli", "record", "--protocol", "nesm-gamma"]
    cmd += ["--subject", "sub-01", "--condition", "baseline", "--task", "flex-sagittal"]
    cmd += ["--devices", "sim", "--speed", speed, "--out", str(out)]
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    return subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, cwd=REPO, env=env)


def _wait_for_samples(proc: subprocess.Popen, device: str, at_least: int) -> int:
    pattern = re.compile(rf"\b{device} [0-9.]+ Hz (\d+) samples")
    for line in proc.stderr:
        m = pattern.search(line)
        if m and int(m[1]) >= at_least:
            return int(m[1])
    raise AssertionError(f"recorder ended before {at_least} {device} samples")


@pytest.mark.slow
def test_sigkill_loses_at_most_about_one_second(tmp_path):
    proc = _start_recorder(tmp_path, "5")
    try:
        seen = _wait_for_samples(proc, "emg", 12000)  # >= 12 s of EMG received
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    path = TrialId("sub-01", "flex-sagittal", "baseline").path(tmp_path)
    rec = load_recording(path)
    assert rec.recovered
    emg = rec.stream("/emg/raw")
    rate = PROTOCOL.devices.emg.rate_hz
    # Lost: the last flush interval (1 s of trial time) plus what arrived between the status
    # line and the kill (speed 5: a few hundred ms of trial time at most).
    assert emg.n_samples >= seen - 1.5 * rate
    want = expected_streams(PROTOCOL, TrialId("sub-01", "flex-sagittal", "baseline"), seed=1)
    n = emg.n_samples
    assert emg.data.tobytes() == want["/emg/raw"]["data"][:n].astype(np.float32).tobytes()
    assert rec.stream("/aurora/UA").n_samples >= (seen / rate - 1.5) * 40


@pytest.mark.slow
def test_ctrl_c_finishes_the_file(tmp_path):
    proc = _start_recorder(tmp_path, "5")
    try:
        _wait_for_samples(proc, "emg", 6000)
        proc.send_signal(signal.SIGINT)
        rest = proc.stderr.read()
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "record: stopped" in rest
    rec = load_recording(TrialId("sub-01", "flex-sagittal", "baseline").path(tmp_path))
    assert not rec.recovered and not rec.problems
    assert rec.stream("/emg/raw").n_samples >= 6000


# -- errors ----------------------------------------------------------------------------------


def test_device_errors_name_the_device_and_what_to_check(tmp_path, capsys):
    err = DeviceConnectionError("aurora", "cannot open /dev/ttyUSB0", ("port", "cable"))
    assert str(err) == "device 'aurora': cannot open /dev/ttyUSB0 (check: port, cable)"
    args = ["record", "--protocol", "nesm-gamma", "--subject", "sub-01", "--task", "calib"]
    assert main(args + ["--devices", "udp:notaport", "--out", str(tmp_path)]) == 2
    assert "the port must be a number" in capsys.readouterr().err
    assert main(args + ["--devices", "sim", "udp:0", "--speed", "5", "--out", str(tmp_path)]) == 2
    assert "--speed applies to sim/replay devices only" in capsys.readouterr().err
