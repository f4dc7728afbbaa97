"""The protocol's ``gaps.rate_tolerance_pct`` decides when a stream's rate excludes a trial."""

from __future__ import annotations

from dataclasses import replace

import pytest

from pipeline.core.errors import StageError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.trial import check_rates
from pipeline.recording.reader import load_recording

from .matrix import rewrite

TRIAL = "sub-01/sub-01_cond-locked_task-abd-frontal.mcap"


def _with_tolerance(protocol, pct: float):
    return replace(protocol, gaps=replace(protocol.gaps, rate_tolerance_pct=pct))


def test_rate_tolerance_of_the_protocol_is_applied(base, tmp_path) -> None:
    study, _ = base
    path = tmp_path / "trial.mcap"
    path.write_bytes((study / TRIAL).read_bytes())

    def slow_robot(topic, time_s, data, valid):  # 100 Hz -> 97 Hz: 3 % off
        if topic == "/robot/joints":
            time_s = time_s[0] + (time_s - time_s[0]) * 100 / 97
        return time_s, data, valid

    rewrite(path, streams=slow_robot)
    rec = load_recording(path)
    protocol = load_protocol("nesm-gamma")
    assert protocol.gaps.rate_tolerance_pct == 2.0  # the shipped default
    with pytest.raises(StageError, match=r"/robot/joints\]: measured rate 97 Hz") as err:
        check_rates(rec, protocol)
    assert err.value.code == "stream-rate-mismatch"
    check_rates(rec, _with_tolerance(protocol, 3.5))  # a wider tolerance accepts it
    with pytest.raises(StageError):
        check_rates(rec, _with_tolerance(protocol, 2.9))
    check_rates(load_recording(study / TRIAL), protocol)  # the untouched trial passes


def test_validate_applies_the_kinds_rate_rule(base, tmp_path) -> None:
    """``exocompat validate`` reports the trial ``run`` would exclude, through its study kind."""
    from pipeline.commands.validate import check_recording
    from pipeline.config.layout import parse_trial_filename

    study, _ = base
    path = tmp_path / TRIAL.split("/")[1]
    path.write_bytes((study / TRIAL).read_bytes())
    trial = parse_trial_filename(path.name)
    protocol = load_protocol("nesm-gamma")
    assert not [f for f in check_recording(path, trial, protocol) if f.severity == "error"]
    rewrite(path, streams=lambda topic, t, d, v: (t * 1.05 if topic == "/emg/raw" else t, d, v))
    errors = [f.message for f in check_recording(path, trial, protocol) if f.severity == "error"]
    assert len(errors) == 1 and errors[0].startswith("stream-rate-mismatch: ")
