"""Hostile protocols: a study naming a broken protocol file, seen by validate and run.

Each case copies the shipped protocol beside the study (its reference results named by an
absolute path), breaks it, and points study.toml at it. Every case fails before any recording is
processed, so ``run`` is as quick as ``validate``.
"""

from __future__ import annotations

import os

import pytest

from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR

from .matrix import Case, World, check, params

SHIPPED = (PROTOCOLS_DIR / "nesm-gamma.toml").read_text(encoding="utf-8")
REFERENCE = PROTOCOLS_DIR / "reference" / "nesm-gamma-2023.toml"


def _use(w: World, path) -> None:
    w.replace(
        w.study / "study.toml",
        f'[study]\nname = "s"\nprotocol = "{path}"\nsubjects = ["sub-01"]\n',
    )


def _edit(*pairs: tuple[str, str]):
    """The shipped protocol with each ``old`` text replaced by ``new`` (each must occur)."""

    def setup(w: World) -> None:
        text = SHIPPED.replace('"reference/nesm-gamma-2023.toml"', f'"{REFERENCE}"')
        for old, new in pairs:
            assert old in text, old
            text = text.replace(old, new, 1)
        (w.root / "proto.toml").write_text(text, encoding="utf-8")
        _use(w, w.root / "proto.toml")

    return setup


def _raw(data: bytes):
    def setup(w: World) -> None:
        (w.root / "proto.toml").write_bytes(data)
        _use(w, w.root / "proto.toml")

    return setup


def _reference(data: bytes):
    def setup(w: World) -> None:
        (w.root / "ref.toml").write_bytes(data)
        _edit((f'"{REFERENCE}"', f'"{w.root / "ref.toml"}"'))(w)

    return setup


def _special(kind: str):
    def setup(w: World) -> None:
        path = w.root / "proto.toml"
        if kind == "fifo":
            os.mkfifo(path)
        elif kind == "dir":
            path.mkdir()
        else:
            os.symlink("/dev/zero", path)
        _use(w, path)

    return setup


REF = f'"{REFERENCE}"'
# name: (input, setup, expected text in the error)
PROTOCOLS = {
    "binary": ("binary bytes", _raw(b"\xff\xfe\x00\x01"), "not valid TOML"),
    "syntax": ("a TOML syntax error", _raw(b"[protocol\n"), "not valid TOML"),
    "empty": ("an empty file", _raw(b""), "missing key"),
    "fifo": ("a FIFO", _special("fifo"), "not a regular file"),
    "dev-zero": ("a symlink to /dev/zero", _special("zero"), "not a regular file"),
    "directory": ("a directory", _special("dir"), "not a regular file"),
    "unknown-top-key": (
        "an unknown top-level key",
        _edit(("[protocol]", "colour = 1\n[protocol]")),
        "colour: unknown key",
    ),
    "unknown-nested-key": (
        "an unknown key in [movement]",
        _edit(("[movement]", "[movement]\nspeed_typo = 1")),
        "movement.speed_typo: unknown key",
    ),
    "wrong-type": (
        "a rate given as text",
        _edit(("rate_hz = 40.0", 'rate_hz = "fast"')),
        "devices.aurora.rate_hz: must be a number",
    ),
    "out-of-range": (
        "a negative rate",
        _edit(("rate_hz = 40.0", "rate_hz = -40.0")),
        "devices.aurora.rate_hz: must be",
    ),
    "missing-key": (
        "the aurora rate removed",
        _edit(("rate_hz = 40.0", "")),
        "devices.aurora.rate_hz: missing key",
    ),
    "two-key-errors": (
        "two broken keys: both reported",
        _edit(("rate_hz = 40.0", 'rate_hz = "fast"'), ("repetitions = 12", 'repetitions = "many"')),
        "movement.repetitions: must be an integer",
    ),
    "two-rule-errors": (
        "two broken cross-field rules: both reported",
        _edit(
            ('arm_sensor = "UA"', 'arm_sensor = "XX"'),
            ("analysed_repetitions = 10", "analysed_repetitions = 20"),
        ),
        "devices.aurora.arm_sensor: 'XX' is not one of the sensors",
    ),
    "duplicate-muscle": (
        "a muscle listed twice",
        _edit(
            ('muscles = ["TD", "MD", "AD", "PD", "PM"]', 'muscles = ["TD", "MD", "AD", "PD", "TD"]')
        ),
        "devices.emg.muscles: names must be unique, TD repeated",
    ),
    "duplicate-sensor": (
        "a sensor listed twice",
        _edit(('sensors = ["SC", "UA", "AM"]', 'sensors = ["SC", "UA", "UA"]')),
        "devices.aurora.sensors: names must be unique, UA repeated",
    ),
    "reference-missing": (
        "reference_results naming no file",
        _edit((REF, '"/nonexistent/ref.toml"')),
        "protocol.reference_results: /nonexistent/ref.toml: no such file",
    ),
    "reference-binary": (
        "reference_results binary",
        _reference(b"\xff\xfe\x00\x01"),
        "not a UTF-8 text file",
    ),
    "reference-syntax": ("reference_results not TOML", _reference(b"[x\n"), "not valid TOML"),
    "reference-content": (
        "reference_results valid TOML of another kind",
        _reference(b"x = 1\n"),
        "reference.alpha",
    ),
    "reference-directory": (
        "reference_results a directory",
        _edit((REF, '"/tmp"')),
        "not a regular file",
    ),
}

EXTRA = {
    "two-key-errors": "devices.aurora.rate_hz: must be a number",
    "two-rule-errors": "movement.analysed_repetitions: must be <=",
}


def _cases() -> list[Case]:
    cases = []
    for name, (what, setup, text) in PROTOCOLS.items():
        for command in ("validate", "run"):
            argv = (
                (lambda w: ["validate", str(w.study)])
                if command == "validate"
                else (lambda w: ["run", str(w.study), "--out", str(w.out), "--jobs", "1"])
            )
            cases.append(
                Case(f"proto-{name}-{command}", "protocols", what, argv, 2, text, setup=setup)
            )
    return cases


CASES = _cases()


@pytest.mark.parametrize("case", params(CASES))
def test_protocol(case: Case, world: World) -> None:
    got = check(case, world)
    name = case.id.removeprefix("proto-").rsplit("-", 1)[0]
    if name in EXTRA:
        assert EXTRA[name] in got.stderr, got.stderr
