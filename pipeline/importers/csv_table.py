"""Generic CSV files (a robot log, for example): columns mapped to a topic's channels.

The map's ``[[csv.topics]]`` entries each name a topic, its kind and device, and
``columns = {channel = "column header"}``; optional ``scale = {channel = factor}`` converts to
the recording's unit (e.g. deg to rad). Time comes from ``time_column`` (s) or, when that is
empty, from ``start_s`` and ``rate_hz``. A file provides every topic whose columns it has; a
file with only some of a topic's columns is an error naming the missing one. Trigger topics take
one event per row (time, level). Columns no topic uses are listed as unmapped.

The header row is ``header_row`` (its line number in the file) when the map gives it, else the
first row that holds every column of one of the map's topics, so a preamble (a date, a device
line) above the header is skipped; data rows are those after it and after ``units_row`` (the
line of the columns' units, e.g. a Vicon export's), when the map gives one. EMG is in V: its
unit comes from the topic's ``units`` or the units row and must be V, mV or µV (scaled to V),
unless ``scale`` gives the factor to V; counts or no unit is an error. A units row's unit for a
fixed-unit kind (joints, pose) must be the recording's unless ``scale`` converts it.
``describe`` lists a file's columns without a map (see ``find_table``).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.core.units import VOLT_SCALE
from pipeline.importers.common import (
    Part,
    Topic,
    header_at,
    read_lines,
    setting,
    source_error,
)
from pipeline.importers.listing import SourceChannel, SourceStream
from pipeline.recording.schema import KIND_SPECS
from pipeline.synth.clocks import regular_times

_DEFAULT_UNITS = {"digital": "1"}


def _numeric(cells: list[str]) -> bool:
    try:
        [float(c) for c in cells if c]
    except ValueError:
        return False
    return any(cells)


@dataclass(frozen=True)
class Table:
    """Where a map-less reader finds a CSV file's table (line numbers of the file).

    header_line, header: the column names' row; units: the row under it when one non-numeric
    row separates it from the data (a Vicon export's units), else None; data: the data rows;
    preamble: (line, cells) of the rows above the header.
    """

    header_line: int
    header: list[str]
    units: tuple[int, list[str]] | None
    data: list[list[str]]
    preamble: list[tuple[int, list[str]]] = field(default_factory=list)


#: Units a units row may hold besides the voltages (a row of only these is not a header).
_UNIT_WORDS = {"s", "ms", "m", "mm", "cm", "deg", "rad", "N", "Nm", "Nmm", "W", "Hz", "1", "%"}


def _is_units(cells: list[str]) -> bool:
    full = [c for c in cells if c]
    return bool(full) and all(c in VOLT_SCALE or c in _UNIT_WORDS for c in full)


def find_table(lines: list[tuple[int, list[str]]]) -> Table | None:
    """The table of a CSV file: the data start at the first three numeric rows of equal length,
    the header is the row with the most cells above them (the last on ties), ``#`` lines are
    comments; None when no row above the data holds a name. A row of units right above the
    data (every cell a unit: V, mV, s, mm, deg, ...) is the units row, not the header."""
    lines = [(n, r) for n, r in lines if not r[0].startswith("#")]
    for i in range(len(lines)):
        block = [r for _, r in lines[i : i + 3]]
        if all(_numeric(r) and len(r) == len(block[0]) for r in block):
            above = lines[:i]
            if not above:
                return None
            best = max(range(len(above)), key=lambda k: (sum(map(bool, above[k][1])), k))
            if best > 0 and best == len(above) - 1 and _is_units(above[best][1]):
                best -= 1  # "EMG1,EMG2" over "V,V": the names, then their units
            between = above[best + 1 :]
            units = between[0] if len(between) == 1 else None
            line, header = above[best]
            return Table(line, header, units, [r for _, r in lines[i:]], above[:best])
    return None


#: A time column's header: "time", "Time [sec]", "time_s", "Timestamp", "t" (any case).
_TIME_HEADER = re.compile(r"^(time|timestamp|t)\b", re.IGNORECASE)


def _stated_rate(preamble: list[tuple[int, list[str]]]) -> tuple[float, int] | None:
    """(rate Hz, line) of a preamble row that holds one positive number and nothing else (a
    Vicon Nexus export's section rate, under its ``Devices`` row); None if there is none."""
    for line, cells in preamble:
        full = [c for c in cells if c]
        if len(full) == 1 and _numeric(full) and float(full[0]) > 0:
            return float(full[0]), line
    return None


def time_column(header: list[str], data: list[list[str]]) -> tuple[str, float] | None:
    """(name, measured rate Hz) of the first column named like a time (``_TIME_HEADER``) whose
    values are numbers that increase row by row; the rate is (n − 1) / (last − first)."""
    for j, name in enumerate(header):
        if not _TIME_HEADER.match(name):
            continue
        cells = [r[j] if j < len(r) else "" for r in data]
        if len(cells) < 2 or not _numeric(cells) or not all(cells):
            continue
        t = np.array([float(c) for c in cells])
        if np.all(np.diff(t) > 0):
            return name, float((len(t) - 1) / (t[-1] - t[0]))
    return None


def _header(path: Path, cfg: dict, lines) -> int:
    """Index in ``lines`` of the header row (see the module docstring)."""
    wanted = [
        {str(c) for c in spec.get("columns", {}).values()} for spec in setting(cfg, "topics", list)
    ]
    return header_at(path, cfg, lines, lambda cells: any(w and w <= set(cells) for w in wanted))


def _column(path: Path, rows: list[list[str]], j: int, name: str, lines: list[int]) -> np.ndarray:
    out = np.empty(len(rows))
    for i, row in enumerate(rows):
        text = row[j].strip() if j < len(row) else ""
        try:
            out[i] = float(text) if text else np.nan
        except ValueError:
            raise source_error(
                path, f"line {lines[i]}: {text!r} is not a number", stream=name
            ) from None
    return out


def _units(path: Path, spec: dict, kind: str, chans, stated: dict[str, str]):
    """(units, factor per channel) of a topic: EMG scaled to V (see the module docstring)."""
    name = spec["topic"]
    scale = spec.get("scale", {})
    if not isinstance(scale, dict) or not all(
        isinstance(v, (int, float)) and not isinstance(v, bool) for v in scale.values()
    ):
        raise source_error(spec["path"], f"csv.topics {name}: scale must map channels to numbers")
    given = spec.get("units")
    if given is not None and (
        not isinstance(given, list)
        or len(given) != len(chans)
        or not all(isinstance(u, str) for u in given)
    ):
        raise source_error(spec["path"], f"csv.topics {name}: units must list {len(chans)} units")
    own = dict(zip(chans, given, strict=True)) if given else {}
    unit = {c: own.get(c, stated.get(c, "")) for c in chans}
    if kind == "emg":
        factor = {}
        for c in chans:
            if c in scale:
                factor[c] = float(scale[c])
            elif unit[c] in VOLT_SCALE:
                factor[c] = VOLT_SCALE[unit[c]]
            else:
                raise source_error(
                    path,
                    f"EMG channel {c}: unit {unit[c] or 'not given'!r} (not V, mV or µV); give "
                    "the map's units or scale (factor to V)",
                    stream=name,
                )
        return ("V",) * len(chans), [factor[c] for c in chans]
    fixed = KIND_SPECS[kind].units
    if fixed is not None:
        for c, want in zip(chans, fixed, strict=True):
            if stated.get(c) and stated[c] != want and c not in scale:
                raise source_error(
                    path, f"channel {c}: the units row says {stated[c]!r}, {kind} is in {want}"
                )
        units = fixed if not own else tuple(own[c] for c in chans)
    else:
        units = tuple(unit[c] or _DEFAULT_UNITS.get(kind, "") for c in chans)
    return tuple(units), [float(scale.get(c, 1.0)) for c in chans]


def _topic(
    path: Path,
    spec: dict,
    header: list[str],
    rows,
    lines: list[int],
    used: set[str],
    units_row: list[str] | None = None,
) -> Topic | None:
    """The topic ``spec`` from this file, None when the file has none of its columns."""
    name = setting(spec, "topic", str)
    kind = setting(spec, "kind", str)
    if kind not in KIND_SPECS:
        raise source_error(spec["path"], f"csv.topics {name}: unknown kind {kind!r}")
    columns = {str(k): str(v) for k, v in setting(spec, "columns", dict).items()}
    present = [c for c in columns.values() if c in header]
    if not present:
        return None
    absent = [c for c in columns.values() if c not in header]
    if absent:
        raise source_error(path, f"missing column {absent[0]!r} (needed for {name})", stream=name)
    fixed = KIND_SPECS[kind].channels
    chans = fixed if fixed is not None else tuple(columns)
    if set(chans) != set(columns):
        raise source_error(
            spec["path"], f"csv.topics {name}: {kind} needs the channels {', '.join(chans)}"
        )
    stated = {}
    if units_row is not None:
        cells = {h: units_row[j] if j < len(units_row) else "" for j, h in enumerate(header)}
        stated = {c: cells[columns[c]] for c in chans}
    units, factor = _units(path, spec, kind, chans, stated)
    data = np.column_stack(
        [
            _column(path, rows, header.index(columns[c]), name, lines) * f
            for c, f in zip(chans, factor, strict=True)
        ]
    )
    used.update(columns.values())
    time_col = str(spec.get("time_column", ""))
    rate = float(spec["rate_hz"]) if "rate_hz" in spec else None
    if time_col:
        if time_col not in header:
            raise source_error(path, f"missing time column {time_col!r}", stream=name)
        t = _column(path, rows, header.index(time_col), name, lines)
        used.add(time_col)
    elif rate:
        t = regular_times(float(spec.get("start_s", 0.0)), rate, len(rows))
    else:
        raise source_error(spec["path"], f"csv.topics {name}: give time_column or rate_hz")
    valid = np.all(np.isfinite(data), axis=1)
    device = str(spec.get("device", name.strip("/").split("/")[0]))
    if kind == "trigger":
        return Topic(device, name, kind, chans, units, None, t, data)
    if rate is None:
        raise source_error(spec["path"], f"csv.topics {name}: rate_hz (nominal rate) is required")
    # a text cell is exact in float64, float32 would round it (EMG is float32 by default)
    sample = "float64" if kind == "emg" else "float32"
    return Topic(device, name, kind, chans, units, rate, t, data, valid, sample)


def read_csv(path: Path, cfg: dict) -> Part:
    """Every mapped topic one CSV file has, as a Part; cfg: the csv map."""
    lines = read_lines(path)
    at = _header(path, cfg, lines)
    if len(lines) < at + 2:
        raise source_error(path, "no data rows")
    header = lines[at][1]
    first, units_row = at + 1, None
    if "units_row" in cfg:
        line = cfg["units_row"]
        found = [i for i, (n, _) in enumerate(lines) if n == line and i > at]
        if isinstance(line, bool) or not isinstance(line, int) or not found:
            raise source_error(path, f"units_row {line!r}: no such line below the header")
        units_row, first = lines[found[0]][1], found[0] + 1
    rows = [r for _, r in lines[first:]]
    numbers = [n for n, _ in lines[first:]]
    if not rows:
        raise source_error(path, "no data rows")
    part = Part(path, "csv")
    used: set[str] = set()
    for spec in setting(cfg, "topics", list):
        spec = {"path": cfg["path"], "format": "csv", **spec}
        topic = _topic(path, spec, header, rows, numbers, used, units_row)
        if topic is None:
            continue
        part.topics.append(topic)
        dev = part.devices.setdefault(
            topic.device, {"model": str(spec.get("model", f"CSV {topic.device}")), "serial": "csv"}
        )
        dev["nominal_rate_hz"] = topic.rate_hz or dev.get("nominal_rate_hz", 0.0)
    part.unmapped += [f"column {h!r}" for h in header if h and h not in used]
    return part


def describe(path: Path) -> list[SourceStream]:
    """The file's columns as one SourceStream (kind ``columns``, named by the file's stem),
    table found by ``find_table``, units from its units row; no rate (a CSV states none),
    samples = data rows."""
    lines = read_lines(path)
    table = find_table(lines)
    if table is None:
        data = [r for _, r in lines if not r[0].startswith("#")]
        width = max((len(r) for r in data), default=0)
        chans = tuple(SourceChannel(f"column {j + 1}") for j in range(width))
        note = ("no header row: columns are numbered",)
        return [SourceStream(path.stem, "columns", chans, None, len(data), note)]
    units = table.units[1] if table.units else []
    chans = tuple(
        SourceChannel(h or f"column {j + 1}", units[j] if j < len(units) else "")
        for j, h in enumerate(table.header)
    )
    notes = [f"header on line {table.header_line}"] if table.header_line != 1 else []
    if table.units:
        notes.append(f"units on line {table.units[0]} (units_row)")
    rate, timed = None, time_column(table.header, table.data)
    if timed is not None:
        rate = timed[1]
        notes.append(f"rate {rate:.6g} Hz measured from column {timed[0]!r}")
    elif (stated := _stated_rate(table.preamble)) is not None:
        rate = stated[0]
        notes.append(f"rate {rate:g} Hz from line {stated[1]}")
    return [
        SourceStream(
            path.stem,
            "columns",
            chans,
            rate,
            len(table.data),
            tuple(notes),
            header_row=table.header_line,
            units_row=table.units[0] if table.units else None,
            time_column=timed[0] if timed else "",
        )
    ]
