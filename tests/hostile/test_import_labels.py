"""Hostile import labels, map and batch files, and study.toml edits (issue 32, groups 1, 2, 5).

Each case imports small hand-made sources (a robot CSV, an NDI CSV) into a fresh STUDY, which
is the world's OUT: the matrix's ``check`` then proves that nothing outside it was created,
changed or removed: no label, symlinked subject folder or batch entry writes outside STUDY.
These worlds need no generated study, so the cases run without the session's base cohort.
"""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest

from pipeline.recording.schema import JOINT_CHANNELS

from .matrix import Case, World, check, params

REPO = Path(__file__).resolve().parents[2]
NDI_MAP = REPO / "pipeline/importers/maps" / "ndi-track-csv.toml"


@pytest.fixture
def world(tmp_path) -> World:
    """Sources in ``root``, STUDY = ``out`` (not created yet); no base study is needed."""
    w = World(root=tmp_path, study=tmp_path / "study", out=tmp_path / "out")
    _robot_csv(w.root / "robot.csv")
    return w


def _robot_csv(path: Path) -> None:
    """A robot log of 20 samples at 100 Hz: time_s and the nine joint columns."""
    rows = [",".join(["time_s", *JOINT_CHANNELS])]
    rows += [",".join([f"{i / 100:.2f}"] + ["0.1"] * len(JOINT_CHANNELS)) for i in range(20)]
    path.write_text("\n".join(rows) + "\n")


def _ndi_csv(w: World) -> None:
    """An NDI Track export of one tool on port 1, 10 frames, no timestamp column."""
    head = "Port,Frame,State,Q0,Qx,Qy,Qz,Tx,Ty,Tz,Error"
    rows = [head] + [f"1,{i},OK,1,0,0,0,10,20,30,0.1" for i in range(10)]
    (w.root / "tools.csv").write_text("\n".join(rows) + "\n")


def _import(*labels: str, src: str = "robot.csv", extra: tuple[str, ...] = ()):
    return lambda w: ["import", str(w.root / src), *labels, "--out", str(w.out),
                      "--allow-missing", *extra]  # fmt: skip


def _file(name: str, text: str):
    def setup(w: World) -> None:
        (w.root / name).write_text(text)

    return setup


def _batch(*trials: str, head: str = 'study = "out"'):
    """IMPORT.toml with ``head`` as its [import] table and the given [[trial]] bodies."""
    body = "".join(f"\n[[trial]]\n{t}\n" for t in trials)
    return _file("IMPORT.toml", f"[import]\n{head}\n{body}")


def _batch_argv(w: World) -> list[str]:
    return ["import", "--batch", str(w.root / "IMPORT.toml")]


CALIB = 'subject = "sub-01"\ntask = "calib"\nsources = ["robot.csv"]\nallow_missing = true'


def _csv_map(topic: str):
    """A csv map of one /robot/joints topic, ``topic`` holding the keys to add or replace."""
    columns = "\n".join(f'{c} = "{c}"' for c in JOINT_CHANNELS)
    return _file(
        "m.toml",
        '[map]\nformat = "csv"\n[[csv.topics]]\ntopic = "/robot/joints"\nkind = "joints"\n'
        f'time_column = "time_s"\n{topic}\n[csv.topics.columns]\n{columns}\n',
    )


def _map_argv(src: str = "robot.csv"):
    def argv(w: World) -> list[str]:
        extra = ("--map", str(w.root / "m.toml"))
        return _import("--subject", "sub-01", "--task", "calib", src=src, extra=extra)(w)

    return argv


def _ndi_map(rate: str):
    def setup(w: World) -> None:
        text = NDI_MAP.read_text().replace("frame_rate_hz = 40.0", f"frame_rate_hz = {rate}")
        (w.root / "m.toml").write_text(text.replace('time = "Timestamp"', 'time = ""'))
        _ndi_csv(w)

    return setup


def _symlinked_subject(w: World) -> None:
    """STUDY/sub-01 is a symlink to a folder outside STUDY."""
    (w.root / "elsewhere").mkdir()
    w.out.mkdir()
    (w.out / "sub-01").symlink_to(w.root / "elsewhere", target_is_directory=True)


def _bids_sidecar(subject: str):
    """A BIDS folder whose one ``*_recording.json`` names ``subject``: labels are refused before
    any other part of the description is read, so the rest may stay empty."""

    def setup(w: World) -> None:
        src = w.root / "bids" / "sourcedata"
        (src / "sub-01").mkdir(parents=True)
        (w.root / "bids" / "dataset_description.json").write_text('{"Name": "x"}')
        (src / "study.toml").write_text(
            '[study]\nname = "s"\nprotocol = "nesm-gamma"\nsubjects = ["sub-01"]\n'
        )
        trial = {"subject": subject, "task": "calib", "condition": "", "run": "1"}
        (src / "sub-01" / "sub-01_task-calib_recording.json").write_text(
            json.dumps({"metadata": {"trial": trial, "devices": {}}, "streams": {}})
        )

    return setup


def _study_toml(text: str):
    def setup(w: World) -> None:
        w.out.mkdir(exist_ok=True)
        (w.out / "study.toml").write_text(text)

    return setup


def _subjects_are(*subjects: str, **keys):
    """After: study.toml reads as TOML, lists ``subjects`` and keeps ``keys`` (table -> dict)."""

    def after(w: World) -> None:
        doc = tomllib.loads((w.out / "study.toml").read_text())
        assert doc["study"]["subjects"] == list(subjects), doc
        for table, values in keys.items():
            assert doc[table] == values, doc

    return after


NOT_LABEL = "must be a label like sub-01"
CASES = [
    # 1. labels, where they enter
    Case(
        "imp-subject-escape",
        "import labels",
        "import --subject ../escape",
        _import("--subject", "../escape", "--task", "calib"),
        2,
        f"--subject: {NOT_LABEL}",
    ),
    Case(
        "imp-task-escape",
        "import labels",
        "import --task ../../../../x",
        _import("--subject", "sub-01", "--task", "../../../../x"),
        2,
        "--task: must be a task name like 'abd-frontal'",
    ),
    Case(
        "imp-batch-subject-escape",
        "import labels",
        'a batch [[trial]] subject = "../pwned"',
        _batch_argv,
        2,
        f"IMPORT.toml:trial[0].subject: {NOT_LABEL}",
        setup=_batch(CALIB.replace("sub-01", "../pwned")),
    ),
    Case(
        "imp-bids-sidecar-escape",
        "import labels",
        "a BIDS *_recording.json whose subject is ../pwned",
        lambda w: ["import", "--format", "bids", str(w.root / "bids"), "--out", str(w.out)],
        2,
        f"_recording.json:metadata.trial.subject: {NOT_LABEL}",
        setup=_bids_sidecar("../pwned"),
    ),
    Case(
        "imp-subject-symlink-out",
        "import labels",
        "STUDY/sub-01 a symlink to a folder outside STUDY",
        _import("--subject", "sub-01", "--task", "calib"),
        2,
        "outside",
        setup=_symlinked_subject,
    ),
    Case(
        "imp-task-unknown",
        "import labels",
        "import --task bogus-task",
        _import("--subject", "sub-01", "--task", "bogus-task"),
        2,
        "--task: 'bogus-task' is not a task of protocol nesm-gamma",
    ),
    Case(
        "imp-condition-unknown",
        "import labels",
        "import --task abd-frontal --condition sideways",
        _import("--subject", "sub-01", "--task", "abd-frontal", "--condition", "sideways"),
        2,
        "--condition: 'sideways' is not a condition of task abd-frontal",
    ),
    Case(
        "imp-condition-on-cor",
        "import labels",
        "import --task cor --condition locked",
        _import("--subject", "sub-01", "--task", "cor", "--condition", "locked"),
        2,
        "--condition: task cor belongs to no condition, got 'locked'",
    ),
    Case(
        "imp-condition-missing",
        "import labels",
        "import --task abd-frontal without --condition",
        _import("--subject", "sub-01", "--task", "abd-frontal"),
        2,
        "--condition: task abd-frontal needs one of baseline, locked, unlocked",
    ),
    Case(
        "imp-run-zero",
        "import labels",
        "import --run 0",
        _import("--subject", "sub-01", "--task", "calib", "--run", "0"),
        2,
        "--run: must be an integer >= 1, got 0",
    ),
    Case(
        "imp-run-negative",
        "import labels",
        "import --run -1",
        _import("--subject", "sub-01", "--task", "calib", "--run", "-1"),
        2,
        "--run: must be an integer >= 1, got -1",
    ),
    Case(
        "imp-subject-plain",
        "import labels",
        "import --subject 01 (record refuses it too)",
        _import("--subject", "01", "--task", "calib"),
        2,
        f"--subject: {NOT_LABEL}",
    ),
    Case(
        "imp-batch-condition-number",
        "import labels",
        "a batch condition = 3",
        _batch_argv,
        2,
        "IMPORT.toml:trial[0].condition: must be a string, got 3",
        setup=_batch(CALIB.replace('task = "calib"', 'task = "abd-frontal"\ncondition = 3')),
    ),
    Case(
        "rec-run-zero",
        "import labels",
        "record --run 0 (the same rule as import)",
        lambda w: [
            "record",
            "--protocol",
            "nesm-gamma",
            "--subject",
            "sub-01",
            "--task",
            "calib",
            "--run",
            "0",
            "--devices",
            "sim",
            "--out",
            str(w.out),
            "--quiet",
        ],  # fmt: skip
        2,
        "--run: must be an integer >= 1, got 0",
    ),
    # 2. map and batch values
    Case(
        "imp-map-rate-text",
        "import maps",
        'a csv map with rate_hz = "fast"',
        _map_argv(),
        2,
        "m.toml:csv.topics[0].rate_hz: must be a number, got 'fast'",
        setup=_csv_map('rate_hz = "fast"'),
    ),
    Case(
        "imp-map-scale-text",
        "import maps",
        'a csv map with scale = {theta1 = "deg"}',
        _map_argv(),
        2,
        "m.toml:csv.topics[0].scale.theta1: must be a number, got 'deg'",
        setup=_csv_map('rate_hz = 100.0\nscale = {theta1 = "deg"}'),
    ),
    Case(
        "imp-map-units-short",
        "import maps",
        "a csv map whose units are fewer than its channels",
        _map_argv(),
        2,
        "m.toml:csv.topics[0].units: needs one unit per channel (9",
        setup=_csv_map('rate_hz = 100.0\nunits = ["rad"]'),
    ),
    Case(
        "imp-map-topics-numbers",
        "import maps",
        "a csv map with csv.topics = [1, 2]",
        _map_argv(),
        2,
        "m.toml:csv.topics[0]: must be a table, got 1",
        setup=_file("m.toml", '[map]\nformat = "csv"\n[csv]\ntopics = [1, 2]\n'),
    ),
    Case(
        "imp-map-frame-rate-zero",
        "import maps",
        "an NDI map with frame_rate_hz = 0 (times from frames)",
        _map_argv("tools.csv"),
        2,
        "m.toml:ndi-csv.frame_rate_hz: must be > 0, got 0",
        setup=_ndi_map("0"),
    ),
    Case(
        "imp-map-frame-rate-negative",
        "import maps",
        "an NDI map with frame_rate_hz = -40",
        _map_argv("tools.csv"),
        2,
        "m.toml:ndi-csv.frame_rate_hz: must be > 0, got -40",
        setup=_ndi_map("-40"),
    ),
    Case(
        "imp-batch-run-text",
        "import maps",
        'a batch run = "two"',
        _batch_argv,
        2,
        "IMPORT.toml:trial[0].run: must be an integer, got 'two'",
        setup=_batch(CALIB + '\nrun = "two"'),
    ),
    Case(
        "imp-batch-format-bogus",
        "import maps",
        'a batch format = "bogus"',
        _batch_argv,
        2,
        "IMPORT.toml:trial[0].format: must be one of xdf, ndi-csv, c3d, csv, got 'bogus'",
        setup=_batch(CALIB + '\nformat = "bogus"'),
    ),
    Case(
        "imp-batch-study-number",
        "import maps",
        "a batch import.study = 5",
        _batch_argv,
        2,
        "IMPORT.toml:import.study: must be a string, got 5",
        setup=_batch(CALIB, head="study = 5"),
    ),
    # 5. study.toml is parsed and written back whole
    Case(
        "imp-study-toml-comment-bracket",
        "import study.toml",
        "a comment holding ] in the subjects list",
        _import("--subject", "sub-01", "--task", "calib"),
        0,
        "import: sub-01 calib ->",
        setup=_study_toml(
            '[study]\nname = "s"\nprotocol = "nesm-gamma"\nsubjects = [\n'
            '  "sub-02",  # was [sub-2] ]\n]\n\n[notes]\nsite = "lab ]"\n'
        ),
        after=_subjects_are("sub-01", "sub-02", notes={"site": "lab ]"}),
    ),
    Case(
        "imp-study-toml-inline-table",
        "import study.toml",
        "study as an inline table",
        _import("--subject", "sub-01", "--task", "calib"),
        0,
        "import: sub-01 calib ->",
        setup=_study_toml(
            'study = {name = "s", protocol = "nesm-gamma", subjects = ["sub-03"]}\n'
            "[synthetic]\nseed = 7\n"
        ),
        after=_subjects_are("sub-01", "sub-03", synthetic={"seed": 7}),
    ),
    Case(
        "rec-study-name-quote",
        "import study.toml",
        'record into a study folder named with a " (written into study.toml)',
        lambda w: [
            "record",
            "--protocol",
            "nesm-gamma",
            "--subject",
            "sub-01",
            "--task",
            "calib",
            "--devices",
            "sim",
            "--out",
            str(w.out / 'we"ird'),
            "--quiet",
            "--speed",
            "1000",
            "--duration",
            "0.5",
        ],  # fmt: skip
        0,
        "record: recorded",
        after=lambda w: _subjects_are("sub-01")(World(w.root, w.study, w.out / 'we"ird')),
    ),
]


@pytest.mark.parametrize("case", params(CASES))
def test_import_labels(case: Case, world: World) -> None:
    check(case, world)


def test_every_broken_key_of_a_batch_is_reported_at_once(world: World) -> None:
    """Four trials, four faults of different kinds: all four lines, nothing imported."""
    _batch(
        CALIB.replace("sub-01", "../pwned"),
        CALIB.replace('task = "calib"', 'task = "abd-frontal"\ncondition = 3'),
        CALIB + '\nrun = "two"\nformat = "bogus"',
        CALIB.replace('"calib"', '"cor"\ncondition = "locked"'),
    )(world)
    got = check(Case("all", "", "", _batch_argv, 2, "trial[0].subject"), world)
    for key in ("trial[1].condition", "trial[2].run", "trial[2].format", "trial[3].condition"):
        assert f"IMPORT.toml:{key}: " in got.stderr, got.stderr
    assert not world.out.exists()


def test_every_broken_key_of_a_map_is_reported_at_once(world: World) -> None:
    _csv_map('rate_hz = "fast"\nscale = {theta1 = "deg"}\nunits = "rad"\nscales = 1')(world)
    got = check(Case("all", "", "", _map_argv(), 2), world)
    for rule in ("rate_hz: must be a number", "scale.theta1: must be a number",
                 "units: must be a list", "scales: unknown key"):  # fmt: skip
        assert f"m.toml:csv.topics[0].{rule}" in got.stderr, got.stderr
