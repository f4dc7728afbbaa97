"""LabRecorder XDF files (pyxdf, optional extra ``xdf``).

pyxdf reads the file with LabRecorder's clock offsets applied (``synchronize_clocks``), clock
resets handled (``handle_clock_resets``) and, as the live LSL inlet does, de-jittered time stamps;
every stream's times are then on the recording host's LSL clock. Streams are routed by LSL type
and channel labels with ``pipeline.acquisition.lsl.route``, the live LSL device's own routing, so
a live recording and an import of the same session agree. String-marker streams become
``marker`` topics (``/markers/<stream name>``); empty streams are reported, not fatal.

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
from pipeline.importers.common import Part, Topic, setting, source_error


def _first(info: dict, key: str, default: str = "") -> str:
    value = info.get(key) or [default]
    return str(value[0] if value[0] is not None else default)


def _labels(info: dict, n: int) -> list[str]:
    """Channel labels from the stream description (empty unless every channel has one)."""
    try:
        chans = info["desc"][0]["channels"][0]["channel"]
        out = [str(c["label"][0]) for c in chans]
    except (KeyError, IndexError, TypeError):
        return []
    return out if len(out) == n and all(out) else []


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


def read_xdf(path: Path, cfg: dict, muscles=()) -> Part:
    """The streams of one XDF file as a Part (see the module docstring); cfg: the xdf map."""
    pyxdf = import_driver("pyxdf", "xdf", "xdf", "pyxdf (XDF reader)")
    dejitter = setting(cfg, "dejitter", bool)
    reset_jump_s = float(setting(cfg, "clock_reset_jump_s", (int, float)))
    overrides = cfg.get("streams", {})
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
        residual = offset_residual_s(s["clock_times"], s["clock_values"], reset_jump_s)
        extra = {
            "clock": "LSL local_clock of the recording host (LabRecorder clock offsets applied)",
            "clock_offset_residual_s": residual,
            "lsl_stream": name,
            "hostname": _first(info, "hostname"),
        }
        if fmt == "string":
            texts = np.array([str(x[0]) for x in s["time_series"]], dtype=object)[:, None]
            topic = f"/markers/{_safe(name)}"
            dev = f"lsl-{_safe(name)}"
            part.topics.append(Topic(dev, topic, "marker", ("text",), ("",), None, stamps, texts))
            part.devices[dev] = {"model": f"LSL {stype or 'stream'} '{name}'", **extra}
            part.devices[dev]["serial"] = _first(info, "source_id") or _first(info, "uid")
            continue
        device, (topic, kind, chans, units) = route(
            over.get("type", stype), name, n, _labels(info, n), muscles
        )
        values = np.asarray(s["time_series"], dtype=np.float64).reshape(len(stamps), n)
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
        part.topics.append(Topic(device, topic, kind, chans, units, rate_hz, stamps, values, valid))
        dev = part.devices.setdefault(device, {"model": f"LSL {stype or 'stream'}", **extra})
        dev["serial"] = _first(info, "source_id") or _first(info, "uid")
        dev["nominal_rate_hz"] = rate
        dev["clock_offset_residual_s"] = max(dev["clock_offset_residual_s"], residual)
    return part
