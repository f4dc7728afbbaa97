"""Write one trial as an MCAP file: chunked, zstd-compressed, protobuf blocks with sequence numbers.

The file is written in place (no temporary file): a recorder that dies leaves every chunk it
flushed readable, and ``pipeline.recording.reader`` recovers them. Nothing here reads a clock:
log times come from the caller (host receive times, or device times), so the same inputs always
give the same bytes.

Typical use (the synthetic generator, a replay, or a lab's own acquisition loop)::

    with RecordingWriter(path, trial=trial, devices=devices) as w:
        w.add_stream("/emg/raw", kind="emg", channels=("TD", "MD"), units=("V", "V"),
                     nominal_rate_hz=1000.0)
        w.write_stream("/emg/raw", time_s, samples)      # or write_block(...) in a loop
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from pipeline.recording import wire
from pipeline.recording.schema import (
    F_EVENT_LEVEL,
    F_EVENT_TEXT,
    F_EVENT_TIME,
    F_MISSING,
    F_NAMES,
    F_PERIOD,
    F_SEQUENCE,
    F_T0,
    F_TIME,
    F_VALUES,
    F_VALUES64,
    FIRST_COLUMN,
    FORMAT,
    KIND_SPECS,
    SAMPLE_FORMATS,
    file_descriptor_set,
)

#: Required keys of the ``trial`` metadata record (values are strings; condition may be "").
TRIAL_KEYS = ("subject", "condition", "task", "run", "protocol", "protocol_version")


def trial_metadata(trial, run: int | str, protocol, **extra: str) -> dict[str, str]:
    """The ``trial`` metadata record of a recording: TRIAL_KEYS from ``trial`` (its
    ``subject``, ``condition``, ``task``), ``run`` and ``protocol`` (its ``name``, ``version``),
    then the ``extra`` string keys (e.g. ``imported="true"``, the recorder's tags)."""
    return {
        "subject": trial.subject,
        "condition": trial.condition,
        "task": trial.task,
        "run": str(run),
        "protocol": protocol.name,
        "protocol_version": protocol.version,
        **extra,
    }


#: Required keys of each device description in the ``devices`` metadata record.
DEVICE_KEYS = ("model", "serial", "nominal_rate_hz", "channels", "units")

#: Default block length (s). Measured with bench/recording.py on a 60 s trial: 20 / 50 / 100 /
#: 200 ms blocks read in about 29 / 20 / 14 / 13 ms and write in 280 / 140 / 72 / 40 ms. 100 ms
#: is where the per-message cost stops mattering, while a live viewer still updates at 10 Hz.
DEFAULT_BLOCK_S = 0.1
#: Default uncompressed chunk size (bytes): about 25 s of a full trial (robot, 3 sensors,
#: 5 EMG channels) per chunk; a recorder calls flush() more often to bound what a crash loses.
DEFAULT_CHUNK_SIZE = 1024 * 1024


@dataclass
class _StreamState:
    topic: str
    kind: str
    layout: str
    channel_id: int
    channels: tuple[str, ...]
    units: tuple[str, ...]
    nominal_rate_hz: float | None
    period_s: float
    block_samples: int
    names_field: bytes
    next_sequence: int = 0


class RecordingWriter:
    """Context manager writing one MCAP recording.

    path: the final file name; it must not exist unless ``overwrite`` is True (raw recordings
        are never modified, so replacing one has to be asked for).
    trial: the ``trial`` metadata (TRIAL_KEYS, all strings; extra string keys are kept).
    devices: device name -> description with at least DEVICE_KEYS; stored as JSON strings.
    chunk_size: uncompressed bytes per MCAP chunk before it is compressed and written.
    block_s: block length (s) used by ``write_stream``/``write_streams`` to cut arrays.

    Leaving the ``with`` block normally finishes the file (summary, footer). Leaving it through an
    exception flushes what was written and closes the file *without* a footer, so the reader
    reports it as recovered: an interrupted recording never looks complete.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        trial: Mapping[str, str],
        devices: Mapping[str, Mapping],
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        block_s: float = DEFAULT_BLOCK_S,
        overwrite: bool = False,
    ):
        self.path = Path(path)
        if not block_s > 0:
            raise ValueError(f"block_s must be > 0 s, got {block_s!r}")
        if chunk_size < 1:
            raise ValueError(f"chunk_size must be >= 1 byte, got {chunk_size!r}")
        trial_record = _trial_record(trial)
        devices_record = _devices_record(devices)
        self.block_s = float(block_s)
        self._streams: dict[str, _StreamState] = {}
        self._schema_ids: dict[str, int] = {}
        self._closed = False
        self._file = open(self.path, "wb" if overwrite else "xb")  # noqa: SIM115 (closed in close)
        self._mcap = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library=FORMAT)
        # Metadata goes first so that even a file cut short after its first chunk is usable.
        self._mcap.add_metadata("trial", trial_record)
        self._mcap.add_metadata("devices", devices_record)
        self._file.flush()

    # -- context manager ---------------------------------------------------------------------

    def __enter__(self) -> RecordingWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    # -- streams -----------------------------------------------------------------------------

    def add_stream(
        self,
        topic: str,
        *,
        kind: str,
        channels: Iterable[str] | None = None,
        units: Iterable[str] | None = None,
        nominal_rate_hz: float | None = None,
        sample_format: str = "float32",
    ) -> None:
        """Register a topic.

        kind: "joints", "trigger", "pose", "emg", "digital" or "marker".
        channels: column names. Fixed for joints (schema.JOINT_CHANNELS), pose
            (schema.POSE_CHANNELS), trigger ("level",) and marker ("text",); None takes those. Required for
            emg and digital (e.g. muscle names).
        units: one unit string per channel; None takes the kind's defaults where it has them.
        nominal_rate_hz: the device's nominal rate (Hz); required except for events (trigger,
            marker).
        sample_format: "float32" (the EMG default) or "float64" (EMG only: an imported source
            whose values float32 would round, e.g. XDF double64 or int32). float64 is recorded
            as the channel metadata ``sample_format`` and written to ``samples_f64``.
        """
        self._check_open()
        if topic in self._streams:
            raise ValueError(f"{self.path}: stream {topic!r} was already added")
        if not topic.startswith("/"):
            raise ValueError(f"{self.path}: topic {topic!r} must start with '/'")
        spec = KIND_SPECS.get(kind)
        if spec is None:
            raise ValueError(f"{topic}: unknown kind {kind!r} (one of {', '.join(KIND_SPECS)})")
        chans = tuple(channels) if channels is not None else spec.channels
        if chans is None or not chans:
            raise ValueError(f"{topic}: kind {kind!r} needs its channel names")
        if spec.channels is not None and chans != spec.channels:
            raise ValueError(
                f"{topic}: kind {kind!r} has the fixed channels {spec.channels}, got {chans}"
            )
        unit_t = tuple(units) if units is not None else spec.units
        if unit_t is None:
            raise ValueError(f"{topic}: kind {kind!r} needs one unit per channel")
        if len(unit_t) != len(chans):
            raise ValueError(f"{topic}: {len(chans)} channels but {len(unit_t)} units")
        if sample_format not in SAMPLE_FORMATS or (sample_format == "float64" and kind != "emg"):
            raise ValueError(f"{topic}: sample_format {sample_format!r} (float64 is for emg only)")
        layout = "float64" if sample_format == "float64" else spec.layout
        if spec.layout in ("event", "text"):
            rate = None
            block_samples = 1
        else:
            if nominal_rate_hz is None or not float(nominal_rate_hz) > 0:
                raise ValueError(f"{topic}: nominal_rate_hz must be > 0, got {nominal_rate_hz!r}")
            rate = float(nominal_rate_hz)
            block_samples = max(1, round(self.block_s * rate))
        if spec.message not in self._schema_ids:
            self._schema_ids[spec.message] = self._mcap.register_schema(
                name=spec.message, encoding="protobuf", data=file_descriptor_set()
            )
        channel_id = self._mcap.register_channel(
            topic=topic,
            message_encoding="protobuf",
            schema_id=self._schema_ids[spec.message],
            metadata={
                "kind": kind,
                "channels": json.dumps(list(chans)),
                "units": json.dumps(list(unit_t)),
                "nominal_rate_hz": "" if rate is None else repr(rate),
                "block_samples": str(block_samples),
                # only when not the default, so that float32 recordings stay byte-identical
                **({"sample_format": sample_format} if layout == "float64" else {}),
            },
        )
        names = b"".join(wire.string_field(F_NAMES, c) for c in chans)
        self._streams[topic] = _StreamState(
            topic=topic,
            kind=kind,
            layout=layout,
            channel_id=channel_id,
            channels=chans,
            units=unit_t,
            nominal_rate_hz=rate,
            period_s=0.0 if rate is None else 1.0 / rate,
            block_samples=block_samples,
            names_field=names if layout in ("float32", "float64", "levels") else b"",
        )

    def write_block(
        self,
        topic: str,
        *,
        time_s: np.ndarray,
        data: np.ndarray,
        valid: np.ndarray | None = None,
        log_time_ns: int,
        sequence: int | None = None,
    ) -> None:
        """Write one block of k consecutive samples as one message (events: one per event).

        time_s: (k,) float64 device time of each sample (s).
        data: (k, c) values in channel order ((k,) is accepted when c == 1). EMG is stored as
            float32 (V), digital and trigger levels must be 0 or 1, others float64.
        valid: (k,) bool, False where the device flagged the sample missing; None = all valid.
        log_time_ns: host receive time of the block (ns, >= 0), the MCAP log time.
        sequence: block number; None takes the next one. A larger number than the next one
            records that the blocks in between were dropped.
        """
        st = self._state(topic)
        t, d, v = _check_block(st, time_s, data, valid)
        self._write(st, t, d, v, _check_log_time(topic, log_time_ns), sequence)

    def write_stream(
        self,
        topic: str,
        time_s: np.ndarray,
        data: np.ndarray,
        valid: np.ndarray | None = None,
        host_time_s: np.ndarray | None = None,
        *,
        drop_blocks: Iterable[int] = (),
    ) -> None:
        """Cut a whole stream into blocks of ``block_s`` and write them in order.

        time_s: (n,) device time (s); data: (n, c); valid: (n,) bool or None.
        host_time_s: (n,) host receive time of each sample (s); a block's log time is that of
            its last sample. None uses the device time (it must then be >= 0).
        drop_blocks: indices of blocks (0-based, in this call) to leave out while still
            consuming their sequence numbers, as a lossy link would; the reader reports gaps.
        """
        st = self._state(topic)
        t, d, v = _check_block(st, time_s, data, valid, allow_empty=True)
        host = _host_times(topic, t, host_time_s)
        drop = set(int(b) for b in drop_blocks)
        for b, (i0, i1, log_ns) in enumerate(_blocks(st, host)):
            if b in drop:
                st.next_sequence += 1
                continue
            self._write(st, t[i0:i1], d[i0:i1], v[i0:i1], log_ns, None)

    def write_streams(self, streams: Mapping[str, Mapping | tuple]) -> None:
        """Write several whole streams, their blocks interleaved in log-time order.

        streams: topic -> {"time_s", "data", optional "valid", "host_time_s", "drop_blocks"}
            (or a tuple (time_s, data[, valid[, host_time_s]])), each as for ``write_stream``.
        Ties in log time keep the order of ``streams``, then block order, so output is
        deterministic. This is what a recorder receiving all devices at once would produce.
        """
        prepared = []
        for topic, spec in streams.items():
            st = self._state(topic)
            if isinstance(spec, Mapping):
                args = (spec["time_s"], spec["data"], spec.get("valid"), spec.get("host_time_s"))
                drop = set(int(b) for b in spec.get("drop_blocks", ()))
            else:
                args = tuple(spec) + (None,) * (4 - len(spec))
                drop = set()
            t, d, v = _check_block(st, args[0], args[1], args[2], allow_empty=True)
            host = _host_times(topic, t, args[3])
            prepared.append((st, t, d, v, list(_blocks(st, host)), drop))
        keys = []  # (log_ns, stream order, block index)
        for si, (_, _, _, _, blocks, _) in enumerate(prepared):
            keys.extend((log_ns, si, b) for b, (_, _, log_ns) in enumerate(blocks))
        keys.sort()
        for _, si, b in keys:
            st, t, d, v, blocks, drop = prepared[si]
            i0, i1, log_ns = blocks[b]
            if b in drop:
                st.next_sequence += 1
                continue
            self._write(st, t[i0:i1], d[i0:i1], v[i0:i1], log_ns, None)

    # -- file --------------------------------------------------------------------------------

    def flush(self, fsync: bool = False) -> None:
        """End the current chunk and hand it to the OS (``fsync=True``: also to the disk).

        A recorder calls this periodically: everything flushed survives a crash of the
        process (and, with fsync, of the machine).
        """
        self._check_open()
        self._mcap.flush()
        if fsync:
            os.fsync(self._file.fileno())

    def close(self) -> None:
        """Finish the file: last chunk, summary section with indexes and statistics, footer."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.finish()
        finally:
            self._file.close()

    def abort(self) -> None:
        """Flush what was written and close the file without a footer (reads as recovered)."""
        if self._closed:
            return
        self._closed = True
        try:
            self._mcap.flush()
        finally:
            self._file.close()

    # -- internals ---------------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the recording is closed")

    def _state(self, topic: str) -> _StreamState:
        self._check_open()
        try:
            return self._streams[topic]
        except KeyError:
            have = ", ".join(self._streams) or "none"
            raise ValueError(f"{self.path}: unknown stream {topic!r} (added: {have})") from None

    def _write(self, st, t, d, v, log_ns: int, sequence: int | None) -> None:
        if sequence is None:
            sequence = st.next_sequence
        elif sequence < st.next_sequence:
            raise ValueError(
                f"{st.topic}: sequence {sequence} is below the next expected {st.next_sequence}"
            )
        if st.layout == "event":
            for i in range(t.shape[0]):
                payload = (
                    wire.fixed64_field(F_SEQUENCE, sequence + i)
                    + wire.double_field(F_EVENT_TIME, float(t[i]))
                    + wire.varint_field(F_EVENT_LEVEL, int(d[i, 0]))
                )
                self._add(st, sequence + i, log_ns, payload)
            st.next_sequence = sequence + t.shape[0]
            return
        if st.layout == "text":
            for i in range(t.shape[0]):
                payload = (
                    wire.fixed64_field(F_SEQUENCE, sequence + i)
                    + wire.double_field(F_EVENT_TIME, float(t[i]))
                    + wire.bytes_field(F_EVENT_TEXT, str(d[i, 0]).encode())
                )
                self._add(st, sequence + i, log_ns, payload)
            st.next_sequence = sequence + t.shape[0]
            return
        self._add(st, sequence, log_ns, _encode_block(st, sequence, t, d, v))
        st.next_sequence = sequence + 1

    def _add(self, st, sequence: int, log_ns: int, payload: bytes) -> None:
        self._mcap.add_message(
            channel_id=st.channel_id,
            log_time=log_ns,
            data=payload,
            publish_time=log_ns,
            sequence=sequence & 0xFFFFFFFF,
        )


def _encode_block(st: _StreamState, sequence: int, t, d, v) -> bytes:
    """Protobuf bytes of one block message (identical to the compiled class's serialization)."""
    k = t.shape[0]
    t0 = float(t[0])
    parts = [
        wire.fixed64_field(F_SEQUENCE, sequence),
        wire.double_field(F_T0, t0),
        wire.double_field(F_PERIOD, st.period_s),
    ]
    # Regular blocks need no per-sample times: the reader rebuilds t0 + i * period exactly.
    implicit = t0 + np.arange(k, dtype=np.float64) * st.period_s
    if implicit.tobytes() != t.tobytes():
        parts.append(wire.bytes_field(F_TIME, wire.packed_f64(t)))
    if not v.all():
        parts.append(wire.bytes_field(F_MISSING, wire.packed_small_varints(~v)))
    if st.layout == "columns":
        cols = np.ascontiguousarray(d.T, dtype="<f8")
        parts.extend(
            wire.bytes_field(FIRST_COLUMN + j, cols[j].tobytes()) for j in range(len(cols))
        )
    elif st.layout == "float32":
        parts.append(st.names_field)
        parts.append(wire.bytes_field(F_VALUES, wire.packed_f32(d)))
    elif st.layout == "float64":
        parts.append(st.names_field)
        parts.append(wire.bytes_field(F_VALUES64, wire.packed_f64(d)))
    else:  # levels
        parts.append(st.names_field)
        parts.append(wire.bytes_field(F_VALUES, wire.packed_small_varints(d)))
    return b"".join(parts)


def _check_block(st: _StreamState, time_s, data, valid, allow_empty: bool = False):
    """Validate shapes and convert to (t float64 (k,), d (k, c), v bool (k,))."""
    t = np.asarray(time_s, dtype=np.float64)
    if t.ndim != 1:
        raise ValueError(f"{st.topic}: time_s must be 1-D, got shape {t.shape}")
    k = t.shape[0]
    if k == 0 and not allow_empty:
        raise ValueError(f"{st.topic}: empty block")
    dtype = {"float32": np.float32, "text": object}.get(st.layout, np.float64)
    d = np.asarray(data, dtype=dtype)
    c = len(st.channels)
    if d.ndim == 1 and c == 1:
        d = d[:, None]
    if d.shape != (k, c):
        raise ValueError(f"{st.topic}: data must have shape ({k}, {c}), got {d.shape}")
    if st.layout in ("levels", "event") and not np.all((d == 0) | (d == 1)):
        raise ValueError(f"{st.topic}: {st.kind} levels must be 0 or 1")
    if valid is None:
        v = np.ones(k, dtype=bool)
    else:
        v = np.asarray(valid, dtype=bool)
        if v.shape != (k,):
            raise ValueError(f"{st.topic}: valid must have shape ({k},), got {v.shape}")
        if st.layout in ("event", "text") and not v.all():
            raise ValueError(f"{st.topic}: events cannot be flagged missing")
    return t, d, v


def _check_log_time(topic: str, log_time_ns) -> int:
    value = int(log_time_ns)
    if not 0 <= value < 2**64:
        raise ValueError(f"{topic}: log_time_ns must be in [0, 2**64), got {value}")
    return value


def _host_times(topic: str, t: np.ndarray, host_time_s) -> np.ndarray:
    host = t if host_time_s is None else np.asarray(host_time_s, dtype=np.float64)
    if host.shape != t.shape:
        raise ValueError(f"{topic}: host_time_s must have shape {t.shape}, got {host.shape}")
    if host.size and not (np.all(np.isfinite(host)) and host.min() >= 0):
        what = "device time" if host_time_s is None else "host_time_s"
        raise ValueError(
            f"{topic}: log times come from {what}, which must be finite and >= 0 "
            "(pass host_time_s, e.g. the device time shifted to start at 0)"
        )
    return host


def _blocks(st: _StreamState, host: np.ndarray):
    """(start, stop, log_time_ns) of each block; a block is logged when its last sample arrives."""
    n = host.shape[0]
    starts = np.arange(0, n, st.block_samples)
    stops = np.minimum(starts + st.block_samples, n)
    log_ns = np.rint(host[stops - 1] * 1e9).astype(np.uint64) if n else np.empty(0, np.uint64)
    return zip(starts.tolist(), stops.tolist(), log_ns.tolist(), strict=True)


def _trial_record(trial: Mapping[str, str]) -> dict[str, str]:
    missing = [k for k in TRIAL_KEYS if k not in trial]
    if missing:
        raise ValueError(
            f"trial metadata lacks {', '.join(missing)} (needs {', '.join(TRIAL_KEYS)})"
        )
    bad = [k for k, v in trial.items() if not isinstance(k, str) or not isinstance(v, str)]
    if bad:
        raise ValueError(f"trial metadata values must be strings: {', '.join(map(str, bad))}")
    return {k: trial[k] for k in (*TRIAL_KEYS, *sorted(set(trial) - set(TRIAL_KEYS)))}


def _devices_record(devices: Mapping[str, Mapping]) -> dict[str, str]:
    out = {}
    for name in sorted(devices):
        desc = devices[name]
        missing = [k for k in DEVICE_KEYS if k not in desc]
        if missing:
            raise ValueError(f"device {name!r} lacks {', '.join(missing)}")
        out[name] = json.dumps(desc, sort_keys=True, separators=(",", ":"), default=_json_default)
    return out


def _json_default(value):
    """Let device descriptions hold numpy scalars and arrays (e.g. a rate as np.float64)."""
    if isinstance(value, np.ndarray | np.generic):
        return value.tolist()
    raise TypeError(f"device description value {value!r} is not JSON serialisable")
