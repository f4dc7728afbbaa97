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

from pipeline.core import labels
from pipeline.core.errors import StudyError, UsageError
from pipeline.kinds.shoulder.protocol import Protocol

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


def expected_trials(protocol: Protocol, subject: str) -> list[TrialId]:
    """Every trial the protocol asks of one subject, as its study kind lists them."""
    from pipeline import kinds

    return kinds.of(protocol).expected_trials(protocol, subject)


def required_topics(protocol: Protocol, trial: TrialId) -> tuple[str, ...]:
    """The recording topics a trial needs for its analysis (docs/recording-format.md)."""
    from pipeline import kinds

    return kinds.of(protocol).required_topics(protocol, trial)


def trial_problems(protocol: Protocol | None, trial: TrialId, run: object = 1) -> dict[str, str]:
    """label key (subject, task, condition, run) -> the rule it breaks, naming the value.

    The characters first (``pipeline.core.labels``), then the protocol (None: characters only): the
    task must be one it defines, with a condition exactly where its trials have one (``cor``
    takes none, ``abd-frontal`` one of the protocol's conditions).
    """
    problems = labels.label_problems(trial.subject, trial.task, trial.condition, run)
    if protocol is None or problems.keys() & {"subject", "task", "condition"}:
        return problems
    expected = expected_trials(protocol, trial.subject)
    if trial in expected:
        return problems
    tasks = sorted({t.task for t in expected})
    conditions = sorted({t.condition for t in expected if t.task == trial.task})
    if not conditions:
        problems["task"] = (
            f"{trial.task!r} is not a task of protocol {protocol.name} (one of {', '.join(tasks)})"
        )
    elif conditions == [""]:
        problems["condition"] = (
            f"task {trial.task} belongs to no condition, got {trial.condition!r}"
        )
    elif not trial.condition:
        problems["condition"] = f"task {trial.task} needs one of {', '.join(conditions)}"
    else:
        problems["condition"] = (
            f"{trial.condition!r} is not a condition of task {trial.task} in protocol "
            f"{protocol.name} (one of {', '.join(c for c in conditions if c)})"
        )
    return problems


def check_trial(protocol: Protocol | None, trial: TrialId, run: object, where) -> None:
    """``UsageError`` listing every label of the trial that breaks the rule (``trial_problems``).

    where: label key -> how the user gave it, e.g. ``--subject`` or ``IMPORT.toml:trial[0].task``.
    """
    problems = trial_problems(protocol, trial, run)
    if problems:
        raise UsageError("\n".join(f"{where(k)}: {rule}" for k, rule in problems.items()))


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
