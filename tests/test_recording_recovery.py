"""A recorder killed with SIGKILL mid-recording: every chunk it flushed is recovered."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from pipeline.recording.reader import load_recording

# The child records EMG blocks whose values are a function of the sample index, flushes a chunk
# every 4 blocks and reports how many samples it has flushed; it never finishes on its own.
CHILD = textwrap.dedent(
    """
    import sys, time
    import numpy as np
    from pipeline.recording import sample
    from pipeline.recording.writer import RecordingWriter

    def block(i0, k):
        idx = np.arange(i0, i0 + k)
        return (np.sin(idx[:, None] * 0.01 + np.arange(2)) * 1e-3).astype(np.float32)

    w = RecordingWriter(sys.argv[1], trial=sample.TRIAL, devices=sample.devices())
    w.add_stream("/emg/raw", kind="emg", channels=("TD", "MD"), units=("V", "V"),
                 nominal_rate_hz=1000.0)
    w.add_stream("/robot/trigger", kind="trigger")
    i0, k = 0, 50
    while True:
        for _ in range(4):
            t = 3.0 + np.arange(i0, i0 + k) / 1000.0
            w.write_block("/emg/raw", time_s=t, data=block(i0, k), log_time_ns=(i0 + k) * 10**6)
            i0 += k
        w.write_block("/robot/trigger", time_s=[t[0]], data=[[i0 // 200 % 2]],
                      log_time_ns=i0 * 10**6)
        w.flush()
        print(i0, flush=True)
        time.sleep(0.005)
    """
)


@pytest.mark.skipif(not hasattr(signal, "SIGKILL"), reason="needs POSIX signals")
def test_sigkilled_writer_is_recovered_to_the_last_flush(tmp_path):
    path = tmp_path / "sub-01_task-cor.mcap"
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(path)],
        stdout=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        flushed = [int(proc.stdout.readline()) for _ in range(6)]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL
    assert flushed == [200, 400, 600, 800, 1000, 1200]

    rec = load_recording(path)
    assert rec.recovered
    assert any("not finished" in p for p in rec.problems)
    emg = rec.stream("/emg/raw")
    n = emg.n_samples
    # Everything flushed before the last report, perhaps a few chunks more; whole blocks only.
    assert n >= flushed[-1] and n % 50 == 0
    idx = np.arange(n)
    expected = (np.sin(idx[:, None] * 0.01 + np.arange(2)) * 1e-3).astype(np.float32)
    assert emg.data.tobytes() == expected.tobytes()
    assert np.array_equal(emg.time_s, 3.0 + idx / 1000.0)
    assert emg.gaps == ()
    trig = rec.stream("/robot/trigger")
    assert trig.n_samples == n // 200
    assert rec.recovered_messages == emg.n_messages + trig.n_messages == n // 50 + n // 200
    assert rec.trial["subject"] == "sub-01"  # "01" as written, in the file-name form
