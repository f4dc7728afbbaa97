"""Hostile C3D sources for ``exocompat import`` (issue group: C3D and format detection).

Each case writes a small C3D with the `c3d` package (EMG channels ``EMG1 TD`` ... ``EMG5 PM``
in V, 100 Hz frames of 10 analog samples) and damages one thing: the file is cut, a scale
overflows float32, a map names a label past ANALOG:USED, a muscle sits on a force channel,
ANALOG:RATE is 0. The import writes into OUT (the case's study folder); nothing else may change.
"""

from __future__ import annotations

import csv
import struct
from pathlib import Path

import numpy as np
import pytest

from pipeline.importers.common import detect_format
from pipeline.recording.reader import load_recording

from .matrix import Case, World, check, params

c3d = pytest.importorskip("c3d")

EMG = ["EMG1 TD", "EMG2 MD", "EMG3 AD", "EMG4 PD", "EMG5 PM", "Trigger"]
N_FRAMES, PER_FRAME = 50, 10


def write_c3d(
    path: Path,
    labels=EMG,
    units=("V",) * 6,
    *,
    channels: int | None = None,
    scale: float | None = None,
    analog_rate: float | None = None,
) -> np.ndarray:
    """A float C3D of ``channels`` (default: one per label) analog channels; returns the
    (channels, samples) values written. ``scale`` and ``analog_rate`` are patched into the
    file's ANALOG:SCALE and ANALOG:RATE afterwards (the writer refuses a rate of 0 and divides
    the samples by the scale)."""
    n = len(labels) if channels is None else channels
    w = c3d.Writer(point_rate=100.0, analog_rate=1000.0)
    w.set_point_labels(["REF"])
    w.set_analog_labels(list(labels))
    w.set_analog_scales(np.ones(n))
    w.set_analog_offsets(np.zeros(n, dtype=np.int16))
    if units:
        packed, width = c3d.Writer.pack_labels(list(units))
        w.analog_group.add_str("UNITS", "Analog units.", packed, width, len(units))
    values = (np.arange(n)[:, None] + 1.0) * 10.0 + np.sin(np.arange(N_FRAMES * PER_FRAME))
    values = values.astype(np.float32)
    point = np.array([[100.0, 200.0, 300.0, 0.0, 0.0]], dtype=np.float32)
    frames = [(point, values[:, k : k + PER_FRAME]) for k in range(0, values.shape[1], PER_FRAME)]
    w.add_frames(frames)
    with open(path, "wb") as fh:
        w.write(fh)
    if scale is not None:
        patch_floats(path, "ANALOG", "SCALE", scale)
    if analog_rate is not None:
        patch_floats(path, "ANALOG", "RATE", analog_rate)
    return values


def patch_floats(path: Path, group: str, name: str, value: float) -> None:
    """Set every element of the float parameter GROUP:NAME of an Intel C3D file to ``value``."""
    buf = bytearray(path.read_bytes())
    i, groups = (buf[0] - 1) * 512 + 4, {}
    while True:
        n, gid = struct.unpack_from("bb", buf, i)
        n = abs(n)
        label = buf[i + 2 : i + 2 + n].decode()
        (offset,) = struct.unpack_from("<h", buf, i + 2 + n)
        if gid < 0:
            groups[-gid] = label
        elif groups.get(gid) == group and label == name:
            at = i + 4 + n
            kind, ndims = struct.unpack_from("bB", buf, at)
            assert kind == 4, f"{group}:{name} is not a float parameter"
            dims = buf[at + 2 : at + 2 + ndims]
            count = int(np.prod(list(dims))) if ndims else 1
            struct.pack_into(f"<{count}f", buf, at + 2 + ndims, *([value] * count))
            path.write_bytes(bytes(buf))
            return
        i += 2 + n + offset


def _src(w: World) -> Path:
    return w.root / "emg.c3d"


def _source(**kw):
    def setup(w: World) -> None:
        write_c3d(_src(w), **kw)

    return setup


def _cut(w: World) -> None:
    write_c3d(_src(w))
    data = _src(w).read_bytes()
    w.replace(_src(w), data[: len(data) // 2])


def _map(labels: str):
    def setup(w: World) -> None:
        write_c3d(_src(w), labels=[*EMG[:5], "Spare"], units=("V",) * 6, channels=5)
        (w.root / "map.toml").write_text(
            f'[map]\nformat = "c3d"\n[c3d]\ntrigger_label = ""\npoints = true\n'
            f"[c3d.labels]\n{labels}\n"
        )

    return setup


def _import(*extra: str, map_file: bool = False):
    def argv(w: World) -> list[str]:
        maps = ["--map", str(w.root / "map.toml")] if map_file else []
        return ["import", str(_src(w)), *maps, "--subject", "sub-01", "--task", "mvc-TD",
                "--out", str(w.out), *extra]  # fmt: skip

    return argv


def _quoted_ndi(w: World) -> None:
    """An NDI Track CSV with every cell quoted, as some exports write it (starts ``"Port"``)."""
    header = ["Port", "Frame", "Timestamp", "State", "Q0", "Qx", "Qy", "Qz", "Tx", "Ty", "Tz", "Error"]  # fmt: skip
    with open(w.root / "tools.csv", "w", newline="") as fh:
        out = csv.writer(fh, quoting=csv.QUOTE_ALL)
        out.writerow(header * 4)
        for i in range(40):
            row = []
            for port in "1234":
                t = f"{i / 40:.6f}"
                row += [port, str(i + 1), t, "OK", "1", "0", "0", "0", "10", "20", "30", "0.1"]
            out.writerow(row)


def _rate_is_header_rate(w: World) -> None:
    emg = load_recording(w.out / "sub-01" / "sub-01_task-mvc-TD.mcap").stream("/emg/raw")
    assert emg.nominal_rate_hz == 1000.0 and emg.n_samples == N_FRAMES * PER_FRAME
    assert np.allclose(np.diff(emg.time_s), 1e-3)


def _tools_read(w: World) -> None:
    rec = load_recording(w.out / "sub-01" / "sub-01_task-calib.mcap")
    assert rec.stream("/aurora/SC").n_samples == 40
    assert np.allclose(rec.stream("/aurora/SC").data[0, :3], [0.01, 0.02, 0.03])


AREA = "import C3D"
CASES = [
    Case(
        "c3d-cut-half",
        AREA,
        "a C3D cut at half its length",
        _import(),
        1,
        "truncated: the header announces 50 frames",
        setup=_cut,
    ),
    Case(
        "c3d-scale-overflow",
        AREA,
        "ANALOG:SCALE = 1e38 (samples overflow float32)",
        _import(),
        1,
        "do not fit float32",
        setup=_source(scale=1e38),
    ),
    Case(
        "c3d-quoted-ndi-csv",
        AREA,
        'an NDI CSV with every cell quoted ("Port","Frame",...) is not taken for C3D',
        lambda w: [
            "import",
            str(w.root / "tools.csv"),
            "--subject",
            "sub-01",
            "--task",
            "calib",
            "--out",
            str(w.out),
            "--allow-missing",
        ],  # fmt: skip
        0,
        "/aurora/SC",
        setup=_quoted_ndi,
        after=_tools_read,
    ),
    Case(
        "c3d-label-past-used",
        AREA,
        "a map names an analog label past ANALOG:USED",
        _import(map_file=True),
        1,
        "muscle TD: analog label 'Spare' is past ANALOG:USED = 5",
        setup=_map('TD = "Spare"'),
    ),
    Case(
        "c3d-emg-on-force-channel",
        AREA,
        "the muscle's channel is in N (a force plate)",
        _import(),
        1,
        "muscle TD: analog channel 'EMG1 TD' in 'N', not a voltage",
        setup=_source(units=("N", "V", "V", "V", "V", "V")),
    ),
    Case(
        "c3d-emg-no-unit",
        AREA,
        "no ANALOG:UNITS for the EMG channels",
        _import(),
        1,
        "muscle TD: analog channel 'EMG1 TD' has no unit (ANALOG:UNITS)",
        setup=_source(units=()),
    ),
    Case(
        "c3d-analog-rate-zero",
        AREA,
        "ANALOG:RATE = 0: the rate comes from the header",
        _import(),
        0,
        "ANALOG:RATE = 0: analog rate computed from the header, 100 Hz x 10 analog sample(s) "
        "per frame = 1000 Hz",
        setup=_source(analog_rate=0.0),
        after=_rate_is_header_rate,
    ),
    Case(
        "c3d-analog-rate-disagrees",
        AREA,
        "ANALOG:RATE = 500 Hz where the header lays out 10 samples per 100 Hz frame",
        _import(),
        1,
        "ANALOG:RATE = 500 Hz disagrees with the header (100 Hz x 10 analog samples per "
        "frame = 1000 Hz)",
        setup=_source(analog_rate=500.0),
    ),
    Case(
        "c3d-foreign-allow-missing",
        AREA,
        "a foreign C3D (force channels only) with --allow-missing",
        _import("--allow-missing"),
        0,
        "no analog channel for muscle TD: left out",
        setup=_source(labels=["Fx1", "Fy1", "Fz1"], units=("N", "N", "N")),
    ),
]


@pytest.fixture
def world(tmp_path) -> World:
    """A world without the base study: every case here imports into an empty OUT."""
    (tmp_path / "study").mkdir()
    return World(root=tmp_path, study=tmp_path / "study", out=tmp_path / "out")


@pytest.mark.parametrize("case", params(CASES))
def test_import_c3d(case: Case, world: World) -> None:
    check(case, world)


def test_quoted_csv_is_not_c3d_but_a_c3d_still_is(world: World) -> None:
    _quoted_ndi(world)
    assert detect_format(world.root / "tools.csv") == "ndi-csv"
    write_c3d(_src(world))
    assert detect_format(_src(world)) == "c3d"
