"""Hostile study folders: study.toml, subject labels, the files present, seen by validate and run."""

from __future__ import annotations

import shutil

import pandas as pd
import pytest

from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR

from .matrix import Case, World, check, params

TASK_TRIALS = [
    f"cond-{c}_task-{t}"
    for c in ("baseline", "unlocked", "locked")
    for t in ("abd-frontal", "flex-sagittal", "flex-horizontal")
]


def _study_toml(text: str):
    return lambda w: w.replace(w.study / "study.toml", text)


def _subjects(labels: str):
    return _study_toml(f'[study]\nname = "s"\nprotocol = "nesm-gamma"\nsubjects = {labels}\n')


def _protocol_copy(w: World) -> None:
    """README step 2: the shipped protocol copied into the study and named by its path."""
    shutil.copy(PROTOCOLS_DIR / "nesm-gamma.toml", w.study / "protocol.toml")
    w.replace(
        w.study / "study.toml",
        '[study]\nname = "s"\nprotocol = "protocol.toml"\nsubjects = ["sub-01"]\n',
    )


def _remove(name: str):
    return lambda w: w.trial(name).unlink()


def _add_file(w: World) -> None:
    (w.study / "sub-01" / "sub-01_task-foo.mcap").write_bytes(b"x")


def _no_subject_folder(w: World) -> None:
    shutil.rmtree(w.study / "sub-01")


def _subject_folder_is_file(w: World) -> None:
    shutil.rmtree(w.study / "sub-01")
    (w.study / "sub-01").write_text("not a folder")


def _empty_trials(names):
    def setup(w: World) -> None:
        for name in names:
            w.replace(w.trial(name), b"")

    return setup


def _every_exclusion_listed(w: World) -> None:
    """All task trials failed: qc.csv, the tables and a report listing the exclusions exist."""
    qc = pd.read_csv(w.out / "tables" / "qc.csv")
    assert (qc["code"] == "unreadable").sum() == len(TASK_TRIALS)
    assert (w.out / "report.html").is_file() and (w.out / "report.pdf").is_file()
    html = (w.out / "report.html").read_text()
    assert html.count("unreadable") >= len(TASK_TRIALS)
    assert len(pd.read_csv(w.out / "tables" / "kinematics.csv")) == 0


def _no_subjects_run(w: World) -> None:
    qc = pd.read_csv(w.out / "tables" / "qc.csv")
    assert set(qc["code"]) == {"bad-subject-label"}


VALIDATE = lambda w: ["validate", str(w.study)]  # noqa: E731
RUN = lambda w: ["run", str(w.study), "--out", str(w.out), "--jobs", "1", "--quiet", "--no-report"]  # noqa: E731
RUN_REPORT = lambda w: RUN(w)[:-1]  # noqa: E731

# name: (input, setup, validate (exit, text), run (exit, text or qc code, is a qc code))
STUDIES = {
    "no-study-toml": (
        "study.toml missing",
        lambda w: (w.study / "study.toml").unlink(),
        (2, "study.toml: missing"),
        (2, "study.toml: missing", False),
    ),
    "study-toml-binary": (
        "study.toml of binary bytes",
        lambda w: w.replace(w.study / "study.toml", b"\xff\xfe\x00\x01"),
        (2, "not valid TOML"),
        (2, "not valid TOML", False),
    ),
    "study-toml-invalid": (
        "study.toml with a syntax error",
        _study_toml("[study\n"),
        (2, "not valid TOML"),
        (2, "not valid TOML", False),
    ),
    "no-study-table": (
        "study.toml without [study]",
        _study_toml("x = 1\n"),
        (2, "missing table [study]"),
        (2, "missing table [study]", False),
    ),
    "unknown-key": (
        "an unknown key in [study]",
        _study_toml('[study]\nprotocol = "nesm-gamma"\nsubjects = ["sub-01"]\nx = 1\n'),
        (2, "study.x: unknown key"),
        (2, "study.x: unknown key", False),
    ),
    "no-protocol-key": (
        "[study] without protocol",
        _study_toml('[study]\nsubjects = ["sub-01"]\n'),
        (2, "study.protocol: missing key"),
        (2, "study.protocol: missing key", False),
    ),
    "subjects-empty": (
        "subjects = []",
        _subjects("[]"),
        (2, "non-empty list"),
        (2, "non-empty list", False),
    ),
    "subjects-string": (
        "subjects a string, not a list",
        _subjects('"sub-01"'),
        (2, "non-empty list"),
        (2, "non-empty list", False),
    ),
    "labels-all-invalid": (
        "every subject label invalid",
        _subjects('["01", "sub_02"]'),
        (1, "is not a subject label"),
        (1, "bad-subject-label", True),
    ),
    "label-traversal": (
        "a label naming ../",
        _subjects('["sub-01", "../../etc"]'),
        (1, "is not a subject label"),
        (1, "bad-subject-label", True),
    ),
    "label-number": (
        "a label that is a number",
        _subjects('["sub-01", 1]'),
        (1, "is not a subject label"),
        (1, "bad-subject-label", True),
    ),
    "label-duplicate": (
        "a subject listed twice",
        _subjects('["sub-01", "sub-01"]'),
        (2, "duplicate subject label"),
        (2, "duplicate subject label", False),
    ),
    "protocol-unknown": (
        "protocol name not shipped",
        _study_toml('[study]\nprotocol = "nope"\nsubjects = ["sub-01"]\n'),
        (2, "no such protocol file"),
        (2, "no such protocol file", False),
    ),
    "protocol-missing-path": (
        "protocol path to no file",
        _study_toml('[study]\nprotocol = "x/p.toml"\nsubjects = ["sub-01"]\n'),
        (2, "no such protocol file"),
        (2, "no such protocol file", False),
    ),
    "protocol-copied": (
        "README step 2: protocol copied into the study",
        _protocol_copy,
        (2, "protocol.reference_results"),
        (2, "protocol.reference_results", False),
    ),
    "missing-trial": (
        "one task trial missing",
        _remove(TASK_TRIALS[4]),
        (1, "missing"),
        (1, "missing-trial", True),
    ),
    "missing-calib": (
        "the calib trial missing",
        _remove("task-calib"),
        (1, "missing"),
        (1, "no-calibration", True),
    ),
    "missing-cor": (
        "the cor trial missing",
        _remove("task-cor"),
        (1, "missing"),
        (1, "no-calibration", True),
    ),
    "missing-mvc": (
        "one MVC trial missing",
        _remove("task-mvc-TD"),
        (1, "missing"),
        (1, "missing-trial", True),
    ),
    "unexpected-file": (
        "a file no protocol trial names",
        _add_file,
        (0, "not a trial of this protocol"),
        (0, "unexpected-file", True),
    ),
    "no-subject-folder": (
        "the subject folder missing",
        _no_subject_folder,
        (1, "missing"),
        (1, "missing-trial", True),
    ),
    "subject-folder-file": (
        "the subject folder is a file",
        _subject_folder_is_file,
        (1, "missing"),
        (1, "missing-trial", True),
    ),
    "extra-subject": (
        "a listed subject without recordings",
        _subjects('["sub-01", "sub-02"]'),
        (1, "sub-02"),
        (1, "missing-trial", True),
    ),
    "mvc-copied": (
        "mvc-MD replaced by a byte copy of mvc-TD (a result for those bytes is cached)",
        lambda w: w.replace(w.trial("task-mvc-MD"), w.trial("task-mvc-TD").read_bytes()),
        (1, "metadata trial.task"),
        (1, "metadata-mismatch", True),
    ),
    "calib-unreadable": (
        "the calib trial empty",
        _empty_trials(["task-calib"]),
        (1, "empty file"),
        (1, "no-calibration", True),
    ),
    "every-task-fails": (
        "every task trial empty",
        _empty_trials(TASK_TRIALS),
        (1, "empty file"),
        (1, "unreadable", True),
    ),
}

AFTER = {"every-task-fails": _every_exclusion_listed, "labels-all-invalid": _no_subjects_run}


def _cases() -> list[Case]:
    cases = []
    for name, (what, setup, (v_code, v_text), (r_code, r_text, is_qc)) in STUDIES.items():
        cases.append(
            Case(
                f"study-{name}-validate",
                "study folders",
                what,
                VALIDATE,
                v_code,
                v_text,
                setup=setup,
            )
        )
        cases.append(
            Case(
                f"study-{name}-run",
                "study folders",
                what,
                RUN_REPORT if name in AFTER else RUN,
                r_code,
                "" if is_qc else r_text,
                qc=r_text if is_qc else "",
                setup=setup,
                warm=True,
                after=AFTER.get(name),
            )
        )
    cases.append(
        Case(
            "study-label-path-once-validate",
            "study folders",
            "a bad label: its place printed once",
            VALIDATE,
            1,
            "error: " + "{study}/study.toml:study.subjects[0]: '01' is not a subject label",
            setup=_subjects('["01", "sub-01"]'),
        )
    )
    cases.append(
        Case(
            "study-path-missing-validate",
            "study folders",
            "STUDY does not exist",
            lambda w: ["validate", str(w.root / "nope")],
            2,
            "no such directory",
        )
    )
    cases.append(
        Case(
            "study-path-missing-run",
            "study folders",
            "STUDY does not exist",
            lambda w: ["run", str(w.root / "nope"), "--out", str(w.out)],
            2,
            "no such directory",
        )
    )
    cases.append(
        Case(
            "study-path-file-validate",
            "study folders",
            "STUDY is a file",
            lambda w: ["validate", str(w.study / "study.toml")],
            2,
            "not a study folder",
        )
    )
    cases.append(
        Case(
            "study-path-file-run",
            "study folders",
            "STUDY is a file",
            lambda w: ["run", str(w.study / "study.toml"), "--out", str(w.out)],
            2,
            "not a study folder",
        )
    )
    return cases


CASES = _cases()


@pytest.mark.parametrize("case", params(CASES))
def test_study(case: Case, world: World) -> None:
    check(case, world)
