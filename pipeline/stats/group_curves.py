"""group_curves.csv: mean ± SD over subjects of each condition's mean cycle.

Per task x quantity x axis x muscle x condition and cycle point, the mean and SD (ddof = 1; NaN
with one subject) of the subjects' mean cycles in trajectories.csv (``quantity`` as there) and
emg_profiles.csv (``quantity`` = ``emg``, % MVC). A point where no subject has a value is left
out. The report's SPM figures draw these bands (docs/results-tables.md).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from pipeline.stats import _table
from pipeline.stats.vocabulary import Vocabulary

KEYS = ("task", "quantity", "axis", "muscle", "condition")
COLUMNS = (*KEYS, "point", "n", "mean", "sd")


def _bands(curves: pd.DataFrame, keys: list[str], value: str, fixed: dict) -> list[pd.DataFrame]:
    """One frame per group of ``keys``: point, n, mean, sd of ``value`` over subjects, with the
    ``fixed`` key columns (the same for every group) added to it, not to the whole table."""
    parts = []
    for rows in _group_rows(curves, keys):
        group = curves.take(rows)
        key = tuple(group[k].iloc[0] for k in keys)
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
    return parts


def _group_rows(table: pd.DataFrame, keys: list[str]) -> list[np.ndarray]:
    """The row positions of each group of ``keys`` (rows with a missing key in none, as in a
    groupby; groups in no particular order: the output is sorted afterwards). A groupby of the
    whole table would sort a copy of it first, and its grouper holds a code array per key
    (26 to 36 MB at 64 subjects); this holds three integer arrays of the table's length."""
    ids = np.zeros(len(table), np.int64)
    kept = np.ones(len(table), bool)
    for key in keys:
        codes, uniques = pd.factorize(table[key])  # code -1: missing
        ids *= len(uniques)  # in place: no temporary of the table's length
        ids += codes
        kept &= codes >= 0
    rows = np.flatnonzero(kept)
    order = rows[np.argsort(ids[rows], kind="stable")]
    if not len(order):
        return []
    return np.split(order, np.flatnonzero(np.diff(ids[order])) + 1)


def group_curves(
    trajectories: pd.DataFrame, emg_profiles: pd.DataFrame, vocabulary: Vocabulary
) -> pd.DataFrame:
    """group_curves.csv from the mean-cycle tables (columns :data:`COLUMNS`), rows in the
    study's ``vocabulary`` order."""
    traj = trajectories
    if traj["axis"].isna().any():  # a copy only when needed: the table is the cohort's largest
        traj = traj.assign(axis=traj["axis"].fillna("").astype(str))
    parts = [
        *_bands(traj, ["task", "quantity", "axis", "condition"], "mean", {"muscle": ""}),
        *_bands(
            emg_profiles,
            ["task", "muscle", "condition"],
            "mean_pct_mvc",
            {"quantity": "emg", "axis": ""},
        ),
    ]
    if not parts:
        return pd.DataFrame(columns=list(COLUMNS))
    out = pd.concat(parts, ignore_index=True)[list(COLUMNS)]
    return _table.sort_rows(
        out, list(KEYS), vocabulary
    )  # stable: points stay in order within a group
