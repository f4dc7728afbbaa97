"""CoR tracking in the report: figure, group table and Methods paragraph.

The figure follows Fig. 4a/b of Pan et al. (IEEE TNSRE 2023): for a representative subject,
the robot's centre of rotation (O_GH of the passive chain, from its encoders) and the GH centre
(tracker) over the mean cycle, in the vertical (y-z, sagittal) and horizontal (x-y) planes of
frame O, unlocked against locked, one row per task. Both paths start from the GH mean cycle's
first point (trajectories.csv ``delta_gh`` and ``delta_cor``), so the static offset shows as
the distance between them; a frozen (locked) chain is a single point.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from functools import partial

import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.lines import Line2D

from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.report.figures import (
    CONDITION_COLOURS,
    CONDITION_LABELS,
    _grid,
    _no_data,
    _norm_axis,
    _row_label,
    _text,
    expected_grid_size,
)
from pipeline.kinds.shoulder.report.results import kinematics_view
from pipeline.reporting.figure_registry import FigureContext, ReportFigure
from pipeline.reporting.views import TableView

#: (title, horizontal axis, vertical axis) of each column.
PLANES = (
    ("vertical plane: z vs y (mm)", "y", "z"),
    ("horizontal plane: y vs x (mm)", "x", "y"),
)
ROBOT_CONDITIONS = ("unlocked", "locked")


def _path(t: pd.DataFrame, task: str, condition: str, quantity: str) -> np.ndarray | None:
    """(points, 3) mean-cycle path x, y, z (mm) of ``quantity``, or None when absent."""
    sub = t[(t["task"] == task) & (t["condition"] == condition) & (t["quantity"] == quantity)]
    if sub.empty:
        return None
    wide = sub.pivot_table(index="point", columns="axis", values="mean")
    if not set("xyz") <= set(wide.columns):
        return None
    return wide[["x", "y", "z"]].to_numpy(float)


def cor_tracking_figure(
    trajectories: pd.DataFrame,
    subject: str | None,
    tasks: Sequence[str],
    conditions: Sequence[str] = ROBOT_CONDITIONS,
) -> Figure | None:
    """The CoR tracking figure (module docstring), or None when there is nothing to draw."""
    if subject is None or trajectories.empty or not tasks:
        return None
    t = _norm_axis(trajectories[trajectories["subject"] == subject])
    if not (t["quantity"] == "delta_cor").any():
        return None
    fig, axes = _grid(len(tasks), len(PLANES), title=True)
    index = {"x": 0, "y": 1, "z": 2}
    for i, task in enumerate(tasks):
        for j, (title, h, v) in enumerate(PLANES):
            ax = axes[i, j]
            drawn = False
            for c in conditions:
                colour = CONDITION_COLOURS.get(c, "grey")
                gh, cor = _path(t, task, c, "delta_gh"), _path(t, task, c, "delta_cor")
                if gh is None or cor is None:
                    continue
                ax.plot(gh[:, index[h]], gh[:, index[v]], "--", color=colour, lw=1.0)
                ax.plot(cor[:, index[h]], cor[:, index[v]], "-", color=colour, lw=1.4)
                ax.plot(cor[0, index[h]], cor[0, index[v]], "o", color=colour, ms=3)
                drawn = True
            if not drawn:
                _no_data(ax)
            ax.set_aspect("equal", adjustable="datalim")
            ax.set_xlabel(f"{h} (mm)", fontsize=7)
            if i == 0:
                ax.set_title(title, fontsize=7)
        _row_label(axes[i, 0], task)
    fig.suptitle(f"CoR tracking, subject {_text(subject)}", fontsize=9, y=0.995, va="top")
    handles = [
        Line2D([], [], color=CONDITION_COLOURS.get(c, "grey"), label=CONDITION_LABELS.get(c, c))
        for c in conditions
    ]
    handles += [
        Line2D([], [], color="black", ls="-", label="robot CoR"),
        Line2D([], [], color="black", ls="--", label="GH centre"),
    ]
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), fontsize=7, frameon=False)
    return fig


def cor_tracking_view(
    descriptives: pd.DataFrame,
    stats: pd.DataFrame,
    tasks: Sequence[str],
    conditions: Sequence[str],
    alpha: float,
) -> TableView:
    """Group table: median [IQR] per robot condition (``descriptives``: the CoR tracking rows of
    descriptives.csv, quantity named metric), unlocked-vs-locked test per row (marks at
    significance level ``alpha``)."""
    robot = [c for c in conditions if c in ROBOT_CONDITIONS]
    shown = descriptives.copy()
    lag = shown["metric"] == "lag_s"  # tens of ms: shown in ms, not as 0.1 s
    quartiles = ["median", "q1", "q3"]
    shown.loc[lag, quartiles] = shown.loc[lag, quartiles].astype(float) * 1000
    shown.loc[lag, ["metric", "unit"]] = ["lag", "ms"]
    view = kinematics_view(
        shown,
        stats.rename(columns={"quantity": "metric"}),
        tasks,
        robot,
        alpha,
    )
    return dataclasses.replace(
        view,
        caption="CoR tracking: robot CoR against P_GH, group median [IQR] per condition and "
        "the unlocked-vs-locked test",
        columns=(view.columns[0], "quantity", *view.columns[2:]),
        table_id="table-cor-tracking",
        note="static_offset: mean CoR − P_GH over the analysed cycles; dynamic_rms / "
        "dynamic_max: the remaining error; lag: delay of the CoR behind P_GH (not tested: "
        "a locked chain does not move). " + view.note,
    )


def methods_paragraph(protocol: Protocol) -> str:
    """The Methods paragraph of the CoR tracking analysis."""
    c = protocol.cor_tracking
    noise = (
        " The dynamic RMS was corrected for white tracker noise, whose variance was estimated "
        "per cycle as one sixth of the variance of the second differences of the error."
        if c.subtract_noise
        else ""
    )
    return (
        "In the robot conditions the robot's centre of rotation (CoR) was computed from the "
        "passive-chain encoders P1–P4 by the device's forward kinematics (Pan et al., eq. 5), "
        "interpolated at the tracker samples through the trial's synchronisation, and compared "
        "with P_GH over the analysed cycles. The static offset is the mean of CoR − P_GH; the "
        "dynamic error is the remainder, summarised by its RMS and maximum per axis and in 3-D."
        + noise
        + " The lag of the CoR behind P_GH was the delay maximising their normalised "
        f"cross-correlation (searched within ±{c.max_lag_s:g} s, refined to a sub-sample "
        "delay by a parabola through the peak), per axis and for the 3-D vector; axes along "
        f"which the CoR moved with an SD below {c.lag_min_sd_mm:g} mm were given no lag. Static "
        "offset and dynamic error were compared between HIL-unlocked and HIL-locked with the "
        "rule used for the kinematic metrics."
    )


def cor_tracking_figures(context: FigureContext) -> list[ReportFigure]:
    """Figure source of Fig. 11: CoR tracking of the representative subject."""
    subject = context.representative
    who = f"subject {subject}" if subject else "no subject"
    trajectories = context.tables["trajectories.csv"]
    has_cor = (trajectories["subject"] == subject) & (trajectories["quantity"] == "delta_cor")
    size = expected_grid_size(len(context.protocol.tasks), bool(has_cor.any()), title=True)
    return [
        ReportFigure(
            "fig-11",
            "11",
            "CoR tracking of a representative subject",
            "Robot CoR (solid; passive encoders) and GH centre (dashed; tracker) over the mean "
            "cycle in the vertical and horizontal planes, both from the GH path's first point, "
            f"unlocked against locked (a frozen chain is a point); one row per task. Shown: {who}.",
            partial(cor_tracking_figure, trajectories, subject, context.protocol.tasks),
            size_in=size,
        )
    ]
