"""Every C3D file of ``../shared/real-data/c3d/`` (BTS, Vicon, c3d.org, kineticstoolkit) through
``import --write-map``, an edit of that map, and ``import --map``: the recording equals ezc3d and
the `c3d` package, or the file is refused in one line naming it and the reason.

Each file is read once per module by ezc3d, by the `c3d` package and by the import (the files
are up to 5 MB). Values: EMG and voltage analogs in V, other analogs in their own unit after the
file's ANALOG:SCALE, OFFSET and GEN_SCALE; markers in m; model outputs in their own units.
"""

from __future__ import annotations

import contextlib
import io
import os
import warnings
from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.recording.reader import load_recording
from tests.conftest import REAL_DATA

#: The voltage units these five files state, and their factor to V (written out here, not taken
#: from the importer, so a wrong factor there fails the comparison).
FILE_VOLTS = {"V": 1.0, "mV": 1e-3}


def volts(unit: str) -> float | None:
    return FILE_VOLTS.get(unit.strip())


ezc3d = pytest.importorskip("ezc3d")
c3d = pytest.importorskip("c3d")

FOLDER = Path(os.environ.get("EXOCOMPAT_REAL_DATA") or REAL_DATA) / "c3d"
FILES = sorted(p.name for p in FOLDER.glob("*.c3d")) if FOLDER.is_dir() else []
pytestmark = pytest.mark.skipif(not FILES, reason=f"real C3D files not found in {FOLDER}")

#: The EMG channels a user maps to the protocol's muscles after --write-map (label per muscle).
EMG = {
    "bts-emg-forceplates.c3d": {  # mV
        "TD": "Left Rectus femoris",
        "MD": "Right Rectus femoris",
        "AD": "Left Tibialis anterior",
        "PD": "Right Tibialis anterior",
        "PM": "Left Gastrocnemius medialis",
    },
    "vicon-delsys-shoulder-emg.c3d": {  # V
        "TD": "Trap_sup.EMG6",
        "MD": "Delt_med.EMG2",
        "AD": "Delt_ant.EMG1",
        "PD": "Delt_post.EMG3",
        "PM": "Pec.IM EMG12",
    },
    "vicon-plugingait-walk.c3d": {"TD": "Sensor 1.EMG1", "MD": "Sensor 2.EMG2"},  # V
}
#: What the import notes for a file, beyond the muscles left out.
NOTES = {
    "many-analogs-no-analog-rate.c3d": "no ANALOG:RATE: analog rate computed from the header, "
    "100 Hz x 1 analog sample(s) per frame = 100 Hz",
    "c3dorg-sample01-eb015pi.c3d": "ANALOG:LABELS has 32 labels, ANALOG:USED = 16",
}


class Reference:
    """One file as ezc3d and the `c3d` package read it."""

    def __init__(self, path: Path):
        e = ezc3d.c3d(str(path))
        self.params = e["parameters"]
        self.points = e["data"]["points"][:3]  # (3, points, frames), mm; NaN where invalid
        self.analogs = e["data"]["analogs"][0]  # (channels, samples)
        self.header = e["header"]
        with open(path, "rb") as fh, warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = c3d.Reader(fh)
            frames = [(p.copy(), a.copy()) for _, p, a in r.read_frames()]
            self.c3d_rates = (float(r.point_rate), float(r.analog_rate))
        self.c3d_points = np.stack([p for p, _ in frames])  # (frames, points, 5)
        self.c3d_analogs = np.concatenate([a for _, a in frames], axis=1)

    def strings(self, group: str, key: str) -> list[str]:
        """A string parameter with its continuations (LABELS, LABELS2, ... past 255 entries)."""
        out, names = [], [key, *(f"{key}{k}" for k in range(2, 100))]
        for n in names:
            if n not in self.params[group]:
                break
            out += [str(x).strip() for x in self.params[group][n]["value"]]
        return out


@pytest.fixture(scope="module", params=FILES)
def imported(request, tmp_path_factory):
    """(file name, Reference, recording, import stdout) after write-map, edit, import."""
    name = request.param
    src = FOLDER / name
    root = tmp_path_factory.mktemp(name.replace(".", "-"))
    mapfile = root / "map.toml"
    assert main(["import", str(src), "--write-map", str(mapfile)]) == 0
    text = mapfile.read_text(encoding="utf-8")
    for muscle, label in EMG.get(name, {}).items():
        line = f'# {muscle} = ""   # no voltage channel is named {muscle}: write its label here'
        assert line in text
        text = text.replace(line, f'{muscle} = "{label}"')
    mapfile.write_text(text, encoding="utf-8")
    study = root / "study"
    argv = ["import", str(src), "--map", str(mapfile), "--subject", "sub-01", "--task", "mvc-TD"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        code = main([*argv, "--out", str(study), "--allow-missing"])
    assert code == 0, out.getvalue()
    path = study / "sub-01" / "sub-01_task-mvc-TD.mcap"
    return name, Reference(src), load_recording(path), out.getvalue(), path


def _index(labels: list[str], label: str) -> int:
    return labels.index(label)


def test_emg_in_volts_equals_both_readers(imported):
    name, ref, rec, _, _ = imported
    muscles = EMG.get(name)
    if not muscles:
        assert "/emg/raw" not in rec.streams
        return
    labels, units = ref.strings("ANALOG", "LABELS"), ref.strings("ANALOG", "UNITS")
    emg = rec.stream("/emg/raw")
    assert emg.channels == tuple(muscles) and emg.units == ("V",) * len(muscles)
    for k, label in enumerate(muscles.values()):
        i = _index(labels, label)
        factor = volts(units[i])
        want = np.float32(ref.analogs[i] * factor)
        np.testing.assert_array_equal(emg.data[:, k], want)  # float32 of ezc3d's double
        np.testing.assert_allclose(emg.data[:, k], ref.c3d_analogs[i] * factor, rtol=1e-6, atol=0)
    rate = ref.header["analogs"]["frame_rate"]
    assert emg.nominal_rate_hz == rate == ref.c3d_rates[1]
    t0 = ref.header["points"]["first_frame"] / ref.header["points"]["frame_rate"]
    np.testing.assert_allclose(emg.time_s[[0, -1]], [t0, t0 + (emg.n_samples - 1) / rate])


def test_other_analogs_keep_their_units_and_values(imported):
    name, ref, rec, _, _ = imported
    labels, units = ref.strings("ANALOG", "LABELS"), ref.strings("ANALOG", "UNITS")
    n = ref.analogs.shape[0]
    rest = [i for i in range(n) if labels[i] not in EMG.get(name, {}).values()]
    s = rec.stream("/c3d/analogs")
    assert s.channels == tuple(labels[i] or f"analog{i + 1}" for i in rest)
    for k, i in enumerate(rest):
        unit = units[i] if i < len(units) else ""
        factor = volts(unit)
        assert s.units[k] == (
            "V" if factor else unit.encode("utf-8", "surrogateescape").decode("latin-1")
        )
        want = ref.analogs[i] * (factor or 1.0)
        np.testing.assert_array_equal(s.data[:, k], np.float32(want))
        np.testing.assert_allclose(s.data[:, k], ref.c3d_analogs[i] * (factor or 1.0), rtol=1e-6)
    assert s.nominal_rate_hz == ref.c3d_rates[1]


def test_markers_in_metres_and_model_outputs_in_their_units(imported):
    name, ref, rec, _, _ = imported
    labels = ref.strings("POINT", "LABELS")[: ref.points.shape[1]]
    outputs = {}
    for group, unit_key in (("ANGLES", "ANGLE_UNITS"), ("FORCES", "FORCE_UNITS"), ("MOMENTS", "MOMENT_UNITS"), ("POWERS", "POWER_UNITS")):  # fmt: skip
        for lab in ref.strings("POINT", group):
            outputs[lab] = ref.strings("POINT", unit_key)[0]
    topics = [t for t in rec.streams if t.startswith("/c3d/") and t != "/c3d/analogs"]
    assert len(topics) == len(labels)
    for j, lab in enumerate(labels):
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in lab) or f"point{j + 1}"
        s = rec.stream(f"/c3d/{safe}")
        scale = 1.0 if lab in outputs else 1e-3
        assert s.units == ((outputs[lab],) * 3 if lab in outputs else ("m",) * 3)
        valid = ref.c3d_points[:, j, 3] >= 0
        np.testing.assert_array_equal(s.valid, valid)
        np.testing.assert_array_equal(s.valid, np.isfinite(ref.points[0, j]))
        np.testing.assert_array_equal(s.data[valid], np.float32(ref.points[:, j, valid].T * scale))
        np.testing.assert_allclose(
            s.data[valid], ref.c3d_points[valid, j, :3] * scale, rtol=1e-6, atol=1e-9
        )
        assert s.nominal_rate_hz == ref.c3d_rates[0]


def test_notes_name_what_was_handled(imported):
    name, _, _, stdout, _ = imported
    if name in NOTES:
        assert NOTES[name] in stdout
    assert "unmapped" not in stdout  # the written map routes every channel somewhere


def test_inspect_reads_the_imported_foreign_file(imported, capsys):
    name, _, rec, _, path = imported
    assert main(["inspect", str(path)]) in (0, 1)  # 1: problems listed (e.g. missing points)
    out = capsys.readouterr()
    assert "Traceback" not in out.out + out.err and "/c3d/analogs" in out.out


def test_list_shows_model_outputs_apart(capsys):
    src = FOLDER / "vicon-plugingait-walk.c3d"
    assert main(["import", str(src), "--list"]) == 0
    out = capsys.readouterr().out
    assert "POINT [points] 58 channel(s), 100 Hz, 221 sample(s)" in out
    assert "POINT:ANGLES [model-output] 14 channel(s)" in out and "LKneeAngles (deg)" in out
    assert "ANALOG [analog] 248 channel(s), 2000 Hz, 4420 sample(s)" in out
    assert "Sensor 1.ACCX1 (mm/s²)" in out and "EVENT [markers]" in out


def test_ready_map_lists_model_outputs_as_unmapped(tmp_path, capsys):
    src = FOLDER / "vicon-plugingait-walk.c3d"
    argv = ["import", str(src), "--subject", "sub-01", "--task", "mvc-TD"]
    assert main([*argv, "--out", str(tmp_path), "--allow-missing"]) == 0
    out = capsys.readouterr().out
    assert (
        "unmapped: vicon-plugingait-walk.c3d: model outputs POINT:ANGLES (deg): LHipAngles" in out
    )
    assert "unmapped: vicon-plugingait-walk.c3d: analog channel 'Force.Fx1' (N)" in out
    rec = load_recording(tmp_path / "sub-01" / "sub-01_task-mvc-TD.mcap")
    assert "/c3d/LKneeAngles" not in rec.streams and rec.stream("/c3d/LASI").units == ("m",) * 3


def _refused(argv, capsys, *needles):
    assert main(argv) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "Traceback" not in err[0], err
    for n in needles:
        assert n in err[0], err[0]


@pytest.mark.parametrize(
    ("labels", "needle"),
    [
        ('TD = "FX1"', "muscle TD: analog channel 'FX1' in 'nt', not a voltage"),
        ('TD = "CH7"', "muscle TD: analog channel 'CH7' in 'd.u.', not a voltage"),
        ('TD = "CH20"', "analog label 'CH20' is past ANALOG:USED = 16"),
    ],
)
def test_c3dorg_wrong_map_is_one_line(tmp_path, capsys, labels, needle):
    src = FOLDER / "c3dorg-sample01-eb015pi.c3d"
    mapfile = tmp_path / "m.toml"
    mapfile.write_text(f'[map]\nformat = "c3d"\n[c3d]\ntrigger_label = ""\npoints = true\n[c3d.labels]\n{labels}\n')  # fmt: skip
    argv = ["import", str(src), "--map", str(mapfile), "--subject", "sub-01", "--task", "mvc-TD"]
    _refused([*argv, "--out", str(tmp_path / "s"), "--allow-missing"], capsys, src.name, needle)
