"""The trials an export reads: a study folder, its protocol and the recordings it holds."""

from __future__ import annotations

from pathlib import Path

from pipeline import kinds
from pipeline.config.study import load_study
from pipeline.core.errors import StudyError
from pipeline.export.staging import StudySource
from pipeline.kinds import load_protocol
from pipeline.kinds.trials import discover_trials


def open_study(study_root: Path) -> StudySource:
    """Load ``study_root``; StudyError when its kind's studies are not exported (no
    ``StudyKind.interchange``) or it holds no trials."""
    study = load_study(study_root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    kinds.interchange(protocol, "be exported")
    disc = discover_trials(study.root, protocol, study.subjects)
    if not disc.found:
        raise StudyError(f"{study.root}: no trial recordings found to export")
    return StudySource(study, protocol, dict(sorted(disc.found.items())))
