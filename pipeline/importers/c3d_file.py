"""What a C3D file holds, read by its own semantics, before any map is applied.

ezc3d (optional extra ``c3d``) reads the data and applies ``ANALOG:SCALE``, ``ANALOG:OFFSET``
and ``ANALOG:GEN_SCALE``; this module checks what ezc3d accepts silently:

- the header's frame count against the data the file holds (a cut file is refused; ezc3d
  shortens its own header to what it read);
- ``ANALOG:USED``: labels past it name no data and are ignored, with a note;
- ``ANALOG:RATE``: absent or not positive, it is computed from the header (point rate x analog
  samples per frame), with a note; present and different from the header's, the file is refused
  (the header's layout decides which sample belongs to which frame);
- ``POINT:ANGLES``, ``FORCES``, ``MOMENTS``, ``POWERS`` and ``SCALARS`` (and any model-output
  group ``POINT:TYPE_GROUPS`` names) are model outputs in their ``*_UNITS``, never positions;
- labels and units in a legacy 8-bit encoding (``mm/s²`` written as one byte) are decoded as
  Latin-1 instead of reaching the recording as undecodable text.

Which parameters the file stores (ezc3d fills absent ones with defaults, e.g. ``ANALOG:RATE`` =
1) comes from a scan of the parameter section's names.
"""

from __future__ import annotations

import struct
import subprocess
import sys
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.acquisition.device import import_driver
from pipeline.importers.common import source_error

#: Model-output groups of POINT (Vicon Plug-in Gait and others) -> the parameter giving their unit.
MODEL_OUTPUTS = {
    "ANGLES": "ANGLE_UNITS",
    "FORCES": "FORCE_UNITS",
    "MOMENTS": "MOMENT_UNITS",
    "POWERS": "POWER_UNITS",
    "SCALARS": "SCALAR_UNITS",
}
#: Point groups that are positions (virtual markers such as joint centres).
POSITION_GROUPS = {"MODELED_MARKERS": "MODELED_MARKER_UNITS"}
#: Processor byte of the parameter section: Intel, DEC (both little-endian), MIPS (big-endian).
PROCESSORS = {84: "<", 85: "<", 86: ">"}
FLOAT32_MAX = float(np.finfo(np.float32).max)


@dataclass(frozen=True)
class C3DContent:
    """One C3D file's points, analogs and events, checked (see the module docstring).

    point_labels: (n_points,) labels of the first POINT:USED points (empty ones named pointN).
    point_units: (n_points,) each point's unit as the file states it (POINT:UNITS for markers,
        the group's ``*_UNITS`` for model outputs and modeled markers).
    point_groups: (n_points,) "" for a marker, else its POINT group (``ANGLES``, ...).
    points: (3, n_points, n_frames) float64 in point_units, NaN where the point is invalid.
    analog_labels, analog_units: (n_channels,) of the first ANALOG:USED channels.
    analogs: (n_channels, n_samples) float64 after the file's scale, offset and gen_scale.
    first_frame: first frame number from 0 (the header counts from 1).
    event_times_s, event_texts: (n_events,) EVENT:TIMES in s and "context label".
    groups: the parameter groups of the file, in file order.
    notes: what was found and handled (labels past ANALOG:USED, a computed rate).
    """

    path: Path
    point_rate_hz: float
    analog_rate_hz: float
    first_frame: int
    point_labels: tuple[str, ...]
    point_units: tuple[str, ...]
    point_groups: tuple[str, ...]
    points: np.ndarray
    analog_labels: tuple[str, ...]
    analog_units: tuple[str, ...]
    analogs: np.ndarray
    ignored_analog_labels: tuple[str, ...]
    event_times_s: np.ndarray
    event_texts: tuple[str, ...]
    groups: tuple[str, ...]
    notes: tuple[str, ...]

    @property
    def n_frames(self) -> int:
        return int(self.points.shape[2])

    @property
    def start_s(self) -> float:
        """Time (s) of the first frame: first frame / point rate."""
        return self.first_frame / self.point_rate_hz if self.point_rate_hz > 0 else 0.0


def text(value) -> str:
    """A label or unit as text: bytes ezc3d could not decode as UTF-8 are read as Latin-1."""
    s = str(value)
    try:
        s.encode("utf-8")
    except UnicodeEncodeError:
        s = s.encode("utf-8", "surrogateescape").decode("latin-1")
    return s.strip()


def _param(group: Mapping, key: str, default=None):
    return group[key]["value"] if key in group else default


def _scalar(group: Mapping, key: str, default: float = 0.0) -> float:
    value = np.asarray(_param(group, key, [default])).reshape(-1)
    return float(value[0]) if value.size else default


def _strings(group: Mapping, key: str) -> list[str]:
    """A string list parameter and its continuations (``LABELS``, ``LABELS2``, ``LABELS3``...)."""
    out, k = [text(x) for x in _param(group, key, [])], 2
    while f"{key}{k}" in group:
        out += [text(x) for x in _param(group, f"{key}{k}", [])]
        k += 1
    return out


@dataclass(frozen=True)
class RawHeader:
    """The header words ezc3d rewrites to what it read, and where each parameter is stored."""

    first_frame: int  # as stored, from 1
    last_frame: int
    analog_words_per_frame: int  # ANALOG:USED x analog samples per frame
    data_start_block: int
    processor: int  # 84 Intel, 85 DEC, 86 MIPS
    analog_used: int  # ANALOG:USED as stored (ezc3d sets it to 0 when ANALOG:RATE is 0)
    #: "GROUP:NAME" of every parameter the file stores -> (byte offset of its data, type, count)
    parameters: Mapping[str, tuple[int, int, int]]


def raw_header(path: Path) -> RawHeader:
    """The header words and the parameter names of a C3D file (SourceError if not C3D)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(512)
            if len(head) < 512 or head[1] != 0x50 or head[0] < 2:
                raise source_error(path, "not a C3D file (no C3D header key)")
            start = (head[0] - 1) * 512
            fh.seek(start)
            first = fh.read(4)
            if len(first) < 4 or first[3] not in PROCESSORS:
                raise source_error(path, "not a C3D file (no parameter section)")
            body = first + fh.read(max(first[2], 1) * 512 - 4)
    except OSError as exc:
        raise source_error(path, f"cannot read ({exc.strerror or exc})") from None
    end = PROCESSORS[first[3]]
    words = struct.unpack(f"{end}6H", head[2:14])
    (data_start,) = struct.unpack(f"{end}H", head[16:18])
    found = _parameters(body, end)
    params = {k: (start + at, kind, n) for k, (at, kind, n) in found.items()}
    at, kind, _ = found.get("ANALOG:USED", (0, 0, 0))
    used = struct.unpack_from(f"{end}H", body, at)[0] if kind == 2 and at + 2 <= len(body) else 0
    return RawHeader(words[2], words[3], words[1], data_start, first[3], used, params)


def _parameters(body: bytes, end: str) -> dict[str, tuple[int, int, int]]:
    """``GROUP:NAME`` -> (offset of the data in ``body``, type, element count) of a parameter
    section (type -1 char, 1 byte, 2 int16, 4 float)."""
    groups: dict[int, str] = {}
    params: list[tuple[int, str, int, int, int]] = []
    i = 4
    while i + 2 <= len(body):
        n, gid = struct.unpack_from("bb", body, i)
        if n == 0:
            break
        n = abs(n)
        name = body[i + 2 : i + 2 + n].decode("latin-1").strip().upper()
        if i + 6 + n > len(body):
            break
        (offset,) = struct.unpack_from(f"{end}h", body, i + 2 + n)
        if gid < 0:
            groups[-gid] = name
        else:
            kind, ndims = struct.unpack_from("bB", body, i + 4 + n)
            dims = body[i + 6 + n : i + 6 + n + ndims]
            count = int(np.prod(list(dims))) if ndims else 1
            params.append((gid, name, i + 6 + n + ndims, kind, count))
        if offset <= 0:
            break
        i += 2 + n + offset
    return {f"{groups.get(g, '?')}:{p}": (at, kind, count) for g, p, at, kind, count in params}


def _float_bytes(value: float, processor: int) -> bytes:
    """``value`` as a C3D float of the file's processor (DEC: x 4, 16-bit halves swapped)."""
    if processor == 86:
        return struct.pack(">f", value)
    if processor == 85:
        b = struct.pack("<f", value * 4.0)
        return b[2:4] + b[0:2]
    return struct.pack("<f", value)


# ezc3d 1.7 dies with SIGSEGV on some malformed files (e.g. an empty ANALOG:SCALE, as the `c3d`
# package writes by default), which no except clause can catch: a child process reads the file
# first, so such a file is one error line instead of a crashed import.
_PROBE = "import sys, ezc3d; ezc3d.c3d(sys.argv[1])"
PROBE_TIMEOUT_S = 120.0


def _probe(path: Path, shown: Path) -> None:
    """SourceError (naming ``shown``) when reading ``path`` with ezc3d kills the process."""
    try:
        done = subprocess.run(
            [sys.executable, "-c", _PROBE, str(path)],
            capture_output=True,
            timeout=PROBE_TIMEOUT_S,
        )
    except subprocess.TimeoutExpired:
        raise source_error(
            shown, f"ezc3d did not read the file within {PROBE_TIMEOUT_S:g} s"
        ) from None
    if done.returncode < 0:
        raise source_error(
            shown,
            f"not a readable C3D file (ezc3d crashed reading it, signal {-done.returncode}; "
            "check the ANALOG:SCALE and ANALOG:OFFSET parameters)",
        )


def _open(path: Path, shown: Path | None = None):
    ezc3d = import_driver("ezc3d", "c3d", "c3d", "ezc3d (C3D reader)")
    _probe(path, shown or path)
    try:
        return ezc3d.c3d(str(path))
    except Exception as exc:  # ezc3d raises RuntimeError / IOError from C++
        raise source_error(shown or path, f"not a readable C3D file ({exc})") from None


def _open_with_rate(path: Path, raw: RawHeader, rate_hz: float):
    """ezc3d's reading of a temporary copy of ``path`` whose ANALOG:RATE is ``rate_hz``.

    ezc3d lays the analog samples out by ANALOG:RATE / POINT:RATE: with a rate of 0 it reads no
    analog sample and takes the analog words for the next frames' points. The source file is
    only read; the copy is deleted after reading."""
    at, kind, count = raw.parameters["ANALOG:RATE"]
    if kind != 4 or count < 1:
        raise source_error(path, "ANALOG:RATE is not a float parameter", "ANALOG")
    buf = bytearray(path.read_bytes())
    buf[at : at + 4] = _float_bytes(rate_hz, raw.processor)
    with tempfile.TemporaryDirectory(prefix="exocompat-c3d-") as tmp:
        copy = Path(tmp) / path.name
        copy.write_bytes(bytes(buf))
        return _open(copy, shown=path)


def _check_length(path: Path, raw: RawHeader, n_read: int, point_float: bool, n_points: int):
    """Refuse a file that holds fewer frames than its header announces (a cut file)."""
    announced = raw.last_frame - raw.first_frame + 1
    word = 4 if point_float else 2
    need = (raw.data_start_block - 1) * 512 + max(announced, 0) * (
        4 * n_points + raw.analog_words_per_frame
    ) * word
    size = path.stat().st_size
    if n_read < announced or size < need:
        raise source_error(
            path,
            f"truncated: the header announces {announced} frames ({need} bytes), "
            f"the file holds {size} bytes ({n_read} whole frames)",
        )


def _analog_rate(path: Path, an: Mapping, raw: RawHeader, point_rate: float, per_frame: float):
    """(rate Hz, notes): ANALOG:RATE, or the header's point rate x samples per frame."""
    header_rate = point_rate * per_frame
    stored = "ANALOG:RATE" in raw.parameters
    rate = _scalar(an, "RATE") if stored else 0.0
    if stored and rate > 0:
        if header_rate > 0 and abs(rate - header_rate) > 1e-6 * header_rate:
            raise source_error(
                path,
                f"ANALOG:RATE = {rate:g} Hz disagrees with the header ({point_rate:g} Hz x "
                f"{per_frame:g} analog samples per frame = {header_rate:g} Hz)",
                "ANALOG",
            )
        return rate, []
    if header_rate <= 0:
        raise source_error(
            path, "no ANALOG:RATE and no point rate in the header to compute it from", "ANALOG"
        )
    why = f"ANALOG:RATE = {rate:g}" if stored else "no ANALOG:RATE"
    note = (
        f"{why}: analog rate computed from the header, {point_rate:g} Hz x "
        f"{per_frame:g} analog sample(s) per frame = {header_rate:g} Hz"
    )
    return header_rate, [note]


def _point_kinds(pt: Mapping, labels: list[str]) -> tuple[list[str], list[str]]:
    """(group, unit) per point label: "" and POINT:UNITS for markers, else its POINT group."""
    unit = (_strings(pt, "UNITS") or ["mm"])[0] or "mm"
    outputs = dict(MODEL_OUTPUTS)
    types = _strings(pt, "TYPE_GROUPS")  # pairs: plural group, singular (Vicon)
    for plural, singular in zip(types[::2], types[1::2], strict=False):
        if plural.upper() not in POSITION_GROUPS:
            outputs.setdefault(plural.upper(), f"{singular.upper()}_UNITS")
    where: dict[str, tuple[str, str]] = {}
    for group, unit_key in {**outputs, **POSITION_GROUPS}.items():
        group_unit = (_strings(pt, unit_key) or [""])[0]
        if group in POSITION_GROUPS:
            group_unit = group_unit or unit
        for lab in _strings(pt, group):
            where.setdefault(lab, (group if group in outputs else "", group_unit))
    kinds = [where.get(lab, ("", unit)) for lab in labels]
    return [g for g, _ in kinds], [u for _, u in kinds]


def _events(params: Mapping) -> tuple[np.ndarray, tuple[str, ...]]:
    """EVENT:TIMES (minutes, seconds) as s and "context label" texts, in time order."""
    ev = params.get("EVENT", {})
    times = np.asarray(_param(ev, "TIMES", []), dtype=np.float64)
    if times.size == 0:
        return np.zeros(0), ()
    times = times.reshape(2, -1)
    seconds = times[0] * 60.0 + times[1]
    labels, contexts = _strings(ev, "LABELS"), _strings(ev, "CONTEXTS")
    texts = [
        " ".join(x for x in (contexts[i] if i < len(contexts) else "", labels[i] if i < len(labels) else "") if x)
        for i in range(len(seconds))
    ]  # fmt: skip
    order = np.argsort(seconds, kind="stable")
    return seconds[order], tuple(texts[i] for i in order)


def load_c3d(path: Path) -> C3DContent:
    """The checked content of the C3D file at ``path``; SourceError naming file and reason."""
    raw = raw_header(path)
    c = _open(path)
    pt, an = c["parameters"]["POINT"], c["parameters"]["ANALOG"]
    point_rate = _scalar(pt, "RATE") or float(c["header"]["points"]["frame_rate"])
    stored_used = "ANALOG:USED" in raw.parameters
    n_used = raw.analog_used if stored_used else int(_scalar(an, "USED", 0.0))
    per_frame = raw.analog_words_per_frame / n_used if n_used else 0.0
    rate, notes = _analog_rate(path, an, raw, point_rate, per_frame) if n_used else (0.0, [])
    if notes and "ANALOG:RATE" in raw.parameters:  # stored, not positive: ezc3d misreads
        c = _open_with_rate(path, raw, rate)
        pt, an = c["parameters"]["POINT"], c["parameters"]["ANALOG"]
    params = c["parameters"]
    points = np.asarray(c["data"]["points"], dtype=np.float64)[:3]  # (3, points, frames)
    analogs = np.asarray(c["data"]["analogs"], dtype=np.float64)
    analogs = analogs[0] if analogs.ndim == 3 and analogs.shape[0] else np.zeros((0, 0))
    n_points = points.shape[1]
    _check_length(path, raw, points.shape[2], _scalar(pt, "SCALE", -1.0) < 0, n_points)
    want = (n_used, round(points.shape[2] * per_frame))
    if n_used and analogs.shape != want:
        raise source_error(
            path,
            f"ezc3d read {analogs.shape[0]} x {analogs.shape[1]} analog samples where the "
            f"header's layout holds {want[0]} x {want[1]} (check ANALOG:RATE and ANALOG:USED)",
            "ANALOG",
        )
    labels = _strings(pt, "LABELS")
    if len(labels) > n_points:
        notes.append(
            f"POINT:LABELS has {len(labels)} labels, POINT:USED = {n_points}: "
            f"labels past {n_points} name no data and are ignored"
        )
    point_labels = [
        (labels[j] if j < len(labels) else "") or f"point{j + 1}" for j in range(n_points)
    ]
    groups, point_units = _point_kinds(pt, point_labels)
    names = _strings(an, "LABELS")
    n_channels = analogs.shape[0]
    ignored = tuple(names[n_channels:])
    if ignored:
        notes.append(
            f"ANALOG:LABELS has {len(names)} labels, ANALOG:USED = {n_channels}: "
            f"{len(ignored)} labels past it name no data and are ignored"
        )
    names = [(names[i] if i < len(names) else "") or f"analog{i + 1}" for i in range(n_channels)]
    units = _strings(an, "UNITS")
    units = [units[i] if i < len(units) else "" for i in range(n_channels)]
    event_times, event_texts = _events(params)
    return C3DContent(
        path=path,
        point_rate_hz=point_rate,
        analog_rate_hz=rate,
        first_frame=int(c["header"]["points"]["first_frame"]),
        point_labels=tuple(point_labels),
        point_units=tuple(point_units),
        point_groups=tuple(groups),
        points=points,
        analog_labels=tuple(names),
        analog_units=tuple(units),
        analogs=analogs,
        ignored_analog_labels=ignored,
        event_times_s=event_times,
        event_texts=event_texts,
        groups=tuple(g for g in params if g and g != "__METADATA__"),
        notes=tuple(notes),
    )


def as_float32(path: Path, stream: str, values: np.ndarray) -> np.ndarray:
    """``values`` as float32; SourceError when a finite value does not fit (a huge scale)."""
    finite = values[np.isfinite(values)]
    if finite.size and float(np.max(np.abs(finite))) > FLOAT32_MAX:
        raise source_error(
            path,
            f"values up to {float(np.max(np.abs(finite))):.3g} do not fit float32 "
            "(check ANALOG:SCALE, ANALOG:GEN_SCALE and POINT:SCALE)",
            stream,
        )
    if np.isinf(values).any():
        raise source_error(path, "infinite values (check the scale parameters)", stream)
    return values.astype(np.float32)
