"""The data dictionary of the results tables: type, unit and meaning of every column.

One source for three outputs: the units kept in each Parquet file's schema metadata
(``pipeline.results.parquet``), the Frictionless Table Schema data package
``docs/results-tables.schema.json`` (``python -m pipeline.results.dictionary`` regenerates it) and the
prose of ``docs/results-tables.md`` (a test checks that the three agree). Column names and order
come from ``pipeline.results.tables.COLUMNS`` and ``REPLICATION_COLUMNS``.

A unit of ``""`` means the column has none (labels, counts, flags); ``"unit column"`` means the
table is long and each row's unit is in its ``unit`` column.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path

from pipeline.core.atomic import write_text
from pipeline.results.tables import COLUMNS, REPLICATION_COLUMNS

ROW_UNIT = "unit column"
#: Table Schema field types used here (https://specs.frictionlessdata.io/table-schema/).
TYPES = ("string", "number", "integer", "boolean")


@dataclass(frozen=True)
class Field:
    """One column: Table Schema ``type``, unit (``""``: none) and a one-line description."""

    type: str
    unit: str
    description: str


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

_TABLES: dict[str, dict[str, Field]] = {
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
    "swing_traces.csv": {
        "condition": Field("string", "", "inplane or outofplane (arm-swing induction)"),
        "frequency_hz": Field("number", "Hz", "motor frequency the trial is named by"),
        "t_s": Field("number", "s", "time from the start of the first analysed cycle"),
        "motor_deg": Field("number", "deg", "motor angle as its IMU measures it"),
        "arm_deg": Field("number", "deg", "arm angle as its IMU measures it"),
    },
    "swing_means.csv": {
        "condition": Field("string", "", "inplane or outofplane (arm-swing induction)"),
        "frequency_hz": Field("number", "Hz", "motor frequency the trials are named by"),
        "n_subjects": Field("integer", "", "subjects with a trial analysed here"),
        "r": Field("number", "", "mean over subjects of xcorr.csv r"),
        "lag_s": Field("number", "s", "mean over subjects of xcorr.csv lag_s"),
        "rom_deg": Field("number", "deg", "mean over subjects of rom_torque.csv rom_deg"),
        "peak_torque_nm": Field("number", "N·m", "mean over subjects of peak_torque_nm"),
    },
    "qc.csv": {
        "stage": Field("string", "", "pipeline stage that wrote the row"),
        "severity": Field("string", "", "info, warning or error (error: excluded)"),
        "code": Field("string", "", "short stable identifier"),
        "message": Field("string", "", "what happened and where"),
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


def table_columns(table: str) -> tuple[str, ...]:
    """The columns of ``table`` in order (``KeyError`` for an unknown table)."""
    return REPLICATION_COLUMNS if table == "replication.csv" else COLUMNS[table]


def fields(table: str) -> dict[str, Field]:
    """Column name -> ``Field`` of ``table``, in column order."""
    own = _TABLES[table]
    return {c: own.get(c) or _LABELS[c] for c in table_columns(table)}


def units(table: str) -> dict[str, str]:
    """Column name -> unit (``""`` none, ``"unit column"`` per row) of ``table``."""
    return {c: f.unit for c, f in fields(table).items()}


def tables() -> tuple[str, ...]:
    """Every documented table, in the order of docs/results-tables.md."""
    return tuple(_TABLES)


def table_schema(table: str) -> dict:
    """The Frictionless Table Schema of ``table``: its fields; empty cells are missing values."""
    return {
        "fields": [
            {"name": c, "type": f.type, "description": f.description}
            | ({"unit": f.unit} if f.unit else {})
            for c, f in fields(table).items()
        ],
        "missingValues": [""],
    }


def data_package() -> dict:
    """A Frictionless tabular data package describing ``OUT/tables/*.csv``."""
    return {
        "profile": "tabular-data-package",
        "name": "exocompat-results",
        "title": "exocompat results tables",
        "description": "Columns, types and units of OUT/tables/*.csv (docs/results-tables.md).",
        "resources": [
            {
                "name": t.removesuffix(".csv").replace("_", "-"),
                "path": f"tables/{t}",
                "profile": "tabular-data-resource",
                "format": "csv",
                "mediatype": "text/csv",
                "encoding": "utf-8",
                "schema": table_schema(t),
            }
            for t in tables()
        ],
    }


def data_package_text() -> str:
    """``data_package()`` as the JSON text stored in docs/results-tables.schema.json."""
    return json.dumps(data_package(), indent=2, ensure_ascii=False) + "\n"


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/results-tables.schema.json")
    write_text(target, data_package_text())
    print(f"wrote {target}")
