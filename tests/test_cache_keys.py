"""Each trial task's cache key holds the protocol settings its stage functions read, and only
those (``pipeline.runner.cache.settings_sha256``).

The settings a kind declares per stage (``TRIAL_SETTINGS``) are checked against the code the
way tests/test_protocol_keys.py finds readers: with ``ast``, from the task function through
every call that passes the protocol on (``functools.partial`` included), collecting the
protocol attributes read (``protocol.emg``, ``protocol.name``; a schema method such as
``mvc_tasks()`` counts as the fields it reads). A protocol handed to code the walk cannot
follow fails the check, so a read cannot hide. Then a study run shows it end to end: editing
the description, the statistics or the SPM settings reuses every trial result; editing
``emg.bandpass_hz`` recomputes the MVC and task trials only.
"""

from __future__ import annotations

import ast
import functools
import inspect
import shutil
import textwrap
from dataclasses import fields
from pathlib import Path

import pytest

from pipeline.kinds.armswing import kind as armswing_kind
from pipeline.kinds.armswing.protocol import ArmswingProtocol
from pipeline.kinds.shoulder import kind as shoulder
from pipeline.kinds.shoulder.protocol import Protocol


class Escape(AssertionError):
    """The protocol object reaches code the walk cannot follow."""


@functools.cache
def _tree(fn) -> ast.FunctionDef:
    node = ast.parse(textwrap.dedent(inspect.getsource(fn))).body[0]
    assert isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef), fn
    return node


def _callee(fn, expr: ast.expr):
    """The function object ``expr`` names in ``fn``'s module (a name or ``module.name``)."""
    if isinstance(expr, ast.Name):
        return vars(inspect.getmodule(fn)).get(expr.id)
    if isinstance(expr, ast.Attribute):
        owner = _callee(fn, expr.value)
        if inspect.ismodule(owner):
            return getattr(owner, expr.attr, None)
    return None


def protocol_reads(fn, param: str, schema: type) -> set[str]:
    """The attributes of the protocol ``param`` of ``fn`` read by ``fn`` and the functions it
    passes the protocol to; ``Escape`` when the protocol goes where the walk cannot follow."""
    reads: set[str] = set()
    tree = _tree(fn)
    used = set()  # ids of the Name nodes accounted for (attribute bases, followed arguments)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
            if node.value.id == param:
                used.add(id(node.value))
                reads |= _member(schema, node.attr)
        elif isinstance(node, ast.Call):
            target, args = node.func, list(node.args)
            if _callee(fn, target) is functools.partial:
                target, args = args[0], args[1:]
            passed = [i for i, a in enumerate(args) if isinstance(a, ast.Name) and a.id == param]
            passed_kw = [
                k.arg
                for k in node.keywords
                if isinstance(k.value, ast.Name) and k.value.id == param
            ]
            if not passed and not passed_kw:
                continue
            callee = _callee(fn, target)
            if not inspect.isfunction(callee):
                raise Escape(f"{fn.__qualname__}: the protocol is passed to {ast.unparse(target)}")
            names = [a.arg for a in _tree(callee).args.posonlyargs + _tree(callee).args.args]
            for i in passed:
                reads |= protocol_reads(callee, names[i], schema)
            for name in passed_kw:
                reads |= protocol_reads(callee, name, schema)
            used |= {id(a) for a in args if isinstance(a, ast.Name) and a.id == param}
            used |= {id(k.value) for k in node.keywords if isinstance(k.value, ast.Name)}
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and node.id == param and isinstance(node.ctx, ast.Load):
            if id(node) not in used:
                raise Escape(f"{fn.__qualname__}: the protocol is used whole: {ast.unparse(node)}")
    return reads


def _member(schema: type, name: str) -> set[str]:
    """A schema member read: a field or property is itself; a method is what it reads."""
    if name in {f.name for f in fields(schema)}:
        return {name}
    member = inspect.getattr_static(schema, name)
    if inspect.isfunction(member):
        return protocol_reads(member, "self", schema)
    assert isinstance(member, property), f"{schema.__name__}.{name}"
    return {name}


# --- the kinds' declarations against the code ----------------------------------------------------

SHOULDER_TASKS = {
    "calibrate": shoulder.calib_task,
    "ghfit": shoulder.cor_task,
    "mvc": shoulder.mvc_task,
    "task": shoulder.task_trial,
}


@pytest.mark.parametrize("stage", sorted(SHOULDER_TASKS))
def test_shoulder_stage_settings_are_what_its_code_reads(stage):
    found = protocol_reads(SHOULDER_TASKS[stage], "protocol", Protocol)
    assert set(shoulder.TRIAL_SETTINGS[stage]) == found


def test_armswing_settings_are_what_its_code_reads():
    found = protocol_reads(armswing_kind.swing_task, "protocol", ArmswingProtocol)
    assert set(armswing_kind.TRIAL_SETTINGS) == found


def test_a_task_trial_key_holds_its_dependencies_settings_too():
    # its result uses the calib, cor and MVC payloads, computed under their own settings
    # (what the four stages' code reads, found by the walk, not the declared TRIAL_SETTINGS)
    read = set().union(
        *(protocol_reads(fn, "protocol", Protocol) for fn in SHOULDER_TASKS.values())
    )
    key = set(shoulder.key_settings("task"))
    assert key == read
    assert "statistics" not in key and "protocol" not in key  # description, alpha


# --- the walk itself ---------------------------------------------------------------------------


def _helper(p):
    return p.gaps


def _reads_via_partial(protocol):
    return functools.partial(_helper, protocol), protocol.emg, protocol.mvc_tasks()


def _leaks(protocol):
    return [protocol]


def test_walk_follows_partial_and_methods_and_refuses_escapes():
    assert protocol_reads(_reads_via_partial, "protocol", Protocol) == {"gaps", "emg", "devices"}
    with pytest.raises(Escape, match="used whole"):
        protocol_reads(_leaks, "protocol", Protocol)


# --- end to end on the session's paper cohort ---------------------------------------------------


def _edited_study(study: Path, tmp: Path, name: str, edits: list[tuple[str, str]]):
    """(a copy of ``study``, its protocol file): nesm-gamma with ``edits`` (old, new) applied."""
    from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR

    protocols = tmp / f"protocols-{name}"
    shutil.copytree(PROTOCOLS_DIR, protocols)
    toml = protocols / "nesm-gamma.toml"
    text = toml.read_text()
    for old, new in edits:
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    toml.write_text(text)
    copy = tmp / f"study-{name}"
    shutil.copytree(study, copy)
    st = copy / "study.toml"
    st.write_text(st.read_text().replace('protocol = "nesm-gamma"', f'protocol = "{toml}"'))
    return copy, toml


@pytest.mark.slow
def test_trial_results_are_reused_unless_a_setting_they_read_changes(
    paper_study, paper_run, tmp_path
):
    from pipeline.kinds import load_protocol
    from pipeline.runner.study import run_study

    out = tmp_path / "out"
    shutil.copytree(paper_run[0] / "cache", out / "cache")  # the session run's trial results
    subject = ("sub-01",)  # one subject's trials; the cohort step waits for the others
    unread = [
        ('description = "NESM-gamma', 'description = "edited: NESM-gamma'),
        ("alpha = 0.05", "alpha = 0.01"),
        ("permutations = 1000", "permutations = 500"),
    ]
    study, toml = _edited_study(paper_study, tmp_path, "unread", unread)
    protocol = load_protocol(toml)
    assert protocol.statistics.alpha == 0.01 and protocol.protocol.description.startswith("edit")
    n_mvc = len(protocol.devices.emg.muscles)
    n_task = len(protocol.tasks) * len(protocol.conditions)
    reused = run_study(study, out, jobs=1, report=False, subjects=subject)
    assert (reused.cache_hits, reused.cache_misses) == (2 + n_mvc + n_task, 0)

    bandpass = [("bandpass_hz = [20.0, 450.0]", "bandpass_hz = [20.0, 400.0]")]
    study, _ = _edited_study(paper_study, tmp_path, "bandpass", bandpass)
    redone = run_study(study, out, jobs=1, report=False, subjects=subject)
    # calib and cor are reused; every MVC and task trial reads emg and is recomputed
    assert (redone.cache_hits, redone.cache_misses) == (2, n_mvc + n_task)
