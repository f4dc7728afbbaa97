"""Decode the block messages of one stream into numpy arrays, vectorised across messages.

Blocks written by one writer share a layout: the same fields at the same offsets, for every
block with the same number of samples. So messages are grouped by length, the first message of
a group is parsed field by field, and the others are checked to have identical structural bytes
(tags, lengths, channel names) at the same places. Each numeric field of a group is then
gathered from the buffer in one indexing operation (a view holding every n-byte window of the
buffer as one item) and copied into the stream's output arrays block by block, in sequence
order: no Python work per sample or per message. Messages that do not fit a template (other
writers, unusual encodings) are decoded one by one with the compiled protobuf class, with the
same result.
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

    def fill(self, out: _Blocks, rows=None) -> None:
        """Copy the blocks ``rows`` (all: None) to ``out``."""
        sel = slice(None) if rows is None else rows
        out.put("time", self.time[sel])
        out.put("valid", self.valid[sel])
        out.put("data", self.data[sel])


@dataclass
class _Templated:
    """m blocks sharing one layout, still as bytes: they start at ``at`` (m,) in ``u8``.

    ``fill`` copies each field of every block straight from the buffer into the output arrays
    (a gather of that field's bytes, then one copy); nothing is decoded twice.
    """

    u8: np.ndarray
    at: np.ndarray
    lay: _Layout
    layout: str  # the KindSpec's
    seq: np.ndarray

    @property
    def k(self) -> int:
        return self.lay.k

    @property
    def names(self) -> tuple[str, ...] | None:
        return self.lay.names

    def fill(self, out: _Blocks, rows=None) -> None:
        """As ``Group.fill``: the fields of the blocks ``rows`` (all: None) to ``out``."""
        at = self.at if rows is None else self.at[rows]
        fields, k, r = self.lay.fields, self.lay.k, at.size
        if "time" in fields:
            out.put("time", _field(self.u8, at, fields["time"], "<f8"))
        else:
            # The writer's exact arithmetic: t0 + (i * period), i counted from 0.
            t0, period = (_scalar(self.u8, at, fields.get(key)) for key in ("t0", "period"))
            time = out.view("time")
            in_place = time is not None
            time = time if in_place else np.empty((r, k))
            np.multiply(np.arange(k, dtype=np.float64)[None, :], period[:, None], out=time)
            np.add(t0[:, None], time, out=time)
            if not in_place:
                out.put("time", time)
        if "missing" in fields:
            out.put("valid", _field(self.u8, at, fields["missing"], "u1") == 0)
        else:
            out.put("valid", True)
        c = out.arrays["data"].shape[1]
        if self.layout == "columns":
            offs = [fields[("col", j)][0] for j in range(c)]
            step = offs[1] - offs[0] if c > 1 else 0
            if c > 1 and offs == list(range(offs[0], offs[0] + c * step, step)):
                # Evenly spaced columns (tag and length between them): one gather of their
                # span, viewed (r, c, k) (the constructor checks the view stays inside it).
                span = _gather(self.u8, at + offs[0], (c - 1) * step + 8 * k)
                cols = np.ndarray((r, c, k), "<f8", span, 0, (span.strides[0], step, 8))
                out.put("data", cols.transpose(0, 2, 1))
            else:
                cols = [_field(self.u8, at, fields[("col", j)], "<f8") for j in range(c)]
                out.put("data", np.stack(cols, -1))
        else:
            dtype = {"float32": "<f4", "float64": "<f8"}.get(self.layout, "u1")
            out.put("data", _field(self.u8, at, fields["values"], dtype).reshape(r, k, c))


class _Blocks:
    """Where a group's r blocks of k samples go in a stream's output arrays.

    time (n,), valid (n,), data (n, c): the output; at (r,): each block's first sample.
    """

    def __init__(self, time, valid, data, at: np.ndarray, k: int) -> None:
        self.arrays = {"time": time, "valid": valid, "data": data}
        self.at, self.k = at, k
        self.consecutive = at.size == 1 or bool(np.all(np.diff(at) == k))

    def view(self, name: str) -> np.ndarray | None:
        """The (r, k, ...) output view when the blocks are consecutive, else None."""
        if not self.consecutive:
            return None
        a = self.arrays[name]
        start = int(self.at[0])
        return a[start : start + self.at.size * self.k].reshape(self.at.size, self.k, *a.shape[1:])

    def put(self, name: str, values) -> None:
        """Copy values ((r, k, ...) or a scalar) into the blocks."""
        target = self.view(name)
        if target is None:
            # Rows of a window view at disjoint block starts: one copy per block, not per sample.
            _block_windows(self.arrays[name], self.k)[self.at] = values
        else:
            target[...] = values


def _gather(u8: np.ndarray, at: np.ndarray, n: int) -> np.ndarray:
    """(m, n) uint8: a copy of the n bytes at each offset ``at`` (m,) of ``u8``.

    One gather in C: items of a zero-copy view holding every n-byte window of the buffer as
    one n-byte item (copied whole, not byte by byte; read-only like the buffer, its bounds
    checked by the ndarray constructor).
    """
    windows = np.ndarray((u8.size - n + 1,), np.dtype((np.void, n)), u8, 0, (1,))
    return windows[at].view(np.uint8).reshape(at.size, n)


def _field(u8: np.ndarray, at: np.ndarray, where: tuple[int, int], dtype: str) -> np.ndarray:
    """(m, n / itemsize): the n bytes at ``where = (offset, n)`` of each message at ``at``."""
    off, n = where
    return _gather(u8, at + off, n).view(dtype)


def _scalar(u8: np.ndarray, at: np.ndarray, where: tuple[int, int] | None, dtype="<f8"):
    """(m,) of an 8-byte field of each message (float64 or ``dtype``); zeros when absent (the
    protobuf default). Read through a view of the buffer as one 8-byte item per offset."""
    if where is None:
        return np.zeros(at.size, dtype)
    return np.ndarray((u8.size - 7,), dtype, u8, 0, (1,))[at + where[0]]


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
    """Decode the messages ``buf[starts[i]:stops[i]]`` of a block stream with c channels.

    starts, stops: (m,) payload offsets in file order (increasing, not overlapping).
    """
    starts = np.asarray(starts, dtype=np.int64)
    lens = np.asarray(stops, dtype=np.int64) - starts
    u8 = np.frombuffer(buf, dtype=np.uint8)
    mv = memoryview(buf)
    groups: list[Group | _Templated] = []
    problems: list[str] = []
    periods: list[float] = []
    skipped = 0
    lengths = np.unique(lens).tolist()
    for length in lengths:
        members = starts if len(lengths) == 1 else starts[lens == length]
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
                ok = _same_structure(u8, members, lay)
                fits = members if ok is None else members[ok]
                if ok is None:  # the usual case: every message fits
                    ok = np.ones(members.size, dtype=bool)
                try:
                    groups.append(_templated(u8, fits, lay, spec))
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


def _same_structure(u8: np.ndarray, at: np.ndarray, lay: _Layout) -> np.ndarray | None:
    """(m,) bool: the message at ``at`` has the template's bytes at every structural offset;
    None when all do."""
    if lay.structural.size == 0:
        return None
    same = u8[at[:, None] + lay.structural[None, :]] == lay.template[None, :]
    return None if same.all() else np.all(same, axis=1)


def _templated(u8: np.ndarray, at: np.ndarray, lay: _Layout, spec: KindSpec) -> _Templated:
    """The group, after the checks that send it to the compiled class: a missing flag or a
    digital level that is not one byte 0 / 1 (a longer varint, a level above 1).

    at: (m,) with m >= 1 (the template's own message always fits it)."""
    if "missing" in lay.fields and _field(u8, at, lay.fields["missing"], "u1").max() >= 0x80:
        raise _Slow
    if spec.layout == "levels" and _field(u8, at, lay.fields["values"], "u1").max() > 1:
        raise _Slow
    seq = _scalar(u8, at, lay.fields.get("seq"), "<u8").astype(np.int64)
    return _Templated(u8, at, lay, spec.layout, seq)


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
    sizes = np.array([g.seq.size for g in groups], dtype=np.int64)
    ks = np.repeat(np.array([g.k for g in groups], dtype=np.int64), sizes)
    first = np.concatenate(([0], np.cumsum(sizes)[:-1])).tolist()  # each group's first block
    row = np.arange(seq.size) - np.repeat(np.array(first, dtype=np.int64), sizes)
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
        mine = slice(first[i], first[i] + g.seq.size)
        sel = kept[mine]
        rows = row[mine][sel]
        if rows.size == 0:
            continue
        at = out_start[mine][sel]  # first output sample of each of its kept blocks
        g.fill(_Blocks(time_s, valid, data, at, g.k), None if rows.size == g.seq.size else rows)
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
    period = next((p for p in periods if p > 0), None)
    if gaps:
        lost = sum(g.missing_blocks for g in gaps)
        problems.append(f"{len(gaps)} gap(s) in the block sequence, {lost} block(s) missing")
        _check_jumps(s, time_s, float(np.median(kb)), period)
    problems.extend(time_problems(time_s))
    names = next((g.names for g in groups if g.names), None)
    return Assembled(time_s, data, valid, tuple(gaps), names, period, tuple(problems))


def _block_windows(a: np.ndarray, k: int) -> np.ndarray:
    """Writable (n - k + 1, k, ...) view of a (n, ...) C-contiguous array: row i is a[i : i + k].

    Assigning rows at disjoint block starts copies whole blocks (one memcpy each) instead of
    scattering sample by sample.
    """
    n = a.shape[0]
    return np.ndarray((n - k + 1, k, *a.shape[1:]), a.dtype, a, 0, (a.strides[0], *a.strides))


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
    if time_s.size < 2 or (time_s[1:] > time_s[:-1]).all():
        return []
    bad = ~(np.diff(time_s) > 0)
    i = int(np.flatnonzero(bad)[0])
    return [
        f"device time is not increasing at {int(bad.sum())} step(s), first after sample {i} "
        f"(t = {float(time_s[i])!r} s, then {float(time_s[i + 1])!r} s)"
    ]
