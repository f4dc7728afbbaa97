"""representative.csv: how far each subject's kinematic metrics lie from the group medians.

For every task x condition x metric x axis of kinematics.csv the distance of a subject is
``|value - group median| / group IQR`` (linear quartiles; IQR 0 -> the metric is skipped); a
subject's score is the mean of its distances over the metrics it has (NaN: none usable). The
report picks the representative subject of its single-subject figures from these scores
(pipeline/kinds/shoulder/report/representative.py).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

COLUMNS = ("subject", "score")


def _iqr(values: np.ndarray, groups) -> np.ndarray:
    """Per row of ``values`` (n,), the IQR of its group (``groups``: row positions of each).

    ``np.percentile`` (linear) is what ``Series.quantile`` computes: the same floats without
    its per-call frame (4 ms a group, 0.2 s of the paper cohort's statistics).
    """
    out = np.full(values.shape, np.nan)
    for rows in groups:
        v = values[rows]
        out[rows] = np.percentile(v, 75.0) - np.percentile(v, 25.0)
    return out


def median_distance_scores(kinematics: pd.DataFrame) -> pd.DataFrame:
    """One row per subject with a finite metric: ``subject, score`` (score in IQR units)."""
    if kinematics.empty:
        return pd.DataFrame(columns=list(COLUMNS))
    k = kinematics.copy()
    k["axis"] = k["axis"].fillna("").astype(str)
    k["value"] = pd.to_numeric(k["value"], errors="coerce")
    k = k[np.isfinite(k["value"])]
    grouped = k.groupby(["task", "condition", "metric", "axis"])["value"]
    median = grouped.transform("median")
    iqr = pd.Series(_iqr(k["value"].to_numpy(float), grouped.indices.values()), index=k.index)
    ok = iqr > 0
    dist = ((k["value"] - median).abs() / iqr)[ok]
    scores = dist.groupby(k.loc[ok, "subject"]).mean()
    subjects = sorted(str(s) for s in k["subject"].unique())
    out = pd.DataFrame({"subject": subjects})
    out["score"] = [float(scores.get(s, np.nan)) for s in subjects]
    return out
