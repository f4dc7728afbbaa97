"""Group results tables of the report: median [IQR] per condition beside each comparison's test.

Medians and IQRs describe each condition on every subject that has a value for it
(descriptives.csv of the cohort step: numpy "linear" quartiles); the test columns, n and the
change of medians come from the statistics tables (complete cases, the subjects actually tested:
stats_kinematics.csv, stats_emg.csv and emg_changes.csv). Nothing here computes a statistic. Rows significant at the protocol's α
are highlighted.
A group with values but no statistics row (fewer than 3 subjects, say) is listed with its medians
and "no test".
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from pipeline.reporting.views import (
    MISSING,
    TableView,
    fmt_effect,
    fmt_int,
    fmt_num,
    fmt_p,
    fmt_text,
    frame_view,
    is_missing,
    make_view,
    median_iqr,
    stars_legend,
)

METRIC_LABELS = {
    "limb_angle_rom": "ROM θ_lb",
    "limb_angle_rmse": "RMSE θ_lb",
    "gh_rmse": "RMSE ΔP_GH",
    "trunk_rmse": "RMSE ΔP_Trk",
}
_METRIC_ORDER = tuple(METRIC_LABELS)
_AXIS_ORDER = ("", "x", "y", "z")
EMG_COMPARISONS = ("omnibus", "baseline-unlocked", "baseline-locked", "unlocked-locked")


def _order(values, order: Sequence[str]) -> list:
    known = [v for v in order if v in set(values)]
    return known + sorted(v for v in set(values) if v not in order)


def described(descriptives: pd.DataFrame, source: str) -> pd.DataFrame:
    """The rows of descriptives.csv describing ``source`` (e.g. ``kinematics``), with its
    ``quantity`` column named ``metric`` as the views read it."""
    rows = descriptives[descriptives["source"] == source]
    return rows.rename(columns={"quantity": "metric"}).reset_index(drop=True)


def _summaries(rows: pd.DataFrame, keys: list[str]) -> dict[tuple, dict]:
    """n, median, q1, q3 of descriptives.csv rows per keys + condition."""
    cols = [*keys, "condition"]
    return {
        tuple(str(v) for v in r[: len(cols)]): dict(
            zip(("n", "median", "q1", "q3"), r[len(cols) :], strict=True)
        )
        for r in rows[[*cols, "n", "median", "q1", "q3"]].itertuples(index=False, name=None)
    }


def _axis_str(frame: pd.DataFrame) -> pd.DataFrame:
    f = frame.copy()
    f["axis"] = f["axis"].fillna("").astype(str)
    return f


def kinematics_view(
    descriptives: pd.DataFrame,
    stats: pd.DataFrame,
    tasks: Sequence[str],
    conditions: Sequence[str],
    alpha: float,
) -> TableView:
    """One row per task x metric x axis: median [IQR] per condition (``descriptives``: rows of
    descriptives.csv, ``described``), test unlocked vs locked; rows with p <= ``alpha``
    highlighted."""
    k = _axis_str(descriptives) if not descriptives.empty else descriptives
    s = _axis_str(stats) if not stats.empty else stats
    summ = _summaries(k, ["task", "metric", "axis"])
    stat_rows = {(str(r.task), str(r.metric), str(r.axis)): r for r in s.itertuples(index=False)}
    units = {}
    if not k.empty:
        for r in k[["task", "metric", "axis", "unit"]].drop_duplicates().itertuples(index=False):
            units[(str(r.task), str(r.metric), str(r.axis))] = fmt_text(r.unit)
    groups = set(stat_rows) | {key[:3] for key in summ}
    all_tasks = _order({g[0] for g in groups}, tasks)
    rows, classes = [], []
    for task in all_tasks:
        in_task = [g for g in groups if g[0] == task]
        for metric in _order({g[1] for g in in_task}, _METRIC_ORDER):
            for axis in _order({g[2] for g in in_task if g[1] == metric}, _AXIS_ORDER):
                key = (task, metric, axis)
                st = stat_rows.get(key)
                medians = [median_iqr(summ.get((*key, c))) for c in conditions]
                if st is None:
                    test_cells = ["no test", MISSING, MISSING, MISSING, MISSING, MISSING]
                    n = max((summ.get((*key, c), {}).get("n", 0) for c in conditions), default=0)
                    n_cell = fmt_int(n)
                else:
                    test_cells = [
                        fmt_text(st.test),
                        fmt_num(st.statistic),
                        fmt_p(st.p, alpha),
                        fmt_effect(st.effect_size, st.effect_size_name),
                        fmt_num(st.change_pct, 1),
                        fmt_num(st.normality_p, 3),
                    ]
                    n_cell = fmt_int(st.n)
                rows.append(
                    [
                        task,
                        METRIC_LABELS.get(metric, metric),
                        axis or MISSING,
                        units.get(key, ""),
                        n_cell,
                        *medians,
                        *test_cells,
                    ]
                )
                sig = st is not None and not is_missing(st.p) and float(st.p) <= alpha
                classes.append("sig" if sig else "")
    columns = [
        "task",
        "metric",
        "axis",
        "unit",
        "n",
        *[f"{c} median [IQR]" for c in conditions],
        "test (unlocked vs locked)",
        "statistic",
        "p",
        "effect size",
        "Δ median (%)",
        "Shapiro-Wilk p",
    ]
    return make_view(
        "Kinematic metrics: group median [IQR] per condition and the unlocked-vs-locked test",
        columns,
        rows,
        row_classes=classes,
        table_id="table-kinematics",
        note="n: subjects in the test (complete cases); Δ median: 100 × (locked − unlocked) / "
        f"unlocked median of the tested subjects. Rows with p ≤ {alpha:g} are highlighted; "
        f"{stars_legend(alpha)}.",
    )


def _emg_changes(changes: pd.DataFrame) -> dict[tuple[str, str, str], float]:
    """change_pct per task x muscle x pair from emg_changes.csv."""
    return {
        (str(r.task), str(r.muscle), str(r.comparison)): r.change_pct
        for r in changes.itertuples(index=False)
    }


def emg_view(
    descriptives: pd.DataFrame,
    stats: pd.DataFrame,
    changes: pd.DataFrame,
    tasks: Sequence[str],
    muscles: Sequence[str],
    conditions: Sequence[str],
    alpha: float,
) -> TableView:
    """One row per task x muscle x comparison: medians of the conditions compared (``descriptives``:
    the EMG rows of descriptives.csv), the test (stats_emg.csv) and the change of medians (emg_changes.csv); the omnibus p or adjusted post
    hoc p <= ``alpha`` highlighted."""
    summ = _summaries(descriptives, ["task", "muscle"])
    change_of = _emg_changes(changes)
    by_group: dict[tuple[str, str], list] = {}
    for r in stats.itertuples(index=False):
        by_group.setdefault((str(r.task), str(r.muscle)), []).append(r)
    groups = set(by_group) | {key[:2] for key in summ}
    rows, classes = [], []
    for task in _order({g[0] for g in groups}, tasks):
        for muscle in _order({g[1] for g in groups if g[0] == task}, muscles):
            key = (task, muscle)
            med = {c: median_iqr(summ.get((*key, c))) for c in conditions}
            st_rows = sorted(
                by_group.get(key, []),
                key=lambda r: (
                    EMG_COMPARISONS.index(r.comparison)
                    if r.comparison in EMG_COMPARISONS
                    else len(EMG_COMPARISONS)
                ),
            )
            if not st_rows:
                rows.append(
                    [task, muscle, "no test", MISSING, *[med[c] for c in conditions]]
                    + [MISSING] * 6
                )
                classes.append("")
                continue
            for st in st_rows:
                involved = (
                    set(conditions) if st.comparison == "omnibus" else set(st.comparison.split("-"))
                )
                cells = [med[c] if c in involved else "" for c in conditions]
                change = change_of.get((task, muscle, st.comparison), float("nan"))
                rows.append(
                    [
                        task,
                        muscle,
                        st.comparison,
                        fmt_int(st.n),
                        *cells,
                        fmt_text(st.test),
                        fmt_num(st.statistic),
                        fmt_p(st.p, alpha),
                        fmt_p(st.p_adj, alpha) if st.comparison != "omnibus" else MISSING,
                        fmt_effect(st.effect_size, st.effect_size_name),
                        fmt_num(change, 1) if st.comparison != "omnibus" else MISSING,
                    ]
                )
                decisive = st.p if st.comparison == "omnibus" else st.p_adj
                sig = not is_missing(decisive) and float(decisive) <= alpha
                classes.append(
                    ("sig " if sig else "") + ("omnibus" if st.comparison == "omnibus" else "")
                )
    columns = [
        "task",
        "muscle",
        "comparison",
        "n",
        *[f"{c} median [IQR] (% MVC)" for c in conditions],
        "test",
        "statistic",
        "p",
        "p adjusted",
        "effect size",
        "Δ median (%)",
    ]
    return make_view(
        "EMG peaks (% MVC): group median [IQR] per condition, omnibus test and post hoc pairs",
        columns,
        rows,
        row_classes=[c.strip() for c in classes],
        table_id="table-emg",
        note="Post hoc rows: p adjusted over the three pairs of the family; Δ median: 100 × "
        "(second − first) / first median on subjects with both conditions (emg_changes.csv). "
        f"Highlighted: omnibus p ≤ {alpha:g} or adjusted post hoc p ≤ {alpha:g}; "
        f"{stars_legend(alpha)}.",
    )


def replication_view(replication: pd.DataFrame | None) -> TableView | None:
    """The replication table as given (None when the runner gave none)."""
    if replication is None:
        return None
    view = frame_view(
        "Replication of the reference study's reported results",
        replication,
        table_id="table-replication",
        note="One row per reported quantity; agree = direction and significance agree "
        "(see pipeline/kinds/shoulder/statistics/replication.py).",
    )
    if "agree" in replication.columns:
        classes = tuple("" if bool(a) else "warning" for a in replication["agree"].fillna(False))
        view = TableView(
            view.caption,
            view.columns,
            view.rows,
            classes,
            view.note,
            view.table_id,
            view.numeric,
        )
    return view
