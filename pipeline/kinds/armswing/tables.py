"""The arm-swing kind's results tables (docs/armswing.md, docs/results-tables.md).

Every table this kind writes, as a ``TableSpec`` (``pipeline.results.tables``): columns, the keys
rows sort on and, for the documented ones, each column's type, unit and description.
``KIND.table_specs`` hands them to the runner. Rows sort by subject, condition and frequency as
a number (``analysis.sort_trial_rows``), not as ``make_table``'s text keys.
"""

from __future__ import annotations

from pipeline.results.tables import QC_TABLE, Field, TableSpec, table_spec

_CONDITION = Field("string", "", "inplane or outofplane (arm-swing induction)")
_TRIAL_KEYS = ("subject", "condition", "frequency_hz")

SWING_TRACES = table_spec(
    "swing_traces.csv",
    ("subject", "condition", "frequency_hz", "t_s", "motor_deg", "arm_deg"),
    (*_TRIAL_KEYS, "t_s"),
    {
        "subject": Field("string", "", "subject label of study.toml"),
        "condition": _CONDITION,
        "frequency_hz": Field("number", "Hz", "motor frequency the trial is named by"),
        "t_s": Field("number", "s", "time from the start of the first analysed cycle"),
        "motor_deg": Field("number", "deg", "motor angle as its IMU measures it"),
        "arm_deg": Field("number", "deg", "arm angle as its IMU measures it"),
    },
)
SWING_MEANS = table_spec(
    "swing_means.csv",
    ("condition", "frequency_hz", "n_subjects", "r", "lag_s", "rom_deg", "peak_torque_nm"),
    ("condition", "frequency_hz"),
    {
        "condition": _CONDITION,
        "frequency_hz": Field("number", "Hz", "motor frequency the trials are named by"),
        "n_subjects": Field("integer", "", "subjects with a trial analysed here"),
        "r": Field("number", "", "mean over subjects of xcorr.csv r"),
        "lag_s": Field("number", "s", "mean over subjects of xcorr.csv lag_s"),
        "rom_deg": Field("number", "deg", "mean over subjects of rom_torque.csv rom_deg"),
        "peak_torque_nm": Field("number", "N·m", "mean over subjects of peak_torque_nm"),
    },
)

#: Every table of the kind: xcorr.csv and rom_torque.csv are described in docs/armswing.md only.
TABLES: dict[str, TableSpec] = {
    "xcorr.csv": TableSpec(
        "xcorr.csv", ("subject", "condition", "frequency_hz", "r", "lag_s"), _TRIAL_KEYS
    ),
    "rom_torque.csv": TableSpec(
        "rom_torque.csv",
        ("subject", "condition", "frequency_hz", "rom_deg", "peak_torque_nm"),
        _TRIAL_KEYS,
    ),
    "swing_traces.csv": SWING_TRACES,
    "swing_means.csv": SWING_MEANS,
    "qc.csv": QC_TABLE,
}
