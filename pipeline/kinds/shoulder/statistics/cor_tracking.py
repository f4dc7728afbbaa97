"""CoR tracking statistics: unlocked vs locked, paired over subjects (Pan et al., III-F rule).

Input: ``cor_tracking.csv`` (``subject, task, condition, quantity, axis, value, unit``). Every
task x quantity x axis measured in both robot conditions is compared with the kinematic metrics'
rule (:func:`pipeline.kinds.shoulder.statistics.kinematic.compare_kinematics`: Shapiro-Wilk as
``statistics.kinematic_normality`` says, then paired t or Wilcoxon signed-rank; medians and change of the tested subjects).
``lag_s`` is not tested: the locked chain does not move, so it has no lag.
"""

from __future__ import annotations

import pandas as pd

from pipeline.kinds.shoulder.statistics.kinematic import compare_kinematics
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.tables import COLUMNS
from pipeline.stats.vocabulary import Vocabulary

TESTED = ("static_offset", "dynamic_rms", "dynamic_max")


def compare_cor_tracking(
    table: pd.DataFrame, *, alpha: float, normality: str, vocabulary: Vocabulary = PAPER
) -> tuple[pd.DataFrame, list[dict[str, str]]]:
    """stats_cor_tracking.csv rows (unlocked vs locked) and qc records for ``table``;
    ``normality`` as in :func:`~pipeline.kinds.shoulder.statistics.kinematic.compare_kinematics`."""
    t = table[table["quantity"].isin(TESTED)].rename(columns={"quantity": "metric"})
    stats, qc = compare_kinematics(t, alpha=alpha, normality=normality, vocabulary=vocabulary)
    stats = stats.rename(columns={"metric": "quantity"})
    return stats.loc[:, list(COLUMNS["stats_cor_tracking.csv"])], qc
