"""Write a parsed TOML document back as TOML (the stdlib reads TOML but has no writer).

Enough of TOML for the project's own small files (``study.toml``): tables, arrays of tables,
strings, integers, floats, booleans, dates and times, arrays and inline tables. ``dumps`` checks
its own output by reading it back with ``tomllib``, so a value it cannot write faithfully is a
``ValueError``, never a changed file. Comments and layout are not kept: the document is the
data ``tomllib`` returns.
"""

from __future__ import annotations

import datetime
import json
import math
import re
import tomllib

_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _key(key: str) -> str:
    return key if _BARE_KEY.match(key) else string(key)


def string(text: str) -> str:
    """``text`` as a TOML basic string."""
    # JSON's escapes (\" \\ \b \f \n \r \t \uXXXX) are TOML's; TOML also escapes DEL.
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _value(value: object) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return string(value)
    if isinstance(value, datetime.date | datetime.time):
        return value.isoformat()
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_key(str(k))} = {_value(v)}" for k, v in value.items()) + "}"
    raise ValueError(f"cannot write {type(value).__name__} values as TOML")


def _is_table_array(value: object) -> bool:
    return isinstance(value, list) and bool(value) and all(isinstance(v, dict) for v in value)


def _body(lines: list[str], path: list[str], table: dict, header: str) -> None:
    """``header`` (or none at the top), the table's plain keys, then its tables."""
    plain = {k: v for k, v in table.items() if not isinstance(v, dict) and not _is_table_array(v)}
    subtables = {k: v for k, v in table.items() if isinstance(v, dict)}
    if header and (plain or not subtables or header.startswith("[[")):
        lines += ["", header] if lines else [header]
    lines += [f"{_key(k)} = {_value(v)}" for k, v in plain.items()]
    for k, v in table.items():
        dotted = ".".join(_key(p) for p in [*path, k])
        if k in subtables:
            _body(lines, [*path, k], v, f"[{dotted}]")
        elif _is_table_array(v):
            for item in v:
                _body(lines, [*path, k], item, f"[[{dotted}]]")


def dumps(document: dict) -> str:
    """``document`` (as ``tomllib.loads`` returns it) as TOML text that reads back equal."""
    lines: list[str] = []
    _body(lines, [], document, "")
    text = "\n".join(lines) + "\n"
    if tomllib.loads(text) != document:
        raise ValueError("the TOML written does not read back as the document")
    return text
