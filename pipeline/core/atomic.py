"""Atomic output: write to a temporary file in the destination folder, then rename over the target.

An interrupted run therefore leaves either the previous file or the complete new one, never a
half-written table or report.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pandas as pd


@contextmanager
def atomic_path(target: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``target``; on success rename it to ``target``."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    # mkstemp creates 0600; give the output the permissions a plain open() would (0666 & ~umask).
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp_path, 0o666 & ~umask)
    try:
        yield tmp_path
        os.replace(tmp_path, target)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def write_bytes(target: str | os.PathLike, data: bytes) -> None:
    """Atomically write ``data`` to ``target``."""
    with atomic_path(target) as tmp:
        tmp.write_bytes(data)


def write_text(target: str | os.PathLike, text: str) -> None:
    """Atomically write UTF-8 ``text`` to ``target``."""
    write_bytes(target, text.encode("utf-8"))


def csv_text(table: pd.DataFrame) -> str:
    """A tidy table as CSV text: comma-separated, header row, ``.`` decimal, no index.

    Floats are written with Python's ``repr``: the shortest text that parses back to the same
    double, so the same inputs give the same bytes, no precision is lost between a result and its
    ground truth, and 1.1 reads ``1.1`` (not ``1.1000000000000001`` as with ``%.17g``).
    """
    return table.to_csv(index=False, lineterminator="\n", float_format=_shortest)


def _shortest(value: float) -> str:
    """The shortest decimal text that round-trips to ``value`` (``repr`` of the Python float)."""
    return repr(float(value))


def write_csv(target: str | os.PathLike, table: pd.DataFrame) -> str:
    """Atomically write ``table`` as CSV (see ``csv_text``); return the text written."""
    text = csv_text(table)
    write_text(target, text)
    return text
