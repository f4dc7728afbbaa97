"""group_curves.csv (pipeline.stats.group_curves) against pandas' pivot_table of each group."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.stats.group_curves import COLUMNS, KEYS, group_curves

POINTS = 21


def _reference(table: pd.DataFrame, keys: list[str], value: str, fixed: dict) -> pd.DataFrame:
    """Per group: pivot_table(subject x point) and its count, mean, SD (ddof 1) per point."""
    parts = []
    for key, group in table.groupby(keys, sort=False):
        wide = group.pivot_table(index="subject", columns="point", values=value)
        band = pd.DataFrame(
            {
                "point": wide.columns.to_numpy(),
                "n": wide.count().to_numpy(),
                "mean": wide.mean().to_numpy(float),
                "sd": wide.std(ddof=1).to_numpy(float),
            }
        )
        parts.append(band.assign(**dict(zip(keys, key, strict=True)), **fixed))
    return pd.concat(parts, ignore_index=True)


def _long(g: np.random.Generator, n_subjects: int, ident: dict, value: str) -> pd.DataFrame:
    subjects = [f"sub-{i:02d}" for i in g.permutation(n_subjects) + 1]  # rows not in order
    rows = [
        {**ident, "subject": s, "point": p, value: g.normal(10.0, 3.0)}
        for s in subjects
        for p in range(POINTS)
    ]
    return pd.DataFrame(rows)


@pytest.fixture(scope="module")
def tables():
    """Trajectories and EMG profiles with 1 to 13 subjects per group, missing cells, NaN
    values, a point and a subject without any value, duplicate cells and a missing axis."""
    g = np.random.default_rng(4)
    traj, emg = [], []
    for i, (n, condition) in enumerate(((13, "baseline"), (8, "unlocked"), (3, "locked"))):
        for quantity, axis in (("limb_angle", None), ("delta_gh", "x"), ("delta_gh", "z")):
            ident = {"task": "abd-frontal", "condition": condition, "quantity": quantity}
            traj.append(_long(g, n + i % 2, {**ident, "axis": axis}, "mean"))
        for muscle in ("MD", "AD"):
            ident = {"task": "flex-sagittal", "condition": condition, "muscle": muscle}
            emg.append(_long(g, n, ident, "mean_pct_mvc"))
    emg.append(_long(g, 1, {"task": "abd-frontal", "condition": "locked", "muscle": "MD"}, "mean_pct_mvc"))  # fmt: skip
    traj, emg = pd.concat(traj, ignore_index=True), pd.concat(emg, ignore_index=True)
    traj = traj.drop(index=g.choice(len(traj), 40, replace=False))  # missing cells
    traj.loc[g.choice(traj.index, 30, replace=False), "mean"] = np.nan
    traj.loc[(traj.quantity == "delta_gh") & (traj.point == 0), "mean"] = np.nan  # no value
    emg.loc[(emg.subject == "sub-02") & (emg.condition == "unlocked"), "mean_pct_mvc"] = np.nan
    dup = emg[emg.subject == "sub-03"].head(5).assign(mean_pct_mvc=lambda d: d.mean_pct_mvc + 1)
    emg = pd.concat([emg, dup], ignore_index=True)  # duplicate cells: averaged, as pivot_table
    return traj.reset_index(drop=True), emg


def test_group_curves_equal_per_group_pivot_tables_byte_for_byte(tables):
    traj, emg = tables
    got = group_curves(traj, emg, PAPER)
    ref = pd.concat(
        [
            _reference(
                traj.fillna({"axis": ""}),
                ["task", "quantity", "axis", "condition"],
                "mean",
                {"muscle": ""},
            ),  # fmt: skip
            _reference(
                emg,
                ["task", "muscle", "condition"],
                "mean_pct_mvc",
                {"quantity": "emg", "axis": ""},
            ),  # fmt: skip
        ],
        ignore_index=True,
    )[list(COLUMNS)]
    ref = ref.sort_values(list(KEYS), kind="mergesort")  # vocabulary order is sorted here
    got_sorted = got.sort_values(list(KEYS), kind="mergesort")
    assert got_sorted.to_csv(index=False) == ref.to_csv(index=False)
    assert list(got.columns) == list(COLUMNS)
    # the cases the fixture builds are all there
    assert {1, 3, 8, 13} <= set(got.n) and got.sd[got.n == 1].isna().all()
    assert not ((got.quantity == "delta_gh") & (got.point == 0)).any()  # no value: left out


def test_empty_tables_give_the_header_only():
    traj = pd.DataFrame(
        columns=["subject", "task", "condition", "quantity", "axis", "point", "mean"]
    )
    emg = pd.DataFrame(columns=["subject", "task", "condition", "muscle", "point", "mean_pct_mvc"])
    out = group_curves(traj, emg, PAPER)
    assert out.empty and list(out.columns) == list(COLUMNS)
