"""Study-folder layout: BIDS-style trial file names (docs/recording-format.md).

``STUDY/sub-01/sub-01_cond-unlocked_task-abd-frontal.mcap``; trials that belong to no condition
(calib, cor, mvc-<MUSCLE>) drop the ``cond-`` part: ``sub-01_task-cor.mcap``.
"""

from __future__ import annotations

import os
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from pipeline.core import labels
from pipeline.core.errors import StudyError

# The file name is made of the labels' own rule (pipeline.core.labels), so a name parses back.
_NAME_RE = re.compile(
    rf"^(?P<subject>{labels.SUBJECT})(?:_cond-(?P<condition>{labels.CONDITION}))?"
    rf"_task-(?P<task>{labels.TASK})\.mcap$"
)


@dataclass(frozen=True, order=True)
class TrialId:
    """One trial of a study. ``condition`` is empty for calib, cor and mvc trials."""

    subject: str
    task: str
    condition: str = ""

    @property
    def filename(self) -> str:
        cond = f"_cond-{self.condition}" if self.condition else ""
        return f"{self.subject}{cond}_task-{self.task}.mcap"

    def path(self, study_root: Path) -> Path:
        return Path(study_root) / self.subject / self.filename

    @property
    def label(self) -> str:
        """Short label for logs and qc rows, e.g. ``sub-01 locked abd-frontal``."""
        return " ".join(x for x in (self.subject, self.condition, self.task) if x)


def parse_trial_filename(name: str) -> TrialId | None:
    """The trial a file name denotes, or None when it does not follow the naming scheme."""
    m = _NAME_RE.match(name)
    if m is None:
        return None
    return TrialId(m["subject"], m["task"], m["condition"] or "")


def recording_trial(name: str, metadata: Mapping[str, str]) -> TrialId:
    """The trial of a recording: named by its file ``name`` (the study layout), else by its
    ``trial`` metadata record (subject, task, condition; "" where absent)."""
    named = parse_trial_filename(name)
    if named is not None:
        return named
    m = metadata
    return TrialId(m.get("subject", ""), m.get("task", ""), m.get("condition", ""))


def check_inside(root: Path, path: Path) -> Path:
    """``path`` resolved (symlinks included); ``StudyError`` when that lies outside ``root``.

    Labels are checked where they enter; this is the last line before a write, so that no
    label, symlinked subject folder or ``..`` can place a file outside the study or OUT.
    """
    resolved_root = Path(root).resolve()
    resolved = Path(path).resolve()
    if resolved != resolved_root and resolved_root not in resolved.parents:
        raise StudyError(f"{path}: resolves to {resolved}, outside {resolved_root}; not written")
    return resolved


@dataclass(frozen=True)
class Discovery:
    """What a study folder holds against what its protocol expects."""

    found: dict[TrialId, Path]
    missing: tuple[TrialId, ...]
    unexpected: tuple[Path, ...]


def check_out_dir(study_root: Path, out_dir: Path) -> Path:
    """The resolved output folder, created; ``StudyError`` (one line) when it cannot be used.

    Refused: the study folder itself, a folder that contains it or lies anywhere inside it (raw
    recordings are never written beside), a path that is a file, and a folder that cannot be
    created or written (``/dev/null/x``, ``/proc/x``, read-only or immutable).
    """
    study_root = Path(study_root).resolve()
    out = Path(out_dir).resolve()
    if out == study_root or out in study_root.parents:
        raise StudyError(f"{out}: the output folder must not be or contain the study folder")
    if study_root in out.parents:
        raise StudyError(
            f"{out}: the output folder is inside the study folder {study_root}; "
            "choose a folder outside it (raw recordings are never written beside)"
        )
    if out.exists() and not out.is_dir():
        raise StudyError(f"{out}: the output path exists and is not a folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".exocompat-write-test.", dir=out)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise StudyError(f"{out}: cannot write the output folder ({exc.strerror or exc})") from None
    return out
