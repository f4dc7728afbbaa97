"""Hostile input to ``exocompat view`` and ``kinematics --urdf``: one clear line, no file."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd
import pytest

from .matrix import Case, World, check, params

TASK = "cond-unlocked_task-abd-frontal"
MODEL = (
    Path(__file__).resolve().parents[2]
    / "pipeline/kinds/shoulder/protocols/devices/nesm-gamma.toml"
)


def _view(*extra: str, trial: str = TASK):
    return lambda w: ["view", str(w.trial(trial)), "--out", str(w.out / "view.mcap"), *extra]


def _no_view(w: World) -> None:
    assert not (w.out / "view.mcap").exists(), "a view file was written"


def _truncate(name: str):
    def setup(w: World) -> None:
        path = w.trial(name)
        w.replace(path, path.read_bytes()[: len(path.read_bytes()) // 3])

    return setup


def _remove(name: str):
    return lambda w: w.trial(name).unlink()


def _results(calib_dx_mm: float = 0.0, tables: bool = True):
    """OUT/results: the base run's calibration.csv (optionally moved) and emg_mvc.csv."""

    def setup(w: World) -> None:
        res = w.out / "results"
        if not tables:
            res.mkdir(parents=True)
            return
        (res / "tables").mkdir(parents=True)
        shutil.copy(w.base_out / "tables" / "emg_mvc.csv", res / "tables" / "emg_mvc.csv")
        cal = pd.read_csv(w.base_out / "tables" / "calibration.csv")
        cal.loc[cal["quantity"] == "calib_position_x", "value"] += calib_dx_mm
        cal.to_csv(res / "tables" / "calibration.csv", index=False)

    return setup


CASES = [
    Case("view-calib-trial", "view", "view of a calib trial", _view(trial="task-calib"), 2,
         "calib is not a task trial", after=_no_view),
    Case("view-missing-file", "view", "view of a file that does not exist",
         _view(trial="task-nothing"), 2, "no such file", after=_no_view),
    Case("view-no-out", "view", "view without --out", lambda w: ["view", str(w.trial(TASK))], 2,
         "give TRIAL.mcap and --out VIEW.mcap"),
    Case("view-no-calib", "view", "the subject's calib trial is missing", _view(), 2,
         "sub-01_task-calib.mcap is not beside it", setup=_remove("task-calib"), after=_no_view),
    Case("view-cor-truncated", "view", "the subject's cor trial is cut short", _view(), 1,
         "the subject's GH fit failed", setup=_truncate("task-cor"), after=_no_view),
    Case("view-trial-truncated", "view", "the task trial is cut short", _view(), 1,
         "recording was cut short", setup=_truncate(TASK), after=_no_view),
    Case("view-results-no-tables", "view", "--results without tables/",
         lambda w: _view("--results", str(w.out / "results"))(w), 2, "no tables/ folder",
         setup=_results(tables=False), after=_no_view),
    Case("view-results-other-calibration", "view",
         "--results whose calibration is not the calib trial's",
         lambda w: _view("--results", str(w.out / "results"))(w), 2,
         "calib_position_x is", setup=_results(calib_dx_mm=0.5), after=_no_view),
    Case("urdf-below-a-file", "view", "kinematics --urdf below a regular file",
         lambda w: ["kinematics", str(MODEL), "--urdf", str(w.out / "file" / "robot.urdf")], 2,
         "file: File exists", setup=lambda w: (w.out / "file").write_text("x")),
]  # fmt: skip


@pytest.mark.parametrize("case", params(CASES))
def test_view(case: Case, world: World) -> None:
    world.out.mkdir(parents=True, exist_ok=True)
    check(case, world)
