"""LabRecorder XDF files (pyxdf, optional extra ``xdf``).

pyxdf reads the file with LabRecorder's clock offsets applied (``synchronize_clocks``), clock
resets handled (``handle_clock_resets``) and, as the live LSL inlet does, de-jittered time stamps;
every stream's times are then on the recording host's LSL clock. Streams are routed by LSL type
and channel labels with ``pipeline.acquisition.lsl.route``, the live LSL device's own routing, so
a live recording and an import of the same session agree. String-marker streams become
``marker`` topics, one per channel (``/markers/<stream name>`` for a one-channel stream,
``/markers/<stream name>-<channel label>`` for each channel of a wider one); empty streams are
reported, not fatal.

Each channel's ``<unit>`` is read. An EMG stream's units must be V, mV or µV (scaled to V); counts,
another unit or none is refused unless the map gives ``[xdf.streams."<name>"] scale`` (the factor
to V). Other streams keep the units the file states. double64, int32 and int64 channels are
stored as float64 (float32 would round them); float32, int16 and int8 as float32. Time stamps
must be finite (a NaN stamp is refused, naming the stream).

Per LSL stream the device gets ``lsl_streams[<name>]``: its channel format, the nominal rate, the
rate pyxdf's de-jittering fits (``dejittered_rate_hz``, None with ``dejitter = false``) and the
rate measured from the time stamps as recorded, (n − 1) / (last − first) (``measured_rate_hz``).

Each device gets ``clock_offset_residual_s``: the RMS residual (s) of a straight line through
each clock segment's offset measurements (the measurements pyxdf's synchronisation fits), the
figure the ``common-clock`` sync method turns into its quality.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from pipeline.acquisition.device import import_driver
from pipeline.acquisition.lsl import route
from pipeline.core.units import not_volts, volt_factors
from pipeline.importers.common import Part, Topic, setting, source_error
from pipeline.importers.listing import SourceChannel, SourceStream


def _first(info: dict, key: str, default: str = "") -> str:
    value = info.get(key) or [default]
    return str(value[0] if value[0] is not None else default)


#: XDF channel formats float32 cannot hold exactly: stored as float64.
FLOAT64_FORMATS = ("double64", "int32", "int64")


def _desc_channels(info: dict) -> list:
    try:
        return list(info["desc"][0]["channels"][0]["channel"])
    except (KeyError, IndexError, TypeError):
        return []


def _channel_field(chan, key: str) -> str:
    try:
        value = chan[key][0]
    except (KeyError, IndexError, TypeError):
        return ""
    return str(value).strip() if value is not None else ""


def _labels(info: dict, n: int) -> list[str]:
    """Channel labels from the stream description (empty unless every channel has one)."""
    out = [_channel_field(c, "label") for c in _desc_channels(info)]
    return out if len(out) == n and all(out) else []


def channel_units(info: dict, n: int) -> list[str]:
    """(n,) the ``<unit>`` of each channel as the file states it ("" where it states none)."""
    out = [_channel_field(c, "unit") for c in _desc_channels(info)]
    return out if len(out) == n else [""] * n


def emg_scale(units: list[str], over: dict, what: str, path: Path) -> np.ndarray:
    """(n,) factor to V of each channel of an EMG stream; SourceError for a non-voltage unit.

    over: the map's ``[xdf.streams."<name>"]`` table; its ``scale`` (a number, to V) wins.
    """
    if "scale" in over:
        scale = over["scale"]
        if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not scale > 0:
            raise source_error(path, f"{what}: map scale must be a positive number, got {scale!r}")
        return np.full(len(units), float(scale))
    bad = not_volts(units)
    if bad:
        raise source_error(
            path,
            f"{what}: routed as EMG but a channel's unit is {units[bad[0]] or 'not given'!r} "
            '(not V, mV or µV); give [xdf.streams."<name>"] scale = <factor to V> in a map',
        )
    return volt_factors(units)


def measured_rate_hz(stamps: np.ndarray) -> float | None:
    """(n − 1) / (last − first) of time stamps (s) as recorded; None for fewer than 2 or a
    non-increasing span."""
    if len(stamps) < 2 or not stamps[-1] > stamps[0]:
        return None
    return float((len(stamps) - 1) / (stamps[-1] - stamps[0]))


def offset_residual_s(clock_times, clock_values, reset_jump_s: float) -> float:
    """RMS residual (s) of a line fitted to each clock segment's offset measurements.

    clock_times, clock_values: (k,) times (s) and offsets (s) LabRecorder measured. A segment
    ends where the clock time goes backwards or the offset jumps by more than ``reset_jump_s``
    (a clock reset). 0 with fewer than three measurements in every segment.
    """
    t = np.asarray(clock_times, dtype=np.float64)
    v = np.asarray(clock_values, dtype=np.float64)
    if len(t) < 3:
        return 0.0
    cut = np.flatnonzero((np.diff(t) < 0) | (np.abs(np.diff(v)) > reset_jump_s)) + 1
    resid = []
    for ts, vs in zip(np.split(t, cut), np.split(v, cut), strict=True):
        if len(ts) >= 3:
            fit = np.polyval(np.polyfit(ts - ts[0], vs, 1), ts - ts[0])
            resid.append(vs - fit)
    return float(np.sqrt(np.mean(np.concatenate(resid) ** 2))) if resid else 0.0


class _Collect(logging.Handler):
    def __init__(self):
        super().__init__(logging.WARNING)
        self.records: list[logging.LogRecord] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.records.append(record)


@contextmanager
def _pyxdf_log():
    """pyxdf's warnings and errors, collected instead of printed (an error fails the import)."""
    logger = logging.getLogger("pyxdf")
    handler, propagate = _Collect(), logger.propagate
    logger.addHandler(handler)
    logger.propagate = False
    try:
        yield handler.records
    finally:
        logger.removeHandler(handler)
        logger.propagate = propagate


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "-" for c in name) or "stream"


def _load(pyxdf, path: Path, dejitter: bool) -> list[dict]:
    """pyxdf's streams of ``path`` (clocks synchronised, resets handled); SourceError if broken."""
    with _pyxdf_log() as log:
        try:
            streams, _ = pyxdf.load_xdf(
                str(path),
                synchronize_clocks=True,
                handle_clock_resets=True,
                dejitter_timestamps=dejitter,
            )
        except Exception as exc:  # pyxdf raises struct.error, EOFError, OSError, XML errors
            reason = f"not a readable XDF file ({type(exc).__name__}: {exc})"
            raise source_error(path, reason) from None
    # pyxdf skips a damaged stretch and goes on: for an import that is a truncated file.
    errors = [r.getMessage() for r in log if r.levelno >= logging.ERROR]
    if errors:
        raise source_error(path, f"truncated or corrupt XDF file ({errors[0]})")
    return streams


def _stream_id(s: dict):
    return s["info"].get("stream_id", id(s))


def _marker_topics(name: str, n: int, info: dict) -> list[str]:
    """One marker topic per channel: /markers/<name>, or /markers/<name>-<label> when n > 1."""
    if n <= 1:
        return [f"/markers/{_safe(name)}"]
    labels = _labels(info, n) or [f"ch{j + 1}" for j in range(n)]
    return [f"/markers/{_safe(name)}-{_safe(label)}" for label in labels]


def read_xdf(path: Path, cfg: dict, muscles=()) -> Part:
    """The streams of one XDF file as a Part (see the module docstring); cfg: the xdf map."""
    pyxdf = import_driver("pyxdf", "xdf", "xdf", "pyxdf (XDF reader)")
    dejitter = setting(cfg, "dejitter", bool)
    reset_jump_s = float(setting(cfg, "clock_reset_jump_s", (int, float)))
    overrides = cfg.get("streams", {})
    raw = _load(pyxdf, path, False)  # the time stamps as recorded: the measured rate
    streams = _load(pyxdf, path, True) if dejitter else raw
    raw_stamps = {_stream_id(s): np.asarray(s["time_stamps"], dtype=np.float64) for s in raw}
    part = Part(path, "xdf")
    for s in streams:
        info = s["info"]
        name, stype = _first(info, "name"), _first(info, "type")
        n = int(_first(info, "channel_count", "0"))
        fmt = _first(info, "channel_format")
        rate = float(_first(info, "nominal_srate", "0"))
        over = overrides.get(name, {})
        stamps = np.asarray(s["time_stamps"], dtype=np.float64)
        what = f"stream {name!r} (type {stype or '-'}, {n} {fmt} channels)"
        if over.get("skip", False):
            part.unmapped.append(f"{what}: skipped by the map file")
            continue
        if len(stamps) == 0:
            part.notes.append(f"{what}: empty stream, nothing imported")
            continue
        bad = int(np.count_nonzero(~np.isfinite(raw_stamps.get(_stream_id(s), stamps))))
        bad = bad or int(np.count_nonzero(~np.isfinite(stamps)))
        if bad:
            raise source_error(
                path, f"{bad} of {len(stamps)} time stamps are not finite (NaN or inf)", name
            )
        residual = offset_residual_s(s["clock_times"], s["clock_values"], reset_jump_s)
        extra = {
            "clock": "LSL local_clock of the recording host (LabRecorder clock offsets applied)",
            "clock_offset_residual_s": residual,
            "lsl_stream": name,
            "hostname": _first(info, "hostname"),
        }
        if fmt == "string":
            dev = f"lsl-{_safe(name)}"
            for j, topic in enumerate(_marker_topics(name, n, info)):
                texts = np.array([str(x[j]) for x in s["time_series"]], dtype=object)[:, None]
                part.topics.append(
                    Topic(dev, topic, "marker", ("text",), ("",), None, stamps, texts)
                )
            part.devices[dev] = {"model": f"LSL {stype or 'stream'} '{name}'", **extra}
            part.devices[dev]["serial"] = _first(info, "source_id") or _first(info, "uid")
            continue
        device, (topic, kind, chans, units) = route(
            over.get("type", stype), name, n, _labels(info, n), muscles
        )
        stated = channel_units(info, n)
        values = np.asarray(s["time_series"], dtype=np.float64).reshape(len(stamps), n)
        if kind == "emg" and topic == "/emg/raw":
            values = values * emg_scale(stated, over, what, path)[None, :]
        elif topic.startswith("/lsl/"):
            units = tuple(stated)  # no exocompat meaning: keep what the file says
        elif any(u and u != want for u, want in zip(stated, units, strict=True)):
            got = ", ".join(u or "-" for u in stated)
            raise source_error(
                path, f"{what}: routed to {topic} in {', '.join(units)} but states {got}"
            )
        if kind == "trigger":
            rate_hz = None
        elif rate > 0:
            rate_hz = rate
        else:
            part.unmapped.append(f"{what}: irregular-rate numeric stream routed nowhere")
            continue
        if topic.startswith("/lsl/"):
            part.unmapped.append(f"{what}: no exocompat topic for its type; kept as {topic}")
        valid = np.all(np.isfinite(values), axis=1)  # XDF has no missing flag: NaN marks one
        sample = "float64" if kind == "emg" and fmt in FLOAT64_FORMATS else "float32"
        part.topics.append(
            Topic(device, topic, kind, chans, units, rate_hz, stamps, values, valid, sample)
        )
        rates = {
            "topic": topic,
            "channel_format": fmt,
            "nominal_rate_hz": rate,
            "dejittered_rate_hz": float(info["effective_srate"]) if dejitter else None,
            "measured_rate_hz": measured_rate_hz(raw_stamps.get(_stream_id(s), stamps)),
        }
        dev = part.devices.setdefault(device, {"model": f"LSL {stype or 'stream'}", **extra})
        dev["serial"] = _first(info, "source_id") or _first(info, "uid")
        dev["nominal_rate_hz"] = rate
        dev["dejittered_rate_hz"] = rates["dejittered_rate_hz"]
        dev["measured_rate_hz"] = rates["measured_rate_hz"]
        dev.setdefault("lsl_streams", {})[name] = rates
        dev["clock_offset_residual_s"] = max(dev["clock_offset_residual_s"], residual)
    return part


def describe(path: Path) -> list[SourceStream]:
    """One SourceStream per XDF stream: its LSL name, type (``markers`` for a string stream),
    channel labels and ``<unit>``, nominal rate (None when irregular) and sample count, with
    its channel format and measured rate as notes. Time stamps as recorded (no de-jittering)."""
    pyxdf = import_driver("pyxdf", "xdf", "xdf", "pyxdf (XDF reader)")
    out = []
    for s in _load(pyxdf, path, False):
        info = s["info"]
        n = int(_first(info, "channel_count", "0"))
        fmt = _first(info, "channel_format")
        labels = _labels(info, n) or [f"ch{j + 1}" for j in range(n)]
        chans = tuple(
            SourceChannel(lab, u) for lab, u in zip(labels, channel_units(info, n), strict=True)
        )
        stamps = np.asarray(s["time_stamps"], dtype=np.float64)
        rate = float(_first(info, "nominal_srate", "0"))
        notes = [f"channel format {fmt}"]
        measured = measured_rate_hz(stamps)
        if measured is not None and fmt != "string":
            notes.append(f"measured rate {measured:.6g} Hz")
        if len(stamps) == 0:
            notes.append("empty stream")
        kind = "markers" if fmt == "string" else _first(info, "type") or "-"
        out.append(
            SourceStream(_first(info, "name"), kind, chans, rate or None, len(stamps), tuple(notes))
        )
    return out
