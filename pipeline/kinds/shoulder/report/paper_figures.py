"""Figure source of the paper's Figs. 8-10 (Pan et al., IEEE TNSRE 2023) for the report.

Registered in ``pipeline.kinds.shoulder.report.build.FIGURE_SOURCES``; drawn by
``pipeline.kinds.shoulder.report.figures``.
"""

from __future__ import annotations

from functools import partial

from pipeline.kinds.shoulder.report import figures
from pipeline.reporting.figure_registry import FigureContext, ReportFigure
from pipeline.reporting.views import stars_legend


def paper_figures(context: FigureContext) -> list[ReportFigure]:
    """Figs. 8, 9, 10a and 10b: representative kinematics, RMSE boxes, EMG envelopes, peaks."""
    t, protocol, subject = context.tables, context.protocol, context.representative
    tasks, conds, muscles = protocol.tasks, protocol.conditions, protocol.devices.emg.muscles
    who = f"subject {subject}" if subject else "no subject"
    alpha = protocol.statistics.alpha
    marks = stars_legend(alpha)
    rows = len(tasks)

    def of_subject(table: str) -> bool:  # the representative has rows in ``table``
        return subject is not None and (t[table]["subject"] == subject).any()

    return [
        ReportFigure(
            "fig-8",
            "8",
            "Kinematics of a representative subject",
            f"Mean (line) ± SD (band) over the analysed cycles of θ_lb, ΔP_GH and ΔP_Trk (offset "
            f"by their first point) for each condition; one row per task. Shown: {who} "
            f"({context.representative_reason}).",
            partial(
                figures.representative_kinematics, t["trajectories.csv"], subject, tasks, conds
            ),
            size_in=figures.expected_grid_size(rows, of_subject("trajectories.csv"), title=True),
        ),
        ReportFigure(
            "fig-9",
            "9",
            "RMSE against baseline across subjects",
            "RMSE of each HIL condition's mean trajectory against the baseline's, for θ_lb and "
            "each axis of ΔP_GH and ΔP_Trk: box (median, IQR, whiskers to 1.5 IQR) and one dot "
            f"per subject. Unlocked vs locked test (stats_kinematics): {marks}.",
            partial(
                figures.rmse_boxes, t["kinematics.csv"], t["stats_kinematics.csv"], tasks, alpha
            ),
            size_in=figures.expected_grid_size(rows, not t["kinematics.csv"].empty),
        ),
        ReportFigure(
            "fig-10a",
            "10a",
            "EMG envelopes of the representative subject",
            f"Mean ± SD over the analysed cycles of the MVC-normalised envelope of each muscle "
            f"and condition; one row per task. Shown: {who}.",
            partial(
                figures.representative_emg, t["emg_profiles.csv"], subject, tasks, muscles, conds
            ),
            size_in=figures.expected_grid_size(
                rows if muscles else 0, of_subject("emg_profiles.csv"), title=True
            ),
        ),
        ReportFigure(
            "fig-10b",
            "10b",
            "EMG peaks across subjects",
            "Peak % MVC (mean over the analysed cycles of the top-fraction mean) per muscle, task "
            "and condition, one dot per subject. Brackets: post hoc pairs with adjusted p "
            f"(stats_emg p_adj): {marks}.",
            partial(
                figures.emg_peak_boxes,
                t["emg_peaks.csv"],
                t["stats_emg.csv"],
                tasks,
                muscles,
                conds,
                alpha,
            ),
            size_in=figures.expected_grid_size(
                rows if muscles else 0, not t["emg_peaks.csv"].empty
            ),
        ),
    ]
