"""A third study kind defined here and registered at run time runs end to end through the one
runner: its own protocol schema, trials, plan with a dependency, cohort step, tables and report.
Any special case of the shipped kinds in the runner makes this fail."""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial

import numpy as np
import pandas as pd
import pytest

from pipeline import kinds
from pipeline.cli import main
from pipeline.kinds.api import (
    QC_TABLE,
    ProtocolFile,
    StudyKind,
    TableSpec,
    Task,
    TaskResult,
    TrialId,
    TrialInput,
    build,
    make_table,
    run_trial,
)
from pipeline.recording.reader import load_recording
from pipeline.recording.writer import RecordingWriter
from pipeline.runner.study import run_study

META = {"condition": "", "run": "1", "protocol": "toy", "protocol_version": "0.1"}
LEVELS = {"sub-01": {"ref": 0.5, "a": 1.5, "b": 2.25}, "sub-02": {"ref": 1.0, "a": 1.25, "b": 4.0}}


@dataclass(frozen=True)
class Toy:
    tasks: tuple[str, ...]
    gain: float


@dataclass(frozen=True)
class ToyProtocol(ProtocolFile):
    toy: Toy


def mean_level(path, trial):
    """A trial's mean signal level (V): the payload and one row of levels.csv."""
    level = float(np.mean(load_recording(path).streams["/toy/signal"].data))
    row = {"subject": trial.subject, "task": trial.task, "level": level}
    return TaskResult(rows={"levels.csv": [row]}, payload=level)


def level_task(inp, *ref):
    """A trial's level, minus the subject's reference level for task trials."""
    result = run_trial(inp, partial(mean_level, inp.path, inp.trial))
    if ref and ref[0] is not None and result.payload is not None:
        result.rows["levels.csv"][0]["level"] -= ref[0]
    return result


def plan(protocol, subject, trials, file_hashes, cache_root):
    def inp(t):
        keys = (trials[t].name, file_hashes[str(trials[t])])
        return TrialInput(t, trials[t], "toy", keys, cache_root, protocol.sha256)

    ref = TrialId(subject, "ref")
    tasks = [Task(f"{subject}/ref", subject, level_task, (inp(ref),))] if ref in trials else []
    deps = tuple(t.key for t in tasks)  # task trials depend on the reference trial, if any
    tasks += [
        Task(f"{subject}/{t.task}", subject, level_task, (inp(t),), deps)
        for t in sorted(trials)
        if t != ref
    ]
    return tasks


def cohort(tables, protocol, inputs):
    summary = inputs.cached("toy-summary", ("levels.csv",), partial(summarise, tables, protocol))
    return {"summary.csv": summary}, []


def summarise(tables, protocol):
    """summary.csv: per task, the protocol's gain times the mean level over subjects."""
    levels = tables["levels.csv"]
    means = levels[levels["task"] != "ref"].groupby("task")["level"].mean()
    return pd.DataFrame({"task": means.index, "gain_level": protocol.toy.gain * means.to_numpy()})


def report(tables, protocol, out_dir, inputs):
    rows = tables["summary.csv"].to_html(index=False)
    (out_dir / "report.html").write_text(f"<h1>{inputs.result.study.name}</h1>{rows}")
    (out_dir / "report.pdf").write_bytes(b"%PDF-toy")


#: The tables the toy writes: columns and sort keys (no data dictionary: written without units).
TABLES = {
    "levels.csv": TableSpec("levels.csv", ("subject", "task", "level"), ("subject", "task")),
    "qc.csv": QC_TABLE,
}


def toy_table(name, rows):
    return make_table(TABLES[name], rows)


TOY = StudyKind(
    name="toy-levels",
    load_protocol=lambda file, table: build(file, table, ToyProtocol),
    expected_trials=lambda p, s: [TrialId(s, "ref"), *(TrialId(s, t) for t in p.toy.tasks)],
    required_topics=lambda p, trial: ("/toy/signal",),
    plan=plan,
    tables=("levels.csv", "qc.csv"),
    make_table=toy_table,
    table_specs=TABLES,
    cohort=cohort,
    cohort_tables=("summary.csv",),
    report=report,
)

PROTOCOL = """[protocol]
name = "toy"
version = "0.1"
kind = "toy-levels"
description = "constant signal levels"
reference_results = ""
[toy]
tasks = ["a", "b"]
gain = 2.0
"""


@pytest.fixture
def toy_study(tmp_path):
    kinds.register(TOY)
    study = tmp_path / "study"
    for subject, levels in LEVELS.items():
        (study / subject).mkdir(parents=True)
        for task, level in levels.items():
            path = study / subject / f"{subject}_task-{task}.mcap"
            meta = {"subject": subject, "task": task, **META}
            with RecordingWriter(path, trial=meta, devices={}) as w:
                w.add_stream(
                    "/toy/signal", kind="emg", channels=("x",), units=("V",), nominal_rate_hz=100.0
                )
                w.write_stream("/toy/signal", np.arange(50) / 100.0, np.full((50, 1), level))
    (study / "toy.toml").write_text(PROTOCOL)
    (study / "study.toml").write_text(
        '[study]\nname = "toy"\nprotocol = "toy.toml"\nsubjects = ["sub-01", "sub-02"]\n'
    )
    yield study
    kinds.unregister(TOY.name)


@pytest.mark.slow
@pytest.mark.parametrize("jobs", [1, 2])
def test_toy_kind_runs_through_the_one_runner(toy_study, tmp_path, jobs):
    out = tmp_path / "out"
    result = run_study(toy_study, out, jobs=jobs)
    levels = pd.read_csv(out / "tables" / "levels.csv")
    for subject, lv in LEVELS.items():
        got = levels[levels.subject == subject].set_index("task")["level"]
        assert got.to_dict() == {
            "a": lv["a"] - lv["ref"],
            "b": lv["b"] - lv["ref"],
            "ref": lv["ref"],
        }
    summary = pd.read_csv(out / "tables" / "summary.csv").set_index("task")["gain_level"]
    assert summary["b"] == 2.0 * np.mean([lv["b"] - lv["ref"] for lv in LEVELS.values()])
    assert result.n_errors == 0 and result.cache_misses == 6  # one per trial
    assert "<h1>toy</h1>" in (out / "report.html").read_text() and (out / "manifest.json").is_file()
    assert run_study(toy_study, out, jobs=jobs).cache_misses == 0  # the manifest verifies


@pytest.mark.slow
def test_toy_kind_through_the_command_and_its_qc(toy_study, tmp_path, capsys):
    (toy_study / "sub-02" / "sub-02_task-ref.mcap").unlink()
    (toy_study / "sub-01" / "sub-01_task-b.mcap").write_bytes(b"not a recording")
    out = tmp_path / "out"
    assert main(["run", str(toy_study), "--out", str(out), "--no-report", "--quiet"]) == 1
    qc = pd.read_csv(out / "tables" / "qc.csv", keep_default_na=False)
    assert sorted(zip(qc.subject, qc.task, qc.code, strict=True)) == [
        ("sub-01", "b", "unreadable"),
        ("sub-02", "ref", "missing-trial"),
    ]
    assert not (out / "report.html").exists() and "toy: 2 subjects" in capsys.readouterr().out
