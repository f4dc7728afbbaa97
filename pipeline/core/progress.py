"""Progress on long work: a bar per stage on a terminal, plain log lines otherwise.

Everything goes to stderr so that stdout stays clean for data (``--json`` output, summaries).
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """``start(stage, total)``, ``advance(item)`` per finished item, ``finish()``.

    ``quiet`` prints nothing; on a non-terminal stream each item is one log line.
    """

    def __init__(self, quiet: bool = False, stream: TextIO | None = None):
        self.quiet = quiet
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.stage, self.total, self.done, self.t0 = "", 0, 0, 0.0

    def start(self, stage: str, total: int) -> None:
        self.stage, self.total, self.done, self.t0 = stage, total, 0, time.monotonic()
        self._draw("")

    def advance(self, item: str) -> None:
        self.done += 1
        self._draw(item)

    def note(self, text: str) -> None:
        """One line of information between stages (the Dask dashboard's address)."""
        if not self.quiet:
            self.stream.write(f"{text}\n")
            self.stream.flush()

    def finish(self) -> None:
        if not self.quiet and self.tty:
            self.stream.write("\n")
            self.stream.flush()

    def _draw(self, item: str) -> None:
        if self.quiet:
            return
        elapsed = time.monotonic() - self.t0
        if self.tty:
            width = 30
            filled = int(width * self.done / max(self.total, 1))
            bar = "#" * filled + "-" * (width - filled)
            self.stream.write(
                f"\r{self.stage:<12} [{bar}] {self.done}/{self.total} {elapsed:6.1f} s {item:<16}"
            )
        elif item:
            self.stream.write(
                f"[{self.stage}] {item} done ({self.done}/{self.total}, {elapsed:.1f} s)\n"
            )
        self.stream.flush()
