"""The one label rule (pipeline.core.labels, pipeline.kinds.trials.trial_problems) for both study kinds."""

from __future__ import annotations

import pytest

from pipeline.config.layout import TrialId, parse_trial_filename
from pipeline.kinds import load_protocol
from pipeline.kinds.trials import expected_trials, trial_problems


@pytest.fixture(scope="module", params=["nesm-gamma", "armswing-induction"])
def protocol(request):
    return load_protocol(request.param)


def test_every_expected_trial_is_accepted_and_its_file_name_parses_back(protocol) -> None:
    trials = expected_trials(protocol, "sub-A1")
    assert len(trials) >= 6
    for t in trials:
        assert trial_problems(protocol, t, 1) == {}
        assert parse_trial_filename(t.filename) == t


@pytest.mark.parametrize(
    ("subject", "task", "condition", "run", "key"),
    [
        ("../x", "calib", "", 1, "subject"),
        ("sub-01/..", "calib", "", 1, "subject"),
        ("sub-", "calib", "", 1, "subject"),
        (1, "calib", "", 1, "subject"),
        ("sub-01", "a/b", "", 1, "task"),
        ("sub-01", "-x", "", 1, "task"),
        ("sub-01", "x--y", "", 1, "task"),
        ("sub-01", "calib", "Locked", 1, "condition"),
        ("sub-01", "calib", 3, 1, "condition"),
        ("sub-01", "calib", "", 0, "run"),
        ("sub-01", "calib", "", True, "run"),
        ("sub-01", "calib", "", "1", "run"),
    ],
)
def test_characters_and_types_are_refused_naming_the_value(
    subject, task, condition, run, key
) -> None:
    problems = trial_problems(None, TrialId(subject, task, condition), run)
    assert list(problems) == [key]
    value = {"subject": subject, "task": task, "condition": condition, "run": run}[key]
    assert repr(value) in problems[key]


def test_tasks_and_conditions_come_from_the_protocol(protocol) -> None:
    trials = expected_trials(protocol, "sub-01")
    with_condition = next(t for t in trials if t.condition)
    bare = TrialId("sub-01", with_condition.task)
    assert "needs one of" in trial_problems(protocol, bare, 1)["condition"]
    other = TrialId("sub-01", with_condition.task, "sideways")
    assert "is not a condition of task" in trial_problems(protocol, other, 1)["condition"]
    assert (
        "is not a task of protocol" in trial_problems(protocol, TrialId("sub-01", "x"), 1)["task"]
    )
    no_condition = [t for t in trials if not t.condition]
    for t in no_condition:  # calib, cor, mvc-*: none in the arm-swing kind
        moved = TrialId(t.subject, t.task, "locked")
        assert "belongs to no condition" in trial_problems(protocol, moved, 1)["condition"]
