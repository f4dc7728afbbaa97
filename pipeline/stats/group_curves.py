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


def _bands(curves: pd.DataFrame, keys: list[str], value: str, fixed: dict) -> pd.DataFrame:
    """Columns :data:`COLUMNS`: point, n, mean, sd of ``value`` over subjects per group of
    ``keys`` (groups in no particular order, points ascending), with the ``fixed`` key columns.

    Each group's subjects x points matrix is what ``pivot_table(index="subject",
    columns="point", values=value)`` gives (subjects and points sorted, a duplicate cell
    averaged, subjects and points without any value left out), built by indexing instead of
    177 pivots (2.2 s of the paper cohort's statistics); pandas' own ``count``, ``mean`` and
    ``std`` of it then give the same floats, summed in the same order.
    """
    subjects, _ = pd.factorize(curves["subject"], sort=True)  # code order = sorted; -1: NaN
    points, point_values = pd.factorize(curves["point"], sort=True)
    values = curves[value].to_numpy(float)
    firsts, cols = [], {"point": [], "n": [], "mean": [], "sd": []}
    for rows in _group_rows(curves, keys):
        rows = rows[(subjects[rows] >= 0) & (points[rows] >= 0)]  # pivot_table drops NaN keys
        wide, kept_points = _wide(subjects[rows], points[rows], values[rows])
        if wide is None:
            continue
        firsts += [rows[0]] * len(kept_points)
        cols["point"].append(point_values[kept_points].to_numpy())
        cols["n"].append(wide.count().to_numpy())
        cols["mean"].append(wide.mean().to_numpy(float))
        cols["sd"].append(wide.std(ddof=1).to_numpy(float))
    if not firsts:
        return pd.DataFrame(columns=list(COLUMNS))
    firsts = np.asarray(firsts)
    out = {k: curves[k].to_numpy()[firsts] for k in keys}
    out |= {k: np.concatenate(v) for k, v in cols.items()}
    return pd.DataFrame(out).assign(**fixed)[list(COLUMNS)]


def _wide(subject: np.ndarray, point: np.ndarray, value: np.ndarray):
    """(subjects x points frame, point codes of its columns) of one group, as its pivot table
    (None when no cell has a value). ``subject``, ``point``: (rows,) sort-order codes."""
    s, si = np.unique(subject, return_inverse=True)
    p, pi = np.unique(point, return_inverse=True)
    grid = _table.pivot_grid((si, pi), (len(s), len(p)), value)
    has = ~np.isnan(grid)
    rows, columns = has.any(axis=1), has.any(axis=0)
    if not columns.any():
        return None, p[:0]
    # pivot_table's result holds a C-ordered (subjects, points) array: the same layout (not
    # pandas' default copy, transposed) makes pandas sum over subjects in the same order
    wide = pd.DataFrame(np.ascontiguousarray(grid[rows][:, columns]), copy=False)
    return wide, p[columns]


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
        _bands(traj, ["task", "quantity", "axis", "condition"], "mean", {"muscle": ""}),
        _bands(
            emg_profiles,
            ["task", "muscle", "condition"],
            "mean_pct_mvc",
            {"quantity": "emg", "axis": ""},
        ),
    ]
    parts = [p for p in parts if len(p)]
    if not parts:
        return pd.DataFrame(columns=list(COLUMNS))
    out = pd.concat(parts, ignore_index=True)
    return _table.sort_rows(
        out, list(KEYS), vocabulary
    )  # stable: points stay in order within a group
