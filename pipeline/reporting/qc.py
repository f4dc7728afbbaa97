"""Quality-control views of the report: exclusions, sync per link, calibration per subject, qc.

``exclusions`` lists every qc.csv ``error`` row (what was excluded and why): the report shows it
first. The other views summarise the sync offsets and quality per link (every trial is in
sync.csv, which the report links), give the tracker calibration and GH-fit residuals of every
subject, and every warning and error row.
"""

from __future__ import annotations

from collections.abc import Sequence

import pandas as pd

from pipeline.reporting.views import MISSING, TableView, fmt_num, fmt_sig, fmt_text, make_view

_QC_COLUMNS = ("subject", "task", "condition", "stage", "code", "message")
#: Calibration quantities in display order, with their headers.
CALIBRATION_QUANTITIES = (
    ("gh_center_x", "GH centre x"),
    ("gh_center_y", "GH centre y"),
    ("gh_center_z", "GH centre z"),
    ("gh_radius", "GH sphere radius"),
    ("cor_residual_rms", "GH-fit residual RMS"),
    ("calib_position_x", "T_B^S x"),
    ("calib_position_y", "T_B^S y"),
    ("calib_position_z", "T_B^S z"),
    ("calib_rotation_deg", "T_B^S rotation"),
)
_SEVERITY_RANK = {"error": 0, "warning": 1, "info": 2}


def qc_counts(qc: pd.DataFrame) -> dict[str, int]:
    """Number of rows per severity (info, warning, error)."""
    sev = qc["severity"].astype(str) if not qc.empty else pd.Series(dtype=str)
    return {s: int((sev == s).sum()) for s in ("info", "warning", "error")}


def _qc_rows(qc: pd.DataFrame, severities: Sequence[str]) -> pd.DataFrame:
    if qc.empty:
        return qc
    q = qc[qc["severity"].astype(str).isin(severities)].copy()
    q["_rank"] = q["severity"].map(_SEVERITY_RANK).fillna(3)
    q = q.fillna("")
    return q.sort_values(
        ["_rank", "subject", "task", "condition", "stage", "code"], kind="mergesort"
    )


def exclusions_view(qc: pd.DataFrame) -> TableView:
    """Every ``error`` row of qc.csv: the trial, cycles or channel that was excluded, and why."""
    q = _qc_rows(qc, ["error"])
    rows = [
        [fmt_text(r[c]) if r[c] != "" else MISSING for c in _QC_COLUMNS] for _, r in q.iterrows()
    ]
    return make_view(
        "Excluded data (qc.csv error rows)",
        _QC_COLUMNS,
        rows,
        row_classes=["error"] * len(rows),
        table_id="table-exclusions",
    )


def qc_view(qc: pd.DataFrame) -> TableView:
    """Every warning and error row of qc.csv, errors first."""
    q = _qc_rows(qc, ["error", "warning"])
    cols = ("severity", *_QC_COLUMNS)
    rows = [[fmt_text(r[c]) if r[c] != "" else MISSING for c in cols] for _, r in q.iterrows()]
    return make_view(
        "Quality-control warnings and errors",
        cols,
        rows,
        row_classes=[str(r["severity"]) for _, r in q.iterrows()],
        table_id="table-qc",
    )


#: Where the report links sync.csv (every trial's offset, drift and quality), relative to
#: report.html in a run's output folder.
SYNC_CSV = "tables/sync.csv"


def sync_view(sync: pd.DataFrame, tasks: Sequence[str], conditions: Sequence[str]) -> TableView:
    """One row per link (reference ← target, method) over every subject: how many subjects and
    trials, the range of their offsets (ms) and drifts (ppm), and the lowest alignment quality
    with its subject and trial.

    A summary, not a row per subject or trial, so the table keeps its size as a study grows
    (every trial's values are in sync.csv, which the report links); trials are ordered by
    subject, then the protocol's ``tasks`` and ``conditions`` to name the lowest-quality one.
    """
    rows = []
    if not sync.empty:
        s = sync.fillna({"task": "", "condition": ""})
        s = s.assign(
            offset_ms=pd.to_numeric(s["offset_s"], errors="coerce") * 1000.0,
            drift_ppm=pd.to_numeric(s["drift_ppm"], errors="coerce"),
            quality=pd.to_numeric(s["quality"], errors="coerce"),
            _order=[
                (str(subject), *_trial_rank(t, c, tasks, conditions))
                for subject, t, c in zip(s["subject"], s["task"], s["condition"], strict=True)
            ],
        )
        # sync.csv is sorted by label; in protocol order, a tie (trigger quality is often 1)
        # names the first trial recorded, not the alphabetically first condition
        s = s.sort_values("_order", kind="mergesort")
        for (ref, tgt, method), g in s.groupby(["reference", "target", "method"], dropna=False):
            worst = g.loc[g["quality"].idxmin()] if g["quality"].notna().any() else None
            rows.append(
                [
                    f"{fmt_text(ref)} ← {fmt_text(tgt)}",
                    fmt_text(method),
                    str(g["subject"].nunique()),
                    str(len(g)),
                    _range(g["offset_ms"], 2),
                    _range(g["drift_ppm"], 1),
                    fmt_sig(g["quality"].min(), 3),
                    MISSING
                    if worst is None
                    else f"{worst['subject']} {_trial_label(worst['task'], worst['condition'])}",
                ]
            )
    return make_view(
        f"Clock alignment per link over every subject (t_reference = t_target + offset; every "
        f"trial in {SYNC_CSV})",
        [
            "reference ← target",
            "method",
            "subjects",
            "trials",
            "offset (ms)",
            "drift (ppm)",
            "lowest quality",
            "in",
        ],
        rows,
        table_id="table-sync",
    )


def _trial_rank(task: str, condition: str, tasks: Sequence[str], conditions: Sequence[str]):
    """Sort key of a trial in protocol order (tasks, then conditions; unknown ones last)."""
    t = tasks.index(task) if task in tasks else len(tasks)
    c = conditions.index(condition) if condition in conditions else len(conditions)
    return (t, c, task, condition)


def _trial_label(task: str, condition: str) -> str:
    return f"{task} {condition}".strip() or MISSING


def _range(values: pd.Series, digits: int) -> str:
    """``min – max`` of ``values`` with ``digits`` decimals (one number when they are equal)."""
    finite = values.dropna()
    if finite.empty:
        return MISSING
    low, high = fmt_num(finite.min(), digits), fmt_num(finite.max(), digits)
    return low if low == high else f"{low} – {high}"


def calibration_view(calibration: pd.DataFrame, subjects: Sequence[str]) -> TableView:
    """One row per subject: GH centre (AM frame), radius, fit residual, tracker calibration."""
    c = calibration
    present = [q for q, _ in CALIBRATION_QUANTITIES if not c.empty and (c["quantity"] == q).any()]
    extra = (
        sorted(set(c["quantity"]) - {q for q, _ in CALIBRATION_QUANTITIES}) if not c.empty else []
    )
    quantities = present + extra
    headers = dict(CALIBRATION_QUANTITIES)
    units = {}
    values: dict[tuple[str, str], float] = {}
    for _, r in c.iterrows():
        values[(str(r["subject"]), str(r["quantity"]))] = r["value"]
        units.setdefault(str(r["quantity"]), fmt_text(r["unit"]))
    order = (
        list(subjects) + sorted(set(c["subject"].astype(str)) - set(subjects))
        if not c.empty
        else list(subjects)
    )
    rows = []
    for s in order:
        rows.append([s, *[fmt_num(values.get((s, q)), 2) for q in quantities]])
    cols = ["subject", *[f"{headers.get(q, q)} ({units.get(q, '')})" for q in quantities]]
    return make_view(
        "Tracker calibration and GH-centre fit per subject",
        cols,
        rows,
        table_id="table-calibration",
        note="GH centre in the acromion-sensor frame; residual: RMS distance of the upper-arm "
        "positions from the fitted sphere; T_B^S: pose of the calibration link end in the "
        "tracker frame.",
    )
