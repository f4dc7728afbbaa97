"""Starting map files from a source file's listing (``exocompat import FILE --write-map MAP``).

The map names every stream and channel of the file in comments, with its unit, rate and sample
count, and sets what can be read from the file; the user edits it and passes it back with
``--map``, and the map as written is accepted by ``load_map`` and the importer unchanged:

- C3D: a muscle whose analog channel matches it by name, the trigger channel;
- XDF: a table per stream, with ``type`` where the stream's LSL type is not routed but its
  labels name the protocol's muscles (or the joint or pose channels), and ``skip`` where the
  import would refuse it (EMG not in V, mV or µV, which needs a ``scale``);
- NDI CSV: the ready map's columns, the file's ``header_row`` after a preamble, and every tool
  in ``[ndi-csv.tools]`` (the sensor its name ends with, else the ready map's for its port);
- CSV: ``header_row`` and ``units_row`` as found, and an EMG topic ``/csv/<group>`` per group
  of columns (``column_groups``) in a voltage, at the rate the file states or its time column
  gives; the other groups are commented out with the reason. A file whose columns cannot be
  imported keeps one topic, so the import refuses it in one line naming the reason.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

from pipeline.core.toml_write import string as _q
from pipeline.core.units import VOLT_SCALE
from pipeline.importers.common import DEFAULT_MAPS, MAPS_DIR
from pipeline.importers.listing import SourceChannel, SourceStream, format_listing


def _clean(text: str) -> str:
    """``text`` without the characters a TOML comment may not hold (newlines, controls)."""
    return "".join(ch if ch.isprintable() else " " for ch in text)


def _comment(text: str) -> str:
    return " ".join(_clean(text).split())


def _listed(path: str, fmt: str, streams: list[SourceStream]) -> list[str]:
    """The ``--list`` lines as TOML comments."""
    return [f"# {_clean(line)}" for line in format_listing(path, fmt, streams)]


def _c3d(streams: list[SourceStream], muscles: Sequence[str]) -> list[str]:
    from pipeline.importers.c3d import match_label, volts

    analog = next((s for s in streams if s.name == "ANALOG"), None)
    labels = [c.label for c in analog.channels] if analog else []
    units = {c.label: c.unit for c in analog.channels} if analog else {}
    markers = sum(len(s.channels) for s in streams if s.kind == "points")
    outputs = [s for s in streams if s.kind == "model-output"]
    trigger = match_label(labels, "Trigger")
    out = [
        "[map]",
        'format = "c3d"',
        "",
        "[c3d]",
        'model = "C3D EMG"',
        f"trigger_label = {_q(labels[trigger]) if trigger is not None else _q('')}"
        '   # analog channel of the robot\'s trigger -> /emg/digital; "" for none',
        f"points = true               # the {markers} markers -> /c3d/<label> (m)",
        "analogs = true              # analog channels no muscle uses -> /c3d/analogs, own units",
        "model_outputs = true        # model outputs -> /c3d/<label> in their units: "
        + (", ".join(f"{s.name} ({len(s.channels)})" for s in outputs) or "none in this file"),
        "# start_s = 0.0             # EMG-clock time (s) of the first sample",
        "",
        f"[c3d.labels]                # muscle -> analog label (protocol muscles: {', '.join(muscles)})",
    ]
    for m in muscles:
        i = match_label(labels, m)
        if i is not None and volts(units[labels[i]]) is not None:
            out.append(f"{m} = {_q(labels[i])}   # matched by name ({_comment(units[labels[i]])})")
        else:
            out.append(f'# {m} = ""   # no voltage channel is named {m}: write its label here')
    out += [
        "",
        "[c3d.units]                 # analog label -> unit, where the file's is absent or wrong",
    ]
    unitless = [lab for lab in labels if not units[lab]]
    out += [f'# {_q(lab)} = "V"' for lab in unitless[:1]]
    if len(unitless) > 1:
        out.append(f"# ... {len(unitless)} channels have no unit in ANALOG:UNITS")
    return out


def _units(s: SourceStream) -> str:
    return _comment(", ".join(sorted({c.unit or "no unit" for c in s.channels})) or "none")


def _about(s: SourceStream) -> str:
    """A stream's channel count, units, rate and samples, for a comment."""
    rate = f"{s.rate_hz:g} Hz" if s.rate_hz else "irregular"
    return f"{len(s.channels)} channel(s) in {_units(s)}, {rate}, {s.n_samples} sample(s)"


def _xdf_type(s: SourceStream, muscles: Sequence[str]) -> str | None:
    """The LSL type the channel labels say a stream of an unrouted type is: EMG when every
    label names a protocol muscle, Joints or Pose when the labels are those channels."""
    from pipeline.importers.c3d import match_label
    from pipeline.recording.schema import JOINT_CHANNELS, POSE_CHANNELS

    labels = tuple(c.label for c in s.channels)
    if labels and all(any(match_label([lab], m) is not None for m in muscles) for lab in labels):
        return "EMG"
    return {JOINT_CHANNELS: "Joints", POSE_CHANNELS: "Pose"}.get(labels)


def _xdf_stream(s: SourceStream, muscles: Sequence[str]) -> list[str]:
    """The ``[xdf.streams."NAME"]`` table of one stream: where it goes, and the keys the file
    decides (a type its labels say, skip where the import would refuse it)."""
    from pipeline.acquisition.lsl import route

    out = [f"[xdf.streams.{_q(s.name)}]   # {_comment(s.kind)}: {_about(s)}"]
    if s.kind == "markers":
        return [*out, "# -> /markers/<name>, one marker topic per channel"]
    if s.n_samples == 0:
        return [*out, "# empty stream: nothing is imported"]
    labels = [c.label for c in s.channels]
    _, (topic, kind, _, want) = route(s.kind, s.name, len(labels), labels, muscles)
    guess = _xdf_type(s, muscles) if topic.startswith("/lsl/") else None
    if guess is not None:
        out.append(f"type = {_q(guess)}   # LSL type {s.kind!r} is not routed; the labels say so")
        _, (topic, kind, _, want) = route(guess, s.name, len(labels), labels, muscles)
    elif topic.startswith("/lsl/"):
        out.append(
            f'# type = "EMG"   # LSL type {s.kind!r} is not routed (EMG, Joints, Pose, Digital, '
            f"Trigger): kept as {topic} in its own units"
        )
    if not s.rate_hz and kind != "trigger":
        return [*out, "# irregular-rate numeric stream: routed nowhere"]
    units = [c.unit for c in s.channels]
    if kind == "emg" and topic == "/emg/raw":
        if all(u in VOLT_SCALE for u in units):
            return [*out, f"# -> {topic}, {_units(s)} scaled to V"]
        return [
            *out,
            f"skip = true   # EMG in {_units(s)}, not V, mV or µV: give scale and delete skip",
            "# scale = 1.0   # factor from the stream's values to V",
        ]
    if not topic.startswith("/lsl/") and any(
        u and u != w for u, w in zip(units, want, strict=True)
    ):
        return [
            *out,
            f"skip = true   # -> {topic} needs {', '.join(want)}, the file states {_units(s)}",
        ]
    return [*out, f"# -> {topic}"]


def _xdf(streams: list[SourceStream], muscles: Sequence[str]) -> list[str]:
    out = [
        "[map]",
        'format = "xdf"',
        "",
        "[xdf]",
        "dejitter = true            # regular time stamps, as the live inlet's proc_dejitter",
        "clock_reset_jump_s = 1.0   # offset jumps larger than this start a new clock segment",
        "",
        "# One table per stream: type routes it as that LSL type, scale (factor to V) is for EMG",
        "# whose <unit> is not V, mV or µV, skip = true leaves it out (docs/import.md).",
    ]
    seen: set[str] = set()
    for s in streams:
        if s.name in seen:  # the map names streams: one table serves every stream of a name
            out.append(f"# (another stream named {_q(s.name)}: {_comment(s.kind)}, {_about(s)})")
            continue
        seen.add(s.name)
        out += ["", *_xdf_stream(s, muscles)]
    return out


def _ndi(streams: list[SourceStream], sensors: Sequence[str]) -> list[str]:
    """The ready NDI map with the file's header row and every tool in ``[ndi-csv.tools]``: the
    sensor its name ends with, else the ready map's sensor for its port, else none."""
    from pipeline.importers.c3d import match_label
    from pipeline.importers.common import load_map

    ready = (MAPS_DIR / DEFAULT_MAPS["ndi-csv"]).read_text(encoding="utf-8").splitlines()
    by_port = load_map(MAPS_DIR / DEFAULT_MAPS["ndi-csv"])["tools"]
    head = ready[: next(i for i, r in enumerate(ready) if r.startswith("[ndi-csv.tools]"))]
    header_row = next((s.header_row for s in streams if s.header_row), None)
    if header_row and header_row > 1:
        at = head.index("[ndi-csv]") + 1
        head.insert(at, f"header_row = {header_row}   # the header follows a preamble")
    out = [*head, f"[ndi-csv.tools]   # tool (port, or name) -> sensor ({', '.join(sensors)})"]
    used: set[str] = set()
    for s in streams:
        key = s.key or s.name
        name = re.sub(r"\s*(s/n:.*|\(port \d+\))$", "", s.name)  # without serial or port
        named = [m for m in sensors if match_label([name], m) is not None]
        sensor = next((m for m in named if m not in used), None)
        why = "its name"
        if sensor is None and by_port.get(key) in sensors and by_port[key] not in used:
            sensor, why = by_port[key], "the ready map's port"
        about = f"{_comment(s.name)}: {s.n_samples} frame(s)" + "".join(f"; {n}" for n in s.notes)
        if sensor is None:
            out.append(f'# {_q(key)} = ""   # {about}; no sensor: listed as unmapped')
        else:
            used.add(sensor)
            out.append(f"{_q(key)} = {_q(sensor)}   # {about}; by {why}")
    return out


def _stem(label: str) -> str:
    """A column's name without its trailing number ("EMG12" -> "EMG", "IM EMG3" -> "IM EMG")."""
    return re.sub(r"[\s_.-]*\d+$", "", label)


def column_groups(s: SourceStream) -> list[list[SourceChannel]]:
    """Runs of adjacent columns with the same stem and unit (EMG1..EMG16 in V); adjacent
    columns that fall in no run of two or more share one group when their units agree. The
    time column, unnamed and repeated columns are in none."""
    seen = [c.label for c in s.channels]
    cols = [
        c
        for j, c in enumerate(s.channels)
        if c.label != s.time_column
        and not c.label.startswith("column ")
        and c.label not in seen[:j]
    ]
    runs: list[list[SourceChannel]] = []
    for c in cols:
        last = runs[-1][-1] if runs else None
        if last and (_stem(last.label), last.unit) == (_stem(c.label), c.unit):
            runs[-1].append(c)
        else:
            runs.append([c])
    out: list[list[SourceChannel]] = []
    for run in runs:
        prev = out[-1] if out else None
        lone = len(run) == 1 and prev and prev[-1].unit == run[0].unit
        if lone and (len(prev) == 1 or _stem(prev[0].label) != _stem(prev[-1].label)):
            prev.append(run[0])
        else:
            out.append(run)
    return out


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_]+", "-", text).strip("-") or "columns"


def _csv_topic(s: SourceStream, group: list[SourceChannel], topic: str, why: str) -> list[str]:
    """One ``[[csv.topics]]`` entry for ``group``, commented out (with why) unless ``why`` is
    empty."""
    where = _comment(next((n for n in s.notes if n.startswith("rate ")), ""))
    rate = (
        f"rate_hz = {s.rate_hz!r}   # {where}"
        if s.rate_hz
        else "# rate_hz =   # (Hz) the file states no rate"
    )
    time = (
        f"time_column = {_q(s.time_column)}   # times (s) from this column"
        if s.time_column
        else "start_s = 0.0               # time (s) of the first row; row i at start_s + i / rate_hz"
    )
    lines = [
        "[[csv.topics]]",
        f"topic = {_q(topic)}",
        'kind = "emg"',
        'device = "csv"',
        rate,
        time,
        "[csv.topics.columns]        # channel -> column",
        *(f"{_q(c.label)} = {_q(c.label)}" for c in group),
    ]
    if not why:
        return lines
    return [f"# {why}:", *(f"# {line}" for line in lines)]


def _csv(streams: list[SourceStream]) -> list[str]:
    """A starting CSV map: one EMG topic /csv/<group> per group of columns in a voltage with a
    rate; the other groups commented out with the reason (the first stays active when none
    can be, so the import names the reason in one line)."""
    out = ["[map]", 'format = "csv"', ""]
    first = streams[0] if streams else None
    rows = []
    if first and first.header_row:
        rows.append(f"header_row = {first.header_row}   # line of the column names")
    if first and first.units_row:
        rows.append(f"units_row = {first.units_row}    # line of the columns' units")
    if rows:
        out += ["[csv]", *rows, ""]
    out.append("# Each group of columns as an EMG topic /csv/<group> to route (rename the topic,")
    out.append("# e.g. /emg/raw, and the channels to the protocol's muscles; docs/import.md).")
    names: list[str] = []
    blocks = []
    for s in streams:
        for g in column_groups(s):
            stem = _stem(g[0].label)
            name = _safe(
                stem if stem and stem == _stem(g[-1].label) else f"{g[0].label}-{g[-1].label}"
            )
            name = name if name not in names else f"{name}-{len(names) + 1}"
            names.append(name)
            units = {c.unit for c in g}
            why = ""
            if not units <= set(VOLT_SCALE):
                shown = _comment(", ".join(sorted(u or "no unit" for u in units)))
                why = f"not imported: {shown}, not a voltage"
            elif not s.rate_hz:
                why = "not imported: the file states no rate (set rate_hz)"
            blocks.append([s, g, f"/csv/{name}", why])
    if blocks and all(b[3] for b in blocks):
        blocks[0][3] = ""
    for s, g, topic, why in blocks:
        out += ["", *_csv_topic(s, g, topic, why)]
    return out


def starting_map(
    path: str,
    fmt: str,
    streams: list[SourceStream],
    muscles: Sequence[str],
    sensors: Sequence[str],
) -> str:
    """The text of a starting map for the source ``path`` of format ``fmt``."""
    head = [
        f"# Starting map for {_comment(path)}, written by exocompat import --write-map.",
        "# Edit it, then import with --map THIS_FILE (docs/import.md). The file holds:",
        *_listed(path, fmt, streams),
        "",
    ]
    if fmt == "c3d":
        body = _c3d(streams, muscles)
    elif fmt == "xdf":
        body = _xdf(streams, muscles)
    elif fmt == "ndi-csv":
        body = _ndi(streams, sensors)
    else:
        body = _csv(streams)
    return "\n".join([*head, *body, ""])
