"""Every protocol key is read by the code: a key added to a schema that nothing reads fails here.

The check walks the schema dataclasses (``Protocol``, ``ArmswingProtocol`` and the tables they
contain) and requires each field name to be read as an attribute (``x.name``, found with ``ast``)
somewhere in ``pipeline/``. Reads that do not make a key act do not count:

- inside the cross-field rule functions (a value that is only validated does nothing);
- inside a method or property of a schema class, unless that method is itself read elsewhere
  (``Protocol.robot_model_path`` reads ``model_file`` for the analysis; a property no code uses
  would not).
"""

from __future__ import annotations

import ast
import typing
from dataclasses import dataclass, fields, is_dataclass
from pathlib import Path

from pipeline.kinds.armswing.protocol import ArmswingProtocol
from pipeline.kinds.shoulder.protocol import Protocol

PACKAGE = Path(__file__).resolve().parents[1] / "pipeline"

#: Functions whose reads only validate a protocol: (module path relative to pipeline/, name).
VALIDATORS = {
    ("protocol.py", "_check_rules"),
    ("protocol.py", "_check_homogeneous"),
    ("armswing/protocol.py", "check_rules"),
    ("stages/emg_settings.py", "check_settings"),
}

#: Fields read generically (by ``dataclasses.fields``, ``asdict`` or ``getattr`` with a computed
#: name), which an attribute scan cannot see. Each entry says where it is read.
GENERIC: dict[str, str] = {}


def schema_classes(*roots: type) -> list[type]:
    """The dataclasses reachable from ``roots`` through field types (tuples, unions included)."""
    found: list[type] = []

    def visit(tp) -> None:
        if is_dataclass(tp) and isinstance(tp, type):
            if tp in found:
                return
            found.append(tp)
            for hint in typing.get_type_hints(tp).values():
                visit(hint)
        for arg in typing.get_args(tp):
            visit(arg)

    for root in roots:
        visit(root)
    return found


@dataclass(frozen=True)
class _Read:
    attr: str
    module: str  # path relative to the package
    function: str  # innermost enclosing function ("" at module level)
    owner: str  # class whose method it is in ("" outside a class)


def _reads_in(node: ast.AST, module: str, function: str = "", owner: str = ""):
    """``_Read`` of every attribute load under ``node``."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.ClassDef):
            yield from _reads_in(child, module, function, child.name)
        elif isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef):
            yield from _reads_in(child, module, child.name, owner)
        else:
            if isinstance(child, ast.Attribute) and isinstance(child.ctx, ast.Load):
                yield _Read(child.attr, module, function, owner)
            yield from _reads_in(child, module, function, owner)


def attribute_reads(package: Path) -> list[_Read]:
    """Every ``x.attr`` load in the package's modules, with its enclosing function and class."""
    return [
        read
        for path in sorted(package.rglob("*.py"))
        for read in _reads_in(
            ast.parse(path.read_text(encoding="utf-8")), path.relative_to(package).as_posix()
        )
    ]


def unread_fields(classes: list[type], package: Path = PACKAGE) -> list[str]:
    """``Class.field`` of every schema field no code reads (see the module docstring)."""
    names = {c.__name__ for c in classes}
    reads = [r for r in attribute_reads(package) if (r.module, r.function) not in VALIDATORS]
    plain = {r.attr for r in reads if r.owner not in names}
    in_methods = [r for r in reads if r.owner in names]
    while True:  # a schema method counts once something outside reads it (to a fixpoint)
        more = {r.attr for r in in_methods if r.function in plain} - plain
        if not more:
            break
        plain |= more
    return [
        f"{c.__name__}.{f.name}"
        for c in classes
        for f in fields(c)
        if f.name not in plain and f.name not in GENERIC
    ]


def test_every_protocol_key_is_read():
    unread = unread_fields(schema_classes(Protocol, ArmswingProtocol))
    assert unread == [], f"protocol keys no code reads (make them act or remove them): {unread}"


# --- the checker itself ------------------------------------------------------------------------


@dataclass(frozen=True)
class _DummySection:
    zz_unread_key_s: float  # no code in pipeline/ reads this name
    alpha: float  # read by the statistics


@dataclass(frozen=True)
class _DummySchema:
    movement: _DummySection
    statistics: float


def test_checker_reports_a_dummy_unread_field():
    classes = schema_classes(_DummySchema)
    assert classes == [_DummySchema, _DummySection]
    assert unread_fields(classes) == ["_DummySection.zz_unread_key_s"]


def test_checker_ignores_reads_in_rules_and_unused_methods(tmp_path):
    pkg = tmp_path / "pipeline"
    pkg.mkdir()
    (pkg / "protocol.py").write_text(
        "class _DummySection:\n"
        "    @property\n"
        "    def used(self):\n"
        "        return self.alpha\n"
        "    @property\n"
        "    def unused(self):\n"
        "        return self.zz_unread_key_s\n"
        "def _check_rules(p):\n"
        "    return p.movement.zz_unread_key_s\n"
    )
    (pkg / "analysis.py").write_text("def f(p):\n    return p.movement, p.statistics.used\n")
    assert unread_fields(schema_classes(_DummySchema), pkg) == ["_DummySection.zz_unread_key_s"]
    (pkg / "report.py").write_text("def g(p):\n    return p.movement.unused\n")
    assert unread_fields(schema_classes(_DummySchema), pkg) == []
