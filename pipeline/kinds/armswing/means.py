"""The arm-swing study's cohort step: means over subjects per condition and motor frequency.

Bloom et al. report Tables II and III as values per condition and frequency; with several
subjects the report shows their mean, computed here (the report computes no statistic).
"""

from __future__ import annotations

import pandas as pd

from pipeline.kinds.armswing.tables import SWING_MEANS

#: (table, column) averaged into swing_means.csv, in its column order.
AVERAGED = (
    ("xcorr.csv", "r"),
    ("xcorr.csv", "lag_s"),
    ("rom_torque.csv", "rom_deg"),
    ("rom_torque.csv", "peak_torque_nm"),
)
KEYS = ["condition", "frequency_hz"]


def swing_means(xcorr: pd.DataFrame, rom_torque: pd.DataFrame) -> pd.DataFrame:
    """swing_means.csv: one row per condition x frequency (text, e.g. ``0.67``) analysed.

    ``n_subjects``: subjects with an xcorr.csv row there; ``r`` (1), ``lag_s`` (s), ``rom_deg``
    (deg), ``peak_torque_nm`` (N·m): arithmetic means over subjects, NaN-skipping (empty when
    no subject has a value).
    """
    sources = {"xcorr.csv": xcorr, "rom_torque.csv": rom_torque}
    parts = []
    for table, column in AVERAGED:
        values = pd.to_numeric(sources[table][column], errors="coerce")
        frame = sources[table][KEYS].assign(**{column: values})
        parts.append(frame.groupby(KEYS, sort=False)[column].mean())
    n = xcorr.groupby(KEYS, sort=False)["subject"].nunique().rename("n_subjects")
    means = pd.concat([n, *parts], axis=1).reset_index()
    means["n_subjects"] = means["n_subjects"].fillna(0).astype(int)
    frame = means.reindex(columns=list(SWING_MEANS.columns))
    order = frame.assign(_f=frame["frequency_hz"].astype(float))
    order = order.sort_values(["condition", "_f"], kind="mergesort")
    return order.drop(columns="_f").reset_index(drop=True)
