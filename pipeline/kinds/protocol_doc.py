"""Write docs/protocol.md, the reference of every protocol key, from the schema's field metadata.

``python -m pipeline.kinds.protocol_doc [TARGET]`` (default ``docs/protocol.md``). Each section of a
protocol kind is one table: key, type, unit, range, the value in the kind's shipped protocol file
and the key's one-line meaning (``pipeline.config.keys.about``). tests/test_protocol_doc.py
keeps the committed page equal to this output.
"""

from __future__ import annotations

import sys
import types
import typing
from dataclasses import fields, is_dataclass
from pathlib import Path
from typing import Any

from pipeline.core.atomic import write_text
from pipeline.kinds import load_protocol

_PACKAGE_ROOT = Path(__file__).resolve().parents[2]  # the folder holding pipeline/

#: (title, shipped protocol) of each kind documented, in page order.
KINDS = (
    ("Reference study (Pan et al., IEEE TNSRE 2023)", "nesm-gamma"),
    ("Arm-swing induction bench (Bloom et al.)", "armswing-induction"),
)

HEADER = """# Protocol reference

Every key of a protocol file, generated from the schema (`python -m pipeline.kinds.protocol_doc`;
do not edit by hand). Every key is required unless its table is marked optional; an unknown key,
a wrong type or a value out of range is reported as `file:key: rule`, and cross-field rules
(windows, band edges below Nyquist, names that must be among the devices') are checked after the
structure. The value column is that of the protocol file shipped with its kind; the method each
key belongs to is described in [method.md](method.md) and [armswing.md](armswing.md).
"""


def _plain(tp: Any) -> Any:
    """The type without ``| None``."""
    if typing.get_origin(tp) in (typing.Union, types.UnionType):
        return next(a for a in typing.get_args(tp) if a is not type(None))
    return tp


def _table_type(tp: Any) -> type | None:
    """The dataclass a field holds (one table, or an array of tables), else None."""
    tp = _plain(tp)
    if is_dataclass(tp):
        return tp
    args = typing.get_args(tp)
    if typing.get_origin(tp) is tuple and len(args) == 2 and is_dataclass(args[0]):
        return args[0]
    return None


_SCALARS = {str: "string", int: "integer", float: "number", bool: "boolean"}


def _type(tp: Any, plural: bool = False) -> str:
    """A key's TOML type in a few words: ``number``, ``list of 2 numbers``, ``one of "a", "b"``."""
    tp = _plain(tp)
    args = typing.get_args(tp)
    if typing.get_origin(tp) is typing.Literal:
        return "one of " + ", ".join(_toml(a) for a in args)
    lists = "lists" if plural else "list"
    if typing.get_origin(tp) is tuple:
        if len(args) == 2 and args[1] is Ellipsis:
            return f"{lists} of {_type(args[0], plural=True)}"
        if len(set(args)) == 1:
            return f"{lists} of {len(args)} {_type(args[0], plural=True)}"
    return _SCALARS[tp] + ("s" if plural else "")


def _number(x: float) -> str:
    return str(int(x)) if float(x).is_integer() else f"{x:g}"


def _range(spec) -> str:
    """``> 0``, ``[0, 1]``, ``(0, 1)``, ... from a ``range`` metadata entry."""
    if spec is None:
        return ""
    lo, hi, lo_open, hi_open = spec
    if hi is None:
        return f"{'>' if lo_open else '>='} {_number(lo)}"
    if lo is None:
        return f"{'<' if hi_open else '<='} {_number(hi)}"
    return f"{'(' if lo_open else '['}{_number(lo)}, {_number(hi)}{')' if hi_open else ']'}"


def _toml(value: Any) -> str:
    """A value as it is written in TOML."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, tuple | list):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    return repr(value)


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _rows(cls: type, values: list[Any]) -> list[str]:
    """Table rows of the plain keys of ``cls``; ``values``: the instance(s) in the shipped file."""
    hints = typing.get_type_hints(cls)
    rows = []
    for f in fields(cls):
        if f.metadata.get("internal") or _table_type(hints[f.name]) is not None:
            continue
        shown = " / ".join(f"`{_cell(_toml(getattr(v, f.name)))}`" for v in values)
        rows.append(
            f"| `{f.name}` | {_type(hints[f.name])} | {f.metadata.get('unit', '')} | "
            f"{_range(f.metadata.get('range'))} | {shown} | {_cell(f.metadata['doc'])} |"
        )
    return rows


def _sections(cls: type, values: list[Any], path: str, doc: str, array: bool) -> list[str]:
    """Markdown of one table (its plain keys) and then of each table inside it."""
    out = []
    rows = _rows(cls, values)
    if rows:
        name = f"[[{path}]]" if array else f"[{path}]" if path else "top level"
        out += [f"### `{name}`" if path else f"### {name}", "", doc[0].upper() + doc[1:], ""]
        out += [
            "| key | type | unit | range | value | meaning |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        out += [*rows, ""]
    hints = typing.get_type_hints(cls)
    for f in fields(cls):
        sub = _table_type(hints[f.name])
        if sub is None or f.metadata.get("internal"):
            continue
        inner = [getattr(v, f.name) for v in values]
        is_array = not is_dataclass(_plain(hints[f.name]))
        if is_array:
            inner = [item for group in inner for item in group]
        inner = [v for v in inner if v is not None]
        meaning = f.metadata["doc"] + (" (an array of tables)" if is_array else "")
        sub_path = f"{path}.{f.name}" if path else f.name
        out += _sections(sub, inner, sub_path, meaning + ".", is_array)
    return out


def page() -> str:
    """The whole docs/protocol.md."""
    out = [HEADER]
    for title, name in KINDS:
        proto = load_protocol(name)
        shipped = proto.path.relative_to(
            _PACKAGE_ROOT
        ).as_posix()  # the same in a checkout and a wheel
        out += [f"## {title}: `{shipped}`", ""]
        out += _sections(type(proto), [proto], "", "Keys outside any table.", False)
    return "\n".join(out).rstrip("\n") + "\n"


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/protocol.md")
    write_text(target, page())
    print(f"wrote {target}")
