"""Hostile stream sources for ``import``: NaN time stamps (issue 32, group 3), XDF units, and NDI
exports with faults (issue 28, Deliver 4). Each imports into OUT (the study folder the import
writes), so nothing outside OUT may change; none needs the base study."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.recording.reader import load_recording
from tests.test_importers import write_xdf

from .matrix import Case, World, check, params

REPO = Path(__file__).resolve().parents[2]
T = 5.0 + np.arange(50) / 100.0
SENTINEL = "-3.697314E28"
TRACK_GROUP = "Frame,Time [sec],Face,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error,Markers,State,Tx,Ty,Tz"


@pytest.fixture
def world(tmp_path) -> World:
    """A world without a study: the import writes OUT, its sources sit beside it."""
    return World(root=tmp_path, study=tmp_path / "none", out=tmp_path / "out")


def _import(src: str, task: str = "cor", *extra: str):
    return lambda w: [
        "import", str(w.root / src), "--subject", "sub-01", "--task", task, "--out", str(w.out),
        *[e.format(root=w.root) for e in extra],
    ]  # fmt: skip


def _exact_map(w: World) -> None:
    text = (REPO / "pipeline/importers/maps" / "xdf-lsl.toml").read_text()
    (w.root / "exact.toml").write_text(text.replace("dejitter = true", "dejitter = false"))


def _xdf(name: str, stamps=T, units=("V",), exact: bool = False):
    def setup(w: World) -> None:
        stream = dict(
            name="E",
            type="EMG",
            channels=("TD",),
            units=units,
            rate=100.0,
            format="float32",
            time_s=stamps,
            data=np.zeros((len(stamps), 1)),
        )
        write_xdf(w.root / name, [stream])
        if exact:
            _exact_map(w)

    return setup


def _with_nan(at: int) -> np.ndarray:
    t = T.copy()
    t[at] = np.nan
    return t


def _text(name: str, text: str):
    def setup(w: World) -> None:
        (w.root / name).write_text(text)

    return setup


def _track(rows: list[list[str]]) -> str:
    """An NDI Track export with tools on ports 1 and 10 (see the layout in docs/import.md)."""
    tools = ("Port 0x01: 8700339 s/n:3A1B", "Port 0x0A: spare s/n:1")
    header = "Tools," + ",".join(f"{t},{TRACK_GROUP}" for t in tools)
    lines = [header]
    for frame, (a, b) in enumerate(rows, start=1):
        cells = ["2"]
        for tool, state in zip(tools, (a, b), strict=True):
            bad = state != "OK"
            nums = [SENTINEL] * 8 if bad else ["1", "0", "0", "0", "10", "20", "30", "0.1"]
            cells += [tool, str(frame), f"{frame / 40:.3f}", "0", state, *nums, "1"]
            cells += ["OK", "1", "2", "3"]
        lines.append(",".join(cells))
    return "\n".join(lines) + "\n"


def _ndi_map(tools: str, extra: str = ""):
    def setup(w: World) -> None:
        text = (REPO / "pipeline/importers/maps" / "ndi-track-csv.toml").read_text()
        head, _ = text.split("[ndi-csv.tools]")
        head = head.replace("[ndi-csv]", f"[ndi-csv]\n{extra}")
        (w.root / "ndi.toml").write_text(f"{head}[ndi-csv.tools]\n{tools}")

    return setup


def _both(*setups):
    def setup(w: World) -> None:
        for s in setups:
            s(w)

    return setup


def _no_position_from_the_sentinel(w: World) -> None:
    rec = load_recording(w.out / "sub-01" / "sub-01_task-calib.mcap")
    cal = rec.stream("/aurora/CAL")
    assert cal.valid.tolist() == [True, False, False]
    assert np.nanmax(np.abs(cal.data)) <= 1.0  # m and unit quaternions: never -3.7e25


def _nothing_written(w: World) -> None:
    assert not list(w.out.rglob("*.mcap")) if w.out.exists() else True


CASES = [
    Case(
        "imp-xdf-nan-stamp",
        "import streams",
        "XDF EMG stream with a NaN time stamp, dejitter = false",
        _import("nan.xdf", "mvc-TD", "--map", "{root}/exact.toml"),
        1,
        "[E]: 1 of 50 time stamps are not finite (NaN or inf)",
        setup=_xdf("nan.xdf", _with_nan(7), exact=True),
        after=_nothing_written,
    ),
    Case(
        "imp-xdf-nan-stamp-dejittered",
        "import streams",
        "XDF EMG stream with a NaN time stamp, de-jittered",
        _import("nan.xdf", "mvc-TD"),
        1,
        "[E]: 1 of 50 time stamps are not finite (NaN or inf)",
        setup=_xdf("nan.xdf", _with_nan(0)),
    ),
    Case(
        "imp-xdf-emg-in-counts",
        "import streams",
        "XDF EMG stream whose <unit> is counts",
        _import("counts.xdf", "mvc-TD"),
        1,
        "unit is 'counts' (not V, mV or µV)",
        setup=_xdf("counts.xdf", units=("counts",)),
    ),
    Case(
        "imp-csv-nan-time",
        "import streams",
        "robot CSV whose time_s cell is nan",
        _import("joints.csv", "cor", "--allow-missing"),
        1,
        "[/robot/joints]: 1 of 2 time stamps are not finite",
        setup=_text(
            "joints.csv",
            "time_s,theta1,theta2,theta3,theta4,p1,theta_p2,theta_p3,theta_p4,p7\n"
            "0.0,0,0,0,0,0,0,0,0,0\nnan,0,0,0,0,0,0,0,0,0\n",
        ),
    ),
    Case(
        "imp-csv-no-topic",
        "import streams",
        "CSV with none of the map's columns (--allow-missing)",
        _import("other.csv", "cor", "--allow-missing", "--format", "csv"),
        1,
        "no topic found for sub-01_task-cor.mcap",
        setup=_text("other.csv", "a,b\n1,2\n"),
        after=_nothing_written,
    ),
    Case(
        "imp-ndi-sentinel",
        "import streams",
        "NDI Track export: Missing and Too Few Markers frames carry -3.697314E28",
        _import("track.csv", "calib", "--map", "{root}/ndi.toml"),
        0,
        "unmapped: track.csv: tool 'Port 0x0A: spare s/n:1': not in [ndi-csv.tools]",
        setup=_both(
            _text(
                "track.csv", _track([["OK", "OK"], ["Missing", "OK"], ["Too Few Markers", "OK"]])
            ),
            _ndi_map('"1" = "CAL"\n'),
        ),
        after=_no_position_from_the_sentinel,
    ),
    Case(
        "imp-ndi-no-port",
        "import streams",
        "--format ndi-csv on a CSV with a preamble and no port column",
        _import("aurora.csv", "calib", "--format", "ndi-csv"),
        1,
        "no 'Port' column",
        setup=_text("aurora.csv", "Test Date:\n\nSample:,Xa,Ya\n1,0,0\n"),
    ),
    Case(
        "imp-ndi-short-row",
        "import streams",
        "NDI Track row cut inside a tool group",
        _import("track.csv", "calib", "--map", "{root}/ndi.toml"),
        1,
        "line 3: 6 cells, header has 37",
        setup=_both(
            _text(
                "track.csv",
                _track([["OK", "OK"]]) + _track([["OK", "OK"]]).splitlines()[1][:40] + "\n",
            ),
            _ndi_map('"1" = "CAL"\n'),
        ),
    ),
    Case(
        "imp-ndi-frame-rate-zero",
        "import streams",
        "NDI map with frame_rate_hz = 0",
        _import("track.csv", "calib", "--map", "{root}/ndi.toml"),
        2,
        "ndi-csv.frame_rate_hz: must be > 0",
        setup=_both(
            _text("track.csv", _track([["OK", "OK"]])),
            lambda w: (w.root / "ndi.toml").write_text(
                (REPO / "pipeline/importers/maps/ndi-track-csv.toml")
                .read_text()
                .replace("frame_rate_hz = 40.0", "frame_rate_hz = 0")
            ),
        ),
    ),
]


@pytest.mark.parametrize("case", params(CASES))
def test_import_stream(case: Case, world: World) -> None:
    check(case, world)
