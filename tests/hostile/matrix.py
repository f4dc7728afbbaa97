"""The hostile-input matrix: what a case is, how it runs, how its promises are checked.

A ``Case`` names its input (a mutation of a fresh ``World``), the command line, the expected
exit code and the expected error line or qc code. ``check`` runs the command in-process and
asserts, beyond the exit code and message: no traceback and no RuntimeWarning reached the
console, and no file outside OUT was created, changed or removed.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import shutil
import stat
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.recording.reader import load_recording
from pipeline.recording.writer import RecordingWriter


@dataclass
class World:
    """One case's files: ``root`` holds ``study`` (a hard-linked copy) and ``out``."""

    root: Path
    study: Path
    out: Path
    base_out: Path | None = None

    def trial(self, name: str, subject: str = "sub-01") -> Path:
        """A trial file of the study, e.g. ``trial("task-calib")``."""
        return self.study / subject / f"{subject}_{name}.mcap"

    def replace(self, path: Path, data: bytes | str) -> None:
        """Replace ``path`` by new content (a new inode: the base study stays intact)."""
        path.unlink(missing_ok=True)
        path.write_bytes(data.encode() if isinstance(data, str) else data)

    def warm(self) -> None:
        """Give OUT a copy of the base run's result store, so only changed trials recompute."""
        src = self.base_out / "cache" / "store"
        shutil.copytree(src, self.out / "cache" / "store", copy_function=os.link)


@dataclass(frozen=True)
class Case:
    """One row of the matrix.

    ``argv`` and ``setup`` take the case's ``World``; ``expect`` is a text the console output
    must contain (``{study}`` stands for the study folder), ``qc`` a code OUT/tables/qc.csv must
    contain (both optional).
    """

    id: str
    area: str
    input: str
    argv: Callable[[World], list[str]]
    exit: int
    expect: str = ""
    qc: str = ""
    setup: Callable[[World], None] = field(default=lambda w: None)
    warm: bool = False
    after: Callable[[World], None] | None = None  # extra assertions on the result


def params(cases: list[Case]) -> list:
    """pytest parameters of ``cases``; those that run the analysis are marked ``slow``."""
    return [
        pytest.param(
            c, id=c.id, marks=[pytest.mark.slow] if c.warm or c.area == "OUT state" else []
        )
        for c in cases
    ]


@dataclass(frozen=True)
class Outcome:
    code: int
    stdout: str
    stderr: str


def snapshot(root: Path, skip: Path) -> dict[str, tuple]:
    """Every path below ``root`` outside ``skip`` with its type, size and mtime (ns)."""
    found = {}
    for dirpath, dirnames, filenames in os.walk(root):
        here = Path(dirpath)
        if here == skip or skip in here.parents:
            dirnames[:] = []
            continue
        for name in dirnames + filenames:
            p = here / name
            if p == skip:
                continue
            st = os.lstat(p)
            size = st.st_size if stat.S_ISREG(st.st_mode) else 0
            found[str(p)] = (stat.S_IFMT(st.st_mode), size, st.st_mtime_ns)
    return found


#: What a numpy scalar looks like when a message formats it with repr, e.g. ``np.float64(1.5)``.
NUMPY_REPR = re.compile(r"\bnp\.(?:float|int|uint|bool|str)\w*\(")


def invoke(argv: list[str]) -> Outcome:
    """Run ``exocompat ARGV`` in this process; an uncaught exception fails the case."""
    out, err = io.StringIO(), io.StringIO()
    with (
        contextlib.redirect_stdout(out),
        contextlib.redirect_stderr(err),
        warnings.catch_warnings(record=True) as caught,
    ):
        warnings.simplefilter("always")
        try:
            code = main(argv)
        except SystemExit as exc:  # argparse usage errors
            code = exc.code if isinstance(exc.code, int) else 2
    runtime = [w for w in caught if issubclass(w.category, RuntimeWarning)]
    assert not runtime, f"RuntimeWarning reached the console: {runtime[0].message}"
    return Outcome(int(code), out.getvalue(), err.getvalue())


def check(case: Case, world: World) -> Outcome:
    """Set up, run and check one case (see the module docstring)."""
    if case.warm:
        world.warm()
    case.setup(world)
    argv = case.argv(world)
    before = snapshot(world.root, world.out)
    got = invoke(argv)
    text = got.stdout + got.stderr
    assert "Traceback" not in text, text
    qc_file = world.out / "tables" / "qc.csv"
    messages = qc_file.read_text("utf-8") if qc_file.is_file() else ""
    assert not NUMPY_REPR.search(text + messages), f"a numpy repr in a message:\n{text}"
    assert got.code == case.exit, f"exit {got.code}, expected {case.exit}:\n{text}"
    if case.expect:
        expect = case.expect.replace("{study}", str(world.study.resolve()))
        assert expect in text, f"expected {expect!r} in:\n{text}"
    if case.qc:
        codes = set(pd.read_csv(world.out / "tables" / "qc.csv")["code"])
        assert case.qc in codes, f"qc code {case.qc!r} not in {sorted(codes)}"
    assert snapshot(world.root, world.out) == before, "files outside OUT changed"
    if case.after is not None:
        case.after(world)
    return got


def rewrite(path: Path, *, trial=None, streams=None, drop=(), jump=None) -> None:
    """Rewrite the recording at ``path`` through the project's writer (a new inode).

    ``trial(dict) -> dict`` edits the trial metadata; ``streams(topic, time, data, valid)``
    returns edited ``(time, data, valid)``; topics in ``drop`` are left out; ``jump`` =
    ``(topic, n)`` makes that topic's block sequence jump by ``n`` half-way, with no time lost.
    """
    rec = load_recording(path)
    meta = dict(rec.metadata["trial"])
    meta = trial(meta) if trial else meta
    path.unlink()
    with RecordingWriter(path, trial=meta, devices=rec.devices) as w:
        for topic, s in sorted(rec.streams.items()):
            if topic in drop:
                continue
            w.add_stream(
                topic,
                kind=s.kind,
                channels=s.channels,
                units=s.units,
                nominal_rate_hz=s.nominal_rate_hz,
            )
        for topic, s in sorted(rec.streams.items()):
            if topic in drop:
                continue
            t, d, v = s.time_s.copy(), s.data.copy(), s.valid.copy()
            if streams is not None:
                t, d, v = streams(topic, t, d, v)
            host = s.time_s - s.time_s[0]
            if jump is not None and jump[0] == topic:
                half = len(t) // 2
                w.write_stream(topic, t[:half], d[:half], v[:half], host_time_s=host[:half])
                w.write_block(topic, time_s=t[half : half + 1], data=d[half : half + 1],
                              valid=v[half : half + 1], log_time_ns=int(host[half] * 1e9),
                              sequence=w._state(topic).next_sequence + jump[1])  # fmt: skip
                t, d, v, host = t[half + 1 :], d[half + 1 :], v[half + 1 :], host[half + 1 :]
            w.write_stream(topic, t, d, v, host_time_s=host)
