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
    iqr = grouped.transform(lambda v: v.quantile(0.75) - v.quantile(0.25))
    ok = iqr > 0
    dist = ((k["value"] - median).abs() / iqr)[ok]
    scores = dist.groupby(k.loc[ok, "subject"]).mean()
    subjects = sorted(str(s) for s in k["subject"].unique())
    out = pd.DataFrame({"subject": subjects})
    out["score"] = [float(scores.get(s, np.nan)) for s in subjects]
    return out
