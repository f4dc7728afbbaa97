"""Hostile recordings: one trial file damaged or replaced, seen by inspect, validate and run.

Each mutation is applied to one task trial of the base study (sub-01, locked, abd-frontal) and
checked through three commands: ``inspect FILE``, ``validate STUDY`` and ``run STUDY`` (with the
base run's result store, so only the damaged trial is recomputed).
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from pipeline.recording.mcapscan import _REC, MAGIC, OP_CHANNEL, OP_CHUNK, OP_DATA_END, OP_SCHEMA

from .matrix import Case, World, check, params, rewrite

TRIAL = "cond-locked_task-abd-frontal"


def _records(buf: bytes) -> list[tuple[int, int, int]]:
    """Top-level records of an MCAP file: (opcode, byte offset, body length)."""
    pos, out = len(MAGIC), []
    while pos + 9 <= len(buf):
        op, length = _REC.unpack_from(buf, pos)
        out.append((op, pos, length))
        pos += 9 + length
    return out


def _first(buf: bytes, op: int, after: int = 0) -> tuple[int, int]:
    """(offset, length) of the first top-level record ``op`` at or after byte ``after``."""
    return next((p, n) for o, p, n in _records(buf) if o == op and p >= after)


def _flip(buf: bytes, at: int) -> bytes:
    return buf[:at] + bytes([buf[at] ^ 0x04]) + buf[at + 1 :]


def _bytes(fn):
    """A mutation of the trial's bytes: ``fn(buf) -> bytes``."""

    def setup(w: World) -> None:
        path = w.trial(TRIAL)
        w.replace(path, fn(path.read_bytes()))

    return setup


def _chunk_flip(buf: bytes) -> bytes:
    pos, n = [(p, n) for o, p, n in _records(buf) if o == OP_CHUNK][1]
    return _flip(buf, pos + 9 + n // 2)


def _summary_flip(op: int, field_at: int):
    def fn(buf: bytes) -> bytes:
        data_end, _ = _first(buf, OP_DATA_END)
        pos, _ = _first(buf, op, after=data_end)
        return _flip(buf, pos + 9 + field_at)

    return fn


def _huge_length(buf: bytes) -> bytes:
    pos, _ = _first(buf, OP_CHUNK)
    return buf[: pos + 1] + (2**60).to_bytes(8, "little") + buf[pos + 9 :]


def _symlink(target: str):
    def setup(w: World) -> None:
        path = w.trial(TRIAL)
        path.unlink()
        os.symlink(target, path)

    return setup


def _fifo(w: World) -> None:
    path = w.trial(TRIAL)
    path.unlink()
    os.mkfifo(path)


def _directory(w: World) -> None:
    path = w.trial(TRIAL)
    path.unlink()
    path.mkdir()


def _meta(**changes):
    def setup(w: World) -> None:
        rewrite(w.trial(TRIAL), trial=lambda m: {**m, **changes})

    return setup


def _samples(topic: str, column: int, rows: slice, value: float):
    """Set ``data[rows, column]`` of ``topic`` to ``value`` (e.g. NaN encoder samples)."""

    def edit(t, time_s, data, valid):
        if t == topic:
            data[rows, column] = value
        return time_s, data, valid

    def setup(w: World) -> None:
        rewrite(w.trial(TRIAL), streams=edit)

    return setup


def _quaternion(value: float, rows: slice = slice(1000, 1003)):
    def edit(t, time_s, data, valid):
        if t == "/aurora/UA":
            data[rows, 3:7] = value
        return time_s, data, valid

    return lambda w: rewrite(w.trial(TRIAL), streams=edit)


def _drop(topic: str):
    return lambda w: rewrite(w.trial(TRIAL), drop=(topic,))


def _time_reversed(w: World) -> None:
    def edit(t, time_s, data, valid):
        if t == "/aurora/SC":
            time_s[500:510] = time_s[500:510][::-1]
        return time_s, data, valid

    rewrite(w.trial(TRIAL), streams=edit)


def _jump(blocks: int):
    return lambda w: rewrite(w.trial(TRIAL), jump=("/aurora/UA", blocks))


def _trigger(edit_events):
    def edit(topic, time_s, data, valid):
        if topic == "/robot/trigger":
            edit_events(time_s, data)
        return time_s, data, valid

    return lambda w: rewrite(w.trial(TRIAL), streams=edit)


def _swap_first(t, d):
    t[[0, 1]] = t[[1, 0]]


def _repeat_first(t, d):
    t[1], d[1] = t[0], d[0]


def _late_last(t, d):
    t[-1] += 1000.0


def _tracker_at_double_rate(w: World) -> None:
    def edit(topic, time_s, data, valid):
        if topic.startswith("/aurora/"):
            time_s = time_s[0] + (time_s - time_s[0]) / 2
        return time_s, data, valid

    rewrite(w.trial(TRIAL), streams=edit)


UNREADABLE = "unreadable"
# name: (input, setup, inspect (exit, text), validate (exit, text), run (exit, qc code))
MUTATIONS = {
    "empty": (
        "0-byte file",
        _bytes(lambda b: b""),
        (1, "empty file"),
        (1, "empty file"),
        (1, UNREADABLE),
    ),
    "text": (
        "a text file",
        _bytes(lambda b: b"hello\n"),
        (1, "not an MCAP recording"),
        (1, "not an MCAP recording"),
        (1, UNREADABLE),
    ),
    "short-magic": (
        "5 bytes of the magic",
        _bytes(lambda b: b[:5]),
        (1, "too short"),
        (1, "too short"),
        (1, UNREADABLE),
    ),
    "wrong-magic": (
        "magic of another version",
        _bytes(lambda b: b"\x89MCAP9\r\n" + b[8:]),
        (1, "does not start like"),
        (1, "does not start like"),
        (1, UNREADABLE),
    ),
    "random": (
        "magic then random bytes",
        _bytes(lambda b: MAGIC + np.random.default_rng(0).bytes(5000)),
        (1, "cut short"),
        (1, "cut short"),
        (1, UNREADABLE),
    ),
    "cut-header": (
        "cut inside the header record",
        _bytes(lambda b: b[:20]),
        (1, "cut short"),
        (1, "cut short"),
        (1, UNREADABLE),
    ),
    "cut-before-chunks": (
        "cut after the metadata, before the first chunk",
        _bytes(lambda b: b[: _first(b, OP_CHUNK)[0]]),
        (1, "before its first complete chunk"),
        (1, "before its first complete chunk"),
        (1, UNREADABLE),
    ),
    "cut-mid-chunk": (
        "cut inside the first chunk",
        _bytes(lambda b: b[: _first(b, OP_CHUNK)[0] + 100]),
        (1, "before its first complete chunk"),
        (1, "before its first complete chunk"),
        (1, UNREADABLE),
    ),
    "cut-half": (
        "cut at half its length",
        _bytes(lambda b: b[: len(b) // 2]),
        (1, "not finished"),
        (0, "not closed cleanly"),
        (1, ""),
    ),
    "no-summary": (
        "cut at DataEnd: no summary, no footer",
        _bytes(lambda b: b[: _first(b, OP_DATA_END)[0]]),
        (1, "not finished"),
        (0, "not closed cleanly"),
        (0, ""),
    ),
    "chunk-crc": (
        "one flipped byte inside a chunk",
        _bytes(_chunk_flip),
        (1, "skipped a corrupt record (opcode 6)"),
        (1, "recording-corrupt-chunk"),
        (1, "recording-corrupt-chunk"),
    ),
    "huge-length": (
        "a chunk record claiming 2^60 bytes",
        _bytes(_huge_length),
        (1, "before its first complete chunk"),
        (1, "before its first complete chunk"),
        (1, UNREADABLE),
    ),
    "summary-schema": (
        "one flipped bit in a summary Schema record's name",
        _bytes(_summary_flip(OP_SCHEMA, 8)),
        (1, "disagrees with the chunks"),
        (0, "disagrees with the chunks"),
        (0, ""),
    ),
    "summary-channel": (
        "one flipped bit in a summary Channel record's topic",
        _bytes(_summary_flip(OP_CHANNEL, 9)),
        (1, "disagrees with the chunks"),
        (0, "disagrees with the chunks"),
        (0, ""),
    ),
    "trailing-garbage": (
        "bytes after the closing magic",
        _bytes(lambda b: b + b"garbage"),
        (0, "no problems found"),
        (0, "0 error(s)"),
        (0, ""),
    ),
    "bad-footer-magic": (
        "closing magic damaged",
        _bytes(lambda b: b[:-8] + b"\0" * 8),
        (1, "closing magic"),
        (0, "closing magic"),
        (0, ""),
    ),
    "dev-zero": (
        "a symlink to /dev/zero",
        _symlink("/dev/zero"),
        (1, "not a regular file"),
        (1, "not a regular file"),
        (1, UNREADABLE),
    ),
    "fifo": (
        "a FIFO",
        _fifo,
        (1, "not a regular file"),
        (1, "not a regular file"),
        (1, UNREADABLE),
    ),
    "directory": (
        "a directory with the trial's name",
        _directory,
        (1, "is a directory"),
        (1, "is a directory"),
        (1, UNREADABLE),
    ),
    "dangling-link": (
        "a symlink to nothing",
        _symlink("/nonexistent/x.mcap"),
        (2, "no such file"),
        (1, "no such file"),
        (1, UNREADABLE),
    ),
    "subject-plain": (
        "trial.subject '01' as in docs/recording-format.md",
        _meta(subject="01"),
        (0, "subject='sub-01'"),
        (0, "0 error(s)"),
        (0, ""),
    ),
    "subject-other": (
        "trial.subject of another subject",
        _meta(subject="sub-02"),
        (0, "subject='sub-02'"),
        (1, "metadata trial.subject"),
        (1, "metadata-mismatch"),
    ),
    "task-other": (
        "trial.task of another task",
        _meta(task="flex-sagittal"),
        (0, "task='flex-sagittal'"),
        (1, "metadata trial.task"),
        (1, "metadata-mismatch"),
    ),
    "protocol-other": (
        "trial.protocol of another protocol",
        _meta(protocol="other"),
        (0, "protocol='other'"),
        (1, "metadata trial.protocol"),
        (1, "protocol-mismatch"),
    ),
    "no-tracker-topic": (
        "the /aurora/UA topic missing",
        _drop("/aurora/UA"),
        (0, "no problems found"),
        (1, "topic /aurora/UA missing"),
        (1, UNREADABLE),
    ),
    "no-emg-topic": (
        "the /emg/raw topic missing",
        _drop("/emg/raw"),
        (0, "no problems found"),
        (1, "topic /emg/raw missing"),
        (1, UNREADABLE),
    ),
    "no-trigger-topic": (
        "the /robot/trigger topic missing",
        _drop("/robot/trigger"),
        (0, "no problems found"),
        (1, "topic /robot/trigger missing"),
        (1, UNREADABLE),
    ),
    "time-reversed": (
        "10 tracker timestamps in reverse order",
        _time_reversed,
        (1, "/aurora/SC"),
        (0, "/aurora/SC"),
        (1, ""),
    ),
    "nan-encoder": (
        "30 NaN theta2 encoder samples",
        _samples("/robot/joints", 1, slice(3000, 3030), np.nan),
        (1, "non-finite"),
        (0, "non-finite"),
        (1, "robot-long-gap"),
    ),
    "nan-encoder-short": (
        "3 NaN theta2 encoder samples",
        _samples("/robot/joints", 1, slice(3000, 3003), np.nan),
        (1, "non-finite"),
        (0, "non-finite"),
        (0, "robot-gap-filled"),
    ),
    "inf-encoder": (
        "30 +inf theta2 encoder samples",
        _samples("/robot/joints", 1, slice(3000, 3030), np.inf),
        (1, "non-finite"),
        (0, "non-finite"),
        (1, "robot-long-gap"),
    ),
    "nan-encoder-all": (
        "every theta2 encoder sample NaN",
        _samples("/robot/joints", 1, slice(None), np.nan),
        (1, "non-finite"),
        (0, "non-finite"),
        (1, "robot-encoder-missing"),
    ),
    "sequence-jump-huge": (
        "a UA block sequence jumping by 10^9 with no time lost",
        _jump(10**9),
        (1, "corrupt sequence numbers"),
        (1, "corrupt sequence numbers"),
        (1, UNREADABLE),
    ),
    "sequence-jump-small": (
        "a UA block sequence jumping by 1 with no time lost (one block of slack)",
        _jump(1),
        (1, "1 block(s) missing"),
        (0, "1 dropped block(s)"),
        (0, ""),
    ),
    "trigger-reversed": (
        "the first two trigger events in reverse time order",
        _trigger(_swap_first),
        (1, "/robot/trigger"),
        (0, "/robot/trigger"),
        (0, "sync-trigger-suspect"),
    ),
    "trigger-duplicated": (
        "a trigger event repeated (same time and level)",
        _trigger(_repeat_first),
        (1, "/robot/trigger"),
        (0, "/robot/trigger"),
        (0, "sync-trigger-suspect"),
    ),
    "trigger-implausible": (
        "the last trigger event 1000 s after the robot's last sample",
        _trigger(_late_last),
        (0, "/robot/trigger"),
        (0, "0 error(s)"),
        (0, "sync-trigger-suspect"),
    ),
    "rate-mismatch": (
        "tracker streams at 80 Hz where the protocol says 40 Hz",
        _tracker_at_double_rate,
        (0, "80.00"),
        (1, "stream-rate-mismatch"),
        (1, "stream-rate-mismatch"),
    ),
    "zero-quaternion": (
        "3 zero UA quaternions",
        _quaternion(0.0),
        (1, "zero quaternions"),
        (0, "zero quaternions"),
        (0, "tracker-gap-filled"),
    ),
    "nan-quaternion": (
        "3 NaN UA quaternions",
        _quaternion(np.nan),
        (1, "/aurora/UA"),
        (0, "/aurora/UA"),
        (0, "tracker-gap-filled"),
    ),
    "inf-quaternion": (
        "3 inf UA quaternions",
        _quaternion(np.inf),
        (1, "/aurora/UA"),
        (0, "/aurora/UA"),
        (0, "tracker-gap-filled"),
    ),
    "zero-quaternion-long": (
        "40 zero UA quaternions",
        _quaternion(0.0, slice(1000, 1040)),
        (1, "zero quaternions"),
        (0, "zero quaternions"),
        (1, "tracker-long-gap"),
    ),
}


def _argv(command: str):
    if command == "inspect":
        return lambda w: ["inspect", str(w.trial(TRIAL))]
    if command == "validate":
        return lambda w: ["validate", str(w.study)]
    return lambda w: [
        "run", str(w.study), "--out", str(w.out), "--jobs", "1", "--quiet", "--no-report"
    ]  # fmt: skip


def _cases() -> list[Case]:
    cases = []
    for name, (what, setup, inspect, validate, run) in MUTATIONS.items():
        for command, (code, text) in (("inspect", inspect), ("validate", validate)):
            cases.append(
                Case(
                    f"rec-{name}-{command}",
                    "recordings",
                    what,
                    _argv(command),
                    code,
                    text,
                    setup=setup,
                )
            )
        code, qc = run
        cases.append(
            Case(
                f"rec-{name}-run",
                "recordings",
                what,
                _argv("run"),
                code,
                qc=qc,
                setup=setup,
                warm=True,
            )
        )
    return cases


CASES = _cases()


@pytest.mark.parametrize("case", params(CASES))
def test_recording(case: Case, world: World) -> None:
    check(case, world)
