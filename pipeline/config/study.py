"""The study folder's ``study.toml``: the study's name, its protocol and its subjects."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pipeline.config.schema import read_toml
from pipeline.core.errors import StudyError
from pipeline.core.labels import SUBJECT_RE


@dataclass(frozen=True)
class Study:
    """A study folder: ``study.toml`` names the protocol and lists the subjects."""

    root: Path
    name: str
    protocol_ref: str
    subjects: tuple[str, ...]
    rejected_subjects: tuple[tuple[str, str], ...] = ()  # (label as written, reason)
    synthetic: dict = field(default_factory=dict)

    def subject_dir(self, subject: str) -> Path:
        return self.root / subject


def load_study(root: str | Path) -> Study:
    """Read ``root/study.toml``; raise ``StudyError`` for a missing file, key or unsafe subject."""
    root = Path(root)
    path = root / "study.toml"
    if not root.is_dir():
        raise StudyError(f"{root}: not a study folder (no such directory)")
    if not path.is_file():
        raise StudyError(f"{path}: missing (a study folder needs study.toml naming its protocol)")
    table, _ = read_toml(path, StudyError)
    study = table.get("study")
    if not isinstance(study, dict):
        raise StudyError(f"{path}:study: missing table [study]")
    unknown = set(study) - {"name", "protocol", "subjects"}
    if unknown:
        raise StudyError(f"{path}:study.{sorted(unknown)[0]}: unknown key")
    for key in ("protocol", "subjects"):
        if key not in study:
            raise StudyError(f"{path}:study.{key}: missing key")
    subjects = study["subjects"]
    if not isinstance(subjects, list) or not subjects:
        raise StudyError(f"{path}:study.subjects: must be a non-empty list of subject labels")
    accepted, rejected = [], []
    for i, s in enumerate(subjects):
        # Subject labels become folder names and report text: only BIDS-safe labels are accepted,
        # so no label can name a path outside the study folder. A bad label excludes that subject
        # (the runner reports it in qc.csv), not the whole study.
        if not isinstance(s, str) or not SUBJECT_RE.match(s):
            rejected.append(
                (
                    str(s),
                    f"{path}:study.subjects[{i}]: {str(s)!r} is not a subject label like 'sub-01' "
                    "(letters and digits after 'sub-'; no path separators)",
                )
            )
        elif s in accepted:
            raise StudyError(f"{path}:study.subjects[{i}]: duplicate subject label {s!r}")
        else:
            accepted.append(s)
    return Study(
        root=root.resolve(),
        name=str(study.get("name", root.name)),
        protocol_ref=str(study["protocol"]),
        subjects=tuple(accepted),
        rejected_subjects=tuple(rejected),
        synthetic=dict(table.get("synthetic", {})),
    )
