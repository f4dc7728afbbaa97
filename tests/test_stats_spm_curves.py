"""The SPM step's curve matrices (pipeline.stats.spm._curves) against pandas' pivot_table."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pipeline.stats import _table, spm

CONDITIONS = ("baseline", "unlocked", "locked")


def _reference(group: pd.DataFrame, value: str, conditions):
    """The subjects x conditions x points matrix by pivot_table, as the step first did."""
    wide = group.pivot_table(
        index=["subject", "condition"], columns="point", values=value, dropna=False
    )
    curves = {key: row.to_numpy(float) for key, row in wide.iterrows()}
    ok = pd.DataFrame(
        [
            {"subject": s, "condition": c, "ok": 0.0 if np.all(np.isfinite(v)) else np.nan}
            for (s, c), v in curves.items()
        ],
        columns=["subject", "condition", "ok"],
    )
    _, kept, dropped = _table.complete_cases(ok, "ok", conditions)
    y = np.array([[curves[(s, c)] for c in conditions] for s in kept], float)
    return y.reshape(len(kept), len(conditions), wide.shape[1]), kept, dropped


def _family(g: np.random.Generator, n: int, points: int = 11) -> pd.DataFrame:
    rows = [
        {"subject": f"sub-{s:02d}", "condition": c, "point": p, "mean": g.normal()}
        for s in g.permutation(n) + 1
        for c in (*CONDITIONS, "extra")
        for p in range(points)
    ]
    return pd.DataFrame(rows).sample(frac=1.0, random_state=1)  # rows in no order


@pytest.fixture(scope="module")
def families() -> list[pd.DataFrame]:
    """Complete; with a missing point, NaN and inf values, a subject lacking a condition, a
    condition nobody has, and duplicate cells."""
    g = np.random.default_rng(2)
    full = _family(g, 9)
    holes = _family(g, 8)
    holes = holes.drop(holes.index[(holes.subject == "sub-03") & (holes.point == 4)][:1])
    holes.loc[(holes.subject == "sub-05") & (holes.condition == "locked"), "mean"] = np.nan
    holes.loc[holes.index[(holes.subject == "sub-06")][:1], "mean"] = np.inf
    holes = holes[~((holes.subject == "sub-07") & (holes.condition == "unlocked"))]
    nobody = _family(g, 4)
    nobody = nobody[nobody.condition != "baseline"]
    dup = full[full.subject == "sub-02"].head(6).assign(mean=lambda d: d["mean"] + 0.5)
    return [full, holes, nobody, pd.concat([full, dup])]


def test_curves_equal_pivot_tables_exactly(families):
    for group in families:
        y, kept, dropped = spm._curves(group, "mean", CONDITIONS)
        ref_y, ref_kept, ref_dropped = _reference(group, "mean", CONDITIONS)
        assert (kept, dropped) == (ref_kept, ref_dropped)
        assert y.shape == ref_y.shape
        np.testing.assert_array_equal(y, ref_y)
    # the fixture's cases are there: drops for the hole, the NaN, the inf and the absent curve
    assert set(spm._curves(families[1], "mean", CONDITIONS)[2]) == {
        "sub-03",
        "sub-05",
        "sub-06",
        "sub-07",
    }
    assert spm._curves(families[2], "mean", CONDITIONS)[0].shape == (0, 3, 11)
