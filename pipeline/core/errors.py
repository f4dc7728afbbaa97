"""Exceptions for expected faults: each carries a message a user can act on and an exit code.

The CLI prints the message of any ``ExocompatError`` without a traceback and exits with its
``exit_code``; anything else is a bug and keeps its traceback.
"""

from __future__ import annotations


class ExocompatError(Exception):
    """Base class for expected faults (bad input, bad configuration)."""

    exit_code = 2


class UsageError(ExocompatError):
    """Wrong command-line use: a missing path, an incompatible option."""


class ProtocolError(ExocompatError):
    """A protocol or device-model file breaks a rule; the message names ``file:key`` and the rule."""


class StudyError(ExocompatError):
    """A study folder cannot be used as a whole (no study.toml, unknown protocol, unsafe path)."""


class RecordingError(ExocompatError):
    """A recording cannot be read; the message names the file, the stream and the reason."""

    exit_code = 1

    def __init__(self, path, reason: str, stream: str | None = None):
        self.path = str(path)
        self.stream = stream
        self.reason = reason
        where = f"{self.path}" + (f" [{stream}]" if stream else "")
        super().__init__(f"{where}: {reason}")


class StageError(ExocompatError):
    """A stage cannot process one trial; becomes an ``error`` row of qc.csv, not a crash.

    ``code`` is a short stable identifier (e.g. ``sync-event-missing``) used in qc.csv.
    """

    exit_code = 1

    def __init__(self, code: str, message: str):
        self.code = code
        super().__init__(message)
