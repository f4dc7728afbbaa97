"""Hostile command lines: every command given values it must refuse in one line."""

from __future__ import annotations

import json

import pytest

from .matrix import Case, World, check, invoke, params

COHORT = "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
MODEL = "pipeline/kinds/shoulder/protocols/devices/nesm-gamma.toml"
TRIAL = "sub-01/sub-01_task-calib.mcap"


def _file(name: str, data: bytes = b"x"):
    def setup(w: World) -> None:
        (w.root / name).write_bytes(data)

    return setup


def _cohort(text: str):
    def setup(w: World) -> None:
        (w.root / "cohort.toml").write_text(f'extends = "{_repo()}/{COHORT}"\n{text}')

    return setup


def _repo() -> str:
    from pathlib import Path

    return str(Path(__file__).resolve().parents[2])


def _record(
    *extra: str,
    out: str = "",
    speed: str = "1000",
    subject: str = "sub-01",
    protocol: str = "nesm-gamma",
):
    return lambda w: [
        "record", "--protocol", protocol.format(root=w.root), "--subject", subject,
        "--task", "calib", "--devices", "sim", "--out", str(w.root / out) if out else str(w.out),
        "--speed", speed, "--quiet", *extra,
    ]  # fmt: skip


def _rec_devices(*devices: str):
    return lambda w: [
        "record", "--protocol", "nesm-gamma", "--subject", "sub-01", "--task", "calib",
        "--out", str(w.out), "--quiet", "--devices", *devices,
    ]  # fmt: skip


def _pose(*values: str):
    return lambda w: ["kinematics", f"{_repo()}/{MODEL}", "--pose", *values]


def _synth(*extra: str, out="out"):
    return lambda w: ["synth", "--cohort", f"{_repo()}/{COHORT}", "--subjects", "1",
                      "--out", str(w.root / out), *extra]  # fmt: skip


def _no_ground_truth(w: World) -> None:
    assert not (w.root / "out" / "ground_truth").exists()
    assert not (w.root / "out").exists() or not any((w.root / "out").iterdir())


NINE = ["0"] * 9
CASES = [
    # synth
    Case(
        "cmd-synth-seed-negative",
        "commands",
        "synth --seed -1",
        _synth("--seed", "-1"),
        2,
        "--seed must be",
        after=_no_ground_truth,
    ),
    Case(
        "cmd-synth-subjects-zero",
        "commands",
        "synth --subjects 0",
        lambda w: [
            "synth",
            "--cohort",
            f"{_repo()}/{COHORT}",
            "--subjects",
            "0",
            "--out",
            str(w.root / "out"),
        ],
        2,
        "--subjects must be",
        after=_no_ground_truth,
    ),
    Case(
        "cmd-synth-jobs-zero",
        "commands",
        "synth --jobs 0",
        _synth("--jobs", "0"),
        2,
        "--jobs must be",
        after=_no_ground_truth,
    ),
    Case(
        "cmd-synth-cohort-missing",
        "commands",
        "synth --cohort of no file",
        lambda w: ["synth", "--cohort", str(w.root / "none.toml"), "--out", str(w.root / "o")],
        2,
        "no such cohort spec",
    ),
    Case(
        "cmd-synth-cohort-binary",
        "commands",
        "synth --cohort of binary bytes",
        lambda w: ["synth", "--cohort", str(w.root / "b.toml"), "--out", str(w.root / "o")],
        2,
        "not valid TOML",
        setup=_file("b.toml", b"\xff\xfe\x00"),
    ),
    Case(
        "cmd-synth-cohort-unknown-key",
        "commands",
        "a cohort spec with an unknown key",
        lambda w: ["synth", "--cohort", str(w.root / "cohort.toml"), "--out", str(w.root / "o")],
        2,
        "tracker.noise_typo: unknown key",
        setup=_cohort("[tracker]\nnoise_typo = 1.0\n"),
    ),
    Case(
        "cmd-synth-cohort-unknown-section",
        "commands",
        "a cohort spec with an unknown table",
        lambda w: ["synth", "--cohort", str(w.root / "cohort.toml"), "--out", str(w.root / "o")],
        2,
        "trackr: unknown key",
        setup=_cohort("[trackr]\nx = 1.0\n"),
    ),
    Case(
        "cmd-synth-out-file",
        "commands",
        "synth --out an existing file",
        _synth(out="f"),
        2,
        "exists and is not empty",
        setup=_file("f"),
    ),
    Case(
        "cmd-synth-out-study",
        "commands",
        "synth --out a real (non-generated) study",
        lambda w: [
            "synth",
            "--cohort",
            f"{_repo()}/{COHORT}",
            "--subjects",
            "1",
            "--out",
            str(w.study),
            "--force",
        ],
        2,
        "not a generated study",
        setup=lambda w: w.replace(
            w.study / "study.toml", '[study]\nprotocol = "nesm-gamma"\nsubjects = ["sub-01"]\n'
        ),
    ),
    # replay
    Case(
        "cmd-replay-missing",
        "commands",
        "replay a missing file",
        lambda w: ["replay", str(w.root / "none.mcap")],
        2,
        "no such file",
    ),
    Case(
        "cmd-replay-text",
        "commands",
        "replay a text file",
        lambda w: ["replay", str(w.root / "t.mcap")],
        1,
        "not an MCAP recording",
        setup=_file("t.mcap", b"hello"),
    ),
    Case(
        "cmd-replay-speed-inf",
        "commands",
        "replay --speed inf",
        lambda w: ["replay", str(w.study / TRIAL), "--speed", "inf"],
        2,
        "--speed must be",
    ),
    Case(
        "cmd-replay-speed-nan",
        "commands",
        "replay --speed nan",
        lambda w: ["replay", str(w.study / TRIAL), "--speed", "nan"],
        2,
        "--speed must be",
    ),
    Case(
        "cmd-replay-speed-zero",
        "commands",
        "replay --speed 0",
        lambda w: ["replay", str(w.study / TRIAL), "--speed", "0"],
        2,
        "--speed must be",
    ),
    Case(
        "cmd-replay-speed-negative",
        "commands",
        "replay --speed -2",
        lambda w: ["replay", str(w.study / TRIAL), "--speed", "-2"],
        2,
        "--speed must be",
    ),
    Case(
        "cmd-replay-directory",
        "commands",
        "replay a directory",
        lambda w: ["replay", str(w.study)],
        1,
        "is a directory",
    ),
    # record
    Case(
        "cmd-record-udp-port",
        "commands",
        "record --devices udp:99999",
        _rec_devices("udp:99999"),
        2,
        "port",
    ),
    Case(
        "cmd-record-udp-port-text",
        "commands",
        "record --devices udp:abc",
        _rec_devices("udp:abc"),
        2,
        "port",
    ),
    Case(
        "cmd-record-unknown-device",
        "commands",
        "record --devices bogus",
        _rec_devices("bogus"),
        2,
        "bogus",
    ),
    Case(
        "cmd-record-out-file",
        "commands",
        "record --out an existing file",
        _record(out="f"),
        2,
        "not a folder",
        setup=_file("f"),
    ),
    Case(
        "cmd-record-duration-negative",
        "commands",
        "record --duration -5",
        _record("--duration", "-5"),
        2,
        "--duration must be",
    ),
    Case(
        "cmd-record-duration-nan",
        "commands",
        "record --duration nan",
        _record("--duration", "nan"),
        2,
        "--duration must be",
    ),
    Case(
        "cmd-record-speed-zero",
        "commands",
        "record --speed 0",
        _record(speed="0"),
        2,
        "--speed must be",
    ),
    Case(
        "cmd-record-speed-inf",
        "commands",
        "record --speed inf",
        _record(speed="inf"),
        2,
        "--speed must be",
    ),
    Case(
        "cmd-record-subject-plain",
        "commands",
        "record --subject 01",
        _record(subject="01"),
        2,
        "label like sub-01",
    ),
    Case(
        "cmd-record-protocol-missing",
        "commands",
        "record --protocol of no file",
        _record(protocol="{root}/p.toml"),
        2,
        "no such protocol file",
    ),
    # kinematics
    Case(
        "cmd-kin-pose-nan",
        "commands",
        "kinematics --pose nan ...",
        _pose("nan", *NINE[1:]),
        2,
        "--pose values must be finite",
    ),
    Case(
        "cmd-kin-pose-inf",
        "commands",
        "kinematics --pose inf ...",
        _pose("inf", *NINE[1:]),
        2,
        "--pose values must be finite",
    ),
    Case(
        "cmd-kin-pose-count",
        "commands",
        "kinematics --pose with too few values",
        _pose("0", "0"),
        2,
        "--pose needs 9 values",
    ),
    Case(
        "cmd-kin-model-binary",
        "commands",
        "kinematics on a binary TOML",
        lambda w: ["kinematics", str(w.root / "m.toml"), "--pose", *NINE],
        2,
        "m.toml",
        setup=_file("m.toml", b"\xff\xfe\x00\x01"),
    ),
    Case(
        "cmd-kin-model-missing",
        "commands",
        "kinematics on a missing model",
        lambda w: ["kinematics", str(w.root / "none.toml"), "--pose", *NINE],
        2,
        "none.toml",
    ),
    Case(
        "cmd-kin-model-directory",
        "commands",
        "kinematics on a directory",
        lambda w: ["kinematics", str(w.study), "--pose", *NINE],
        2,
        "study",
    ),
    Case(
        "cmd-kin-samples-few",
        "commands",
        "kinematics --samples 1",
        lambda w: ["kinematics", f"{_repo()}/{MODEL}", "--out", str(w.out), "--samples", "1"],
        2,
        "--samples must be at least 10",
    ),
    Case(
        "cmd-kin-no-mode",
        "commands",
        "kinematics without --out or --pose",
        lambda w: ["kinematics", f"{_repo()}/{MODEL}"],
        2,
        "give --out OUT",
    ),
    # inspect, validate, run
    Case(
        "cmd-inspect-missing",
        "commands",
        "inspect a missing file",
        lambda w: ["inspect", str(w.root / "none.mcap")],
        2,
        "no such file",
    ),
    Case(
        "cmd-inspect-directory",
        "commands",
        "inspect a directory",
        lambda w: ["inspect", str(w.study)],
        1,
        "is a directory",
    ),
    Case(
        "cmd-validate-file",
        "commands",
        "validate a file",
        lambda w: ["validate", str(w.study / TRIAL)],
        2,
        "not a study folder",
    ),
    Case(
        "cmd-run-jobs-zero",
        "commands",
        "run --jobs 0",
        lambda w: ["run", str(w.study), "--out", str(w.out), "--jobs", "0"],
        2,
        "--jobs must be at least 1",
    ),
    Case(
        "cmd-run-representative-unknown",
        "commands",
        "run --representative sub-99",
        lambda w: ["run", str(w.study), "--out", str(w.out), "--representative", "sub-99"],
        2,
        "--representative sub-99",
    ),
    Case(
        "cmd-run-subjects-unknown",
        "commands",
        "run --subjects sub-01,sub-99",
        lambda w: ["run", str(w.study), "--out", str(w.out), "--subjects", "sub-01,sub-99"],
        2,
        "sub-99 not a subject of the study",
    ),
    Case(
        "cmd-run-workers-local",
        "commands",
        "run --workers 2 without --executor dask",
        lambda w: ["run", str(w.study), "--out", str(w.out), "--workers", "2"],
        2,
        "need --executor dask",
    ),
    Case("cmd-no-command", "commands", "exocompat without a command", lambda w: [], 2, "usage"),
    Case(
        "cmd-unknown-command",
        "commands",
        "an unknown command",
        lambda w: ["frobnicate"],
        2,
        "invalid choice",
    ),
    Case(
        "cmd-run-no-out",
        "commands",
        "run without --out",
        lambda w: ["run", str(w.study)],
        2,
        "--out",
    ),
]


@pytest.mark.parametrize("case", params(CASES))
def test_command(case: Case, world: World) -> None:
    check(case, world)


def test_inspect_json_is_valid_json_with_problems(world: World) -> None:
    """--json prints one parseable object even when the file has problems (NaN-free)."""
    path = world.study / "sub-01" / "sub-01_cond-locked_task-abd-frontal.mcap"
    world.replace(path, path.read_bytes()[: len(path.read_bytes()) // 2])
    got = invoke(["inspect", str(path), "--json"])
    assert got.code == 1
    doc = json.loads(got.stdout, parse_constant=lambda c: pytest.fail(f"{c} in JSON"))
    assert doc["recovered"] and doc["problems"]
