"""What every export shares: the study it reads (``StudySource``), what it wrote
(``ExportResult``) and the staged output folder that replaces the old one only when complete."""

from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from pipeline.config.layout import TrialId
from pipeline.config.schema import ProtocolFile
from pipeline.config.study import Study
from pipeline.core.errors import UsageError


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote: the trial count, one line per trial it had to leave out, and
    notes on what it wrote differently (an EMG stream kept out of EDF)."""

    written: int
    skipped: tuple[str, ...]
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class StudySource:
    """A study to export: its folder, protocol and the trial files found (in trial order)."""

    study: Study
    protocol: ProtocolFile
    trials: dict[TrialId, Path]


def check_outdir(source: StudySource, out_dir: Path, protect: Iterable[Path] = ()) -> Path:
    """The resolved output folder; UsageError when it lies inside the study folder, or holds
    the study folder or a ``protect`` folder (an export replaces its folder whole)."""
    out = Path(out_dir).resolve()
    root = source.study.root.resolve()
    if out == root or root in out.parents:
        raise UsageError(f"{out}: the export folder must not be inside the study folder {root}")
    for keep in (root, *(Path(p).resolve() for p in protect)):
        if out in keep.parents:
            raise UsageError(f"{out}: the export folder must not contain {keep}")
    return out


def _only_files(folder: Path, suffixes: tuple[str, ...]) -> bool:
    """True when every file below ``folder`` ends in one of ``suffixes``."""
    return all(p.is_dir() or p.name.endswith(suffixes) for p in folder.rglob("*"))


def files_export(suffixes: tuple[str, ...]) -> Callable[[Path], bool]:
    """A test for an earlier export that writes only files ending in ``suffixes``."""
    return lambda folder: _only_files(folder, suffixes)


@contextmanager
def staged_outdir(
    source: StudySource,
    out_dir: Path,
    is_export: Callable[[Path], bool],
    *,
    force: bool = False,
    protect: Iterable[Path] = (),
) -> Iterator[Path]:
    """Yield a new folder to write the export into; on success it replaces ``out_dir``.

    ``out_dir`` may be absent, empty or an earlier export (``is_export``); any other folder
    needs ``force``. The old folder is removed only after the new one is complete and in
    place, and a failed export leaves ``out_dir`` as it was, so no stale file ever survives.
    """
    out = check_outdir(source, out_dir, protect)
    if out.exists() and not out.is_dir():
        raise UsageError(f"{out}: exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not (force or is_export(out)):
        raise UsageError(f"{out}: not empty and not an earlier export; give --force to replace it")
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".export", dir=out.parent))
    try:
        yield stage
        os.chmod(stage, 0o777 & ~_umask())
        if out.exists():
            old = stage.with_suffix(".old")
            os.replace(out, old)
            os.replace(stage, out)
            shutil.rmtree(old)
        else:
            os.replace(stage, out)
    finally:
        if stage.exists():
            shutil.rmtree(stage)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask
