"""Content-addressed result store under ``OUT/cache/store/``.

A result is stored under a key made of everything it depends on: the sha256 of each input
recording, the sha256 of the protocol settings its computation reads (``settings_sha256``: a
trial task names the sections its stage functions take; the cohort steps use the whole
protocol file), the package version and a fingerprint of the package's own source (so an edited
or patched installation never reuses results of other code). Touching one recording changes the
keys of exactly the results computed from it; editing one protocol section, those of the tasks
that read it; a new version or code invalidates all.

Each entry is JSON (``pipeline.runner.codec``: it cannot execute code when read) with the sha256 of its
bytes in a file beside it. An entry whose bytes do not match that hash, or that does not decode,
is recomputed and reported (``Cache.corrupt``), and so is one that cannot be written. Entries are written to a temporary name and
renamed into place, and no write ever removes another key, so several runs, studies or
machines may share one cache folder.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import json
import os
import stat
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TypeVar

from pipeline._version import __version__
from pipeline.core.atomic import write_bytes, write_text
from pipeline.runner import codec

T = TypeVar("T")

_CHUNK = 1 << 20
NOT_REGULAR = "not-a-regular-file"
_PACKAGE = Path(__file__).resolve().parents[1]  # pipeline/: every module, not only the runner


@functools.cache
def code_fingerprint() -> str:
    """sha256 over the package's Python sources and templates (names and bytes), hex."""
    h = hashlib.sha256(__version__.encode())
    for path in sorted(_PACKAGE.rglob("*")):
        if path.suffix in (".py", ".j2", ".css", ".proto") and "__pycache__" not in path.parts:
            h.update(str(path.relative_to(_PACKAGE)).encode())
            h.update(path.read_bytes())
    return h.hexdigest()


def file_sha256(path: Path) -> str:
    """Hex sha256 of a file's bytes, read in 1 MiB chunks (the file is opened read-only).

    A path that is not a regular file (a device, FIFO or socket, which would block or never
    end) is not opened: its "hash" is ``not-a-regular-file``, and reading it fails later with
    a clear error.
    """
    if not stat.S_ISREG(os.stat(path).st_mode):
        return NOT_REGULAR
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while chunk := fh.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()


def settings_sha256(protocol: object, names: Iterable[str]) -> str:
    """Hex sha256 of the protocol settings ``names`` (attributes of ``protocol``: sections such as
    ``emg``, fields such as ``conditions``, properties such as ``name``), name by name.

    Each value is rendered as sorted JSON (a dataclass as its fields); a ``Path`` value (the
    robot model file) counts by its file's sha256, so editing that file recomputes its readers.
    """
    parts = {}
    for name in sorted(set(names)):
        value = getattr(protocol, name)
        if isinstance(value, Path):
            value = file_sha256(value) if value.is_file() else f"absent: {value}"
        elif dataclasses.is_dataclass(value):
            value = dataclasses.asdict(value)
        parts[name] = value
    text = json.dumps(parts, sort_keys=True, default=str, allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


class Store:
    """JSON entries by key under ``root``: ``get(key)`` and ``put(key, value)``."""

    def __init__(self, root: Path):
        self.root = Path(root)

    def _paths(self, key: str) -> tuple[Path, Path]:
        entry = self.root / key[:2] / f"{key}.json"
        return entry, entry.with_suffix(".sha256")

    def get(self, key: str) -> object:
        """The value stored under ``key``; ``KeyError`` if absent, ``CorruptEntry`` if damaged."""
        entry, data = self._verified(key)
        try:
            return codec.loads(data)
        except codec.DecodeError as exc:
            raise CorruptEntry(f"{entry}: {exc}") from None

    def verify(self, key: str) -> None:
        """Check that ``key``'s entry exists and matches its recorded sha256, without decoding
        it; ``KeyError`` if absent, ``CorruptEntry`` if damaged (as ``get``)."""
        self._verified(key)

    def _verified(self, key: str) -> tuple[Path, bytes]:
        """(the entry's path, its bytes), once they match the recorded sha256."""
        entry, digest = self._paths(key)
        try:
            data = entry.read_bytes()
            recorded = digest.read_text(encoding="ascii").strip()
        except FileNotFoundError:
            raise KeyError(key) from None
        except (OSError, UnicodeDecodeError) as exc:
            raise CorruptEntry(f"{entry}: unreadable ({exc})") from None
        if hashlib.sha256(data).hexdigest() != recorded:
            raise CorruptEntry(f"{entry}: content does not match its recorded sha256")
        return entry, data

    def put(self, key: str, value: object) -> None:
        """Store ``value`` under ``key`` (entry first, then its hash: a reader never sees a
        hash without its entry; a torn pair fails verification and is recomputed)."""
        entry, digest = self._paths(key)
        data = codec.dumps(value).encode("utf-8")
        try:
            write_bytes(entry, data)
            write_text(digest, hashlib.sha256(data).hexdigest() + "\n")
        except OSError as exc:  # e.g. a directory where the entry goes
            raise UnwritableEntry(f"{entry}: cannot be stored ({exc.strerror or exc})") from None


class CorruptEntry(Exception):
    """A store entry that fails its sha256 or does not decode; the message names the file."""


class UnwritableEntry(CorruptEntry):
    """A store entry that cannot be written (its path is a folder, the disk refused)."""


class Cache:
    """Results keyed by their inputs in a ``Store``; ``root=None`` disables caching.

    ``corrupt`` lists a message for each damaged entry met (each was recomputed).
    """

    def __init__(self, root: Path | None, protocol_sha256: str):
        """``protocol_sha256``: the protocol settings every key holds: ``settings_sha256`` of
        what the computations read, or the whole protocol file's sha256."""
        self.store = Store(root / "store") if root is not None else None
        self.protocol_sha256 = protocol_sha256
        self.hits = 0
        self.misses = 0
        self.corrupt: list[str] = []

    def key(self, kind: str, input_hashes: list[str]) -> str:
        parts = [kind, self.protocol_sha256, code_fingerprint(), *input_hashes]
        return hashlib.sha256("\n".join(parts).encode()).hexdigest()

    def get_or_compute(self, kind: str, input_hashes: list[str], fn: Callable[[], T]) -> T:
        """The cached result for these inputs, or ``fn()`` (stored for next time)."""
        if self.store is None:
            self.misses += 1
            return fn()
        key = self.key(kind, input_hashes)
        try:
            value = self.store.get(key)
            self.hits += 1
            return value
        except KeyError:
            pass
        except CorruptEntry as exc:
            self.corrupt.append(f"{exc}; recomputed")
        self.misses += 1  # counted before fn() runs: a failing computation is a miss too
        value = fn()
        try:
            self.store.put(key, value)
        except UnwritableEntry as exc:  # a store fault never changes a result
            self.corrupt.append(f"{exc}; recomputed, not kept")
        return value
