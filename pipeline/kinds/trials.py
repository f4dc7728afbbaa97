"""A protocol's trials: the ones its kind expects, their topics, and a study folder against them.

The protocol-aware half of the study layout (``pipeline.config.layout`` holds the file names):
each question goes to the protocol's kind through the registry.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.config.layout import Discovery, TrialId, parse_trial_filename
from pipeline.config.schema import ProtocolFile
from pipeline.core import labels
from pipeline.core.errors import UsageError
from pipeline.kinds import of


def expected_trials(protocol: ProtocolFile, subject: str) -> list[TrialId]:
    """Every trial the protocol asks of one subject, as its study kind lists them."""
    return of(protocol).expected_trials(protocol, subject)


def required_topics(protocol: ProtocolFile, trial: TrialId) -> tuple[str, ...]:
    """The recording topics a trial needs for its analysis (docs/recording-format.md)."""
    return of(protocol).required_topics(protocol, trial)


def trial_problems(
    protocol: ProtocolFile | None, trial: TrialId, run: object = 1
) -> dict[str, str]:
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


def check_trial(protocol: ProtocolFile | None, trial: TrialId, run: object, where) -> None:
    """``UsageError`` listing every label of the trial that breaks the rule (``trial_problems``).

    where: label key -> how the user gave it, e.g. ``--subject`` or ``IMPORT.toml:trial[0].task``.
    """
    problems = trial_problems(protocol, trial, run)
    if problems:
        raise UsageError("\n".join(f"{where(k)}: {rule}" for k, rule in problems.items()))


def discover_trials(
    study_root: Path, protocol: ProtocolFile, subjects: tuple[str, ...]
) -> Discovery:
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
