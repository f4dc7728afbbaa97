"""descriptives.csv and representative.csv of the cohort step against direct computations."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.tables import make_table
from pipeline.stats import representative
from pipeline.stats.descriptives import group_descriptives
from pipeline.stats.representative import median_distance_scores

SUBJECTS = [f"sub-{i:02d}" for i in range(1, 8)]
CONDITIONS = ("baseline", "unlocked", "locked")


def _long(rng, keys: dict[str, list[str]], value: str, extra: dict) -> pd.DataFrame:
    """Random values per subject x condition x keys, about one in six missing."""
    index = pd.MultiIndex.from_product(
        [SUBJECTS, ["abd-frontal", "flex-sagittal"], CONDITIONS, *keys.values()],
        names=["subject", "task", "condition", *keys],
    )
    frame = index.to_frame(index=False).assign(**extra)
    values = rng.normal(10.0, 3.0, len(frame))
    values[rng.random(len(frame)) < 1 / 6] = np.nan
    return frame.assign(**{value: values})


@pytest.fixture(scope="module")
def inputs():
    rng = np.random.default_rng(3)
    kin = _long(rng, {"metric": ["gh_rmse"], "axis": ["x", "y", "z"]}, "value", {"unit": "mm"})
    emg = _long(rng, {"muscle": ["TD", "PM"]}, "peak_pct_mvc", {})
    cor = _long(rng, {"quantity": ["dynamic_rms"], "axis": ["3d"]}, "value", {"unit": "mm"})
    kin.loc[(kin["task"] == "flex-sagittal") & (kin["axis"] == "x"), "value"] = np.nan
    return (
        make_table("kinematics.csv", kin),
        make_table("emg_peaks.csv", emg),
        make_table("cor_tracking.csv", cor),
    )


def _direct(table: pd.DataFrame, keys: list[str], value: str) -> pd.DataFrame:
    """n, median, q1, q3 with pandas (linear quartiles, NaN skipped)."""
    g = table.groupby([*keys, "condition"])[value]
    return pd.DataFrame(
        {
            "n": g.count(),
            "median": g.median(),
            "q1": g.quantile(0.25),
            "q3": g.quantile(0.75),
        }
    )


@pytest.mark.parametrize(
    ("source", "position", "keys", "value"),
    [
        ("kinematics", 0, ["task", "metric", "axis"], "value"),
        ("emg_peaks", 1, ["task", "muscle"], "peak_pct_mvc"),
        ("cor_tracking", 2, ["task", "quantity", "axis"], "value"),
    ],
)
def test_descriptives_equal_pandas_quantiles(inputs, source, position, keys, value):
    desc = group_descriptives(*inputs, vocabulary=PAPER)
    rows = desc[desc["source"] == source]
    if source == "kinematics":
        rows = rows.rename(columns={"quantity": "metric"})
    got = rows.set_index([*keys, "condition"])[["n", "median", "q1", "q3"]].sort_index()
    want = _direct(inputs[position], keys, value).sort_index()
    assert len(got) == len(want) == len(inputs[position]) // len(SUBJECTS)
    pd.testing.assert_frame_equal(got.astype(float), want.astype(float))


def test_descriptives_units_and_empty_groups(inputs):
    desc = group_descriptives(*inputs, vocabulary=PAPER)
    assert set(desc.loc[desc["source"] == "emg_peaks", "unit"]) == {"% MVC"}
    assert set(desc.loc[desc["source"] == "kinematics", "muscle"]) == {""}
    # a group with no finite value keeps its row: n = 0, no median
    gone = desc[(desc["task"] == "flex-sagittal") & (desc["axis"] == "x")]
    assert len(gone) == len(CONDITIONS) and (gone["n"] == 0).all() and gone["median"].isna().all()
    # the contract's columns, in order
    assert tuple(desc.columns) == tuple(make_table("descriptives.csv", desc).columns)


def test_descriptives_of_no_tables():
    empty = [make_table(n, []) for n in ("kinematics.csv", "emg_peaks.csv", "cor_tracking.csv")]
    assert group_descriptives(*empty, vocabulary=PAPER).empty


def test_representative_scores_equal_a_direct_computation(inputs):
    kin = inputs[0]
    got = median_distance_scores(kin).set_index("subject")["score"]
    # per subject, the mean over its finite metric groups (IQR > 0) of |value - median| / IQR
    want = {}
    finite = kin[np.isfinite(kin["value"])]
    for s in sorted(finite["subject"].unique()):
        dists = []
        for _, g in finite.groupby(["task", "condition", "metric", "axis"]):
            q1, med, q3 = np.quantile(g["value"].to_numpy(), [0.25, 0.5, 0.75])
            mine = g.loc[g["subject"] == s, "value"]
            if len(mine) and q3 > q1:
                dists.append(abs(float(mine.iloc[0]) - med) / (q3 - q1))
        want[s] = np.mean(dists) if dists else np.nan
    assert list(got.index) == list(want)
    np.testing.assert_allclose(got.to_numpy(float), list(want.values()), rtol=1e-12)


def test_representative_iqr_is_series_quantiles_bit_for_bit():
    """The per-group IQR equals pandas' ``Series.quantile(0.75) - quantile(0.25)`` (==), on
    groups of 1 to 12 values (odd and even, ties), so the scores are the same floats."""
    g = np.random.default_rng(6)
    groups = [np.round(g.normal(5.0, 2.0, n), 2 if n % 3 else 12) for n in range(1, 13)]
    values = np.concatenate(groups)
    rows = np.split(g.permutation(values.size), np.cumsum([len(v) for v in groups])[:-1])
    got = representative._iqr(values, rows)
    for r in rows:
        v = pd.Series(values[r])
        assert (got[r] == v.quantile(0.75) - v.quantile(0.25)).all()
