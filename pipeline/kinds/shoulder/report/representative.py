"""Choice of the representative subject shown in the single-subject figures (Figs. 8 and 10a).

Rule: among the subjects with the most task x condition trajectories (so the figures are as
complete as the data allow), take the one whose kinematic metrics lie closest to the group
medians: the lowest score of representative.csv (the cohort step's mean |value - group median| /
group IQR, pipeline/stats/representative.py) wins, ties go to the first label in
sort order. A subject named by the caller is used as is when it has any data.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

RULE = (
    "the subject with the most complete trajectories whose kinematic metrics are closest to the "
    "group medians (mean over metrics of |value − median| / IQR)"
)


@dataclass(frozen=True)
class Representative:
    """The chosen subject (None when no subject has data) and why it was chosen."""

    subject: str | None
    reason: str
    scores: dict[str, float]


def _scores(table: pd.DataFrame) -> dict[str, float]:
    """representative.csv as {subject: score}."""
    return {str(r.subject): float(r.score) for r in table.itertuples(index=False)}


def choose_representative(
    subjects: list[str],
    representative: pd.DataFrame,
    trajectories: pd.DataFrame,
    requested: str | None = None,
) -> Representative:
    """Apply the module's rule to representative.csv (``subject, score``) and trajectories.csv,
    or honour ``requested``, and say why in ``reason``."""
    scores = _scores(representative)
    have_traj = (
        trajectories.groupby("subject")[["task", "condition"]]
        .apply(lambda g: len(g.drop_duplicates()))
        .to_dict()
        if not trajectories.empty
        else {}
    )
    with_data = [s for s in subjects if have_traj.get(s, 0) > 0 or s in scores]
    note = ""
    if requested is not None:
        if requested in with_data:
            return Representative(requested, "chosen by the user", scores)
        note = f"the requested subject {requested!r} has no data; "
    if not with_data:
        return Representative(None, note + "no subject has kinematic data", scores)
    most = max(have_traj.get(s, 0) for s in with_data)
    pool = sorted(s for s in with_data if have_traj.get(s, 0) == most)

    def key(s: str) -> tuple[float, str]:
        v = scores.get(s, float("nan"))
        return (v if np.isfinite(v) else float("inf"), s)

    best = min(pool, key=key)
    score = scores.get(best, float("nan"))
    detail = f"score {score:.2f}" if np.isfinite(score) else "no comparable metrics"
    return Representative(best, f"{note}chosen by rule: {RULE}; {detail}", scores)
