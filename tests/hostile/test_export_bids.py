"""Hostile exports and BIDS imports: stale folders, foreign runs, damaged datasets.

Each case works on a two-trial copy of the base study (calib, and abd-frontal locked with robot,
tracker, EMG and sync events), so an export takes a second or two; a dataset to damage is copied (hard links,
damage replaces a file) from one export made per session.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from pipeline.export.bids import export_bids
from pipeline.recording.reader import load_recording
from pipeline.recording.writer import RecordingWriter

from .matrix import Case, World, check, params

TASK = "sub-01_cond-locked_task-abd-frontal.mcap"  # robot, tracker, EMG and sync events
KEEP = ("sub-01_task-calib.mcap", TASK)
_EXPORT: dict[str, Path] = {}


def _small(w: World) -> None:
    """Leave the study two trials (unlinking the others leaves the base study intact)."""
    for path in (w.study / "sub-01").glob("*.mcap"):
        if path.name not in KEEP:
            path.unlink()


def _base_export(w: World) -> Path:
    """One export of the two-trial study per session (read it, never write into it)."""
    if "bids" not in _EXPORT or not _EXPORT["bids"].is_dir():
        root = Path(tempfile.mkdtemp(prefix="hostile-export-"))
        export_bids(w.study, root / "bids")
        _EXPORT["bids"] = root / "bids"
    return _EXPORT["bids"]


def _dataset(w: World) -> Path:
    """A copy of the session's export in OUT/bids (hard links: damage must replace a file)."""
    _small(w)
    shutil.copytree(_base_export(w), w.out / "bids", copy_function=os.link)
    return w.out / "bids"


def _export(*extra: str, out: str = "bids"):
    return lambda w: ["export", str(w.study), "--to", "bids", str(w.out / out), *extra]


def _import(w: World) -> list[str]:
    return ["import", "--format", "bids", str(w.out / "bids"), "--out", str(w.out / "study")]


def _digests(folder: Path) -> dict[str, str]:
    return {
        p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


# -- setups -------------------------------------------------------------------------------------


def _stale(w: World) -> None:
    _small(w)
    shutil.copytree(_base_export(w), w.out / "bids", copy_function=os.link)
    (w.study / "sub-01" / TASK).unlink()  # the trial is deleted since


def _no_stale(w: World) -> None:
    left = [p.name for p in (w.out / "bids").rglob("*abdfrontal*")]
    assert left == [], left
    assert [p.name for p in w.out.iterdir()] == ["bids"]  # no staging folder left


def _foreign_folder(w: World) -> None:
    _small(w)
    (w.out / "bids").mkdir(parents=True)
    (w.out / "bids" / "notes.txt").write_text("mine")


def _results(cycles: bytes | None, hashes=None):
    """OUT/run: the base run's manifest (hashes edited by ``hashes``) and a cycles.csv."""

    def setup(w: World) -> None:
        _small(w)
        run = w.out / "run"
        (run / "tables").mkdir(parents=True)
        doc = json.loads((w.base_out / "manifest.json").read_text())
        doc["inputs"] = {
            k: v
            for k, v in doc["inputs"].items()
            if not k.startswith("recording/") or k.endswith(KEEP)
        }
        if hashes is not None:
            doc["inputs"] = hashes(doc["inputs"])
        (run / "manifest.json").write_text(json.dumps(doc))
        if cycles is not None:
            (run / "tables" / "cycles.csv").write_bytes(cycles)

    return setup


def _other_study(inputs: dict) -> dict:
    key = f"recording/sub-01/{TASK}"
    return {**inputs, key: "0" * 64}


def _twice_identical(w: World) -> None:
    export_bids(w.study, w.out / "second")
    first, second = _digests(w.out / "bids"), _digests(w.out / "second")
    assert first == second and len(first) > 20


def _rewrite_task(w: World, edit) -> None:
    """Write the task trial again with ``edit(streams)`` applied to its {topic: arrays} (and
    kinds, channels, units, rates), through the project's writer."""
    _small(w)
    path = w.study / "sub-01" / TASK
    rec = load_recording(path)
    path.unlink()
    streams = {
        topic: {
            "spec": (s.kind, s.channels, s.units, s.nominal_rate_hz),
            "time_s": s.time_s, "data": s.data, "valid": s.valid,
        }
        for topic, s in rec.streams.items()
    }  # fmt: skip
    edit(streams)
    t0 = min(float(v["time_s"][0]) for v in streams.values() if len(v["time_s"]))
    with RecordingWriter(path, trial=dict(rec.metadata["trial"]), devices=rec.devices) as wr:
        for topic, v in sorted(streams.items()):
            kind, channels, units, rate = v.pop("spec")
            wr.add_stream(topic, kind=kind, channels=channels, units=units, nominal_rate_hz=rate)
            v["host_time_s"] = v["time_s"] - t0
        wr.write_streams(streams)


def _add_ref(streams: dict) -> None:
    t = streams["/robot/joints"]["time_s"][:300]
    ref = np.random.default_rng(0).normal(size=(t.size, 3)).astype(np.float32)
    streams["/c3d/REF"] = {
        "spec": ("emg", ("x", "y", "z"), ("m",) * 3, 100.0),
        "time_s": t, "data": ref, "valid": np.ones(t.size, bool),
    }  # fmt: skip


def _cut_ua(streams: dict) -> None:
    ua = streams["/aurora/UA"]
    for key in ("time_s", "data", "valid"):
        ua[key] = ua[key][:-4]


def _extra_topic(w: World) -> None:
    """The task trial with an imported trial's extra topic /c3d/REF (3 float32 channels)."""
    _rewrite_task(w, _add_ref)


def _short_tracker(w: World) -> None:
    """The task trial with the UA sensor 4 samples shorter than its siblings."""
    _rewrite_task(w, _cut_ua)


def _round_trip(w: World) -> None:
    """Imported again, every stream of the task trial comes back exactly."""
    from pipeline.cli import main

    assert (
        main(["import", "--format", "bids", str(w.out / "bids"), "--out", str(w.out / "again")])
        == 0
    )
    name = f"sub-01/{TASK}"
    a, b = load_recording(w.study / name), load_recording(w.out / "again" / name)
    assert sorted(a.streams) == sorted(b.streams)
    for topic, s in a.streams.items():
        r = b.streams[topic]
        np.testing.assert_array_equal(r.time_s, s.time_s)
        np.testing.assert_array_equal(r.data, s.data)
        np.testing.assert_array_equal(r.valid, s.valid)


def _damage(edit):
    """A copy of the export with ``edit(bids_root)`` applied (replacing files, never writing)."""

    def setup(w: World) -> None:
        edit(_dataset(w))

    return setup


def _truncate_gz(root: Path) -> None:
    (path,) = root.glob("sourcedata/sub-01/*abdfrontal_acq-locked_emg.tsv.gz")
    data = path.read_bytes()
    path.unlink()
    path.write_bytes(data[: len(data) // 2])


def _rate_zero(root: Path) -> None:
    (path,) = root.glob("sourcedata/sub-01/*abdfrontal_acq-locked_recording.json")
    doc = json.loads(path.read_text())
    doc["streams"]["/emg/raw"]["nominal_rate_hz"] = 0
    path.unlink()
    path.write_text(json.dumps(doc))


def _events_value_2(root: Path) -> None:
    (path,) = root.glob("sub-01/motion/*abdfrontal*robot*_events.tsv")
    lines = path.read_text().splitlines()
    head, first = lines[0].split("\t"), lines[1].split("\t")
    first[head.index("value")] = "2"
    path.unlink()
    path.write_text("\n".join([lines[0], "\t".join(first), *lines[2:]]) + "\n")


def _failed_then_fixed(w: World) -> None:
    from pipeline.cli import main

    root = _dataset(w)
    (path,) = root.glob("sourcedata/sub-01/*abdfrontal_acq-locked_emg.tsv.gz")
    good = path.read_bytes()
    _truncate_gz(root)
    assert main(_import(w)) == 1
    path.unlink()
    path.write_bytes(good)


def _nothing_left(w: World) -> None:
    assert not (w.out / "study").exists()
    assert sorted(p.name for p in w.out.iterdir()) == ["bids"]  # no staging folder


def _foreign(truncate: bool = False, template: str = ""):
    """OUT/foreign: a BIDS EMG dataset of "other software" (one 2-s EDF at 1 kHz), its EDF cut
    in half with ``truncate``, and a map whose subject template is ``template``."""
    from pipeline.export.edf import edf_bytes

    def setup(w: World) -> None:
        root = w.out / "foreign"
        emg = root / "sub-01" / "emg"
        emg.mkdir(parents=True)
        (root / "dataset_description.json").write_text('{"Name": "x", "BIDSVersion": "1.11.0"}')
        x = np.sin(np.arange(2000) / 50.0) * 1e-3
        data = edf_bytes([{"label": "EMG1", "unit": "V", "data": x, "range": (-1e-3, 1e-3)}],
                         1000.0, "x")  # fmt: skip
        (emg / "sub-01_task-x_emg.edf").write_bytes(data[: len(data) // 2] if truncate else data)
        (emg / "sub-01_task-x_channels.tsv").write_text("name\ttype\tunits\nEMG1\tEMG\tV\n")
        (emg / "sub-01_task-x_emg.json").write_text('{"SamplingFrequency": 1000}')
        if template:
            (w.out / "map.toml").write_text(
                f'[map]\nformat = "bids"\n[bids.entities]\nsubject = "{template}"\n'
            )

    return setup


def _foreign_import(*extra: str):
    return lambda w: ["import", "--format", "bids", str(w.out / "foreign"), "--out",
                      str(w.out / "study"), "--allow-missing", *[e.format(out=w.out) for e in extra]]  # fmt: skip


def _nothing_imported(w: World) -> None:
    assert not (w.out / "study").exists() and not (w.root / "x").exists()
    assert not [p for p in w.out.iterdir() if p.name.startswith(".")]  # no staging folder


CASES = [
    Case("export-stale-trial", "export", "re-export after a trial was deleted", _export(), 0,
         "exported 1 trial(s)", setup=_stale, after=_no_stale),
    Case("export-foreign-folder", "export", "OUTDIR holds files that are no export", _export(), 2,
         "not empty and not an earlier export; give --force", setup=_foreign_folder),
    Case("export-holds-study", "export", "OUTDIR is the folder that contains the study",
         lambda w: ["export", str(w.study), "--to", "bids", str(w.root)], 2,
         "the export folder must not contain", setup=_small),
    Case("export-results-garbage", "export", "--results with a binary cycles.csv",
         _export("--results", "{run}"), 2, "cycles.csv: not a cycles table",
         setup=_results(b"\xff\xfe\x00\x81garbage\x00")),
    Case("export-results-no-columns", "export", "--results with a cycles.csv without its columns",
         _export("--results", "{run}"), 2, "not a cycles table (no column subject",
         setup=_results(b"a;b\n1;2\n")),
    Case("export-results-other-study", "export", "--results of a run on another study",
         _export("--results", "{run}"), 2, "a run on another study",
         setup=_results(b"", hashes=_other_study)),
    Case("export-twice-identical", "export", "two exports into fresh folders", _export(), 0,
         "exported 2 trial(s)", setup=_small, after=_twice_identical),
    Case("export-extra-topic", "export", "an imported trial's extra topic /c3d/REF", _export(), 0,
         "exported 2 trial(s)", setup=_extra_topic, after=_round_trip),
    Case("export-short-tracker", "export", "a tracker sensor 4 samples shorter than the others",
         _export(), 0, "exported 2 trial(s)", setup=_short_tracker, after=_round_trip),
    Case("bids-in-truncated-gz", "BIDS import", "the lossless EMG .tsv.gz cut in half", _import, 1,
         "not a readable TSV of numbers", setup=_damage(_truncate_gz), after=_nothing_left),
    Case("bids-in-rate-zero", "BIDS import", "nominal_rate_hz 0 in a recording.json", _import, 1,
         "nominal_rate_hz 0 must be finite and > 0", setup=_damage(_rate_zero),
         after=_nothing_left),
    Case("bids-in-events-value-2", "BIDS import", "a robot trigger event of level 2", _import, 1,
         "cannot rebuild the recording", setup=_damage(_events_value_2), after=_nothing_left),
    Case("bids-in-foreign-cut-edf", "BIDS import", "another software's EDF cut in half",
         _foreign_import(), 1, "truncated or empty", setup=_foreign(truncate=True),
         after=_nothing_imported),
    Case("bids-in-foreign-escape", "BIDS import", "a map whose subject template is ../../x",
         _foreign_import("--map", "{out}/map.toml"), 1,
         "its trial labels break the label rule", setup=_foreign(template="../../x"),
         after=_nothing_imported),
    Case("bids-in-rerun", "BIDS import", "a rerun after a failed import into the same STUDY",
         _import, 0, "recording(s) written into", setup=_failed_then_fixed),
]  # fmt: skip


@pytest.mark.parametrize("case", params(CASES))
def test_export_bids(case: Case, world: World) -> None:
    argv = case.argv
    run = str(world.out / "run")
    case = Case(**{**case.__dict__, "argv": lambda w: [a.replace("{run}", run) for a in argv(w)]})
    check(case, world)
