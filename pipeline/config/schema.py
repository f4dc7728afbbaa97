"""The protocol-schema machinery: a parsed TOML document into frozen dataclasses, file:key errors.

A kind's schema is a tree of frozen dataclasses whose fields carry ``pipeline.config.keys.about``
metadata (meaning, unit, range). ``build`` walks a TOML document against it, so an unknown key, a
missing key, a wrong type or a value out of range raises one ``ProtocolError`` that names
``file:key`` and the rule broken (every broken key at once). ``ProtocolFile`` is what every
kind's protocol has: its ``[protocol]`` table and the file it came from.
"""

from __future__ import annotations

import hashlib
import math
import tomllib
import types
import typing
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, fields, is_dataclass, replace
from pathlib import Path
from typing import Any, Literal, get_args, get_origin

from pipeline.config.keys import about
from pipeline.core.errors import ProtocolError

# Upper bounds of the size and count keys: far above any real protocol, low enough that a typo
# (cycle_points = 1e9) is refused by validate instead of allocating gigabytes in every trial.
MAX_COUNT = 1000  # repetitions, cycles and other counts per trial
MAX_CYCLE_POINTS = 10_001  # 0.01 % steps
MAX_RATE_HZ = 1e6  # device rates and resampling grids


@dataclass(frozen=True)
class ProtocolInfo:
    """The ``[protocol]`` table: what the file is."""

    name: str = field(metadata=about("protocol name; recordings state it in their trial metadata"))
    version: str = field(metadata=about("protocol version, written to the provenance"))
    kind: str = field(
        metadata=about(
            "kind of study, a registered study kind (docs/developing.md), e.g. "
            '"shoulder-compatibility": selects the schema of the rest of the file'
        )
    )
    description: str = field(metadata=about("one-line description, in the report and Parquet"))
    reference_results: str = field(
        metadata=about(
            "results a paper reports for this protocol (path relative to the protocol file), "
            'compared with a study\'s in replication.csv; "" for none'
        )
    )


@dataclass(frozen=True)
class ProtocolFile:
    """What every kind of protocol has: its ``[protocol]`` table and the file it came from.

    ``path`` and ``sha256`` are filled by ``load_protocol``, never read from the file.
    """

    protocol: ProtocolInfo = field(metadata=about("what the file is"))
    path: Path = field(default=Path(), kw_only=True, metadata={"internal": True})
    sha256: str = field(default="", kw_only=True, metadata={"internal": True})

    @property
    def name(self) -> str:
        return self.protocol.name

    @property
    def version(self) -> str:
        return self.protocol.version


def fail(file: Path, key: str, rule: str) -> typing.NoReturn:
    """Raise the ``ProtocolError`` ``file:key: rule``."""
    raise ProtocolError(f"{file}:{key}: {rule}")


def _type_name(tp: Any) -> str:
    origin = get_origin(tp)
    if origin is Literal:
        return "one of " + ", ".join(repr(a) for a in get_args(tp))
    if origin is tuple:
        args = get_args(tp)
        if len(args) == 2 and args[1] is Ellipsis:
            return f"a list of {_type_name(args[0])}"
        return f"a list of {len(args)} values"
    if is_dataclass(tp):
        return "a table"
    return {str: "a string", int: "an integer", float: "a number", bool: "true or false"}.get(
        tp, str(tp)
    )


def _check_range(file: Path, key: str, value: float, spec) -> None:
    lo, hi, lo_open, hi_open = spec
    if not math.isfinite(value):
        fail(file, key, f"must be a finite number, got {value}")
    if lo is not None and (value < lo or (lo_open and value == lo)):
        fail(file, key, f"must be {'>' if lo_open else '>='} {lo}, got {value}")
    if hi is not None and (value > hi or (hi_open and value == hi)):
        fail(file, key, f"must be {'<' if hi_open else '<='} {hi}, got {value}")


def _convert(file: Path, key: str, value: Any, tp: Any, rng=None) -> Any:
    origin = get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        return _convert(file, key, value, [a for a in get_args(tp) if a is not type(None)][0], rng)
    if is_dataclass(tp):
        if not isinstance(value, dict):
            fail(file, key, f"must be a table, got {type(value).__name__}")
        return build_table(file, key, value, tp)
    if origin is Literal:
        if value not in get_args(tp):
            fail(file, key, f"must be {_type_name(tp)}, got {value!r}")
        return value
    if origin is tuple:
        args = get_args(tp)
        if not isinstance(value, list):
            fail(file, key, f"must be {_type_name(tp)}, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            item_types = [args[0]] * len(value)
        else:
            if len(value) != len(args):
                fail(file, key, f"must be {_type_name(tp)}, got {len(value)}")
            item_types = list(args)
        return tuple(
            _convert(file, f"{key}[{i}]", v, t, rng)
            for i, (v, t) in enumerate(zip(value, item_types, strict=True))
        )
    if tp is bool:
        if not isinstance(value, bool):
            fail(file, key, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(file, key, f"must be an integer, got {value!r}")
    elif tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            fail(file, key, f"must be a number, got {value!r}")
        value = float(value)
    elif tp is str:
        if not isinstance(value, str):
            fail(file, key, f"must be a string, got {value!r}")
        return value
    if rng is not None:
        _check_range(file, key, value, rng)
    return value


def build_table(file: Path, prefix: str, table: dict, cls: type) -> Any:
    """Build ``cls`` from a TOML table. Every field is required: no default is taken from code."""
    hints = typing.get_type_hints(cls)
    spec = [f for f in fields(cls) if not f.metadata.get("internal")]
    known = {f.name for f in spec}
    errors = [
        f"{file}:{f'{prefix}.{k}' if prefix else k}: unknown key (expected one of: "
        f"{', '.join(sorted(known))})"
        for k in table
        if k not in known
    ]
    kwargs = {}
    for f in spec:
        where = f"{prefix}.{f.name}" if prefix else f.name
        try:  # every broken key is reported at once, not only the first
            if f.name not in table:
                if f.metadata.get("optional"):
                    continue
                fail(file, where, f"missing key ({_type_name(hints[f.name])} required)")
            kwargs[f.name] = _convert(
                file, where, table[f.name], hints[f.name], f.metadata.get("range")
            )
        except ProtocolError as exc:
            errors.append(str(exc))
    if errors:
        raise ProtocolError("\n".join(errors))
    return cls(**kwargs)


def read_toml(path: Path, error=ProtocolError) -> tuple[dict, bytes]:
    """The parsed document and its bytes; ``error`` (one line) for an unreadable or invalid file."""
    try:
        if path.exists() and not path.is_file():  # a FIFO or device would block or never end
            raise error(f"{path}: not a regular file")
        raw = path.read_bytes()
    except OSError as exc:
        raise error(f"{path}: cannot read ({exc.strerror or exc})") from None
    try:
        return tomllib.loads(raw.decode("utf-8")), raw
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{path}: not valid TOML ({exc})") from None


def build(file: Path, table: dict, cls: type) -> Any:
    """Build dataclass ``cls`` from a whole TOML document with this module's rules and messages."""
    return build_table(file, "", table, cls)


def resolve_path(name_or_path: str | Path, base: Path | None, folders: Sequence[Path]) -> Path:
    """A protocol given by name (``nesm-gamma``: ``nesm-gamma.toml`` in the first of ``folders``
    that has it) or by path, a relative path taken relative to ``base`` when given."""
    text = str(name_or_path)
    if text.endswith(".toml") or "/" in text:
        path = Path(text)
        if not path.is_absolute() and base is not None:
            path = base / path
        return path
    for folder in folders:
        if (folder / f"{text}.toml").is_file():
            return folder / f"{text}.toml"
    return (folders[0] if folders else Path()) / f"{text}.toml"


def load_file(
    path: Path, builder: Callable[[Path, dict], ProtocolFile], folders: Sequence[Path] = ()
) -> ProtocolFile:
    """The protocol file ``path`` built by ``builder(path, table)``, with its path and sha256;
    ``ProtocolError`` for a missing or unreadable file, naming the protocols in ``folders``."""
    if path.exists() and not path.is_file():
        raise ProtocolError(f"{path}: not a regular file (a folder, FIFO or device)")
    if not path.is_file():
        known = sorted(p.stem for folder in folders for p in folder.glob("*.toml"))
        raise ProtocolError(
            f"{path}: no such protocol file (protocols shipped: {', '.join(known)})"
        )
    table, raw = read_toml(path)
    proto = builder(path, table)
    return replace(proto, path=path.resolve(), sha256=hashlib.sha256(raw).hexdigest())
