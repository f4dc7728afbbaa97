"""NDI Track / NDI ToolBox CSV exports of Aurora tools (docs/import.md, NDI export layout).

The export has one row per frame and, per tool (one tool per port), a group of columns that
starts with the port. Two layouts are read (column names set by the map file, each role a name
or a list of alternatives):

- NDI Track: a first ``Tools`` column (tools in the row), then per tool a group whose first
  header and cell are ``Port 0x0N: <tool name> s/n:<serial>``, then ``Frame, Time [sec], Face,
  State, Q0, Qx, Qy, Qz, Tx, Ty, Tz, Error, Markers`` and per marker ``State, Tx, Ty, Tz`` (the
  tool's own columns are the first of each name in the group);
- NDI ToolBox: ``Port, Frame, [Timestamp,] State, Q0, Qx, Qy, Qz, Tx, Ty, Tz, Error``, the port
  number in the cell; a file with a single group and one row per tool and frame is read the same
  way.

Rows whose state is listed in ``missing_states`` ("Missing", "Too Few Markers", ...) become
``missing`` samples, and so does any sample with NDI's missing-value sentinel (-3.697314E28) in
a cell: its values are NaN, never a position. Tools map to sensors (SC, UA, AM, CAL) by tool
name or port number through the map's ``[ndi-csv.tools]`` table (a tool name wins over the
port); tools no entry names are listed as unmapped. Positions are converted to m, the error
stays in mm.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pipeline.core.units import LENGTH_TO_M
from pipeline.importers.common import (
    Part,
    Topic,
    header_at,
    read_lines,
    setting,
    source_error,
)
from pipeline.importers.listing import SourceChannel, SourceStream
from pipeline.recording.schema import POSE_CHANNELS, POSE_UNITS

#: NDI's missing-value sentinel in numeric cells; a cell within this relative distance is it.
SENTINEL = -3.697314e28
_SENTINEL_RTOL = 1e-6
#: A port cell or header: "Port 0x01: <tool> s/n:<serial>", "Port 1", or just "1".
_PORT = re.compile(
    r"^(?:port\s*)?(0x[0-9a-f]+|\d+)\s*(?::\s*(.*?))?\s*(?:s/n:\s*(\S*))?$", re.IGNORECASE
)
#: Column roles of one tool group, in pose channel order after the port, frame and state.
_POSE_ROLES = ("tx", "ty", "tz", "q0", "qx", "qy", "qz", "error")
#: Roles a map may leave empty: time (then frame / frame_rate_hz) and tool (the tool's name).
_OPTIONAL = ("time", "tool")


def _float(text: str) -> float:
    """A cell's value; NaN for an empty cell or NDI's sentinel."""
    text = text.strip()
    value = float(text) if text else float("nan")
    return float("nan") if is_sentinel(value) else value


def is_sentinel(value: float) -> bool:
    # plain arithmetic, not np.isclose: this runs once per cell (31.7 against 0.13 µs a call)
    return abs(value - SENTINEL) <= _SENTINEL_RTOL * abs(SENTINEL)


def _names(value) -> tuple[str, ...]:
    """A role's column name(s): a string ("" for none) or a list of alternatives."""
    if isinstance(value, str):
        return (value,) if value else ()
    return tuple(str(v) for v in value)


def parse_port(cell: str) -> tuple[str, str, str] | None:
    """(port number as decimal text, tool name, serial) of a port cell; None if it is not one."""
    m = _PORT.match(cell.strip())
    if m is None:
        return None
    number, tool, serial = m.groups()
    port = str(int(number, 16 if number.lower().startswith("0x") else 10))
    return port, (tool or "").strip(), (serial or "").strip()


def _is_port_header(h: str, port_names: tuple[str, ...]) -> bool:
    """A group's first header: the port column's name, or NDI Track's "Port 0x01: ..." cell."""
    return h in port_names or _is_track_port(h)


def _groups(header: list[str], cols: dict, path: Path) -> list[dict[str, int]]:
    """Column index of every role, per tool group (a group starts at each port column)."""
    starts = [i for i, h in enumerate(header) if _is_port_header(h, _names(cols["port"]))]
    if not starts:
        raise source_error(
            path, f"no {' or '.join(_names(cols['port']))!r} column (header: {', '.join(header)})"
        )
    out = []
    for g, start in enumerate(starts):
        stop = starts[g + 1] if g + 1 < len(starts) else len(header)
        names = header[start:stop]
        idx = {"port": start}
        for role, value in cols.items():
            if role == "port":
                continue
            found = [n for n in _names(value) if n in names]
            if found:
                idx[role] = start + names.index(found[0])  # the tool's own, before its markers
            elif role not in _OPTIONAL or _names(value):
                raise source_error(
                    path,
                    f"tool group {g + 1} has no {' or '.join(_names(value))!r} column ({role})",
                    stream=f"group {g + 1}",
                )
        out.append(idx)
    return out


def _row_groups(path: Path, line: int, header: list[str], groups: list[dict], row: list[str]):
    """The tool groups of one row. NDI Track names each tool in its row ("Port 0x01: ..."), and
    a row with fewer tools (the Tools column) moves the next ones left, by the width of the
    absent tools' groups (which differ with their marker counts): each group is placed where its
    tool's cell is, with the header group of that tool. Other layouts: as the header.
    """
    if not all(_is_track_port(header[g["port"]]) for g in groups):
        return groups
    by_tool = {header[g["port"]]: g for g in groups}
    out = []
    for j, cell in enumerate(row):
        if _is_track_port(cell):
            g = by_tool.get(cell)
            if g is None:
                raise source_error(path, f"line {line}: tool {cell!r} is not in the header")
            out.append({role: j + (i - g["port"]) for role, i in g.items()})
    return out


def _is_track_port(cell: str) -> bool:
    return cell.lower().startswith("port ") and parse_port(cell) is not None


def _settings(cfg: dict) -> tuple[dict, float, float, set[str], dict[str, str]]:
    """(columns, frame rate (Hz), position scale to m, missing states, tools) of the map."""
    cols = dict(setting(cfg, "columns", dict))
    need = {"port", "frame", "state", *_OPTIONAL, *_POSE_ROLES}
    if set(cols) != need:
        raise source_error(cfg["path"], f"ndi-csv.columns must name {', '.join(sorted(need))}")
    for role, value in cols.items():
        ok = isinstance(value, str) or (
            isinstance(value, list) and value and all(isinstance(v, str) for v in value)
        )
        if not ok:
            raise source_error(
                cfg["path"], f"ndi-csv.columns.{role}: a column name or a list of names"
            )
    rate = float(setting(cfg, "frame_rate_hz", (int, float)))
    if not rate > 0:
        raise source_error(cfg["path"], f"ndi-csv.frame_rate_hz: must be > 0, got {rate!r}")
    scale = LENGTH_TO_M.get(setting(cfg, "position_unit", str))
    if scale is None:
        raise source_error(
            cfg["path"], f"ndi-csv.position_unit must be one of {', '.join(LENGTH_TO_M)}"
        )
    missing_states = {str(s).lower() for s in setting(cfg, "missing_states", list)}
    tools = {str(k): str(v) for k, v in setting(cfg, "tools", dict).items()}
    return cols, rate, scale, missing_states, tools


def _tool_rows(path: Path, cfg: dict):
    """{tool key: [(time s, ok, pose (8,))]}, {tool key: label} and the header's line number
    of the file, where the key is the tool name when the map names it, else the port number."""
    cols, rate, _, missing_states, tools = _settings(cfg)
    lines = read_lines(path)
    port_names = _names(cols["port"])
    at = header_at(
        path, cfg, lines, lambda cells: any(_is_port_header(h, port_names) for h in cells)
    )
    if len(lines) < at + 2:
        raise source_error(path, "no data rows")
    header = lines[at][1]
    groups = _groups(header, cols, path)
    records: dict[str, list] = {}
    labels: dict[str, str] = {}
    for line, row in lines[at + 1 :]:
        for idx in _row_groups(path, line, header, groups, row):
            if max(idx.values()) >= len(row):
                if not any(c.strip() for c in row[idx["port"] :]):
                    continue  # fewer tools in this row (NDI Track's Tools count)
                raise source_error(path, f"line {line}: {len(row)} cells, header has {len(header)}")
            cell = row[idx["port"]].strip()
            if not cell:
                continue
            parsed = parse_port(cell)
            port, name, serial = parsed if parsed else (cell, "", "")
            if "tool" in idx and row[idx["tool"]].strip():
                name = row[idx["tool"]].strip()
            key = name if name in tools else port  # the map names this tool, not its port
            if cell.lower().startswith("port ") and name:
                label = cell  # NDI Track's "Port 0x01: <tool> s/n:<serial>"
            else:
                label = f"{name} (port {port})" if name else f"port {port}"
            labels.setdefault(key, label)
            try:
                frame = _float(row[idx["frame"]])
                t = _float(row[idx["time"]]) if "time" in idx else frame / rate
                pose = [_float(row[idx[r]]) for r in _POSE_ROLES]
            except ValueError as exc:
                raise source_error(path, f"line {line}: {exc}", stream=f"port {port}") from None
            ok = row[idx["state"]].strip().lower() not in missing_states
            ok = ok and not any(np.isnan(pose[:7]))  # a sentinel or empty cell: no position
            records.setdefault(key, []).append((t, ok, pose))
    return records, labels, lines[at][0]


def read_ndi_csv(path: Path, cfg: dict, sensors=()) -> Part:
    """The tools of one NDI CSV export as pose topics /aurora/<sensor>; cfg: the ndi-csv map."""
    _, rate, scale, _, tools = _settings(cfg)
    records, labels, _ = _tool_rows(path, cfg)
    part = Part(path, "ndi-csv")
    for key, recs in records.items():
        sensor = tools.get(key)
        if sensor is None:
            part.unmapped.append(f"tool {labels[key]!r}: not in [ndi-csv.tools]")
            continue
        if sensors and sensor not in sensors:
            part.unmapped.append(f"tool {labels[key]!r} -> {sensor}: not a protocol sensor")
            continue
        t = np.array([r[0] for r in recs])
        valid = np.array([r[1] for r in recs])
        pose = np.array([r[2] for r in recs], dtype=np.float64)
        data = np.column_stack([pose[:, :3] * scale, pose[:, 3:]])
        topic = f"/aurora/{sensor}"
        part.topics.append(
            Topic("aurora", topic, "pose", POSE_CHANNELS, POSE_UNITS, rate, t, data, valid)
        )
    part.devices["aurora"] = {
        "model": str(cfg.get("model", "NDI Aurora")),
        "serial": "ndi-csv",
        "nominal_rate_hz": rate,
        "tools": {labels[k]: tools[k] for k in records if k in tools},
    }
    return part


def describe(path: Path, cfg: dict | None = None) -> list[SourceStream]:
    """One SourceStream per tool of the export (kind ``tool``), read with the column names of
    ``cfg`` (an ndi-csv map; None: the ready map); positions in the map's unit, frames with a
    missing state or the sentinel counted in a note; ``key``: the tool's key in the map's
    ``[ndi-csv.tools]`` (its port, or its name where the map names it), ``header_row``: the
    header's line."""
    if cfg is None:
        from pipeline.importers.common import maps_by_format

        cfg = maps_by_format([])["ndi-csv"]
    _, rate, _, _, _ = _settings(cfg)
    unit = str(cfg.get("position_unit", ""))
    records, labels, header_row = _tool_rows(path, cfg)
    chans = tuple(
        SourceChannel(c, u)
        for c, u in zip(POSE_CHANNELS, (unit, unit, unit, "1", "1", "1", "1", "mm"), strict=True)
    )
    out = []
    for key, recs in records.items():
        missing = sum(1 for r in recs if not r[1])
        notes = (f"{missing} of {len(recs)} frames missing (state or sentinel)",) if missing else ()
        out.append(
            SourceStream(
                labels[key], "tool", chans, rate, len(recs), notes, key, header_row=header_row
            )
        )
    return out
