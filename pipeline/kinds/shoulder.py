"""The shoulder-compatibility study (Pan et al., IEEE TNSRE 2023) as a plan of trial tasks.

Per subject: the calib trial (tracker calibration), the cor trial (GH centre) and one MVC trial
per muscle; then every task trial, which needs all of them (sync, kinematics, segmentation,
EMG in % MVC); then the subject's metrics against baseline, which need the task trials. Each
trial task is cached by its file name, its sha256 and the sha256s of the trials it depends on.
"""

from __future__ import annotations

from dataclasses import replace
from functools import partial
from pathlib import Path

from pipeline import analysis
from pipeline.layout import TrialId
from pipeline.protocol import Protocol
from pipeline.runner.plan import Task, TaskResult
from pipeline.runner.trial import TrialInput, error_row, run_trial


def plan(
    protocol: Protocol,
    subject: str,
    trials: dict[TrialId, Path],
    file_hashes: dict[str, str],
    cache_root: Path | None,
) -> list[Task]:
    """One subject's tasks in order: calib, cor, mvc-<M>, the task trials, the metrics.

    ``trials`` maps each trial found for the subject to its file; ``file_hashes`` maps each file
    (str path) to its sha256. A missing trial has no task; its dependents get ``None``.
    """
    hashes = {t: file_hashes[str(p)] for t, p in trials.items()}

    def trial_input(trial: TrialId, stage: str, deps: list[TrialId]) -> TrialInput:
        # The file name is part of the key: identical bytes filed as another trial (a copied
        # calib) must be checked as that trial, not answered with the original's result.
        keys = (trials[trial].name, hashes[trial], *[hashes.get(d, "absent") for d in deps])
        return TrialInput(trial, trials[trial], stage, keys, cache_root, protocol.sha256)

    calib_t, cor_t = TrialId(subject, "calib"), TrialId(subject, "cor")
    mvc_trials = [TrialId(subject, t) for t in protocol.mvc_tasks()]
    muscles = protocol.devices.emg.muscles
    tasks: list[Task] = []
    roles: dict[str, str] = {}  # task key -> the role its payload plays for a task trial
    if calib_t in trials:
        tasks.append(
            Task(
                _key(calib_t),
                subject,
                calib_task,
                (trial_input(calib_t, "calibrate", []), protocol),
            )
        )
        roles[_key(calib_t)] = "calib"
    if cor_t in trials:
        tasks.append(
            Task(_key(cor_t), subject, cor_task, (trial_input(cor_t, "ghfit", []), protocol))
        )
        roles[_key(cor_t)] = "cor"
    for trial, muscle in zip(mvc_trials, muscles, strict=True):
        if trial in trials:
            inp = trial_input(trial, "mvc", [])
            tasks.append(Task(_key(trial), subject, mvc_task, (inp, protocol, muscle)))
            roles[_key(trial)] = f"mvc:{muscle}"
    deps = [calib_t, cor_t, *mvc_trials]
    done: list[tuple[str, str]] = []  # (task, condition) of each task trial, in plan order
    for task in protocol.tasks:
        for condition in protocol.conditions:
            trial = TrialId(subject, task, condition)
            if trial in trials:
                args = (trial_input(trial, "task", deps), protocol, tuple(roles.values()))
                tasks.append(Task(_key(trial), subject, task_trial, args, tuple(roles)))
                done.append((task, condition))
    summaries = tuple(_key(TrialId(subject, t, c)) for t, c in done)
    args = (subject, protocol, tuple(done))
    tasks.append(Task(f"{subject}/metrics", subject, metrics_task, args, summaries))
    return tasks


def _key(trial: TrialId) -> str:
    return f"{trial.subject}/{trial.filename.removesuffix('.mcap')}"


def calib_task(inp: TrialInput, protocol: Protocol) -> TaskResult:
    """The calib trial: the tracker-to-robot calibration (payload) and calibration rows."""
    return run_trial(inp, partial(analysis.analyse_calib, inp.path, protocol))


def cor_task(inp: TrialInput, protocol: Protocol) -> TaskResult:
    """The cor trial: the GH centre sphere fit (payload) and calibration rows."""
    return run_trial(inp, partial(analysis.analyse_cor, inp.path, protocol))


def mvc_task(inp: TrialInput, protocol: Protocol, muscle: str) -> TaskResult:
    """One muscle's MVC trial: its MVC amplitude (payload) and emg_mvc rows."""
    return run_trial(inp, partial(analysis.analyse_mvc, inp.path, protocol, muscle))


def task_trial(inp: TrialInput, protocol: Protocol, roles: tuple[str, ...], *deps) -> TaskResult:
    """One task trial; ``deps`` are the payloads of the trials named by ``roles`` (``calib``,
    ``cor``, ``mvc:<muscle>``). Without calibration or GH centre it is excluded."""
    given = dict(zip(roles, deps, strict=True))
    calib, gh = given.get("calib"), given.get("cor")
    if calib is None or gh is None:
        missing = "calib" if calib is None else "cor"
        message = f"excluded: the subject's {missing} trial is missing or failed"
        row = error_row(replace(inp, stage="kinematics"), "no-calibration", message)
        return TaskResult(rows={"qc.csv": [row]})
    mvc = {
        role.removeprefix("mvc:"): payload
        for role, payload in given.items()
        if role.startswith("mvc:") and payload is not None
    }
    compute = partial(analysis.analyse_task, inp.path, inp.trial, protocol, calib, gh, mvc)
    return run_trial(inp, compute)


def metrics_task(
    subject: str, protocol: Protocol, done: tuple[tuple[str, str], ...], *summaries
) -> TaskResult:
    """The subject's metrics against baseline from its task trials' summaries (``None``: failed)."""
    by_trial = {tc: s for tc, s in zip(done, summaries, strict=True) if s is not None}
    return TaskResult(rows=analysis.subject_metrics(subject, by_trial, protocol).rows)
