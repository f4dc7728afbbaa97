"""The characters a trial label may hold: one rule for every place a label enters.

Labels become folder and file names (``STUDY/sub-01/sub-01_cond-locked_task-abd-frontal.mcap``)
and report text, so each is a BIDS-style label that cannot name a path: a subject is ``sub-``
and letters and digits (BIDS ``sub-<label>``), a task letters and digits in words joined by
single hyphens (the protocols' ``abd-frontal``, ``mvc-TD``, ``swing-1p00hz``), a condition lower
case letters, a run an integer >= 1. ``pipeline.kinds.trials.check_trial`` adds the protocol's rules
(which tasks and conditions it defines); ``import``, its batch files and BIDS sidecars,
``record``, ``synth`` and the study runner (``study.toml`` subjects) all apply this module.
"""

from __future__ import annotations

import re

SUBJECT = r"sub-[A-Za-z0-9]+"
TASK = r"[A-Za-z0-9]+(?:-[A-Za-z0-9]+)*"
CONDITION = r"[a-z]+"

SUBJECT_RE = re.compile(rf"^{SUBJECT}$")
_TASK_RE = re.compile(rf"^{TASK}$")
_CONDITION_RE = re.compile(rf"^{CONDITION}$")


def subject_problem(subject: object) -> str | None:
    """Why ``subject`` is not a subject label (the rule and the value), or None when it is."""
    if isinstance(subject, str) and SUBJECT_RE.match(subject):
        return None
    return (
        f"must be a label like sub-01 ('sub-' then letters and digits; no path separators), "
        f"got {subject!r}"
    )


def label_problems(subject: object, task: object, condition: object, run: object) -> dict:
    """key -> rule broken (naming the value) for each label that breaks this module's rule.

    condition: "" for a trial of no condition (calib, cor, mvc-<MUSCLE>).
    """
    problems = {}
    if (why := subject_problem(subject)) is not None:
        problems["subject"] = why
    if not (isinstance(task, str) and _TASK_RE.match(task)):
        problems["task"] = (
            f"must be a task name like 'abd-frontal' (letters and digits, words joined by '-'), "
            f"got {task!r}"
        )
    if not (isinstance(condition, str) and (condition == "" or _CONDITION_RE.match(condition))):
        problems["condition"] = (
            f"must be a condition name like 'locked' (lower-case letters), got {condition!r}"
        )
    if isinstance(run, bool) or not isinstance(run, int) or run < 1:
        problems["run"] = f"must be an integer >= 1, got {run!r}"
    return problems


def parse_run(text: object) -> object:
    """A run given as text (a command-line value, trial metadata) as an int when it is one, else
    unchanged, for ``label_problems`` to name."""
    return int(text) if isinstance(text, str) and text.isascii() and text.isdigit() else text
