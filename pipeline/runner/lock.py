"""One run at a time into an output folder: an exclusive ``flock`` on ``OUT/.exocompat.lock``.

Two runs into one OUT would interleave their writes: a ``--subjects sub-01 --force`` run that
ends while a full run is in its cohort step replaces the streamed tables, and the full run's
manifest then vouches for them. ``out_lock(out)`` takes the lock for the whole run or refuses
at once (``UsageError``, one line, nothing written). The kernel drops a ``flock`` when its
holder dies, so a killed run leaves no stale lock; the file itself stays (it is empty).

Processes forked while the lock is held (the local pool's workers) close their copy of the
descriptor at once: the lock is the run's, and a worker orphaned by a killed run must not keep
OUT locked. Where the OS has no ``fcntl`` (Windows) runs are not locked.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from pipeline.core.errors import UsageError

try:
    import fcntl
except ImportError:  # Windows
    fcntl = None

LOCK_NAME = ".exocompat.lock"
_held: set[int] = set()  # descriptors of the locks this process holds


def _close_in_child() -> None:
    for fd in _held:
        os.close(fd)
    _held.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_close_in_child)


@contextmanager
def out_lock(out_dir: Path) -> Iterator[None]:
    """Hold the exclusive lock of ``out_dir`` (an existing folder) while the block runs;
    ``UsageError`` at once when another run holds it."""
    if fcntl is None:
        yield
        return
    path = Path(out_dir) / LOCK_NAME
    fd = os.open(path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise UsageError(
            f"{out_dir}: another exocompat run is writing into this output folder; wait for it "
            "to finish or choose another --out"
        ) from None
    except OSError as exc:  # a file system without locks (some network mounts)
        os.close(fd)
        raise UsageError(f"{path}: cannot lock the output folder ({exc.strerror or exc})") from None
    _held.add(fd)
    try:
        yield
    finally:
        _held.discard(fd)
        os.close(fd)  # releases the lock
