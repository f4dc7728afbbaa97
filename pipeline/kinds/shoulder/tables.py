"""The shoulder kind's results tables (docs/results-tables.md): columns, sort keys, dictionary.

Every table this kind writes, as a ``TableSpec`` (``pipeline.results.tables``): its columns in
order, the key columns its rows sort on and each column's type, unit and description (the data
dictionary of the Parquet metadata and docs/results-tables.schema.json). ``KIND.table_specs``
hands them to the runner; ``make_table`` builds one of them. The statistics library's tables
(descriptives, representative, group curves, SPM) keep the columns the library writes.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import pandas as pd

from pipeline.results import tables
from pipeline.results.tables import QC_TABLE, ROW_UNIT, Field, TableSpec, table_spec
from pipeline.stats.descriptives import GROUP_COLUMNS, GROUP_KEYS
from pipeline.stats.group_curves import COLUMNS as GROUP_CURVE_COLUMNS
from pipeline.stats.representative import COLUMNS as REPRESENTATIVE_COLUMNS
from pipeline.stats.spm import CLUSTER_COLUMNS, CURVE_COLUMNS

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
    "cor_tracking.csv": ("subject", "task", "condition", "quantity", "axis", "value", "unit"),
    "descriptives.csv": GROUP_COLUMNS,
    "representative.csv": REPRESENTATIVE_COLUMNS,
    "group_curves.csv": GROUP_CURVE_COLUMNS,
    "spm_clusters.csv": CLUSTER_COLUMNS,
    "spm_curves.csv": CURVE_COLUMNS,
}
# The CoR tracking test has the kinematic test's columns, keyed by quantity instead of metric.
COLUMNS["stats_cor_tracking.csv"] = (
    "task",
    "quantity",
    "axis",
    *COLUMNS["stats_kinematics.csv"][3:],
)

#: replication.csv (``statistics.replication``), beside the contract tables.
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
    "descriptives.csv": GROUP_KEYS,
    "representative.csv": ("subject",),
    "spm_clusters.csv": ("task", "quantity", "axis", "muscle", "comparison", "cluster"),
    "spm_curves.csv": ("task", "quantity", "axis", "muscle", "comparison", "point"),
    "group_curves.csv": ("task", "quantity", "axis", "muscle", "condition", "point"),
    "cor_tracking.csv": ("subject", "task", "condition", "quantity", "axis"),
    "stats_cor_tracking.csv": ("task", "quantity", "axis"),
    "replication.csv": (),  # rows in the order of the reference file's claims
}

# The label and statistics columns the tables share; a table's own entries win.
_LABELS = {
    "subject": Field("string", "", "subject label of study.toml"),
    "task": Field("string", "", "task label of the protocol"),
    "condition": Field("string", "", "baseline, unlocked or locked; empty for calib/cor/MVC"),
    "muscle": Field("string", "", "muscle label of the protocol's EMG device"),
    "axis": Field("string", "", "x, y or z in the robot/world frame O; empty for scalars"),
    "metric": Field("string", "", "metric name (see docs/results-tables.md)"),
    "unit": Field("string", "", "unit of this row's value"),
    "point": Field("integer", "", "sample of the time-normalised cycle, 0 to cycle_points - 1"),
    "n": Field("integer", "", "subjects tested (complete cases)"),
    "normality_p": Field("number", "", "Shapiro-Wilk p deciding the test"),
    "test": Field("string", "", "test used"),
    "statistic": Field("number", "", "test statistic (t, F, chi-square or min(R+, R-))"),
    "p": Field("number", "", "p-value"),
    "effect_size": Field("number", "", "effect size, named by effect_size_name"),
    "effect_size_name": Field("string", "", "cohen_dz, rank_biserial, eta2_partial, kendall_w"),
}

# Each table's own columns, in the order of docs/results-tables.md.
_FIELDS: dict[str, dict[str, Field]] = {
    "sync.csv": {
        "reference": Field("string", "", "reference stream: t_reference = t_target + offset_s"),
        "target": Field("string", "", "target stream"),
        "method": Field("string", "", "trigger or abrupt-movement"),
        "offset_s": Field("number", "s", "offset at the target's first sample"),
        "drift_ppm": Field("number", "ppm", "rate difference of the two clocks"),
        "quality": Field("number", "", "pairing fraction or peak correlation, 0-1"),
    },
    "calibration.csv": {
        "quantity": Field("string", "", "calibrated quantity"),
        "value": Field("number", ROW_UNIT, "value of the quantity"),
    },
    "kinematics.csv": {"value": Field("number", ROW_UNIT, "value of the metric")},
    "emg_peaks.csv": {
        "peak_pct_mvc": Field("number", "% MVC", "mean over the analysed cycles of the peak"),
    },
    "emg_mvc.csv": {"mvc_v": Field("number", "V", "maximum of the envelope in the MVC trial")},
    "emg_profiles.csv": {
        "mean_pct_mvc": Field("number", "% MVC", "mean envelope across the analysed cycles"),
        "sd_pct_mvc": Field("number", "% MVC", "SD of the envelope across the analysed cycles"),
    },
    "cycles.csv": {
        "cycle": Field("integer", "", "repetition number"),
        "clock": Field("string", "", "device clock of the times (robot or emg)"),
        "t_start_s": Field("number", "s", "start of the cycle on that clock"),
        "t_end_s": Field("number", "s", "end of the cycle on that clock"),
        "excluded": Field("boolean", "", "True where a long tracker dropout touches the cycle"),
    },
    "trajectories.csv": {
        "quantity": Field("string", "", "limb_angle, delta_gh or delta_trunk"),
        "mean": Field("number", ROW_UNIT, "mean trajectory across cycles"),
        "sd": Field("number", ROW_UNIT, "SD across cycles"),
    },
    "cor_tracking.csv": {
        "quantity": Field("string", "", "static_offset, dynamic_rms, dynamic_max or lag_s"),
        "axis": Field("string", "", "x, y or z in the robot/world frame O, or 3d"),
        "value": Field("number", ROW_UNIT, "value of the quantity"),
    },
    "stats_kinematics.csv": {
        "median_unlocked": Field("number", ROW_UNIT, "median of the tested subjects, unlocked"),
        "median_locked": Field("number", ROW_UNIT, "median of the tested subjects, locked"),
        "change_pct": Field("number", "%", "100 (locked - unlocked) / unlocked medians"),
    },
    "stats_cor_tracking.csv": {
        "quantity": Field("string", "", "static_offset, dynamic_rms or dynamic_max"),
        "axis": Field("string", "", "x, y or z in the robot/world frame O, or 3d"),
        "median_unlocked": Field("number", ROW_UNIT, "median of the tested subjects, unlocked"),
        "median_locked": Field("number", ROW_UNIT, "median of the tested subjects, locked"),
        "change_pct": Field("number", "%", "100 (locked - unlocked) / unlocked medians"),
    },
    "stats_emg.csv": {
        "comparison": Field("string", "", "omnibus or a pair <first>-<second>"),
        "p_adj": Field("number", "", "p adjusted over the three pairs"),
    },
    "emg_changes.csv": {
        "comparison": Field("string", "", "a pair <first>-<second>"),
        "n": Field("integer", "", "subjects with both conditions of the pair"),
        "median_first": Field("number", "% MVC", "median peak of the first condition"),
        "median_second": Field("number", "% MVC", "median peak of the second condition"),
        "change": Field("number", "% MVC", "median_second - median_first"),
        "change_pct": Field("number", "%", "100 change / median_first"),
    },
    "descriptives.csv": {
        "source": Field("string", "", "kinematics, emg_peaks or cor_tracking (table described)"),
        "quantity": Field("string", "", "metric, quantity, or peak_pct_mvc of the source table"),
        "axis": Field("string", "", "x, y, z or 3d; empty for limb-angle metrics and EMG"),
        "muscle": Field("string", "", "EMG muscle; empty for kinematic rows"),
        "n": Field("integer", "", "subjects with a value in this condition"),
        "median": Field("number", ROW_UNIT, "median of the condition's values"),
        "q1": Field("number", ROW_UNIT, "first quartile (numpy linear)"),
        "q3": Field("number", ROW_UNIT, "third quartile (numpy linear)"),
    },
    "representative.csv": {
        "score": Field("number", "IQR", "mean |value - group median| / IQR over the metrics"),
    },
    "group_curves.csv": {
        "quantity": Field("string", "", "a quantity of trajectories.csv, or emg"),
        "point": Field("integer", "", "sample of the time-normalised cycle"),
        "n": Field("integer", "", "subjects with a value at this point"),
        "mean": Field("number", "deg, mm or % MVC", "mean over subjects of the mean cycles"),
        "sd": Field("number", "deg, mm or % MVC", "SD over subjects (ddof 1; empty: one)"),
    },
    "spm_clusters.csv": {
        "quantity": Field("string", "", "limb_angle, delta_gh, delta_trunk or emg"),
        "comparison": Field("string", "", "omnibus or a pair <first>-<second>"),
        "test": Field("string", "", "spm-paired-t, spm-anova1rm, snpm-paired-t or snpm-anova1rm"),
        "alpha": Field("number", "", "alpha of this test (corrected over the pairs for a pair)"),
        "threshold": Field("number", "", "critical t (two-tailed: +-) or F; empty: no test"),
        "n_subjects": Field("integer", "", "subjects with every condition of the family"),
        "cluster": Field("integer", "", "cluster number along the cycle; empty: no cluster"),
        "start_pct": Field("number", "%", "cluster start, % of the cycle"),
        "end_pct": Field("number", "%", "cluster end, % of the cycle"),
        "peak_stat": Field("number", "", "largest statistic in the cluster (signed for t)"),
        "p": Field("number", "", "cluster-level p"),
    },
    "spm_curves.csv": {
        "quantity": Field("string", "", "limb_angle, delta_gh, delta_trunk or emg"),
        "comparison": Field("string", "", "omnibus or a pair <first>-<second>"),
        "test": Field("string", "", "spm-paired-t, spm-anova1rm, snpm-paired-t or snpm-anova1rm"),
        "statistic": Field("number", "", "t or F at this cycle point; empty at an untested point"),
    },
    "replication.csv": {
        "comparison_id": Field("string", "", "claim id in the reference file"),
        "source": Field("string", "", "where the paper states it"),
        "table": Field("string", "", "kinematics or emg"),
        "target": Field("string", "", "metric [axis] or muscle"),
        "pair": Field("string", "", "<first>-<second> or omnibus"),
        "quantity": Field("string", "", "change_pct, change, median_locked or p"),
        "paper_value": Field("number", ROW_UNIT, "the paper's number"),
        "paper_p": Field("number", "", "the paper's p or its bound"),
        "paper_p_relation": Field("string", "", "=, < or >="),
        "paper_direction": Field("string", "", "increase or decrease; empty if not given"),
        "paper_significant": Field("boolean", "", "the paper's p against alpha"),
        "pipeline_n": Field("integer", "", "subjects in the pipeline's test"),
        "pipeline_value": Field("number", ROW_UNIT, "the same quantity from the pipeline"),
        "pipeline_p": Field("number", "", "p (p_adj for EMG post hoc pairs)"),
        "pipeline_direction": Field("string", "", "increase, decrease or none"),
        "pipeline_significant": Field("boolean", "", "pipeline_p < alpha"),
        "truth_value": Field("number", ROW_UNIT, "the same quantity from the ground truth"),
        "agree": Field("boolean", "", "direction and significance (and value) agree"),
    },
}

_COLUMNS = {**COLUMNS, "replication.csv": REPLICATION_COLUMNS}
_SPECS = {
    name: table_spec(name, _COLUMNS[name], _KEYS[name], own, _LABELS)
    for name, own in _FIELDS.items()
}
#: Every table of the kind, in the order of docs/results-tables.md (qc.csv: every kind's).
TABLES: dict[str, TableSpec] = {
    **{name: spec for name, spec in _SPECS.items() if name != "replication.csv"},
    "qc.csv": QC_TABLE,
    "replication.csv": _SPECS["replication.csv"],
}


def make_table(name: str, rows: Iterable[Mapping] | pd.DataFrame) -> pd.DataFrame:
    """Table ``name`` of this kind with its columns in order and rows sorted by its keys
    (``pipeline.results.tables.make_table``)."""
    return tables.make_table(TABLES[name], rows)
