"""Walk an MCAP file's records front to back, tolerating a file whose writer died.

This deliberately does not rely on the summary section: a recording cut short has none, and a
linear pass over a trial (a few MB) costs less than decoding it. Schema and Channel records of
the summary only fill in ids the data section did not define; where they disagree with the
records inside the chunks, the chunks win and the disagreement is reported. Every complete record is read;
a record that runs past the end of the file marks where the writer stopped. Chunks are
decompressed and checked (size and CRC) before their messages are used, so a chunk is either
recovered whole or not at all.
"""

from __future__ import annotations

import os
import stat
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import zstandard
from isal.isal_zlib import crc32  # zlib's CRC-32, computed ~4x faster (ISA-L)

from pipeline.core.errors import RecordingError

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 1, 2, 3, 4, 5, 6
OP_MESSAGE_INDEX, OP_METADATA, OP_DATA_END = 0x07, 0x0C, 0x0F

_REC = struct.Struct("<BQ")  # opcode, record length
_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_CHUNK = struct.Struct("<QQQI")  # message start, message end, uncompressed size, crc
MESSAGE_HEADER = 22  # channel id u16, sequence u32, log time u64, publish time u64


class Malformed(Exception):
    """A record whose bytes do not parse."""


@dataclass
class Channel:
    id: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict[str, str]


@dataclass
class Schema:
    id: int
    name: str
    encoding: str


@dataclass
class Scan:
    """What a pass over the file found.

    data: every message-bearing region (decompressed chunk records, top-level messages)
        concatenated; message payloads are addressed by offsets into it.
    messages: channel id -> (payload starts (m,), payload ends (m,)), int64, in file order.
    finished: a footer (followed by the closing magic) was found.
    parts: the messages as found, (channel ids, starts, ends) arrays per stretch of records;
        ``messages`` is built from them at the end of the scan.
    """

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    data: bytes = b""
    messages: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    parts: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = field(default_factory=list)
    n_messages: int = 0
    n_chunks: int = 0
    finished: bool = False
    problems: list[str] = field(default_factory=list)
    corrupt_chunks: list[int] = field(default_factory=list)  # byte offsets of skipped chunks


def read_bytes(path: Path) -> bytes:
    """The whole file (opened read-only), after checking that it looks like MCAP.

    The file type is checked before opening: a device (``/dev/zero``), FIFO or socket, even
    behind a symlink, is refused instead of hanging or filling memory.
    """
    try:
        mode = os.stat(path).st_mode
        if stat.S_ISDIR(mode):
            raise RecordingError(path, "is a directory, not an MCAP file")
        if not stat.S_ISREG(mode):
            raise RecordingError(
                path, "is not a regular file (a device, FIFO or socket): not an MCAP recording"
            )
        with open(path, "rb") as f:
            buf = f.read()
    except FileNotFoundError:
        raise RecordingError(path, "no such file") from None
    except IsADirectoryError:
        raise RecordingError(path, "is a directory, not an MCAP file") from None
    except OSError as exc:
        raise RecordingError(path, f"cannot be read ({exc.strerror or exc})") from None
    if not buf:
        raise RecordingError(path, "empty file (0 bytes): not an MCAP recording")
    if buf[:8] != MAGIC:
        what = "is too short to be" if len(buf) < 8 else "does not start like"
        raise RecordingError(path, f"not an MCAP recording: the file {what} an MCAP file")
    return buf


def scan_file(path: Path, buf: bytes) -> Scan:
    """Read the records of ``buf`` (a whole file) until the footer or the point it was cut."""
    scan = Scan()
    segments: list[bytes] = []
    base = 0
    pending: bytes | None = None  # the last chunk's records, waiting for its message indexes
    indexed: list[np.ndarray] = []  # message offsets those indexes list
    pos = len(MAGIC)
    end = len(buf)
    header_seen = False
    in_summary = False  # after DataEnd: schema and channel records there never override

    def settle() -> None:
        """Register the pending chunk's messages now that its indexes (if any) are known."""
        nonlocal pending, base
        records, offsets = pending, list(indexed)
        pending = None
        indexed.clear()
        if records is None:
            return
        try:
            _chunk_messages(scan, records, base, offsets)
        except (Malformed, struct.error) as exc:
            scan.problems.append(f"skipped a chunk whose records do not parse: {exc}")
            return
        segments.append(records)
        base += len(records)
        scan.n_chunks += 1

    while pos + 9 <= end:
        op, length = _REC.unpack_from(buf, pos)
        body = pos + 9
        if length > end - body:
            break  # the writer stopped inside this record
        try:
            if op == OP_MESSAGE_INDEX and pending is not None:
                indexed.append(_index_offsets(buf, body, body + length))
                pos = body + length
                continue
            settle()
            if op == OP_HEADER:
                header_seen = True
            elif op == OP_CHUNK:
                pending = _chunk_records(buf, body, body + length)
            elif op == OP_DATA_END:
                in_summary = True
            elif in_summary and op in (OP_SCHEMA, OP_CHANNEL):
                _summary_record(scan, buf[pos : body + length], pos)
            elif op in (OP_SCHEMA, OP_CHANNEL, OP_MESSAGE):
                # A top-level record: copy it so that message offsets address one buffer.
                records = buf[pos : body + length]
                _walk(scan, records, 0, len(records), base)
                segments.append(records)
                base += len(records)
            elif op == OP_METADATA:
                name, p = _string(buf, body)
                values, _ = _string_map(buf, p)
                scan.metadata[name] = values
            elif op == OP_FOOTER:
                scan.finished = buf[body + length : body + length + 8] == MAGIC
                if not scan.finished:
                    scan.problems.append("footer is not followed by the closing magic bytes")
                break
        except (Malformed, struct.error, UnicodeDecodeError) as exc:
            if op in (OP_HEADER, OP_METADATA):
                raise RecordingError(path, f"corrupt record at byte {pos}: {exc}") from None
            if op == OP_CHUNK:
                scan.corrupt_chunks.append(pos)
            scan.problems.append(f"skipped a corrupt record (opcode {op}) at byte {pos}: {exc}")
            pending = None
            indexed.clear()
        pos = body + length
    settle()
    if not header_seen:
        raise RecordingError(path, "cut short before the end of its header: nothing to read")
    scan.data = segments[0] if len(segments) == 1 else b"".join(segments)
    scan.messages = _by_channel(scan.parts)
    return scan


def _by_channel(parts) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """channel id -> (starts, ends) in file order, from (channel ids, starts, ends) parts."""
    if not parts:
        return {}
    cids, starts, ends = (np.concatenate(x) for x in zip(*parts, strict=True))
    order = np.lexsort((starts, cids))
    cids, starts, ends = cids[order], starts[order], ends[order]
    cuts = np.flatnonzero(np.diff(cids)) + 1
    firsts = [0, *cuts.tolist()]
    lasts = [*cuts.tolist(), cids.size]
    return {int(cids[a]): (starts[a:b], ends[a:b]) for a, b in zip(firsts, lasts, strict=True)}


def _summary_record(scan: Scan, record: bytes, pos: int) -> None:
    """Merge a summary Schema or Channel record: only ids the chunks did not define."""
    found = Scan()
    try:
        _walk(found, record, 0, len(record), 0)
    except (Malformed, struct.error, UnicodeDecodeError) as exc:
        scan.problems.append(f"ignored a damaged summary record at byte {pos}: {exc}")
        return
    for table, new in ((scan.schemas, found.schemas), (scan.channels, found.channels)):
        for key, value in new.items():
            if key not in table:
                table[key] = value
            elif table[key] != value:
                scan.problems.append(
                    f"summary record at byte {pos} disagrees with the chunks for id {key}; "
                    "the chunks' record is used"
                )


def _index_offsets(buf: bytes, pos: int, end: int) -> np.ndarray:
    """Message offsets (within the chunk's records) listed by one MessageIndex record."""
    (n,) = _U32.unpack_from(buf, pos + 2)
    if pos + 6 + n > end or n % 16:
        raise Malformed("message index runs past its record")
    pairs = np.frombuffer(buf, dtype="<u8", count=n // 8, offset=pos + 6)
    return pairs[1::2].astype(np.int64)


def _chunk_messages(scan: Scan, records: bytes, base: int, indexed: list[np.ndarray]) -> None:
    """Register the chunk's messages, using its message indexes to avoid a walk in Python.

    Every byte of the chunk is accounted for: indexed offsets must point at message records
    that do not overlap, and whatever lies between them (schemas, channels, unindexed
    messages) is walked record by record. Without usable indexes the whole chunk is walked.
    """
    size = len(records)
    # Sorting suffices: a repeated offset fails the overlap check below and forces a walk.
    offs = np.sort(np.concatenate(indexed)) if indexed else np.empty(0, np.int64)
    u8 = np.frombuffer(records, dtype=np.uint8)
    if offs.size and offs[0] >= 0 and offs[-1] + 9 + MESSAGE_HEADER <= size:
        # Record length (u64) and channel id (u16) of each message, read through a view of
        # the chunk as one typed item at every byte offset (the gather copies only those).
        lens = np.ndarray((size - 7,), "<u8", u8, 0, (1,))[offs + 1].astype(np.int64)
        stops = offs + 9 + lens
        ok = (
            np.all(u8[offs] == OP_MESSAGE)
            and np.all(lens >= MESSAGE_HEADER)
            and stops[-1] <= size
            and np.all(stops[:-1] <= offs[1:])
        )
    else:
        ok = False
    found = Scan()  # merged into scan only when the whole chunk parses
    if not ok:
        _walk(found, records, 0, size, base)
    else:
        # Walk only the stretches not covered by indexed messages.
        holes_from = np.concatenate(([0], stops))
        holes_to = np.concatenate((offs, [size]))
        holes = np.flatnonzero(holes_to > holes_from)
        for a, b in zip(holes_from[holes].tolist(), holes_to[holes].tolist(), strict=True):
            _walk(found, records, a, b, base)
        cids = np.ndarray((size - 1,), "<u2", u8, 0, (1,))[offs + 9].astype(np.int64)
        found.parts.append((cids, offs + 9 + MESSAGE_HEADER + base, stops + base))
        found.n_messages += int(offs.size)
    scan.schemas.update(found.schemas)
    scan.channels.update(found.channels)
    scan.parts.extend(found.parts)
    scan.n_messages += found.n_messages


def _chunk_records(buf: bytes, pos: int, end: int) -> bytes:
    """Decompressed, checked records of the chunk whose body is ``buf[pos:end]``."""
    _, _, size, crc = _CHUNK.unpack_from(buf, pos)
    compression, p = _string(buf, pos + _CHUNK.size)
    (n,) = _U64.unpack_from(buf, p)
    p += 8
    if p + n > end:
        raise Malformed("chunk records run past the chunk")
    data = memoryview(buf)[p : p + n]
    try:
        if compression == "zstd":
            # A decompressor per chunk: they are cheap and not safe to share between threads.
            records = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
        elif compression == "":
            records = bytes(data)
        elif compression == "lz4":
            import lz4.frame  # only files from other tools use it

            records = lz4.frame.decompress(data)
        else:
            raise Malformed(f"unknown compression {compression!r}")
    except zstandard.ZstdError as exc:
        raise Malformed(f"chunk does not decompress ({exc})") from None
    if len(records) != size or (crc and crc32(records) != crc):
        raise Malformed("chunk fails its size or CRC check")
    return records


def _walk(scan: Scan, buf: bytes, pos: int, end: int, base: int) -> None:
    """Schemas, channels and messages in ``buf[pos:end]``; message offsets are shifted by base."""
    cids: list[int] = []  # the messages' channels, starts and ends; kept only if all parse
    starts: list[int] = []
    ends: list[int] = []
    unpack_rec = _REC.unpack_from
    unpack_u16 = _U16.unpack_from
    while pos + 9 <= end:
        op, length = unpack_rec(buf, pos)
        body = pos + 9
        stop = body + length
        if stop > end:
            raise Malformed("record runs past the end of its chunk")
        if op == OP_MESSAGE:
            if length < MESSAGE_HEADER:
                raise Malformed("message record too short")
            cids.append(unpack_u16(buf, body)[0])
            starts.append(base + body + MESSAGE_HEADER)
            ends.append(base + stop)
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", buf, body)
            topic, p = _string(buf, body + 4)
            encoding, p = _string(buf, p)
            meta, _ = _string_map(buf, p)
            scan.channels[cid] = Channel(cid, sid, topic, encoding, meta)
        elif op == OP_SCHEMA:
            sid = unpack_u16(buf, body)[0]
            name, p = _string(buf, body + 2)
            encoding, p = _string(buf, p)
            scan.schemas[sid] = Schema(sid, name, encoding)
        pos = stop
    if pos != end:
        raise Malformed("a partial record at the end of the chunk")
    if cids:
        scan.parts.append(tuple(np.array(x, dtype=np.int64) for x in (cids, starts, ends)))
    scan.n_messages += len(cids)


def _string(buf, pos: int) -> tuple[str, int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    if pos + n > len(buf):
        raise Malformed("string runs past its record")
    return bytes(buf[pos : pos + n]).decode("utf-8"), pos + n


def _string_map(buf, pos: int) -> tuple[dict[str, str], int]:
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        out[key] = value
    if pos != end:
        raise Malformed("map runs past its length")
    return out, pos
