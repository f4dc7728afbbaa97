"""Study-folder layout: BIDS-style trial file names (docs/recording-format.md).

``STUDY/sub-01/sub-01_cond-unlocked_task-abd-frontal.mcap``; trials that belong to no condition
(calib, cor, mvc-<MUSCLE>) drop the ``cond-`` part: ``sub-01_task-cor.mcap``.
"""

from __future__ import annotations

import os
import re
import tempfile
from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import StudyError
from pipeline.protocol import Protocol

_NAME_RE = re.compile(
    r"^(?P<subject>sub-[A-Za-z0-9]+)(?:_cond-(?P<condition>[a-z]+))?_task-(?P<task>[A-Za-z0-9-]+)"
    r"\.mcap$"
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


def expected_trials(protocol: Protocol, subject: str) -> list[TrialId]:
    """Every trial the protocol asks of one subject, as its study kind lists them."""
    from pipeline import kinds

    return kinds.of(protocol).expected_trials(protocol, subject)


def required_topics(protocol: Protocol, trial: TrialId) -> tuple[str, ...]:
    """The recording topics a trial needs for its analysis (docs/recording-format.md)."""
    from pipeline import kinds

    return kinds.of(protocol).required_topics(protocol, trial)


@dataclass(frozen=True)
class Discovery:
    """What a study folder holds against what its protocol expects."""

    found: dict[TrialId, Path]
    missing: tuple[TrialId, ...]
    unexpected: tuple[Path, ...]


def discover_trials(study_root: Path, protocol: Protocol, subjects: tuple[str, ...]) -> Discovery:
    """Match the ``.mcap`` files of each subject folder with the protocol's expected trials.

    Files that do not follow the naming scheme, belong to another subject or to a trial the
    protocol does not define are ``unexpected``; they are reported, never read.
    """
    study_root = Path(study_root)
    found: dict[TrialId, Path] = {}
    missing: list[TrialId] = []
    unexpected: list[Path] = []
    for subject in subjects:
        expected = expected_trials(protocol, subject)
        wanted = set(expected)
        folder = study_root / subject
        present = sorted(folder.glob("*.mcap")) if folder.is_dir() else []
        for path in present:
            trial = parse_trial_filename(path.name)
            if trial in wanted:
                found[trial] = path
            else:
                unexpected.append(path)
        missing += [t for t in expected if t not in found]
    return Discovery(found=found, missing=tuple(missing), unexpected=tuple(unexpected))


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
