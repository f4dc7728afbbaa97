"""NDI Track / NDI ToolBox CSV exports of Aurora tools (docs/import.md, NDI export layout).

The export has one row per frame and, per tool (one tool per port), a group of columns that
starts with the port: ``Port, Frame, [Timestamp,] State, Q0, Qx, Qy, Qz, Tx, Ty, Tz, Error``
(names set by the map file). A file with a single group and one row per tool and frame is read
the same way. Rows whose state is listed in ``missing_states`` ("Missing", "Out of Volume", ...)
become ``missing`` samples. Tools map to sensors (SC, UA, AM, CAL) by port or tool name through
the map's ``[ndi-csv.tools]`` table (a tool name wins over the port); positions are converted to m, the error stays in mm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.importers.common import Part, Topic, read_csv_rows, setting, source_error
from pipeline.recording.schema import POSE_CHANNELS, POSE_UNITS

_UNIT_TO_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}
#: Column roles of one tool group, in pose channel order after the port, frame and state.
_POSE_ROLES = ("tx", "ty", "tz", "q0", "qx", "qy", "qz", "error")
#: Roles a map may leave empty: time (then frame / frame_rate_hz) and tool (the tool's name).
_OPTIONAL = ("time", "tool")


def _float(text: str) -> float:
    text = text.strip()
    return float(text) if text else float("nan")


def _groups(header: list[str], cols: dict, path: Path) -> list[dict[str, int]]:
    """Column index of every role, per tool group (a group starts at each port column)."""
    starts = [i for i, h in enumerate(header) if h == cols["port"]]
    if not starts:
        raise source_error(path, f"no {cols['port']!r} column (header: {', '.join(header)})")
    out = []
    for g, start in enumerate(starts):
        stop = starts[g + 1] if g + 1 < len(starts) else len(header)
        names = header[start:stop]
        idx = {}
        for role, name in cols.items():
            if name and name in names:
                idx[role] = start + names.index(name)
            elif role not in _OPTIONAL or name:
                raise source_error(
                    path,
                    f"tool group {g + 1} has no {name!r} column ({role})",
                    stream=f"group {g + 1}",
                )
        out.append(idx)
    return out


def read_ndi_csv(path: Path, cfg: dict, sensors=()) -> Part:
    """The tools of one NDI CSV export as pose topics /aurora/<sensor>; cfg: the ndi-csv map."""
    cols = {role: str(v) for role, v in setting(cfg, "columns", dict).items()}
    need = {"port", "frame", "state", *_OPTIONAL, *_POSE_ROLES}
    if set(cols) != need:
        raise source_error(cfg["path"], f"ndi-csv.columns must name {', '.join(sorted(need))}")
    rate = float(setting(cfg, "frame_rate_hz", (int, float)))
    scale = _UNIT_TO_M.get(setting(cfg, "position_unit", str))
    if scale is None:
        raise source_error(
            cfg["path"], f"ndi-csv.position_unit must be one of {', '.join(_UNIT_TO_M)}"
        )
    missing_states = {s.lower() for s in setting(cfg, "missing_states", list)}
    tools = {str(k): str(v) for k, v in setting(cfg, "tools", dict).items()}
    header, rows = read_csv_rows(path)
    groups = _groups(header, cols, path)
    records: dict[str, list] = {}
    for line, row in enumerate(rows, start=2):
        for idx in groups:
            if max(idx.values()) >= len(row):
                raise source_error(path, f"line {line}: {len(row)} cells, header has {len(header)}")
            port = row[idx["port"]].strip()
            if not port:
                continue
            if "tool" in idx and row[idx["tool"]].strip() in tools:
                port = row[idx["tool"]].strip()  # the map names this tool, not its port
            try:
                frame = _float(row[idx["frame"]])
                t = _float(row[idx["time"]]) if "time" in idx else frame / rate
                pose = [_float(row[idx[r]]) for r in _POSE_ROLES]
            except ValueError as exc:
                raise source_error(path, f"line {line}: {exc}", stream=f"port {port}") from None
            ok = row[idx["state"]].strip().lower() not in missing_states
            records.setdefault(port, []).append((t, ok, pose))
    part = Part(path, "ndi-csv")
    for port, recs in records.items():
        sensor = tools.get(port)
        if sensor is None:
            part.unmapped.append(f"tool on port {port!r}: not in [ndi-csv.tools]")
            continue
        if sensors and sensor not in sensors:
            part.unmapped.append(f"tool on port {port!r} -> {sensor}: not a protocol sensor")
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
        "tools": {p: tools[p] for p in records if p in tools},
    }
    return part
