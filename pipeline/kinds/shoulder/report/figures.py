"""The report's figures, modelled on Figs. 8-10 of Pan et al. (IEEE TNSRE 2023).

Drawn with matplotlib's object API (``matplotlib.figure.Figure``, no pyplot), so no global
backend or figure state is touched and figures can be made in any process. Each function takes
the tidy tables (docs/results-tables.md) and returns a ``Figure``, or None when there is nothing
to draw; ``pipeline.reporting.figure_output`` saves it as SVG, PDF and PNG.

Sized for a journal page: every figure is the double-column width of IEEE Transactions
(``JOURNAL_WIDTH_IN``, 7.16 in = 182 mm), panels share it; text is 6 pt (ticks) to 8 pt
(titles) at that size, the smallest size journals accept. Missing conditions, subjects or NaN values leave a panel partly or wholly empty
("no data") instead of failing.

Significance marks scale the paper's with the protocol's α (``statistics.alpha``): ``*`` p <= α,
``**`` p <= α/5, ``***`` p <= α/50, which at α = 0.05 are the paper's 0.05, 0.01 and 0.001.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.reporting.figure_output import JOURNAL_WIDTH_IN
from pipeline.reporting.views import stars

CONDITION_COLOURS = {"baseline": "#444444", "unlocked": "#1f77b4", "locked": "#d62728"}
CONDITION_LABELS = {"baseline": "baseline", "unlocked": "HIL-unlocked", "locked": "HIL-locked"}
#: Fig. 8 panels: (quantity, axis, title) in trajectories.csv.
TRAJECTORY_PANELS = (
    ("limb_angle", "", "θ_lb (deg)"),
    ("delta_gh", "x", "ΔP_GH x (mm)"),
    ("delta_gh", "y", "ΔP_GH y (mm)"),
    ("delta_gh", "z", "ΔP_GH z (mm)"),
    ("delta_trunk", "x", "ΔP_Trk x (mm)"),
    ("delta_trunk", "y", "ΔP_Trk y (mm)"),
    ("delta_trunk", "z", "ΔP_Trk z (mm)"),
)
#: Fig. 9 panels: (metric, axis, title) in kinematics.csv / stats_kinematics.csv: the RMSE of
#: each Fig. 8 curve.
_RMSE_METRICS = {
    "limb_angle": "limb_angle_rmse",
    "delta_gh": "gh_rmse",
    "delta_trunk": "trunk_rmse",
}
RMSE_PANELS = tuple(
    (_RMSE_METRICS[quantity], axis, "RMSE " + title.replace(" (", "\n("))
    for quantity, axis, title in TRAJECTORY_PANELS
)
_PANEL_H = 1.3  # inches per panel row


def _text(s: str) -> str:
    """Label text with mathtext disabled: a ``$`` in a subject label is shown, not parsed."""
    return str(s).replace("$", r"\$")


def _top_in(title: bool) -> float:
    """Top margin (inches) of a panel grid: titles, plus the figure's title when it has one."""
    return 0.4 + (0.2 if title else 0.0)


def grid_size_in(rows: int, *, title: bool = False) -> tuple[float, float]:
    """(width, height) in inches of a ``_grid`` figure with ``rows`` panel rows."""
    return JOURNAL_WIDTH_IN, _PANEL_H * rows + 0.55 + _top_in(title)


def expected_grid_size(
    rows: int, has_data: bool, *, title: bool = False
) -> tuple[float, float] | None:
    """``grid_size_in`` of a figure with ``rows`` panel rows that will have data to draw, for
    ``ReportFigure.size_in``; None (not known in advance) when it may draw nothing."""
    return grid_size_in(rows, title=title) if rows and has_data else None


def _grid(rows: int, cols: int, *, title: bool = False) -> tuple[Figure, np.ndarray]:
    """A rows x cols panel grid, ``JOURNAL_WIDTH_IN`` wide, with fixed margins (inches) for row
    labels, titles and legend.

    Fixed margins instead of constrained layout: the layout engine costs as much as drawing.
    """
    left, right, bottom, top = 0.6, 0.08, 0.55, _top_in(title)
    width, height = grid_size_in(rows, title=title)
    fig = Figure(figsize=(width, height))
    fig.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        bottom=bottom / height,
        top=1 - top / height,
        wspace=0.45,
        hspace=0.45,
    )
    axes = np.atleast_2d(fig.subplots(rows, cols, squeeze=False))
    for ax in axes.flat:
        ax.tick_params(labelsize=6, length=2, pad=1.5)
    return fig, axes


def _no_data(ax) -> None:
    ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes, fontsize=7)


def _norm_axis(table: pd.DataFrame) -> pd.DataFrame:
    t = table.copy()
    if "axis" in t:
        t["axis"] = t["axis"].fillna("").astype(str)
    return t


def _legend(fig: Figure, conditions: Sequence[str]) -> None:
    from matplotlib.patches import Patch

    handles = [
        Patch(color=CONDITION_COLOURS.get(c, "grey"), label=CONDITION_LABELS.get(c, c))
        for c in conditions
    ]
    fig.legend(handles=handles, loc="lower center", ncols=len(handles), fontsize=7, frameon=False)


def _row_label(ax, task: str) -> None:
    ax.annotate(
        task,
        xy=(0, 0.5),
        xycoords="axes fraction",
        xytext=(-22, 0),
        textcoords="offset points",
        rotation=90,
        ha="right",
        va="center",
        fontsize=8,
        fontweight="bold",
    )


def _profiles(ax, sub: pd.DataFrame, conditions, mean_col: str, sd_col: str) -> bool:
    """Mean ± SD bands of each condition over the cycle (%); True if anything was drawn."""
    drawn = False
    for c in conditions:
        d = sub[sub["condition"] == c].sort_values("point")
        if d.empty or not np.isfinite(d[mean_col].to_numpy(float)).any():
            continue
        x = d["point"].to_numpy(float)
        npts = x.max() if x.max() > 0 else 1.0
        x = 100.0 * x / npts
        m = d[mean_col].to_numpy(float)
        s = np.nan_to_num(d[sd_col].to_numpy(float))
        colour = CONDITION_COLOURS.get(c, "grey")
        ax.fill_between(x, m - s, m + s, color=colour, alpha=0.2, linewidth=0)
        ax.plot(x, m, color=colour, linewidth=1.0)
        drawn = True
    if not drawn:
        _no_data(ax)
    return drawn


def _cycle_panel_labels(ax, row: int, n_rows: int, title: str) -> None:
    """The panel's title on the first row of a grid, the cycle axis label on the last."""
    if row == 0:
        ax.set_title(title, fontsize=7)
    if row == n_rows - 1:
        ax.set_xlabel("cycle (%)", fontsize=7)


def _representative_title(fig: Figure, subject: str, conditions) -> Figure:
    """``fig`` with the representative subject as its title and the conditions' legend."""
    fig.suptitle(f"Representative subject {_text(subject)}", fontsize=8, y=0.995, va="top")
    _legend(fig, conditions)
    return fig


def representative_kinematics(
    trajectories: pd.DataFrame, subject: str | None, tasks: Sequence[str], conditions
) -> Figure | None:
    """Fig. 8: mean ± SD over cycles of θ_lb, ΔP_GH, ΔP_Trk per condition, one row per task."""
    if subject is None or trajectories.empty or not tasks:
        return None
    t = _norm_axis(trajectories[trajectories["subject"] == subject])
    if t.empty:
        return None
    fig, axes = _grid(len(tasks), len(TRAJECTORY_PANELS), title=True)
    for i, task in enumerate(tasks):
        for j, (quantity, axis, title) in enumerate(TRAJECTORY_PANELS):
            ax = axes[i, j]
            sub = t[(t["task"] == task) & (t["quantity"] == quantity) & (t["axis"] == axis)]
            _profiles(ax, sub, conditions, "mean", "sd")
            _cycle_panel_labels(ax, i, len(tasks), title)
        _row_label(axes[i, 0], task)
    return _representative_title(fig, subject, conditions)


def _stat_lookup(stats: pd.DataFrame, keys: Sequence[str], p_col: str) -> dict[tuple, float]:
    if stats.empty:
        return {}
    s = _norm_axis(stats)
    out = {}
    for _, row in s.iterrows():
        out[tuple(str(row[k]) for k in keys)] = pd.to_numeric(row[p_col], errors="coerce")
    return out


def _boxes(ax, groups: list[np.ndarray], conditions, seed_key: str) -> list[float]:
    """Box + strip plot of each condition's values; returns the top of each group (NaN: none)."""
    tops = []
    rng = np.random.default_rng(zlib.crc32(seed_key.encode()))  # jitter, fixed per panel
    for pos, (values, c) in enumerate(zip(groups, conditions, strict=True)):
        v = values[np.isfinite(values)]
        if v.size == 0:
            tops.append(float("nan"))
            continue
        colour = CONDITION_COLOURS.get(c, "grey")
        ax.boxplot(
            [v],
            positions=[pos],
            widths=0.55,
            showfliers=False,
            manage_ticks=False,
            patch_artist=True,
            boxprops={"facecolor": colour, "alpha": 0.25, "edgecolor": colour},
            medianprops={"color": colour, "linewidth": 1.2},
            whiskerprops={"color": colour},
            capprops={"color": colour},
        )
        jitter = rng.uniform(-0.12, 0.12, v.size)
        ax.scatter(pos + jitter, v, s=6, color=colour, zorder=3, linewidths=0)
        tops.append(float(v.max()))
    ax.set_xticks(range(len(conditions)))
    ax.set_xticklabels(
        [CONDITION_LABELS.get(c, c).replace("HIL-", "") for c in conditions],
        rotation=35,
        ha="right",
        rotation_mode="anchor",
    )
    ax.set_xlim(-0.6, len(conditions) - 0.4)
    if all(not np.isfinite(x) for x in tops):
        _no_data(ax)
    return tops


def _bracket(ax, a: int, b: int, y: float, mark: str, height: float) -> None:
    ax.plot([a, a, b, b], [y, y + height, y + height, y], color="black", linewidth=0.7)
    ax.text((a + b) / 2, y + height, mark, ha="center", va="bottom", fontsize=7)


def _marks(ax, tops: list[float], pairs: list[tuple[int, int, float]], alpha: float) -> None:
    """Draw a bracket with stars over each (a, b, p) pair significant at ``alpha``, stacked
    upwards."""
    finite = [t for t in tops if np.isfinite(t)]
    sig = [(a, b, p) for a, b, p in pairs if stars(p, alpha)]
    if not finite or not sig:
        return
    lo, hi = ax.get_ylim()
    step = 0.08 * (hi - lo if hi > lo else 1.0)
    y = max(finite) + step * 0.5
    for a, b, p in sorted(sig, key=lambda t: t[1] - t[0]):
        _bracket(ax, a, b, y, stars(p, alpha), step * 0.3)
        y += step * 1.3
    ax.set_ylim(lo, max(hi, y + step))


def rmse_boxes(
    kinematics: pd.DataFrame, stats_kinematics: pd.DataFrame, tasks: Sequence[str], alpha: float
) -> Figure | None:
    """Fig. 9: RMSE vs baseline per task and axis across subjects, unlocked vs locked; marks at
    significance level ``alpha``."""
    if kinematics.empty or not tasks:
        return None
    k = _norm_axis(kinematics)
    k["value"] = pd.to_numeric(k["value"], errors="coerce")
    conds = ("unlocked", "locked")
    p_of = _stat_lookup(stats_kinematics, ("task", "metric", "axis"), "p")
    fig, axes = _grid(len(tasks), len(RMSE_PANELS))
    for i, task in enumerate(tasks):
        for j, (metric, axis, title) in enumerate(RMSE_PANELS):
            ax = axes[i, j]
            sub = k[(k["task"] == task) & (k["metric"] == metric) & (k["axis"] == axis)]
            groups = [sub.loc[sub["condition"] == c, "value"].to_numpy(float) for c in conds]
            tops = _boxes(ax, groups, conds, f"{task}{metric}{axis}")
            _marks(ax, tops, [(0, 1, p_of.get((task, metric, axis), float("nan")))], alpha)
            if i == 0:
                ax.set_title(title, fontsize=7)
        _row_label(axes[i, 0], task)
    _legend(fig, conds)
    return fig


def representative_emg(
    profiles: pd.DataFrame, subject: str | None, tasks: Sequence[str], muscles, conditions
) -> Figure | None:
    """Fig. 10a: EMG envelope (% MVC, mean ± SD over cycles) of one subject, task x muscle."""
    if subject is None or profiles.empty or not tasks or not muscles:
        return None
    e = profiles[profiles["subject"] == subject]
    if e.empty:
        return None
    fig, axes = _grid(len(tasks), len(muscles), title=True)
    for i, task in enumerate(tasks):
        for j, muscle in enumerate(muscles):
            ax = axes[i, j]
            sub = e[(e["task"] == task) & (e["muscle"] == muscle)]
            _profiles(ax, sub, conditions, "mean_pct_mvc", "sd_pct_mvc")
            _cycle_panel_labels(ax, i, len(tasks), f"{muscle} (% MVC)")
        _row_label(axes[i, 0], task)
    return _representative_title(fig, subject, conditions)


def emg_peak_boxes(
    peaks: pd.DataFrame,
    stats_emg: pd.DataFrame,
    tasks: Sequence[str],
    muscles,
    conditions,
    alpha: float,
) -> Figure | None:
    """Fig. 10b: peak % MVC across subjects per task x muscle x condition, post hoc marks at
    significance level ``alpha``."""
    if peaks.empty or not tasks or not muscles:
        return None
    e = peaks.copy()
    e["peak_pct_mvc"] = pd.to_numeric(e["peak_pct_mvc"], errors="coerce")
    p_of = _stat_lookup(stats_emg, ("task", "muscle", "comparison"), "p_adj")
    conditions = list(conditions)
    fig, axes = _grid(len(tasks), len(muscles))
    for i, task in enumerate(tasks):
        for j, muscle in enumerate(muscles):
            ax = axes[i, j]
            sub = e[(e["task"] == task) & (e["muscle"] == muscle)]
            groups = [
                sub.loc[sub["condition"] == c, "peak_pct_mvc"].to_numpy(float) for c in conditions
            ]
            tops = _boxes(ax, groups, conditions, f"{task}{muscle}")
            pairs = []
            for a in range(len(conditions)):
                for b in range(a + 1, len(conditions)):
                    key = (task, muscle, f"{conditions[a]}-{conditions[b]}")
                    pairs.append((a, b, p_of.get(key, float("nan"))))
            _marks(ax, tops, pairs, alpha)
            if i == 0:
                ax.set_title(f"{muscle} peak\n(% MVC)", fontsize=7)
        _row_label(axes[i, 0], task)
    _legend(fig, conditions)
    return fig
