"""One trial as a task: the cache lookup and the error guard every kind's trial tasks share.

``run_trial(trial_input, compute)`` answers from the result store (``pipeline.runner.cache``) or runs
``compute()``, and turns a fault into qc rows instead of a crash: an ``ExocompatError`` (a bad
recording) becomes an ``error`` row with its code, any other exception (a defect of exocompat)
an ``internal-error`` row and a traceback for ``errors.log``. A damaged store entry is recomputed
and reported as an ``info`` row (``cache-entry-corrupt``).
"""

from __future__ import annotations

import traceback
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from pipeline.config.layout import TrialId
from pipeline.core.errors import ExocompatError
from pipeline.results.tables import qc_row
from pipeline.runner.cache import Cache
from pipeline.runner.plan import TaskResult


@dataclass(frozen=True)
class TrialInput:
    """What a trial task needs to find its result: the trial, its file and its cache key.

    ``stage`` names the qc stage and the cache kind (``calibrate``, ``task``); ``keys`` are the
    file name, the file's sha256 and the sha256 of each trial it depends on; ``cache_root`` is
    ``OUT/cache`` (``None``: no cache); ``settings_sha256`` is part of the key: the sha256 of the
    protocol settings the task's stage functions read (``pipeline.runner.cache.settings_sha256``), so
    editing any other setting reuses the result.
    """

    trial: TrialId
    path: Path
    stage: str
    keys: tuple[str, ...]
    cache_root: Path | None
    settings_sha256: str


def task_key(trial: TrialId) -> str:
    """A trial task's key in the plan, unique in the study: ``sub-01/sub-01_task-calib``."""
    return f"{trial.subject}/{trial.filename.removesuffix('.mcap')}"


def run_trial(inp: TrialInput, compute: Callable[[], object]) -> TaskResult:
    """The trial's result (``compute()`` returns an object with ``rows`` and ``payload``)."""
    cache = Cache(inp.cache_root, inp.settings_sha256)
    result = TaskResult()
    try:
        outcome = cache.get_or_compute(inp.stage, list(inp.keys), compute)
    except ExocompatError as exc:
        code = getattr(exc, "code", "unreadable")
        result.rows["qc.csv"] = [error_row(inp, code, _with_path(inp.path, str(exc)))]
    except Exception as exc:  # a bug met on this trial's data: keep the rest of the study going
        result.tracebacks.append(f"{inp.path} ({inp.stage}):\n{traceback.format_exc()}")
        message = (
            f"{inp.path}: internal error {type(exc).__name__}: {exc} (a defect of exocompat, not "
            "of the recording; the traceback is in errors.log beside the tables - please report it)"
        )
        result.rows["qc.csv"] = [error_row(inp, "internal-error", message)]
    else:
        result.rows = {table: list(rows) for table, rows in outcome.rows.items()}
        result.payload = outcome.payload
    corrupt = corrupt_rows(cache, inp.trial.subject)
    if corrupt:
        result.rows.setdefault("qc.csv", []).extend(corrupt)
    result.cache_hits, result.cache_misses = cache.hits, cache.misses
    return result


def error_row(inp: TrialInput, code: str, message: str) -> dict:
    """A qc ``error`` row of this trial's stage."""
    t = inp.trial
    return qc_row(t.subject, t.task, t.condition, inp.stage, "error", code, message)


def corrupt_rows(cache: Cache, subject: str) -> list[dict]:
    """One qc ``info`` row per damaged cache entry the cache met (each was recomputed)."""
    return [
        qc_row(subject, "", "", "cache", "info", "cache-entry-corrupt", message)
        for message in cache.corrupt
    ]


def _with_path(path: Path, message: str) -> str:
    return message if str(path) in message else f"{path}: {message}"
