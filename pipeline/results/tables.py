"""The results tables of docs/results-tables.md (contract): names, columns, row order.

Every table is long format, one row per observation. ``make_table`` fixes the column order and
sorts rows on the key columns, so the same results always give the same bytes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import pandas as pd

COLUMNS: dict[str, tuple[str, ...]] = {
    "sync.csv": (
        "subject",
        "task",
        "condition",
        "reference",
        "target",
        "method",
        "offset_s",
        "drift_ppm",
        "quality",
    ),
    "calibration.csv": ("subject", "quantity", "value", "unit"),
    "kinematics.csv": ("subject", "task", "condition", "metric", "axis", "value", "unit"),
    "emg_peaks.csv": ("subject", "task", "condition", "muscle", "peak_pct_mvc"),
    "emg_mvc.csv": ("subject", "muscle", "mvc_v"),
    "emg_profiles.csv": (
        "subject",
        "task",
        "condition",
        "muscle",
        "point",
        "mean_pct_mvc",
        "sd_pct_mvc",
    ),
    "cycles.csv": (
        "subject",
        "task",
        "condition",
        "cycle",
        "clock",
        "t_start_s",
        "t_end_s",
        "excluded",
    ),
    "trajectories.csv": (
        "subject",
        "task",
        "condition",
        "quantity",
        "axis",
        "point",
        "mean",
        "sd",
        "unit",
    ),
    "stats_kinematics.csv": (
        "task",
        "metric",
        "axis",
        "n",
        "normality_p",
        "test",
        "statistic",
        "p",
        "effect_size",
        "effect_size_name",
        "median_unlocked",
        "median_locked",
        "change_pct",
    ),
    "stats_emg.csv": (
        "task",
        "muscle",
        "comparison",
        "n",
        "normality_p",
        "test",
        "statistic",
        "p",
        "p_adj",
        "effect_size",
        "effect_size_name",
    ),
    "swing_traces.csv": ("subject", "condition", "frequency_hz", "t_s", "motor_deg", "arm_deg"),
    "swing_means.csv": (
        "condition",
        "frequency_hz",
        "n_subjects",
        "r",
        "lag_s",
        "rom_deg",
        "peak_torque_nm",
    ),
    "emg_changes.csv": (
        "task",
        "muscle",
        "comparison",
        "n",
        "median_first",
        "median_second",
        "change",
        "change_pct",
    ),
    "descriptives.csv": (
        "source",
        "task",
        "quantity",
        "axis",
        "muscle",
        "condition",
        "unit",
        "n",
        "median",
        "q1",
        "q3",
    ),
    "representative.csv": ("subject", "score"),
    "spm_clusters.csv": (
        "task",
        "quantity",
        "axis",
        "muscle",
        "comparison",
        "test",
        "alpha",
        "threshold",
        "n_subjects",
        "cluster",
        "start_pct",
        "end_pct",
        "peak_stat",
        "p",
    ),
    "spm_curves.csv": (
        "task",
        "quantity",
        "axis",
        "muscle",
        "comparison",
        "test",
        "point",
        "statistic",
    ),
    "group_curves.csv": (
        "task",
        "quantity",
        "axis",
        "muscle",
        "condition",
        "point",
        "n",
        "mean",
        "sd",
    ),
    "qc.csv": ("subject", "task", "condition", "stage", "severity", "code", "message"),
    "cor_tracking.csv": ("subject", "task", "condition", "quantity", "axis", "value", "unit"),
}
# The CoR tracking test has the kinematic test's columns, keyed by quantity instead of metric.
COLUMNS["stats_cor_tracking.csv"] = (
    "task",
    "quantity",
    "axis",
    *COLUMNS["stats_kinematics.csv"][3:],
)

# Columns that identify a row (sort keys); the rest are values.
_KEYS: dict[str, tuple[str, ...]] = {
    "sync.csv": ("subject", "task", "condition", "reference", "target"),
    "calibration.csv": ("subject", "quantity"),
    "kinematics.csv": ("subject", "task", "condition", "metric", "axis"),
    "emg_peaks.csv": ("subject", "task", "condition", "muscle"),
    "emg_mvc.csv": ("subject", "muscle"),
    "emg_profiles.csv": ("subject", "task", "condition", "muscle", "point"),
    "cycles.csv": ("subject", "task", "condition", "cycle"),
    "trajectories.csv": ("subject", "task", "condition", "quantity", "axis", "point"),
    "stats_kinematics.csv": ("task", "metric", "axis"),
    "stats_emg.csv": ("task", "muscle", "comparison"),
    "emg_changes.csv": ("task", "muscle", "comparison"),
    "descriptives.csv": ("source", "task", "quantity", "axis", "muscle", "condition"),
    "representative.csv": ("subject",),
    "swing_traces.csv": ("subject", "condition", "frequency_hz", "t_s"),
    "swing_means.csv": ("condition", "frequency_hz"),
    "spm_clusters.csv": ("task", "quantity", "axis", "muscle", "comparison", "cluster"),
    "spm_curves.csv": ("task", "quantity", "axis", "muscle", "comparison", "point"),
    "group_curves.csv": ("task", "quantity", "axis", "muscle", "condition", "point"),
    "qc.csv": ("subject", "task", "condition", "stage", "severity", "code", "message"),
    "cor_tracking.csv": ("subject", "task", "condition", "quantity", "axis"),
    "stats_cor_tracking.csv": ("task", "quantity", "axis"),
}

QC_SEVERITIES = ("info", "warning", "error")


def make_table(name: str, rows: Iterable[Mapping] | pd.DataFrame) -> pd.DataFrame:
    """A table with the contract's columns in order and rows sorted by its key columns.

    Missing string keys become empty strings (e.g. ``axis`` for limb-angle metrics, ``condition``
    for calib/cor/mvc trials); extra columns are an error, so a typo cannot slip into a table.
    """
    columns = COLUMNS[name]
    frame = rows.copy() if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    extra = set(frame.columns) - set(columns)
    if extra:
        raise ValueError(f"{name}: unexpected columns {sorted(extra)}")
    for col in columns:
        if col not in frame.columns:
            frame[col] = ""
    frame = frame.loc[:, list(columns)]
    keys = list(_KEYS[name])
    for col in keys:
        if frame[col].dtype == object:
            frame[col] = frame[col].fillna("").astype(str)
    frame = frame.sort_values(keys, kind="mergesort").reset_index(drop=True)
    return frame


def qc_row(
    subject: str,
    task: str,
    condition: str,
    stage: str,
    severity: str,
    code: str,
    message: str,
) -> dict[str, str]:
    """One row of qc.csv; ``severity`` error means the trial, cycle or channel was excluded."""
    if severity not in QC_SEVERITIES:
        raise ValueError(f"qc severity must be one of {QC_SEVERITIES}, got {severity!r}")
    return {
        "subject": subject,
        "task": task,
        "condition": condition,
        "stage": stage,
        "severity": severity,
        "code": code,
        "message": message,
    }


#: replication.csv (written by the shoulder kind's replication, beside the contract tables).
REPLICATION_COLUMNS = (
    "comparison_id",
    "source",
    "table",
    "task",
    "target",
    "pair",
    "quantity",
    "unit",
    "paper_value",
    "paper_p",
    "paper_p_relation",
    "paper_direction",
    "paper_significant",
    "pipeline_n",
    "pipeline_value",
    "pipeline_p",
    "pipeline_direction",
    "pipeline_significant",
    "truth_value",
    "agree",
)
