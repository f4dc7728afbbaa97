"""The arguments of ``run_study`` checked before anything runs, as numpy and scipy check theirs:
a ``TypeError`` or ``ValueError`` naming the argument, never a deep error or a silent guess
(``subjects="sub-01"`` would otherwise be read as the subjects ``s``, ``u``, ``b``...)."""

from __future__ import annotations

import os

from pipeline.core.progress import Progress
from pipeline.runner.execute import Executor

FORMATS = ("csv", "parquet")


def check_run_arguments(
    study_root, out_dir, *, jobs, progress, representative, command, formats, executor, subjects
) -> None:
    """Raise TypeError/ValueError naming the first argument of ``run_study`` that is wrong."""
    for name, value in (("study_root", study_root), ("out_dir", out_dir)):
        if not isinstance(value, str | os.PathLike):
            raise TypeError(f"{name} must be a path (str or PathLike), not {type(value).__name__}")
    if jobs is not None:
        if isinstance(jobs, bool) or not isinstance(jobs, int):
            raise TypeError(f"jobs must be an int or None, not {type(jobs).__name__}")
        if jobs < 1:
            raise ValueError(f"jobs must be at least 1 (None: one per core), got {jobs}")
    if progress is not None and not isinstance(progress, Progress):
        raise TypeError(f"progress must be a Progress or None, not {type(progress).__name__}")
    if representative is not None and not isinstance(representative, str):
        raise TypeError(
            f"representative must be a subject label, not {type(representative).__name__}"
        )
    if command is not None and not _strings(command):
        raise TypeError("command must be a list of str (a command line)")
    _check_labels("formats", formats, "csv", FORMATS)
    if not formats:
        raise ValueError("formats must name at least one format, e.g. ('csv',)")
    if executor is not None and not isinstance(executor, Executor):
        raise TypeError(
            f"executor must be an Executor (pipeline.runner.execute.Executor, e.g. "
            f"Executor('dask')) or None, not {type(executor).__name__}"
        )
    if subjects is not None:
        _check_labels("subjects", subjects, "sub-01")
        if not subjects:
            raise ValueError("subjects must name at least one subject (None: every subject)")


def _strings(values) -> bool:
    return isinstance(values, list | tuple) and all(isinstance(v, str) for v in values)


def _check_labels(name: str, values, example: str, allowed: tuple[str, ...] = ()) -> None:
    """TypeError unless ``values`` is a list or tuple of str (a str alone would be split into
    letters); ValueError for a value not in ``allowed`` (when given)."""
    if isinstance(values, str) or not _strings(values):
        raise TypeError(
            f"{name} must be a tuple or list of str, e.g. ({example!r},), not "
            f"{type(values).__name__} {_short(values)}"
        )
    unknown = [v for v in values if allowed and v not in allowed]
    if unknown:
        raise ValueError(f"{name}: unknown {unknown}; choose from {', '.join(allowed)}")


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
