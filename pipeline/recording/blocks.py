"""Decode the block messages of one stream into numpy arrays, vectorised across messages.

Blocks written by one writer share a layout: the same fields at the same offsets, for every
block with the same number of samples. So messages are grouped by length, the first message of
a group is parsed field by field, and the others are checked to have identical structural bytes
(tags, lengths, channel names) at the same places. Their numeric payloads are then gathered for
the whole group at once and viewed as float64/float32 arrays: no Python work per sample and
little per message. Messages that do not fit a template (other writers, unusual encodings) are
decoded one by one with the compiled protobuf class, with the same result.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.recording import wire
from pipeline.recording.schema import (
    F_MISSING,
    F_NAMES,
    F_PERIOD,
    F_SEQUENCE,
    F_T0,
    F_TIME,
    F_VALUES,
    F_VALUES64,
    FIRST_COLUMN,
    MESSAGE_CLASSES,
    KindSpec,
)
from pipeline.recording.types import Gap

# Fields larger than this are gathered by joining memory views, smaller ones by fancy indexing.
_JOIN_BYTES = 64


class _Slow(Exception):
    """A message (or group) the vectorised path leaves to the compiled protobuf class."""


@dataclass
class Group:
    """m blocks of k samples each: seq (m,), time (m, k), valid (m, k), data (m, k, c)."""

    seq: np.ndarray
    time: np.ndarray
    valid: np.ndarray
    data: np.ndarray
    names: tuple[str, ...] | None = None

    @property
    def k(self) -> int:
        return self.time.shape[1]


@dataclass(frozen=True)
class Assembled:
    """A stream's blocks concatenated in sequence order."""

    time_s: np.ndarray
    data: np.ndarray
    valid: np.ndarray
    gaps: tuple[Gap, ...]
    names: tuple[str, ...] | None
    period_s: float | None
    problems: tuple[str, ...]


def decode_blocks(buf: bytes, starts, stops, spec: KindSpec, c: int) -> Assembled:
    """Decode the messages ``buf[starts[i]:stops[i]]`` of a block stream with c channels."""
    starts = np.asarray(starts, dtype=np.int64)
    lens = np.asarray(stops, dtype=np.int64) - starts
    u8 = np.frombuffer(buf, dtype=np.uint8)
    mv = memoryview(buf)
    groups: list[Group] = []
    problems: list[str] = []
    periods: list[float] = []
    skipped = 0
    for length in np.unique(lens).tolist():
        members = starts[lens == length]
        while members.size:
            try:
                lay = _layout(buf, int(members[0]), length, spec, c)
            except (_Slow, wire.WireError):
                lay = None
            if lay is None:
                ok = np.zeros(members.size, dtype=bool)
                ok[0] = True  # decode the first one slowly, retry a template on the rest
                slow = members[:1]
            else:
                ok = _same_structure(u8, members, lay, length)
                try:
                    groups.append(_extract(u8, mv, members[ok], lay, spec, c))
                    periods.append(lay.period_s)
                    slow = members[:0]
                except _Slow:
                    slow = members[ok]
            for s in slow.tolist():
                g = _decode_one(bytes(mv[s : s + length]), spec, c)
                if g is None:
                    skipped += 1
                else:
                    groups.append(g)
            members = members[~ok]
    if skipped:
        problems.append(f"skipped {skipped} undecodable or malformed block(s)")
    return _assemble(groups, spec, c, problems, periods)


@dataclass(frozen=True)
class _Layout:
    fields: dict  # key -> (offset in message, length)
    structural: np.ndarray  # offsets of bytes that must equal the template's
    template: np.ndarray  # those bytes
    k: int
    names: tuple[str, ...] | None
    period_s: float


def _layout(buf: bytes, start: int, length: int, spec: KindSpec, c: int) -> _Layout:
    """Field offsets of the message at ``start`` and its number of samples."""
    fields: dict = {}
    names: list[str] = []
    structural = np.ones(length, dtype=bool)
    columns = spec.layout == "columns"
    values_field = F_VALUES64 if spec.layout == "float64" else F_VALUES
    period = 0.0
    for f, wt, a, n in wire.scan(buf, start, start + length):
        rel = a - start
        if f in (F_SEQUENCE, F_T0, F_PERIOD):
            if wt != wire.WT_I64:
                raise _Slow
            key = {F_SEQUENCE: "seq", F_T0: "t0", F_PERIOD: "period"}[f]
            if f == F_PERIOD:
                period = wire.unpack_f64(buf, a)
        elif f == F_NAMES and not columns:
            if wt != wire.WT_LEN:
                raise _Slow
            names.append(bytes(buf[a : a + n]).decode("utf-8"))
            continue  # names stay structural: every block must carry the same ones
        elif f == F_TIME or f == F_MISSING or (columns and FIRST_COLUMN <= f < FIRST_COLUMN + c):
            key = {F_TIME: "time", F_MISSING: "missing"}.get(f, ("col", f - FIRST_COLUMN))
        elif f == values_field and not columns:
            key = "values"
        else:
            continue  # a field this version does not know: keep it structural, ignore it
        if key in fields or (key not in ("seq", "t0", "period") and wt != wire.WT_LEN):
            raise _Slow  # repeated occurrence or unpacked encoding
        fields[key] = (rel, n)
        structural[rel : rel + n] = False
    if columns:
        sizes = {fields.get(("col", j), (0, 0))[1] for j in range(c)}
        if len(sizes) != 1:
            raise _Slow
        nbytes = sizes.pop()
        if nbytes % 8:
            raise _Slow
        k = nbytes // 8
    else:
        itemsize = {"float32": 4, "float64": 8}.get(spec.layout, 1)
        nbytes = fields.get("values", (0, 0))[1]
        if nbytes % (itemsize * c):
            raise _Slow
        k = nbytes // (itemsize * c)
    if k == 0:
        raise _Slow
    if "time" in fields and fields["time"][1] != 8 * k:
        raise _Slow
    if "missing" in fields and fields["missing"][1] != k:
        raise _Slow
    pos = np.flatnonzero(structural)
    template = np.frombuffer(buf, dtype=np.uint8, count=length, offset=start)[pos]
    return _Layout(fields, pos, template, k, tuple(names) if names else None, period)


def _same_structure(u8: np.ndarray, members: np.ndarray, lay: _Layout, length: int) -> np.ndarray:
    """(m,) bool: message has the template's bytes at every structural offset."""
    if lay.structural.size == 0:
        return np.ones(members.size, dtype=bool)
    got = u8[members[:, None] + lay.structural[None, :]]
    return np.all(got == lay.template[None, :], axis=1)


def _gather(u8: np.ndarray, mv: memoryview, offsets: np.ndarray, n: int) -> np.ndarray:
    """(m, n) uint8: n bytes at each offset."""
    if n >= _JOIN_BYTES:
        joined = b"".join([mv[o : o + n] for o in offsets.tolist()])
        return np.frombuffer(joined, dtype=np.uint8).reshape(offsets.size, n)
    return u8[offsets[:, None] + np.arange(n)[None, :]]


def _extract(u8, mv, members: np.ndarray, lay: _Layout, spec: KindSpec, c: int) -> Group:
    m, k = members.size, lay.k

    def field(key: str, dtype: str) -> np.ndarray | None:
        if key not in lay.fields:
            return None
        off, n = lay.fields[key]
        return _gather(u8, mv, members + off, n).view(dtype)

    seq = field("seq", "<u8")
    seq = np.zeros(m, dtype=np.int64) if seq is None else seq[:, 0].astype(np.int64)
    t0 = field("t0", "<f8")
    t0 = np.zeros(m) if t0 is None else t0[:, 0]
    period = field("period", "<f8")
    period = np.zeros(m) if period is None else period[:, 0]
    time = field("time", "<f8")
    if time is None:
        # The writer's exact arithmetic: t0 + (i * period), i counted from 0.
        time = t0[:, None] + np.arange(k, dtype=np.float64)[None, :] * period[:, None]
    missing = field("missing", "u1")
    if missing is None:
        valid = np.ones((m, k), dtype=bool)
    else:
        if missing.size and missing.max() >= 0x80:
            raise _Slow
        valid = missing == 0
    if spec.layout == "columns":
        data = np.stack([field(("col", j), "<f8") for j in range(c)], axis=-1)
    elif spec.layout == "float32":
        data = field("values", "<f4").reshape(m, k, c)
    elif spec.layout == "float64":
        data = field("values", "<f8").reshape(m, k, c)
    else:
        raw = field("values", "u1")
        if raw.size and raw.max() > 1:
            raise _Slow
        data = raw.astype(np.float64).reshape(m, k, c)
    return Group(seq, time, valid, data, lay.names)


def _decode_one(payload: bytes, spec: KindSpec, c: int) -> Group | None:
    """One block through the compiled protobuf class; None when it is not a valid block."""
    cls = MESSAGE_CLASSES[spec.message]
    try:
        msg = cls.FromString(payload)
    except Exception:  # protobuf's DecodeError and friends
        return None
    if spec.layout == "columns":
        by_number = cls.DESCRIPTOR.fields_by_number
        cols = [np.asarray(getattr(msg, by_number[FIRST_COLUMN + j].name)) for j in range(c)]
        if len({col.size for col in cols}) != 1:
            return None
        data = np.stack(cols, axis=-1).astype(np.float64)
    elif spec.layout in ("float32", "float64"):
        values = msg.samples if spec.layout == "float32" else msg.samples_f64
        flat = np.asarray(values, dtype=np.float32 if spec.layout == "float32" else np.float64)
        if flat.size % c:
            return None
        data = flat.reshape(-1, c)
    else:
        flat = np.asarray(msg.levels, dtype=np.uint64)
        if flat.size % c or (flat.size and flat.max() > 1):
            return None
        data = flat.astype(np.float64).reshape(-1, c)
    k = data.shape[0]
    if k == 0:
        return None
    if len(msg.time_s):
        time = np.asarray(msg.time_s, dtype=np.float64)
        if time.size != k:
            return None
    else:
        time = msg.t0_s + np.arange(k, dtype=np.float64) * msg.period_s
    if len(msg.missing):
        valid = ~np.asarray(msg.missing, dtype=bool)
        if valid.size != k:
            return None
    else:
        valid = np.ones(k, dtype=bool)
    names = tuple(msg.channel_names) if spec.layout != "columns" and msg.channel_names else None
    return Group(
        np.array([msg.sequence], dtype=np.int64),
        time[None, :],
        valid[None, :],
        data[None, :, :],
        names,
    )


def _assemble(groups: list[Group], spec: KindSpec, c: int, problems: list[str], periods):
    dtype = np.float32 if spec.layout == "float32" else np.float64
    if not groups:
        return Assembled(
            np.empty(0), np.empty((0, c), dtype), np.empty(0, bool), (), None, None, tuple(problems)
        )
    seq = np.concatenate([g.seq for g in groups])
    ks = np.concatenate([np.full(g.seq.size, g.k, dtype=np.int64) for g in groups])
    gid = np.concatenate([np.full(g.seq.size, i, dtype=np.int64) for i, g in enumerate(groups)])
    row = np.concatenate([np.arange(g.seq.size) for g in groups])
    order = np.argsort(seq, kind="stable")
    keep = np.ones(order.size, dtype=bool)
    keep[1:] = seq[order][1:] != seq[order][:-1]
    if not keep.all():
        problems.append(f"dropped {int((~keep).sum())} block(s) repeating a sequence number")
    order = order[keep]
    kb = ks[order]
    stops = np.cumsum(kb)
    starts = stops - kb
    n = int(stops[-1])
    time_s = np.empty(n, dtype=np.float64)
    data = np.empty((n, c), dtype=dtype)
    valid = np.empty(n, dtype=bool)
    out_start = np.empty(seq.size, dtype=np.int64)
    out_start[order] = starts
    kept = np.zeros(seq.size, dtype=bool)
    kept[order] = True
    for i, g in enumerate(groups):
        mine = gid == i
        sel = kept[mine]
        rows = row[mine][sel]
        if rows.size == 0:
            continue
        if rows.size == g.seq.size and np.all(np.diff(out_start[mine]) == g.k):
            # The usual case: the group's blocks are consecutive in the output.
            a = int(out_start[mine][0])
            b = a + rows.size * g.k
            time_s[a:b] = g.time.reshape(-1)
            valid[a:b] = g.valid.reshape(-1)
            data[a:b] = g.data.reshape(-1, c)
        else:
            pos = (out_start[mine][sel][:, None] + np.arange(g.k)[None, :]).reshape(-1)
            time_s[pos] = g.time[rows].reshape(-1)
            valid[pos] = g.valid[rows].reshape(-1)
            data[pos] = g.data[rows].reshape(-1, c)
    s = seq[order]
    gaps = []
    if s[0] > 0:
        problems.append(f"first block has sequence {int(s[0])}: earlier blocks are missing")
    for j in np.flatnonzero(np.diff(s) > 1).tolist():
        gaps.append(
            Gap(
                after_sequence=int(s[j]),
                missing_blocks=int(s[j + 1] - s[j] - 1),
                t_start_s=float(time_s[stops[j] - 1]),
                t_end_s=float(time_s[starts[j + 1]]),
            )
        )
    if gaps:
        lost = sum(g.missing_blocks for g in gaps)
        problems.append(f"{len(gaps)} gap(s) in the block sequence, {lost} block(s) missing")
        _check_jumps(s, time_s, float(np.median(kb)), next((p for p in periods if p > 0), None))
    problems.extend(time_problems(time_s))
    names = next((g.names for g in groups if g.names), None)
    period = next((p for p in periods if p > 0), None)
    return Assembled(time_s, data, valid, tuple(gaps), names, period, tuple(problems))


class ImplausibleSequence(ValueError):
    """A sequence jump that no dropout can explain: the sequence numbers are corrupt."""


def _check_jumps(seq: np.ndarray, time_s: np.ndarray, samples_per_block: float, period_s) -> None:
    """Raise ``ImplausibleSequence`` when the sequence numbers span more blocks than fit in
    the stream's duration (with a slack of 10 % and 10 blocks for jitter and lost edges).

    Dropped blocks still take device time, so a stream lasting ``D`` s in blocks of ``b`` s
    numbers at most about ``D / b`` blocks; a jump far beyond that is a corrupt sequence number,
    not a dropout. seq: ``(m,)`` sorted block numbers; time_s: ``(n,)`` sample times, s.
    """
    if not period_s or not samples_per_block or len(seq) < 2:
        return
    block_s = samples_per_block * period_s
    duration_s = float(np.nanmax(time_s) - np.nanmin(time_s)) + block_s
    span = int(seq[-1] - seq[0] + 1)
    allowed = 1.1 * duration_s / block_s + 10
    if span > allowed:
        raise ImplausibleSequence(
            f"block sequence numbers span {span} blocks, but the stream's {duration_s:.3f} s "
            f"hold about {int(duration_s / block_s)}: corrupt sequence numbers"
        )


def time_problems(time_s: np.ndarray) -> list[str]:
    """A finding when device time does not strictly increase (NaN counts as a step back)."""
    if time_s.size < 2:
        return []
    bad = ~(np.diff(time_s) > 0)
    if not bad.any():
        return []
    i = int(np.flatnonzero(bad)[0])
    return [
        f"device time is not increasing at {int(bad.sum())} step(s), first after sample {i} "
        f"(t = {float(time_s[i])!r} s, then {float(time_s[i + 1])!r} s)"
    ]
