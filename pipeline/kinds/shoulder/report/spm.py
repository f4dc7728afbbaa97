"""The report's waveform-statistics pieces: SPM figures, summary table and Methods paragraph.

Figure layout (the standard SPM presentation, Pataky 2012): per task, one column per curve; the
upper row of each block shows the mean ± SD over subjects of the compared conditions' mean
cycles, the lower row the test statistic with its critical threshold (dashed) and the
supra-threshold clusters shaded and labelled with their p. Kinematic blocks show the
unlocked-locked SPM{t}; EMG blocks the rm-ANOVA SPM{F} over the three conditions (the post hoc
pairs are in the summary table and spm_clusters.csv).
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.kinds.shoulder.protocol import CONDITION_PAIRS, Protocol
from pipeline.kinds.shoulder.report.figures import (
    CONDITION_COLOURS,
    TRAJECTORY_PANELS,
    _grid,
    _legend,
    _no_data,
    grid_size_in,
)
from pipeline.reporting.figure_registry import FigureContext, ReportFigure
from pipeline.reporting.views import MISSING, TableView
from pipeline.stats.spm import OMNIBUS, corrected_alpha

KINEMATIC_COMPARISON = "unlocked-locked"
_STAT_LABEL = {"paired-t": "SPM{t}", "anova1rm": "SPM{F}"}


SPM_ROWS = 4  # kinematic means, their SPM{t}; EMG means, their SPM{F}


def _p_text(p: float) -> str:
    return "p<0.001" if p < 0.001 else f"p={p:.3f}"


def _x(points: int) -> np.ndarray:
    return np.linspace(0.0, 100.0, points)


def _means(ax, bands: pd.DataFrame, conditions: Sequence[str]) -> None:
    """Mean ± SD over subjects of each condition's mean cycle (rows of group_curves.csv)."""
    drawn = False
    for c in conditions:
        d = bands[bands["condition"] == c]
        if d.empty:
            continue
        m, s = d["mean"].to_numpy(float), d["sd"].fillna(0).to_numpy(float)
        x, colour = _x(m.size), CONDITION_COLOURS.get(c, "grey")
        ax.fill_between(x, m - s, m + s, color=colour, alpha=0.2, linewidth=0)
        ax.plot(x, m, color=colour, linewidth=1.0)
        drawn = True
    if not drawn:
        _no_data(ax)


def _spm_panel(ax, curve: pd.DataFrame, clusters: pd.DataFrame) -> None:
    """The statistic over the cycle, its critical threshold and the labelled clusters."""
    if curve.empty:
        _no_data(ax)
        return
    z = curve.sort_values("point")["statistic"].to_numpy(float)
    x = _x(z.size)
    ax.plot(x, z, color="black", linewidth=1.0)
    head = clusters.iloc[0]
    thr = float(head["threshold"])
    two_tailed = "paired-t" in str(head["test"])
    for level in (thr, -thr) if two_tailed else (thr,):
        ax.axhline(level, color="#d62728", linestyle="--", linewidth=0.8)
    ax.axhline(0.0, color="grey", linewidth=0.5)
    for _, c in clusters.dropna(subset=["start_pct"]).iterrows():
        inside = (x >= c["start_pct"]) & (x <= c["end_pct"])
        ax.fill_between(x, 0, z, where=inside, color="#ff7f0e", alpha=0.5, linewidth=0)
        ax.text(
            (c["start_pct"] + c["end_pct"]) / 2,
            float(c["peak_stat"]),
            _p_text(float(c["p"])),
            ha="center",
            va="bottom" if c["peak_stat"] >= 0 else "top",
            fontsize=6,
        )
    kind = "anova1rm" if "anova1rm" in str(head["test"]) else "paired-t"
    ax.set_ylabel(_STAT_LABEL[kind], fontsize=6)


def _select(frame: pd.DataFrame, **keys) -> pd.DataFrame:
    mask = np.ones(len(frame), dtype=bool)
    for k, v in keys.items():
        mask &= frame[k].fillna("").astype(str).to_numpy() == v
    return frame[mask]


def spm_figure(
    task: str,
    bands: pd.DataFrame,
    clusters: pd.DataFrame,
    curves: pd.DataFrame,
    muscles: Sequence[str],
    conditions: Sequence[str],
) -> Figure | None:
    """One task's SPM figure (module docstring), or None when the task has no SPM result."""
    if _select(clusters, task=task).empty:
        return None
    n_cols = max(len(TRAJECTORY_PANELS), len(muscles))
    fig, axes = _grid(SPM_ROWS, n_cols, title=True)
    pair = KINEMATIC_COMPARISON.split("-")
    for j, (quantity, axis, title) in enumerate(TRAJECTORY_PANELS):
        keys = {"task": task, "quantity": quantity, "axis": axis}
        _means(axes[0, j], _select(bands, **keys), pair)
        axes[0, j].set_title(title, fontsize=7)
        sel = {**keys, "comparison": KINEMATIC_COMPARISON}
        _spm_panel(axes[1, j], _select(curves, **sel), _select(clusters, **sel))
    for j, muscle in enumerate(muscles):
        _means(axes[2, j], _select(bands, task=task, quantity="emg", muscle=muscle), conditions)
        axes[2, j].set_title(f"{muscle} (% MVC)", fontsize=7)
        sel = {"task": task, "quantity": "emg", "muscle": muscle, "comparison": OMNIBUS}
        _spm_panel(axes[3, j], _select(curves, **sel), _select(clusters, **sel))
        axes[3, j].set_xlabel("cycle (%)", fontsize=7)
    for row in (0, 1, 2, 3):
        for j in range(len(muscles) if row >= 2 else len(TRAJECTORY_PANELS), n_cols):
            axes[row, j].set_axis_off()
    fig.suptitle(f"{task}: SPM of the mean cycles", fontsize=9, y=0.995, va="top")
    _legend(fig, conditions)
    return fig


def spm_view(clusters: pd.DataFrame) -> TableView:
    """Summary table: every comparison with a supra-threshold cluster, one row per comparison."""
    rows = []
    keys = ["task", "quantity", "axis", "muscle", "comparison", "test"]
    if not clusters.empty:
        found = clusters.dropna(subset=["start_pct"])
        for ident, g in found.groupby(keys, sort=False):
            task, quantity, axis, muscle, comparison, test = (str(v) for v in ident)
            curve = " ".join(v for v in (quantity, axis, muscle) if v and v != "nan")
            spans = "; ".join(
                f"{c.start_pct:.1f}–{c.end_pct:.1f} % ({_p_text(c.p)})" for c in g.itertuples()
            )
            h = g.iloc[0]
            rows.append(
                (
                    task,
                    curve,
                    comparison,
                    test,
                    str(int(h["n_subjects"])),
                    f"{h['alpha']:.4g}",
                    f"{h['threshold']:.3f}",
                    spans or MISSING,
                )
            )
    n_tests = 0 if clusters.empty else len(clusters.drop_duplicates(subset=keys))
    return TableView(
        "Waveform statistics (SPM): comparisons with supra-threshold clusters",
        ("task", "curve", "comparison", "test", "n", "α", "threshold", "clusters (% of cycle)"),
        tuple(rows),
        row_classes=("sig",) * len(rows),
        note=f"{len(rows)} of {n_tests} SPM tests have clusters; all are in spm_clusters.csv.",
        table_id="table-spm",
    )


def spm_paragraph(protocol: Protocol) -> str | None:
    """The Methods paragraph of the SPM step from the settings used (None when disabled)."""
    spm = protocol.statistics.spm
    if spm is None or not spm.enabled:
        return None
    alpha = protocol.statistics.alpha
    m = len(CONDITION_PAIRS)
    a = corrected_alpha(alpha, m, spm.correction)
    name = {"bonferroni": "Bonferroni", "sidak": "Šidák"}[spm.correction]
    return (
        "Whole-cycle differences were tested by one-dimensional statistical parametric mapping "
        f"(spm1d; Pataky, Comput Methods Biomech Biomed Engin 2012) on the {protocol.movement.cycle_points}-point mean "
        "cycles of each subject. Kinematic curves (θ_lb and each axis of ΔP_GH and ΔP_Trk) were "
        "compared by two-tailed paired SPM{t} tests, HIL-unlocked vs HIL-locked and each HIL "
        "condition vs baseline; EMG profiles by a one-way repeated-measures SPM{F} over the "
        f"three conditions at α = {alpha:g}, followed by paired SPM{{t}} post hoc tests. The {m} "
        f"pairwise comparisons of each curve were tested at the {name}-corrected α = {a:.4g}. "
        f"Normality was checked by spm1d's D'Agostino-Pearson K² SPM at α = {alpha:g} (paired "
        "differences, or rm-ANOVA residuals); where it was rejected at any point, or could not "
        "be tested (fewer than 8 subjects), the non-parametric test was used "
        f"({spm.permutations} random permutations, seed {spm.seed}, or all permutations when "
        "fewer; cluster extent as the cluster metric). Subjects missing a condition were "
        "excluded from that curve's tests. Clusters are reported as % of the cycle with their "
        "cluster-level p."
    )


def spm_figures(context: FigureContext) -> list[ReportFigure]:
    """Figure source of Figs. 12a, b, ...: one SPM figure per task that has SPM results."""
    t, protocol = context.tables, context.protocol
    muscles, conds = protocol.devices.emg.muscles, protocol.conditions
    tasks = [task for task in protocol.tasks if not _select(t["spm_clusters.csv"], task=task).empty]
    return [
        ReportFigure(
            f"fig-12{chr(97 + i)}",
            f"12{chr(97 + i)}",
            f"Waveform statistics (SPM), {task}",
            "Upper rows: mean ± SD over subjects of the mean cycles (kinematics: HIL-unlocked and "
            "HIL-locked; EMG: the three conditions). Lower rows: the unlocked-locked SPM{t} "
            "(kinematics) or the rm-ANOVA SPM{F} (EMG) with the critical threshold (dashed); "
            "supra-threshold clusters shaded and labelled with their p (spm_clusters.csv).",
            partial(
                spm_figure,
                task,
                t["group_curves.csv"],
                t["spm_clusters.csv"],
                t["spm_curves.csv"],
                muscles,
                conds,
            ),
            size_in=grid_size_in(SPM_ROWS, title=True),  # never None: the task has results
        )
        for i, task in enumerate(tasks)
    ]
