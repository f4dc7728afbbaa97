"""Starting map files from a source file's listing (``exocompat import FILE --write-map MAP``).

The map names every stream and channel of the file in comments, with its unit, rate and sample
count, and sets what can be read from the file (a muscle whose channel matches it by name, the
trigger channel). The user edits it and passes it back with ``--map``; for C3D, the map as
written is accepted by the importer unchanged. For the other formats the ready map of
``protocols/import/`` is the start, followed by the file's streams.
"""

from __future__ import annotations

import json
from collections.abc import Sequence

from pipeline.importers.common import DEFAULT_MAPS, MAPS_DIR
from pipeline.importers.listing import SourceStream, format_listing


def _q(text: str) -> str:
    """``text`` as a TOML basic string (JSON's escapes are TOML's)."""
    return json.dumps(text, ensure_ascii=False)


def _comment(text: str) -> str:
    return " ".join(text.split())


def _listed(path: str, fmt: str, streams: list[SourceStream]) -> list[str]:
    """The ``--list`` lines as TOML comments."""
    return [
        f"# {line}".replace("\n", " ").replace("\r", " ")
        for line in format_listing(path, fmt, streams)
    ]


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
            out.append(f"{m} = {_q(labels[i])}   # matched by name ({units[labels[i]]})")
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


def _xdf(streams: list[SourceStream]) -> list[str]:
    out = ["", "# Per-stream overrides, one per stream of the file (uncomment to use):"]
    for s in streams:
        out += [
            f"# [xdf.streams.{_q(s.name)}]   # {s.kind}, {len(s.channels)} channel(s)",
            '# type = "EMG"             # route as this LSL type, or',
            "# skip = true",
        ]
    return out


def _ndi(streams: list[SourceStream], sensors: Sequence[str]) -> list[str]:
    out = [
        "",
        f"# Tools of the file -> protocol sensor ({', '.join(sensors)}), for [ndi-csv.tools]:",
    ]
    out += [f'# {_q(s.name)} = ""' for s in streams]
    return out


def _csv(streams: list[SourceStream]) -> list[str]:
    out = ["", "# A topic from this file's columns (uncomment and edit; docs/import.md):"]
    for s in streams:
        out += [
            "# [[csv.topics]]",
            f'# topic = "/csv/{s.name}"',
            '# kind = "emg"',
            '# device = "csv"',
            f"# rate_hz = {s.rate_hz or 0:g}",
            '# time_column = ""',
            "# [csv.topics.columns]       # channel -> column",
        ]
        out += [f"# {_q(c.label)} = {_q(c.label)}" for c in s.channels]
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
    else:
        body = (MAPS_DIR / DEFAULT_MAPS[fmt]).read_text(encoding="utf-8").splitlines()
        if fmt == "xdf":
            body += _xdf(streams)
        elif fmt == "ndi-csv":
            body += _ndi(streams, sensors)
        else:
            body += _csv(streams)
    return "\n".join([*head, *body, ""])
