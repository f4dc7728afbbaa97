"""Live view: the derived channels over Foxglove's WebSocket protocol during
``exocompat replay --foxglove``, and the live sync estimates against the analysis' own."""

from __future__ import annotations

import asyncio
import json
import re
import shutil
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from pipeline.kinds.shoulder.view import channels as ch
from tests.test_view import TRIAL, generate_subject

pytest.importorskip("foxglove")
websockets = pytest.importorskip("websockets")

CROP_S = 10.0  # past the tracker's sync reach (the event window ends at 6.5 s) and one trigger edge
SPEED = 2.0
CLIENT_TIMEOUT_S = 30.0


@pytest.fixture(scope="module")
def short_study(tmp_path_factory) -> Path:
    return generate_subject(tmp_path_factory.mktemp("live") / "study", ("unlocked",), CROP_S)


async def _listen(port: int, stats: dict) -> None:
    """Subscribe to every advertised channel; count messages and their log times per topic
    until the server closes the connection (the replay ended) or the timeout.

    Channels are subscribed once no new one has been advertised for a moment: a channel
    subscribed in the instant it is advertised can be refused as unknown (seen with
    foxglove-sdk 0.30 when the client connects before the channels exist)."""
    uri = f"ws://127.0.0.1:{port}"
    async with websockets.connect(
        uri, subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"]
    ) as ws:
        subs: dict[int, str] = {}
        pending: dict[int, str] = {}
        deadline = time.monotonic() + CLIENT_TIMEOUT_S
        while time.monotonic() < deadline:
            try:
                msg = await asyncio.wait_for(ws.recv(), timeout=0.2)
            except TimeoutError:
                if pending:
                    new = []
                    for cid, topic in pending.items():
                        sid = len(subs) + 1
                        subs[sid] = topic
                        new.append({"id": sid, "channelId": cid})
                    pending.clear()
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": new}))
                continue
            except websockets.ConnectionClosed:
                return
            if isinstance(msg, str):
                m = json.loads(msg)
                if m.get("op") == "status":
                    stats.setdefault("status", []).append(m.get("message"))
                if m.get("op") == "advertise":
                    for c in m["channels"]:
                        if c["topic"] not in subs.values():
                            pending[c["id"]] = c["topic"]
                            stats.setdefault("schemas", {})[c["topic"]] = c.get("schemaName")
            elif msg[0] == 0x01:  # MessageData: opcode, subscription id, log time (ns), payload
                _, sid, log_ns = struct.unpack_from("<BIQ", msg)
                stats.setdefault(subs[sid], []).append(log_ns)


def _port(proc: subprocess.Popen, lines: list[str]) -> int:
    for line in proc.stderr:
        lines.append(line)
        m = re.search(r"Foxglove server on ws://127\.0\.0\.1:(\d+)", line)
        if m:
            return int(m.group(1))
    raise AssertionError("replay printed no server address: " + "".join(lines))


def _command(which: str, study: Path, tmp_path: Path) -> list[str]:
    """``replay`` of the short trial, or ``record`` of it (replayed as devices) into a study
    holding copies of the subject's calib, cor and mvc trials."""
    path = TRIAL.path(study)
    live = ["--foxglove", "--host", "127.0.0.1", "--port", "0", "--speed", str(SPEED), "--quiet"]
    if which == "replay":
        return [sys.executable, "-m", "pipeline.cli", "replay", str(path), *live]
    out = tmp_path / "recorded"
    (out / TRIAL.subject).mkdir(parents=True)
    for f in (study / TRIAL.subject).glob("*_task-*.mcap"):
        if "_cond-" not in f.name:
            shutil.copy(f, out / TRIAL.subject / f.name)
    shutil.copy(study / "study.toml", out / "study.toml")
    return [sys.executable, "-m", "pipeline.cli", "record", "--protocol", "nesm-gamma",
            "--subject", TRIAL.subject, "--condition", TRIAL.condition, "--task", TRIAL.task,
            "--devices", f"replay:{path}", "--out", str(out), *live]  # fmt: skip


@pytest.mark.slow  # real time: a few seconds of playback each
@pytest.mark.parametrize("which", ["replay", "record"])
def test_live_frames_and_plots_at_the_trial_rates(which, short_study, tmp_path):
    cmd = _command(which, short_study, tmp_path)
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    try:
        port = _port(proc, lines)
        rest = threading.Thread(target=lambda: lines.extend(proc.stderr), daemon=True)
        rest.start()
        stats: dict = {}
        asyncio.run(_listen(port, stats))
        assert proc.wait(timeout=CLIENT_TIMEOUT_S) == 0, "".join(lines)
    finally:
        if proc.poll() is None:
            proc.kill()
    schemas = stats.pop("schemas")
    assert "status" not in stats, stats["status"]
    assert schemas[ch.TOPIC_TF_ROBOT] == schemas[ch.TOPIC_TF_TRACKER] == "foxglove.FrameTransforms"
    # log times run on the trial's time scale: sample times step at the devices' rates (robot
    # 100 Hz, tracker 40 Hz with one message per sensor, EMG envelope shown at 100 Hz). The
    # tracker moves from the wall clock to the sync estimate once (a step in its times), so the
    # rate is the median step between sample times.
    expected = {
        ch.TOPIC_TF_ROBOT: (100.0, 1),
        ch.TOPIC_THETA: (100.0, 1),
        ch.TOPIC_TF_TRACKER: (40.0, 3),
        ch.TOPIC_DELTA_GH: (40.0, 1),
        ch.TOPIC_COR_ERROR: (40.0, 1),
        ch.TOPIC_EMG: (100.0, 1),
    }
    for topic, (rate, per_time) in expected.items():
        t, n = np.unique(np.array(stats[topic], dtype=np.int64), return_counts=True)
        span_s = (t[-1] - t[0]) / 1e9  # the client joins once the replay has started
        assert span_s > 0.3 * CROP_S, (topic, span_s)
        # a loaded machine's client may read too slowly and the server drop some messages
        # (its backlog is bounded), so only a share is required; the step between sample
        # times is the rate itself
        assert len(t) > 0.25 * rate * span_s, (topic, len(t), span_s, "".join(lines))
        assert np.median(n) == per_time, topic
        assert 1e9 / np.median(np.diff(t)) == pytest.approx(rate, rel=0.01), topic
    if which == "replay":
        assert "/robot/joints" in stats  # the recording's own blocks are still published


def test_live_sync_estimates_equal_the_analysis(short_study):
    """Fed the first seconds of a trial, the live estimates are the analysis' sync rows."""
    import foxglove

    from pipeline.acquisition.device import Block
    from pipeline.kinds.shoulder.one_trial import analyse_trial
    from pipeline.kinds.shoulder.replay import read_file_blocks
    from pipeline.kinds.shoulder.view.live import live_view

    full = generate_subject(short_study.parent / "full", ("unlocked",))
    path = TRIAL.path(full)
    ft = read_file_blocks(path)
    view = live_view(ft, {t: s.channels for t, s in ft.streams.items()}, foxglove.Context())
    start = min(ft.blocks[t][0].release_s for t in ft.streams)
    blocks = sorted(
        ((b.release_s, t, b) for t in ft.streams for b in ft.blocks[t]
         if b.release_s < start + 12.0),
        key=lambda x: x[0],
    )  # fmt: skip
    for release_s, topic, b in blocks:
        if topic != "/emg/raw":
            view.feed(Block(topic, b.time_s, b.data, b.valid, release_s, b.sequence), release_s)
    sub = full / "sub-01"
    calib = analyse_trial(sub / "sub-01_task-calib.mcap", "nesm-gamma")
    gh = analyse_trial(sub / "sub-01_task-cor.mcap", "nesm-gamma")
    rows = analyse_trial(path, "nesm-gamma", calibration=calib, gh=gh, emg=False).tables["sync.csv"]
    offsets = dict(zip(rows["target"], rows["offset_s"], strict=True))
    assert view.syncs["aurora"].offset_s == pytest.approx(offsets["aurora"], abs=1e-9)
    # one trigger edge so far: the offset, without the drift the whole trial's two edges give
    assert view.syncs["emg"].offset_s == pytest.approx(offsets["emg"], abs=1e-3)
