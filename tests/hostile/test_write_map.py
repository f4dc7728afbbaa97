"""Hostile sources for ``exocompat import FILE --write-map``: the starting map written for a file
with quoted or repeated names, EMG in counts or columns without a rate is valid TOML that
``load_map`` accepts, and importing with it unchanged either exits 0 or refuses in one line."""

from __future__ import annotations

import contextlib
import io

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.importers.common import load_map
from pipeline.recording.reader import load_recording
from tests.test_importers import write_xdf

from .matrix import Case, World, check, params

T = 5.0 + np.arange(30) / 100.0


@pytest.fixture
def world(tmp_path) -> World:
    """A world without a study: the import writes OUT, the source and its map sit beside it."""
    return World(root=tmp_path, study=tmp_path / "none", out=tmp_path / "out")


def _written(src: str, write):
    """Setup: ``write(path)`` makes the source, then ``--write-map`` writes ROOT/w.toml."""

    def setup(w: World) -> None:
        write(w.root / src)
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(["import", str(w.root / src), "--write-map", str(w.root / "w.toml")]) == 0
        load_map(w.root / "w.toml")  # the map as written loads

    return setup


def _import(src: str):
    return lambda w: [
        "import", str(w.root / src), "--map", str(w.root / "w.toml"), "--subject", "sub-01",
        "--task", "cor", "--out", str(w.out), "--allow-missing",
    ]  # fmt: skip


def _xdf(*streams):
    def write(path):
        common = dict(rate=100.0, format="float32", time_s=T)
        write_xdf(path, [{**common, **s} for s in streams])

    return write


def _csv(text: str):
    return lambda path: path.write_text(text, encoding="utf-8")


def _topics(*want: str):
    def after(w: World) -> None:
        rec = load_recording(w.out / "sub-01" / "sub-01_task-cor.mcap")
        assert set(rec.streams) == set(want), sorted(rec.streams)

    return after


_ONE = np.ones((len(T), 1))
CASES = [
    Case(
        "wmap-xdf-repeated-quoted-names",
        "write-map",
        'XDF with two streams named `E "1"\\` (one table, TOML-escaped): one topic for both',
        _import("q.xdf"),
        1,
        "also provided by",
        setup=_written(
            "q.xdf",
            _xdf(
                dict(name='E "1"\\', type="EEG", channels=("a",), data=_ONE),
                dict(name='E "1"\\', type="Misc", channels=("b",), data=_ONE * 2),
            ),
        ),
    ),
    Case(
        "wmap-xdf-newlines-in-type-and-units",
        "write-map",
        "XDF stream whose type, label and unit hold a newline or a tab (comments stay one line)",
        _import("n.xdf"),
        0,
        "(/lsl/S)",
        setup=_written(
            "n.xdf",
            _xdf(dict(name="S", type="EE\nG", channels=("a\tb",), data=_ONE, units=("u\nV",))),
        ),
    ),
    Case(
        "wmap-xdf-emg-in-counts",
        "write-map",
        "XDF EMG stream in counts (the import alone refuses it) beside an EEG stream",
        _import("c.xdf"),
        0,
        "stream 'E' (type EMG, 1 float32 channels): skipped by the map file",
        setup=_written(
            "c.xdf",
            _xdf(
                dict(name="E", type="EMG", channels=("TD",), data=_ONE, units=("counts",)),
                dict(name="G", type="EEG", channels=("C3",), data=_ONE, units=("uV",)),
            ),
        ),
        after=_topics("/lsl/G"),
    ),
    Case(
        "wmap-csv-odd-headers",
        "write-map",
        'CSV with a quoted header `a"b`, a repeated column and an unnamed one, units row in mV',
        _import("o.csv"),
        0,
        "(/csv/a-b-EMG1)",
        setup=_written(
            "o.csv",
            _csv(
                'time,a"b,EMG1,EMG1,\n,mV,mV,mV,\n'
                + "".join(f"{i / 100},1,2,3,4\n" for i in range(5))
            ),
        ),
        after=_topics("/csv/a-b-EMG1"),
    ),
    Case(
        "wmap-csv-volts-without-rate",
        "write-map",
        "CSV in V with no time column and no stated rate",
        _import("r.csv"),
        1,
        "give time_column or rate_hz",
        setup=_written("r.csv", _csv("EMG1,EMG2\nV,V\n1,2\n3,4\n5,6\n")),
    ),
]


@pytest.mark.parametrize("case", params(CASES))
def test_write_map(case: Case, world: World) -> None:
    check(case, world)
