"""What every importer shares: the parsed source, map files, format detection, the trial writer.

An importer turns one source file into a ``Part``: the topics it provides (arrays on the source's
own clock, in the units of docs/recording-format.md), the devices they came from, and what it
could not map. ``write_trial`` merges the parts of one trial into one recording with
``pipeline.recording.writer.RecordingWriter``, adding the provenance (source file names and
sha256) to the devices metadata. Sources are only ever opened for reading.
"""

from __future__ import annotations

import csv
import os
import tomllib
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pipeline.config.layout import check_inside
from pipeline.core.atomic import atomic_path
from pipeline.core.errors import ExocompatError, RecordingError
from pipeline.core.resources import package_folder
from pipeline.runner.cache import file_sha256

#: The ready map files (pipeline/importers/maps/*.toml), one per format.
MAPS_DIR = package_folder("pipeline.importers", "maps")
DEFAULT_MAPS = {
    "xdf": "xdf-lsl.toml",
    "ndi-csv": "ndi-track-csv.toml",
    "c3d": "bts-c3d.toml",
    "csv": "robot-csv.toml",
}


class SourceError(ExocompatError):
    """A source cannot be imported; the message names the file, the stream and the reason."""

    exit_code = 1


@dataclass
class Topic:
    """One stream of the trial to write.

    time_s: (n,) float64 device time (s) of each sample or event, on the source's clock.
    data: (n, c) values in ``channels`` order, in ``units``.
    valid: (n,) bool, False where the device flagged the sample missing (None: all valid).
    rate_hz: nominal rate (Hz); None for event topics (trigger, marker).
    device: the device (key of the devices metadata) the topic came from.
    sample_format: "float32" or "float64" (EMG stored without rounding, e.g. from XDF double64).
    """

    device: str
    topic: str
    kind: str
    channels: tuple[str, ...]
    units: tuple[str, ...]
    rate_hz: float | None
    time_s: np.ndarray
    data: np.ndarray
    valid: np.ndarray | None = None
    sample_format: str = "float32"


@dataclass
class Part:
    """What one source file provides.

    devices: device name (robot, aurora, emg, ...) -> description (model, serial,
        nominal_rate_hz and anything else known, e.g. clock_offset_residual_s).
    unmapped: source streams or channels that map to no topic (listed by the command).
    notes: other findings worth showing (empty streams, clock resets handled).
    """

    source: Path
    format: str
    topics: list[Topic] = field(default_factory=list)
    devices: dict[str, dict] = field(default_factory=dict)
    unmapped: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


# -- map files --------------------------------------------------------------------------------


class MapError(ExocompatError):
    """A map or batch file breaks a rule: every broken key as ``file:key: rule`` (exit 2)."""


def load_map(path: str | os.PathLike) -> dict:
    """A map file: ``{"format": ..., "path": ..., <its format's keys>}``.

    MapError listing every key that breaks ``schema.MAP_SECTIONS`` (``file:key: rule``).
    """
    from pipeline.importers.schema import map_errors

    path = Path(path)
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise MapError(f"{path}: cannot read the map file ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise MapError(f"{path}: not valid TOML ({exc})") from None
    errors = map_errors(path, table)
    if errors:
        raise MapError("\n".join(errors))
    fmt = table["map"]["format"]
    return {"format": fmt, "path": path, **table[fmt]}


def maps_by_format(paths: Sequence[str | os.PathLike]) -> dict[str, dict]:
    """format -> map: the given map files, and the ready map of pipeline/importers/maps/ for the rest."""
    out = {fmt: load_map(MAPS_DIR / name) for fmt, name in DEFAULT_MAPS.items()}
    for p in paths:
        m = load_map(p)
        out[m["format"]] = m
    return out


def setting(cfg: dict, key: str, kind: type | tuple):
    """``cfg[key]`` checked against ``kind``; SourceError naming the map file and the key."""
    if key not in cfg:
        raise SourceError(f"{cfg['path']}:{cfg['format']}.{key}: missing key")
    value = cfg[key]
    if not isinstance(value, kind) or isinstance(value, bool) and kind is not bool:
        raise SourceError(f"{cfg['path']}:{cfg['format']}.{key}: wrong type ({value!r})")
    return value


# -- format detection -------------------------------------------------------------------------

#: Header words of an NDI Track / ToolBox CSV export (any one tool group has them all).
NDI_MARKERS = ("Q0", "Qx", "Tx", "State")


def _is_c3d(path: Path, head: bytes) -> bool:
    """A C3D header: key 0x50 in byte 2, the parameter section's block (>= 2) in byte 1, and
    there a processor type (84 Intel, 85 DEC, 86 MIPS) in the section's byte 4. A CSV whose
    text starts with ``"P`` has the key byte too, so the key alone is not enough."""
    if len(head) < 512 or head[1] != 0x50 or head[0] < 2:
        return False
    at = (head[0] - 1) * 512
    if at + 4 <= len(head):
        return head[at + 3] in (84, 85, 86)
    with open(path, "rb") as fh:
        fh.seek(at)
        section = fh.read(4)
    return len(section) == 4 and section[3] in (84, 85, 86)


def detect_format(path: Path) -> str:
    """The source format from the file's content: XDF magic, C3D header key, or a CSV header."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError as exc:
        raise SourceError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if head.startswith(b"XDF:"):
        return "xdf"
    if _is_c3d(path, head):
        return "c3d"
    try:
        lines = head.decode("utf-8-sig").splitlines()
    except UnicodeDecodeError:
        lines = []
    if len(head) == 4096:
        lines = lines[:-1]  # cut by the read: not a whole line
    # the header may follow a preamble (a date, a device line): look at every line read
    rows = [{c.strip().strip('"') for c in line.split(",")} for line in lines]
    if any(all(m in cells for m in NDI_MARKERS) for cells in rows):
        return "ndi-csv"
    if any(len(cells) > 1 for cells in rows):
        return "csv"
    raise SourceError(f"{path}: unknown format (not XDF, C3D or CSV); give --format")


# -- writing ----------------------------------------------------------------------------------


def merge(parts: Sequence[Part]) -> tuple[list[Topic], dict[str, dict]]:
    """All topics of the parts and their devices, each device with the sources it came from."""
    topics: dict[str, tuple[Topic, Path]] = {}
    devices: dict[str, dict] = {}
    for part in parts:
        for t in part.topics:
            if t.topic in topics:
                raise SourceError(
                    f"{part.source} [{t.topic}]: also provided by {topics[t.topic][1]}; "
                    "map one of them elsewhere"
                )
            topics[t.topic] = (t, part.source)
        source = {"file": part.source.name, "format": part.format}
        source["sha256"] = file_sha256(part.source)
        for name, desc in part.devices.items():
            dev = devices.setdefault(name, {"channels": [], "units": [], "sources": []})
            for key, value in desc.items():
                dev.setdefault(key, value)
            if source not in dev["sources"]:
                dev["sources"].append(source)
    for name, dev in devices.items():
        for t, _ in topics.values():
            for c, u in zip(t.channels, t.units, strict=True):
                if t.device == name and c not in dev["channels"]:
                    dev["channels"].append(c)
                    dev["units"].append(u)
        dev.setdefault("model", name)
        dev.setdefault("serial", "import")
        dev.setdefault("nominal_rate_hz", 0.0)
    return [t for t, _ in topics.values()], devices


def write_trial(
    out_path: Path,
    trial: dict[str, str],
    parts: Sequence[Part],
    required: Sequence[str],
    *,
    overwrite: bool = False,
    root: Path | None = None,
) -> list[Topic]:
    """Write the parts of one trial as one recording at ``out_path`` (atomically).

    required: topics the trial's analysis needs; a missing one is an error naming it.
    root: the study folder ``out_path`` must resolve into (``layout.check_inside``).
    Log times are the device times shifted so the earliest sample of the trial is at 0 s (an
    import has no host receive times). Returns the topics written.
    """
    from pipeline.recording.writer import RecordingWriter

    if root is not None:
        check_inside(root, out_path)
    topics, devices = merge(parts)
    if not topics:  # even with --allow-missing: an empty recording is lost data, not a trial
        sources = ", ".join(str(p.source) for p in parts)
        unmapped = sum(len(p.unmapped) for p in parts)
        raise SourceError(
            f"{sources}: no topic found for {out_path.name} ({unmapped} unmapped "
            "stream(s) or column(s)); check the map file (--map) or the format (--format)"
        )
    have = {t.topic for t in topics}
    missing = [t for t in required if t not in have]
    if missing:
        sources = ", ".join(p.source.name for p in parts)
        raise SourceError(
            f"{out_path.name}: no source provides the required topic(s) {', '.join(missing)} "
            f"(sources: {sources}; topics found: {', '.join(sorted(have)) or 'none'})"
        )
    if out_path.exists() and not overwrite:
        raise SourceError(f"{out_path}: exists (raw recordings are not replaced; use --force)")
    for t in topics:  # the writer's check would be a traceback; name the source instead
        bad = int(np.count_nonzero(~np.isfinite(np.asarray(t.time_s, dtype=np.float64))))
        if bad:
            raise SourceError(
                f"{sources_of(parts, t)} [{t.topic}]: {bad} of {len(t.time_s)} time stamps "
                "are not finite (NaN or inf)"
            )
    starts = [float(t.time_s[0]) for t in topics if len(t.time_s)]
    t_min = min(starts) if starts else 0.0
    with atomic_path(out_path) as tmp:
        with RecordingWriter(tmp, trial=trial, devices=devices, overwrite=True) as w:
            for t in topics:
                w.add_stream(
                    t.topic,
                    kind=t.kind,
                    channels=t.channels,
                    units=t.units,
                    nominal_rate_hz=t.rate_hz,
                    sample_format=t.sample_format,
                )
            w.write_streams(
                {
                    t.topic: {
                        "time_s": t.time_s,
                        "data": t.data,
                        "valid": t.valid,
                        "host_time_s": np.asarray(t.time_s, dtype=np.float64) - t_min,
                    }
                    for t in topics
                }
            )
    return topics


def sources_of(parts: Sequence[Part], topic: Topic) -> str:
    """The source file(s) that provide ``topic`` (for an error line)."""
    return ", ".join(str(p.source) for p in parts if any(t is topic for t in p.topics)) or "import"


def read_lines(path: Path) -> list[tuple[int, list[str]]]:
    """(line number, stripped cells) of every non-empty CSV row; SourceError if unreadable."""
    try:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            reader = csv.reader(fh)
            rows = [(reader.line_num, [c.strip() for c in r]) for r in reader]
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise source_error(path, f"cannot read as CSV ({exc})") from None
    return [(n, r) for n, r in rows if any(r)]


def header_at(path: Path, cfg: dict, lines, is_header) -> int:
    """Index in ``lines`` of the header row: the map's ``header_row`` (a line number of the
    file) when given, else the first row ``is_header(cells)`` accepts, else the first row."""
    if "header_row" in cfg:
        line = cfg["header_row"]
        if isinstance(line, bool) or not isinstance(line, int) or line < 1:
            key = f"{cfg['path']}:{cfg['format']}.header_row"
            raise SourceError(f"{key}: a line number >= 1, got {line!r}")
        for i, (n, _) in enumerate(lines):
            if n == line:
                return i
        raise source_error(path, f"header_row {line}: no such non-empty line")
    return next((i for i, (_, cells) in enumerate(lines) if is_header(cells)), 0)


def source_error(path: Path, reason: str, stream: str | None = None) -> SourceError:
    """A one-line error naming the source file (and stream) and the reason."""
    return SourceError(str(RecordingError(path, reason, stream)))
