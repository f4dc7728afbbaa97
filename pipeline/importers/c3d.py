"""C3D exports (BTS EMG-Analyzer, Vicon) by a map: analog EMG, trigger, points, events.

The file is read and checked by ``pipeline.importers.c3d_file`` (ezc3d applies the analog scale
factors and offsets; ANALOG:USED, ANALOG:RATE, cut files and model outputs are handled there).
Each muscle is taken from the analog channel whose label equals the muscle name or ends with it
after a separator (``"EMG1 TD"``, ``"R_TD"``), or from the map's ``[c3d.labels]``. A muscle's
channel must be a voltage: V, mV and µV (``uV``) are converted to V; any other unit, or none, is
an error unless ``[c3d.units]`` states the channel's unit. Other analog channels keep their own
unit (V-scaled when a voltage) on ``/c3d/analogs`` when the map sets ``analogs = true``, else
they are listed as unmapped. The trigger channel (the robot's digital output wired to the
receiver) is thresholded half-way between its extremes into 0/1 for ``/emg/digital``.

Marker trajectories become position-only topics ``/c3d/<label>`` (x, y, z in m, float32;
invalid points missing); model outputs (``POINT:ANGLES``, ``FORCES``, ``MOMENTS``, ``POWERS``,
``SCALARS``) become ``/c3d/<label>`` in their own units when ``model_outputs = true``, else they
are listed as unmapped. The ``EVENT`` group becomes a marker topic ``/markers/c3d-events``
("context label"). The device clock is the analog sample index: sample i is at
first frame / point rate + i / analog rate, or at start_s + i / analog rate when the map gives
``start_s`` (s, the EMG-clock time of the first sample, where the lab knows it).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.core.units import LENGTH_TO_M, volt_factor
from pipeline.importers.c3d_file import C3DContent, as_float32, load_c3d
from pipeline.importers.common import Part, SourceError, Topic, setting, source_error
from pipeline.importers.listing import SourceChannel, SourceStream
from pipeline.synth.clocks import regular_times

_SHOWN_LABELS = 12  # labels an error line lists before "... (N in all)"


def volts(unit: str) -> float | None:
    """Factor from ``unit`` to V, or None when ``unit`` is not a voltage (any case: C3D files
    write ``mv`` and ``VOLT``)."""
    return volt_factor(unit, any_case=True)


def match_label(labels: Sequence[str], wanted: str) -> int | None:
    """Index of the first label equal to ``wanted`` or ending with it after a separator
    (``"EMG1 TD"``, ``"R_TD"``, ``"Sensor.TD"`` for ``TD``); None when there is none."""
    for i, lab in enumerate(labels):
        text = lab.strip()
        if text == wanted or re.search(rf"(^|[\s_\-.:]){re.escape(wanted)}$", text):
            return i
    return None


def _optional(cfg: dict, key: str, kind: type, default):
    return setting(cfg, key, kind) if key in cfg else default


def _table(cfg: dict, key: str) -> dict[str, str]:
    """A ``[c3d.KEY]`` table of strings; SourceError naming the map file and key."""
    table = cfg.get(key, {})
    if not isinstance(table, dict) or not all(isinstance(v, str) for v in table.values()):
        raise SourceError(f"{cfg['path']}:{cfg['format']}.{key}: must be a table of strings")
    return {str(k): v for k, v in table.items()}


def _shown(labels: Sequence[str]) -> str:
    more = f", ... ({len(labels)} in all)" if len(labels) > _SHOWN_LABELS else ""
    return ", ".join(labels[:_SHOWN_LABELS]) + more


class _Channels:
    """Analog channels of one file, found by label for the map (errors name the file)."""

    def __init__(self, f: C3DContent):
        self.f = f

    def named(self, label: str, what: str) -> int:
        """Index of the channel ``label`` the map names for ``what``."""
        f = self.f
        found = [i for i, n in enumerate(f.analog_labels) if n == label]
        if len(found) > 1:
            raise source_error(
                f.path, f"{what}: analog label {label!r} names {len(found)} channels", "ANALOG"
            )
        if found:
            return found[0]
        if label in f.ignored_analog_labels:
            raise source_error(
                f.path,
                f"{what}: analog label {label!r} is past ANALOG:USED = "
                f"{len(f.analog_labels)} (it names no data)",
                "ANALOG",
            )
        raise source_error(
            f.path,
            f"{what}: no analog channel {label!r} (labels: {_shown(f.analog_labels)})",
            "ANALOG",
        )


def _emg(f: C3DContent, cfg: dict, muscles: Sequence[str], allow_missing: bool, part: Part):
    """(muscles found, their (n_samples,) V columns, channel indices used)."""
    labels, units = _table(cfg, "labels"), _table(cfg, "units")
    channels = _Channels(f)
    found, cols, used = [], [], []
    for m in muscles:
        if m in labels:
            i = channels.named(labels[m], f"muscle {m}")
        else:
            i = match_label(f.analog_labels, m)
        if i is None:
            if allow_missing:
                part.notes.append(f"no analog channel for muscle {m}: left out (--allow-missing)")
                continue
            raise source_error(
                f.path,
                f"no analog channel for muscle {m} (labels: {_shown(f.analog_labels)}); "
                "name it in the map's [c3d.labels]",
                "ANALOG",
            )
        label = f.analog_labels[i]
        unit = units.get(label, f.analog_units[i])
        factor = volts(unit)
        if factor is None:
            stated = f"in {unit!r}" if unit else "has no unit (ANALOG:UNITS)"
            raise source_error(
                f.path,
                f"muscle {m}: analog channel {label!r} {stated}, not a voltage (V, mV, µV); "
                "map the muscle to an EMG channel in [c3d.labels] or state the channel's unit "
                "in [c3d.units]",
                "ANALOG",
            )
        found.append(m)
        cols.append(f.analogs[i] * factor)
        used.append(i)
    return found, cols, used


def read_c3d(path: Path, cfg: dict, muscles: Sequence[str], *, allow_missing: bool = False) -> Part:
    """EMG, trigger, analogs, points and events of one C3D file as a Part; cfg: the c3d map.

    allow_missing: a muscle without a channel is left out with a note instead of an error
    (to look at a foreign file with ``inspect``).
    """
    f = load_c3d(path)
    if not f.analog_labels and not allow_missing:
        raise source_error(path, "no analog channels (the EMG of a C3D export is analog data)")
    part = Part(path, "c3d", notes=list(f.notes))
    t0 = float(_optional(cfg, "start_s", (int, float), f.start_s))
    t = regular_times(t0, f.analog_rate_hz, f.analogs.shape[1]) if f.analog_labels else None
    found, cols, used = _emg(f, cfg, muscles, allow_missing, part)
    rate = f.analog_rate_hz
    if found:
        data = as_float32(path, "ANALOG", np.column_stack(cols))
        part.topics.append(
            Topic("emg", "/emg/raw", "emg", tuple(found), ("V",) * len(found), rate, t, data)
        )
    trigger = setting(cfg, "trigger_label", str)
    i = match_label(f.analog_labels, trigger) if trigger else None
    if trigger and i is None and allow_missing and trigger not in f.ignored_analog_labels:
        part.notes.append(f"no analog channel {trigger!r} for the trigger: left out")
    elif trigger:
        if i is None:
            i = _Channels(f).named(trigger, "trigger")  # past ANALOG:USED, or absent: one line
        used.append(i)
        x = f.analogs[i]
        lo, hi = float(np.min(x)), float(np.max(x))
        level = (x > (lo + hi) / 2).astype(np.float64) if hi > lo else np.zeros(len(x))
        part.topics.append(
            Topic("emg", "/emg/digital", "digital", ("trigger",), ("1",), rate, t, level[:, None])
        )
    rest = [i for i in range(len(f.analog_labels)) if i not in used]
    stated = _table(cfg, "units")
    units = [stated.get(lab, u) for lab, u in zip(f.analog_labels, f.analog_units, strict=True)]
    if rest and _optional(cfg, "analogs", bool, False):
        part.topics.append(_analog_topic(f, rest, units, t))
    else:
        part.unmapped += [
            f"analog channel {f.analog_labels[i]!r} ({units[i] or 'no unit'})" for i in rest
        ]
    part.topics += _points(f, cfg, t0, part)
    if len(f.event_times_s):
        text = np.array(f.event_texts, dtype=object)[:, None]
        events_s = f.event_times_s + (t0 - f.start_s)  # on the samples' clock when start_s moves it
        part.topics.append(
            Topic(
                "c3d",
                "/markers/c3d-events",
                "marker",
                ("text",),
                ("",),
                None,
                events_s,
                text,
            )
        )
    if any(t.device == "emg" for t in part.topics):
        part.devices["emg"] = {
            "model": str(cfg.get("model", "C3D EMG")),
            "serial": "c3d",
            "nominal_rate_hz": rate,
        }
    if any(t.device == "c3d" for t in part.topics):
        part.devices["c3d"] = {"model": "C3D points and events", "nominal_rate_hz": f.point_rate_hz}
    return part


def _analog_topic(f: C3DContent, rest: list[int], units: list[str], t: np.ndarray) -> Topic:
    """The analog channels ``rest`` (indices), each in its unit ``units[i]`` (voltages in V)."""
    cols, out = [], []
    for i in rest:
        factor = volts(units[i])
        cols.append(f.analogs[i] * (factor or 1.0))
        out.append("V" if factor else units[i])
    data = as_float32(f.path, "ANALOG", np.column_stack(cols))
    names = tuple(f.analog_labels[i] for i in rest)
    return Topic("c3d", "/c3d/analogs", "emg", names, tuple(out), f.analog_rate_hz, t, data)


def _points(f: C3DContent, cfg: dict, t0: float, part: Part) -> list[Topic]:
    """Markers (m) and, when the map asks, model outputs (own units) as ``/c3d/<label>``."""
    if not f.point_labels or f.n_frames == 0:
        return []
    if f.point_rate_hz <= 0:
        part.unmapped.append(f"points (no POINT:RATE): {_shown(f.point_labels)}")
        return []
    markers = setting(cfg, "points", bool)
    outputs = _optional(cfg, "model_outputs", bool, False)
    t = regular_times(t0, f.point_rate_hz, f.n_frames)
    out, names = [], {"analogs"}
    skipped: dict[str, list[str]] = {}
    for j, (lab, group, unit) in enumerate(
        zip(f.point_labels, f.point_groups, f.point_units, strict=True)
    ):
        if group:
            if not outputs:
                skipped.setdefault(f"model outputs POINT:{group} ({unit or 'no unit'})", []).append(
                    lab
                )
                continue
            scale, units = 1.0, (unit,) * 3
        else:
            if not markers:
                skipped.setdefault("points", []).append(lab)
                continue
            scale = LENGTH_TO_M.get(unit.lower())
            if scale is None:
                skipped.setdefault(f"points in {unit!r}, not a length unit", []).append(lab)
                continue
            units = ("m", "m", "m")
        pos = f.points[:, j, :].T * scale
        safe = "".join(ch if ch.isalnum() or ch in "-_" else "-" for ch in lab)
        safe = safe if safe not in names else f"{safe}-{j + 1}"
        names.add(safe)
        data = as_float32(f.path, f"POINT {lab}", pos)
        valid = np.all(np.isfinite(pos), axis=1)
        out.append(Topic("c3d", f"/c3d/{safe}", "emg", ("x", "y", "z"), units, f.point_rate_hz, t, data, valid))  # fmt: skip
    part.unmapped += [f"{what}: {_shown(labs)}" for what, labs in skipped.items()]
    return out


def describe(path: Path) -> list[SourceStream]:
    """The file's markers, model-output groups, analog channels and events, as it states them."""
    f = load_c3d(path)
    point_notes = [n for n in f.notes if n.startswith("POINT")]
    analog_notes = [n for n in f.notes if not n.startswith("POINT")]
    point_notes.append(f"parameter groups: {', '.join(f.groups)}")
    streams = []
    for group in dict.fromkeys(f.point_groups):
        idx = [j for j, g in enumerate(f.point_groups) if g == group]
        chans = tuple(SourceChannel(f.point_labels[j], f.point_units[j]) for j in idx)
        name, kind = (f"POINT:{group}", "model-output") if group else ("POINT", "points")
        notes = tuple(point_notes) if not group else ("x, y, z per label; never positions",)
        streams.append(SourceStream(name, kind, chans, f.point_rate_hz, f.n_frames, notes))
    if f.analog_labels:
        chans = tuple(
            SourceChannel(a, u) for a, u in zip(f.analog_labels, f.analog_units, strict=True)
        )
        streams.append(SourceStream("ANALOG", "analog", chans, f.analog_rate_hz, f.analogs.shape[1], tuple(analog_notes)))  # fmt: skip
    if len(f.event_times_s):
        kinds = ", ".join(dict.fromkeys(f.event_texts))
        streams.append(SourceStream("EVENT", "markers", (SourceChannel("text"),), None, len(f.event_times_s), (f"events: {kinds}",)))  # fmt: skip
    return streams
