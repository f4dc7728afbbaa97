"""C3D exports (BTS EMG-Analyzer, Vicon) via ezc3d (optional extra ``c3d``).

Analog channels (``ANALOG:LABELS``, ``ANALOG:RATE``, ``ANALOG:UNITS``; ezc3d applies the scale
factors and offsets) are the EMG probes: each muscle is taken from the channel whose label equals
the muscle name or ends with it after a separator (``"EMG1 TD"``, ``"R_TD"``), or from the map's
``[c3d.labels]``; V, mV and µV are converted to V. The trigger channel (the robot's digital output
wired to the receiver) is thresholded half-way between its extremes into 0/1 for
``/emg/digital``. Point trajectories become position-only topics ``/c3d/<label>`` (x, y, z in m,
float32; invalid points missing) and the ``EVENT`` group a marker topic ``/markers/c3d-events``
("context label"). The device clock is the analog sample index: sample i is at
first frame / point rate + i / analog rate, or at start_s + i / analog rate when the map gives
``start_s`` (s, the EMG-clock time of the first sample, where the lab knows it).
"""

from __future__ import annotations

import re
import subprocess
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from pipeline.acquisition.device import import_driver
from pipeline.importers.common import Part, Topic, setting, source_error
from pipeline.synth.clocks import regular_times

_UNIT_TO_V = {"v": 1.0, "mv": 1e-3, "uv": 1e-6, "µv": 1e-6, "μv": 1e-6}
_UNIT_TO_M = {"m": 1.0, "mm": 1e-3, "cm": 1e-2}


def _match(labels: Sequence[str], wanted: str) -> int | None:
    for i, lab in enumerate(labels):
        text = lab.strip()
        if text == wanted or re.search(rf"(^|[\s_\-.:]){re.escape(wanted)}$", text):
            return i
    return None


def _param(group: Mapping, key: str, default=None):
    return group[key]["value"] if key in group else default


def _scalar(group: Mapping, key: str, default: float = 0.0) -> float:
    value = np.asarray(_param(group, key, [default])).reshape(-1)
    return float(value[0]) if value.size else default


# ezc3d 1.7 dies with SIGSEGV on some malformed files (e.g. an empty ANALOG:SCALE, as the `c3d`
# package writes by default), which no except clause can catch: a child process reads the file
# first, so such a file is one error line instead of a crashed import.
_PROBE = "import sys, ezc3d; ezc3d.c3d(sys.argv[1])"
PROBE_TIMEOUT_S = 120.0


def _probe(path: Path) -> None:
    """SourceError when reading ``path`` with ezc3d kills the reading process."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, str(path)],
            capture_output=True,
            timeout=PROBE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise source_error(
            path, f"ezc3d did not read the file within {PROBE_TIMEOUT_S:g} s"
        ) from None
    if done.returncode < 0:
        raise source_error(
            path,
            f"not a readable C3D file (ezc3d crashed reading it, signal {-done.returncode}; "
            "check the ANALOG:SCALE and ANALOG:OFFSET parameters)",
        )


def _open(path: Path):
    ezc3d = import_driver("ezc3d", "c3d", "c3d", "ezc3d (C3D reader)")
    _probe(path)
    try:
        return ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError / IOError from C++
        raise source_error(path, f"not a readable C3D file ({exc})") from None


def read_c3d(path: Path, cfg: dict, muscles: Sequence[str]) -> Part:
    """EMG, trigger, points and events of one C3D file as a Part; cfg: the c3d map."""
    c = _open(path)
    params = c["parameters"]
    an = params["ANALOG"]
    names = [str(x) for x in _param(an, "LABELS", [])]
    data = np.asarray(c["data"]["analogs"], dtype=np.float64)
    if not names or data.size == 0:
        raise source_error(path, "no analog channels (the EMG of a C3D export is analog data)")
    data = data[0]  # (channels, samples)
    rate = _scalar(an, "RATE")
    units = [str(x) for x in _param(an, "UNITS", [])]
    point_rate = _scalar(params["POINT"], "RATE")
    first = int(c["header"]["points"]["first_frame"])
    t0 = first / point_rate if point_rate > 0 else 0.0  # ezc3d counts frames from 0
    t0 = float(cfg.get("start_s", t0))  # a known EMG-clock time of the first sample wins
    t = regular_times(t0, rate, data.shape[1])
    labels = {str(k): str(v) for k, v in cfg.get("labels", {}).items()}
    used, cols = set(), []
    for m in muscles:
        i = names.index(labels[m]) if labels.get(m) in names else _match(names, m)
        if i is None:
            raise source_error(
                path, f"no analog channel for muscle {m} (labels: {', '.join(names)})"
            )
        unit = units[i].strip().lower() if i < len(units) else "v"
        cols.append(data[i] * _UNIT_TO_V.get(unit, 1.0))
        used.add(i)
    part = Part(path, "c3d")
    part.topics.append(
        Topic(
            "emg",
            "/emg/raw",
            "emg",
            tuple(muscles),
            ("V",) * len(muscles),
            rate,
            t,
            np.column_stack(cols).astype(np.float32),
        )
    )
    trigger = setting(cfg, "trigger_label", str)
    if trigger:
        i = _match(names, trigger)
        if i is None:
            raise source_error(path, f"no analog channel {trigger!r} for the trigger")
        used.add(i)
        x = data[i]
        lo, hi = float(np.min(x)), float(np.max(x))
        level = (x > (lo + hi) / 2).astype(np.float64) if hi > lo else np.zeros(len(x))
        part.topics.append(
            Topic("emg", "/emg/digital", "digital", ("trigger",), ("1",), rate, t, level[:, None])
        )
    part.unmapped += [f"analog channel {names[i]!r}" for i in range(len(names)) if i not in used]
    if setting(cfg, "points", bool):
        part.topics += _points(c, t0, point_rate)
    part.topics += _events(c)
    part.devices["emg"] = {
        "model": str(cfg.get("model", "C3D EMG")),
        "serial": "c3d",
        "nominal_rate_hz": rate,
    }
    if any(t.device == "c3d" for t in part.topics):
        part.devices["c3d"] = {"model": "C3D points and events", "nominal_rate_hz": point_rate}
    return part


def _points(c, t0: float, rate: float) -> list[Topic]:
    """Each labelled point trajectory as a position-only topic (m; invalid points missing)."""
    pt = c["parameters"]["POINT"]
    labels = [str(x) for x in _param(pt, "LABELS", [])]
    xyz = np.asarray(c["data"]["points"], dtype=np.float64)[:3]  # (3, points, frames)
    if not labels or xyz.shape[1] == 0 or rate <= 0:
        return []
    unit = str((_param(pt, "UNITS", ["mm"]) or ["mm"])[0]).strip().lower()
    scale = _UNIT_TO_M.get(unit, 1e-3)
    t = regular_times(t0, rate, xyz.shape[2])
    out = []
    for j, lab in enumerate(labels[: xyz.shape[1]]):
        pos = xyz[:, j, :].T * scale
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in lab) or f"point{j + 1}"
        out.append(
            Topic(
                "c3d",
                f"/c3d/{safe}",
                "emg",
                ("x", "y", "z"),
                ("m", "m", "m"),
                rate,
                t,
                pos.astype(np.float32),
                np.all(np.isfinite(pos), axis=1),
            )
        )
    return out


def _events(c) -> list[Topic]:
    """The EVENT group (times in s from the file's start) as one marker topic."""
    ev = c["parameters"].get("EVENT", {})
    times = np.asarray(_param(ev, "TIMES", []), dtype=np.float64)
    if times.size == 0:
        return []
    times = times.reshape(2, -1)
    seconds = times[0] * 60.0 + times[1]  # (minutes, seconds) per event
    labels = [str(x) for x in _param(ev, "LABELS", [])]
    contexts = [str(x) for x in _param(ev, "CONTEXTS", [])]
    texts = [
        " ".join(
            x
            for x in (
                contexts[i] if i < len(contexts) else "",
                labels[i] if i < len(labels) else "",
            )
            if x
        )
        for i in range(len(seconds))
    ]
    order = np.argsort(seconds, kind="stable")
    text = np.array(texts, dtype=object)[order][:, None]
    return [
        Topic("c3d", "/markers/c3d-events", "marker", ("text",), ("",), None, seconds[order], text)
    ]
