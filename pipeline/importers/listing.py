"""What a source file holds, before any map is written: its streams, channels, units and rates.

``exocompat import FILE --list`` prints one ``SourceStream`` per stream (an XDF stream, a C3D
point or analog group, an NDI tool, a CSV file's columns); ``--write-map`` turns the same
listing into a starting map file. Each format module provides ``describe(path) ->
list[SourceStream]``; it reads the file only.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class SourceChannel:
    """One channel of a source stream: its label in the file and its unit as the file states it
    ("" when the file gives none)."""

    label: str
    unit: str = ""


@dataclass(frozen=True)
class SourceStream:
    """One stream (or group) of a source file, as the file describes it.

    name: the stream's name or group in the file (an XDF stream name, ``POINT``, ``ANALOG``,
        ``POINT:ANGLES``, an NDI tool, a CSV file's stem).
    kind: what the file says it is (an XDF stream type, ``markers``, ``analog``,
        ``model-output``, ``tool``, ``columns``).
    channels: the stream's channels in file order.
    rate_hz: nominal rate (Hz) as the file states it; None for irregular or event streams.
    n_samples: number of samples (frames) the stream holds.
    notes: what a reader should know (rate computed from the header, channels past
        ``ANALOG:USED`` ignored, a sentinel found, ...).
    key: how a map file names the stream where that is not ``name`` (an NDI tool's port
        number, the key of ``[ndi-csv.tools]``); "" when it is ``name``.
    header_row, units_row: line numbers (from 1) of a CSV file's header and units rows as
        found, the map keys of the same names; None where there is none.
    time_column: a CSV column of increasing times (s) the rate was measured from; "" for none.
    """

    name: str
    kind: str
    channels: tuple[SourceChannel, ...]
    rate_hz: float | None
    n_samples: int
    notes: tuple[str, ...] = field(default_factory=tuple)
    key: str = ""
    header_row: int | None = None
    units_row: int | None = None
    time_column: str = ""


def format_listing(path: str, fmt: str, streams: list[SourceStream]) -> list[str]:
    """The lines ``--list`` prints: a header line for the file, then one block per stream."""
    lines = [f"{path}: {fmt}, {len(streams)} stream(s)"]
    for s in streams:
        rate = f"{s.rate_hz:g} Hz" if s.rate_hz else "irregular"
        lines.append(
            f"  {s.name} [{s.kind}] {len(s.channels)} channel(s), {rate}, {s.n_samples} sample(s)"
        )
        for c in s.channels:
            lines.append(f"    {c.label}" + (f" ({c.unit})" if c.unit else ""))
        lines += [f"    note: {n}" for n in s.notes]
    return lines
