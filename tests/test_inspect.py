"""`exocompat inspect`: what it prints and how it exits."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from pipeline.cli import main
from pipeline.recording import sample


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    path = tmp_path_factory.mktemp("inspect") / "sub-01_cond-unlocked_task-abd-frontal.mcap"
    sample.write(path, sample.streams(duration_s=2.0, seed=7), block_s=0.05)
    return path


def test_json_summary(recording, capsys):
    assert main(["inspect", str(recording), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["recovered"] is False and out["problems"] == []
    assert out["metadata"]["trial"]["task"] == "abd-frontal"
    assert out["metadata"]["devices"]["emg"]["model"] == "BTS FREEEMG"
    streams = {s["topic"]: s for s in out["streams"]}
    assert set(streams) == set(sample.streams(duration_s=0.1))
    emg = streams["/emg/raw"]
    # 2 s at 1 kHz: 2000 samples, 40 blocks of 50 ms, 1999 intervals over 1.999 s.
    assert (emg["samples"], emg["messages"]) == (2000, 40)
    assert emg["nominal_rate_hz"] == 1000.0
    assert emg["measured_rate_hz"] == pytest.approx(1000.0, rel=1e-9)
    assert emg["duration_s"] == pytest.approx(1.999)
    ua = streams["/aurora/UA"]
    assert (ua["samples"], ua["messages"]) == (80, 40)
    assert streams["/robot/trigger"]["measured_rate_hz"] is None
    assert streams["/robot/trigger"]["samples"] == 3


def test_text_summary(recording, capsys):
    assert main(["inspect", str(recording)]) == 0
    out = capsys.readouterr().out
    assert "/emg/raw" in out and "no problems found" in out and "RECOVERED" not in out


def test_recovered_file_exits_1(recording, tmp_path, capsys):
    cut = tmp_path / "cut.mcap"
    raw = recording.read_bytes()
    cut.write_bytes(raw[: len(raw) - 200])  # footer and summary lost
    assert main(["inspect", str(cut)]) == 1
    out = capsys.readouterr().out
    assert "RECOVERED" in out and "not finished" in out


@pytest.mark.slow
def test_bad_file_in_a_subprocess_prints_no_traceback(tmp_path):
    bad = tmp_path / "noise.mcap"
    bad.write_bytes(b"\x00\x01" * 100)
    proc = subprocess.run(
        [sys.executable, "-m", "pipeline.cli", "inspect", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert "not an MCAP recording" in proc.stderr and "Traceback" not in proc.stderr


def test_usage_errors_exit_2(tmp_path, capsys):
    assert main(["inspect", str(tmp_path / "absent.mcap")]) == 2
    with pytest.raises(SystemExit) as err:
        main(["inspect"])
    assert err.value.code == 2
