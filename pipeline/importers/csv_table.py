"""Generic CSV files (a robot log, for example): columns mapped to a topic's channels.

The map's ``[[csv.topics]]`` entries each name a topic, its kind and device, and
``columns = {channel = "column header"}``; optional ``scale = {channel = factor}`` converts to
the recording's unit (e.g. deg to rad). Time comes from ``time_column`` (s) or, when that is
empty, from ``start_s`` and ``rate_hz``. A file provides every topic whose columns it has; a
file with only some of a topic's columns is an error naming the missing one. Trigger topics take
one event per row (time, level). Columns no topic uses are listed as unmapped.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.importers.common import Part, Topic, read_csv_rows, setting, source_error
from pipeline.recording.schema import KIND_SPECS
from pipeline.synth.clocks import regular_times

_DEFAULT_UNITS = {"emg": "V", "digital": "1"}


def _column(path: Path, rows: list[list[str]], j: int, name: str) -> np.ndarray:
    out = np.empty(len(rows))
    for i, row in enumerate(rows):
        text = row[j].strip() if j < len(row) else ""
        try:
            out[i] = float(text) if text else np.nan
        except ValueError:
            raise source_error(
                path, f"line {i + 2}: {text!r} is not a number", stream=name
            ) from None
    return out


def _topic(path: Path, spec: dict, header: list[str], rows, used: set[str]) -> Topic | None:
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
    scale = {str(k): float(v) for k, v in spec.get("scale", {}).items()}
    data = np.column_stack(
        [_column(path, rows, header.index(columns[c]), name) * scale.get(c, 1.0) for c in chans]
    )
    used.update(columns.values())
    time_col = str(spec.get("time_column", ""))
    rate = float(spec["rate_hz"]) if "rate_hz" in spec else None
    if time_col:
        if time_col not in header:
            raise source_error(path, f"missing time column {time_col!r}", stream=name)
        t = _column(path, rows, header.index(time_col), name)
        used.add(time_col)
    elif rate:
        t = regular_times(float(spec.get("start_s", 0.0)), rate, len(rows))
    else:
        raise source_error(spec["path"], f"csv.topics {name}: give time_column or rate_hz")
    units = KIND_SPECS[kind].units or (_DEFAULT_UNITS.get(kind, ""),) * len(chans)
    units = tuple(spec.get("units", units))
    valid = np.all(np.isfinite(data), axis=1)
    device = str(spec.get("device", name.strip("/").split("/")[0]))
    if kind == "trigger":
        return Topic(device, name, kind, chans, units, None, t, data)
    if rate is None:
        raise source_error(spec["path"], f"csv.topics {name}: rate_hz (nominal rate) is required")
    return Topic(device, name, kind, chans, units, rate, t, data, valid)


def read_csv(path: Path, cfg: dict) -> Part:
    """Every mapped topic one CSV file has, as a Part; cfg: the csv map."""
    header, rows = read_csv_rows(path)
    part = Part(path, "csv")
    used: set[str] = set()
    for spec in setting(cfg, "topics", list):
        topic = _topic(path, {"path": cfg["path"], "format": "csv", **spec}, header, rows, used)
        if topic is None:
            continue
        part.topics.append(topic)
        dev = part.devices.setdefault(
            topic.device, {"model": str(spec.get("model", f"CSV {topic.device}")), "serial": "csv"}
        )
        dev["nominal_rate_hz"] = topic.rate_hz or dev.get("nominal_rate_hz", 0.0)
    part.unmapped += [f"column {h!r}" for h in header if h not in used]
    return part
