"""TOML files of the importers (map files, batch files) checked like protocols.

A schema is a tree of small checkers (``Table``, ``MapOf``, ``ListOf``, ``Str``, ``Num``,
``Int``, ``Bool``); called on a parsed file with a ``Report``, it records every broken rule as
``file:key: rule, got value`` (the form ``pipeline.kinds.shoulder.protocol`` reports), all at once, so that no
wrong type or value reaches an importer as a traceback or, worse, as a silent wrong number (an
unknown key such as ``scales`` for ``scale`` is an error, not ignored).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from pipeline.recording.schema import KIND_SPECS


class Report:
    """The broken rules of one file, each as ``file:key: rule``."""

    def __init__(self, file: Path):
        self.file = file
        self.errors: list[str] = []

    def fail(self, key: str, rule: str) -> None:
        self.errors.append(f"{self.file}:{key}: {rule}")


def _join(key: str, name: str) -> str:
    return f"{key}.{name}" if key else name


@dataclass(frozen=True)
class Str:
    """A string; ``choices``: the allowed values (any when empty); ``prefix``: how it starts."""

    choices: tuple[str, ...] = ()
    prefix: str = ""
    what = "a string"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if not isinstance(value, str):
            report.fail(key, f"must be a string, got {value!r}")
        elif self.choices and value not in self.choices:
            report.fail(key, f"must be one of {', '.join(self.choices)}, got {value!r}")
        elif not value.startswith(self.prefix):
            report.fail(key, f"must start with {self.prefix!r}, got {value!r}")
        else:
            return True
        return False


@dataclass(frozen=True)
class Bool:
    what = "true or false"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if isinstance(value, bool):
            return True
        report.fail(key, f"must be true or false, got {value!r}")
        return False


@dataclass(frozen=True)
class Num:
    """A finite number (an integer is taken), > ``lo`` when given."""

    lo: float | None = None
    what = "a number"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if isinstance(value, bool) or not isinstance(value, int | float):
            report.fail(key, f"must be a number, got {value!r}")
        elif not math.isfinite(value):
            report.fail(key, f"must be a finite number, got {value}")
        elif self.lo is not None and value <= self.lo:
            report.fail(key, f"must be > {self.lo:g}, got {value}")
        else:
            return True
        return False


@dataclass(frozen=True)
class Int:
    """An integer >= ``lo``."""

    lo: int
    what = "an integer"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if isinstance(value, bool) or not isinstance(value, int):
            report.fail(key, f"must be an integer, got {value!r}")
        elif value < self.lo:
            report.fail(key, f"must be an integer >= {self.lo}, got {value}")
        else:
            return True
        return False


@dataclass(frozen=True)
class OneOf:
    """A value that passes one of ``options`` (e.g. a column name or a list of names)."""

    options: tuple[Callable, ...]

    @property
    def what(self) -> str:
        return " or ".join(getattr(o, "what", "a value") for o in self.options)

    def __call__(self, report: Report, key: str, value: object) -> bool:
        for option in self.options:
            trial = Report(report.file)
            if option(trial, key, value):
                return True
        report.fail(key, f"must be {self.what}, got {value!r}")
        return False


@dataclass(frozen=True)
class ListOf:
    """A list of ``item``, at least ``min_len`` long."""

    item: Callable
    min_len: int = 0

    @property
    def what(self) -> str:
        return f"a list, each {self.item.what}" if hasattr(self.item, "what") else "a list"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if not isinstance(value, list):
            report.fail(key, f"must be {self.what}, got {value!r}")
            return False
        if len(value) < self.min_len:
            report.fail(key, f"must hold at least {self.min_len} entries, got {len(value)}")
            return False
        return all([self.item(report, f"{key}[{i}]", v) for i, v in enumerate(value)])


@dataclass(frozen=True)
class MapOf:
    """A table of any keys, each value ``value`` (e.g. ``columns = {channel = "header"}``)."""

    value: Callable
    min_len: int = 0
    what = "a table"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if not isinstance(value, dict):
            report.fail(key, f"must be a table, got {value!r}")
            return False
        if len(value) < self.min_len:
            report.fail(key, f"must hold at least {self.min_len} entries, got {len(value)}")
            return False
        return all([self.value(report, _join(key, str(k)), v) for k, v in value.items()])


@dataclass(frozen=True)
class Table:
    """A table of known keys; ``rules(report, key, table)`` checks across keys once each is
    right on its own."""

    keys: Mapping[str, Callable]
    required: frozenset[str] = frozenset()
    rules: Callable | None = field(default=None)
    what = "a table"

    def __call__(self, report: Report, key: str, value: object) -> bool:
        if not isinstance(value, dict):
            report.fail(key or "(file)", f"must be a table, got {value!r}")
            return False
        ok = True
        for k in value:
            if k not in self.keys:
                known = ", ".join(sorted(self.keys))
                report.fail(_join(key, k), f"unknown key (expected one of: {known})")
                ok = False
        for k, spec in self.keys.items():
            if k in value:
                ok = spec(report, _join(key, k), value[k]) and ok
            elif k in self.required:
                report.fail(_join(key, k), f"missing key ({getattr(spec, 'what', 'a value')})")
                ok = False
        if ok and self.rules is not None:
            n = len(report.errors)
            self.rules(report, key, value)
            ok = len(report.errors) == n
        return ok


# -- map files (docs/import.md) ---------------------------------------------------------------


def _csv_topic_rules(report: Report, key: str, topic: dict) -> None:
    channels = list(topic["columns"])
    for name in topic.get("scale", {}):
        if name not in channels:
            report.fail(f"{key}.scale.{name}", f"is not a channel of {key}.columns")
    if "units" in topic and len(topic["units"]) != len(channels):
        report.fail(
            f"{key}.units",
            f"needs one unit per channel ({len(channels)}: {', '.join(channels)}), "
            f"got {len(topic['units'])}",
        )


_POSITIVE = Num(0)
_CSV_TOPIC = Table(
    {
        "topic": Str(prefix="/"),
        "kind": Str(choices=tuple(KIND_SPECS)),
        "device": Str(),
        "model": Str(),
        "rate_hz": _POSITIVE,
        "time_column": Str(),
        "start_s": Num(),
        "columns": MapOf(Str(), min_len=1),
        "scale": MapOf(Num()),
        "units": ListOf(Str()),
    },
    frozenset({"topic", "kind", "columns"}),
    _csv_topic_rules,
)

#: The schema of each format's table in a map file.
MAP_SECTIONS = {
    "xdf": Table(
        {
            "dejitter": Bool(),
            "clock_reset_jump_s": _POSITIVE,
            "streams": MapOf(Table({"type": Str(), "skip": Bool(), "scale": _POSITIVE})),
        },
        frozenset({"dejitter", "clock_reset_jump_s"}),
    ),
    "ndi-csv": Table(
        {
            "model": Str(),
            "frame_rate_hz": _POSITIVE,
            "position_unit": Str(choices=("mm", "cm", "m")),
            "missing_states": ListOf(Str()),
            "columns": MapOf(OneOf((Str(), ListOf(Str(), min_len=1)))),
            "tools": MapOf(Str()),
            "header_row": Int(1),
        },
        frozenset({"frame_rate_hz", "position_unit", "missing_states", "columns", "tools"}),
    ),
    "c3d": Table(
        {
            "model": Str(),
            "trigger_label": Str(),
            "points": Bool(),
            "analogs": Bool(),
            "model_outputs": Bool(),
            "start_s": Num(),
            "labels": MapOf(Str()),
            "units": MapOf(Str()),
        },
        frozenset({"trigger_label", "points"}),
    ),
    "csv": Table(
        {"topics": ListOf(_CSV_TOPIC, min_len=1), "header_row": Int(1), "units_row": Int(1)},
        frozenset({"topics"}),
    ),
}


def map_errors(file: Path, table: dict) -> list[str]:
    """Every broken rule of a parsed map file: ``[map] format`` and that format's table."""
    report = Report(file)
    head = Table({"format": Str(choices=tuple(MAP_SECTIONS))}, frozenset({"format"}))
    if not head(report, "map", table.get("map", {})):
        return report.errors
    fmt = table["map"]["format"]
    Table({"map": head, fmt: MAP_SECTIONS[fmt]}, frozenset({fmt}))(report, "", table)
    return report.errors
