"""The trials an export reads: a study folder, its protocol and the recordings it holds."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from pipeline.errors import StudyError, UsageError
from pipeline.layout import TrialId, discover_trials
from pipeline.protocol import Protocol, Study, load_protocol, load_study


@dataclass(frozen=True)
class ExportResult:
    """What an export wrote: the trial count, and one line per trial it had to leave out."""

    written: int
    skipped: tuple[str, ...]


@dataclass(frozen=True)
class StudySource:
    """A study to export: its folder, protocol and the trial files found (in trial order)."""

    study: Study
    protocol: Protocol
    trials: dict[TrialId, Path]


def open_study(study_root: Path) -> StudySource:
    """Load ``study_root``; StudyError when it is not a reference-protocol study with trials."""
    study = load_study(study_root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    if not isinstance(protocol, Protocol):
        raise StudyError(
            f"{study.root}: protocol {study.protocol_ref!r} is of kind "
            f"{protocol.protocol.kind!r}; export supports the reference protocol's studies only"
        )
    disc = discover_trials(study.root, protocol, study.subjects)
    if not disc.found:
        raise StudyError(f"{study.root}: no trial recordings found to export")
    return StudySource(study, protocol, dict(sorted(disc.found.items())))


def check_outdir(source: StudySource, out_dir: Path) -> Path:
    """The resolved output folder; UsageError when it lies inside the study folder."""
    out = Path(out_dir).resolve()
    root = source.study.root
    if out == root or root in out.parents:
        raise UsageError(f"{out}: the export folder must not be inside the study folder {root}")
    return out
