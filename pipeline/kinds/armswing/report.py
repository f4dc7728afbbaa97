"""The report of an arm-swing induction study (Bloom et al., Tables II-III and Fig. 9 analogues).

A pure function of the tables (``xcorr.csv``, ``swing_means.csv``, ``swing_traces.csv``,
``qc.csv``) and the protocol, built with the one report builder (``pipeline.reporting.builder``):
HTML with the figure as SVG, PDF with it as vectors, figure files in OUT/figures/.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from functools import partial

import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from pipeline.kinds.armswing import paper
from pipeline.kinds.armswing.analysis import SWING_TRACES_COLUMNS, TRACE_CYCLES
from pipeline.reporting import builder as rb
from pipeline.reporting import qc as qc_views
from pipeline.reporting.figure_output import JOURNAL_WIDTH_IN
from pipeline.reporting.figure_registry import ReportFigure
from pipeline.reporting.provenance_view import provenance_section
from pipeline.reporting.views import MISSING, make_view

CONDITION_TITLES = {"inplane": "In-plane", "outofplane": "Out-of-plane"}
FIGURE_ID = "fig-9"
_PANEL_H = 1.5  # inches per frequency row


def _fmt(v, spec: str) -> str:
    return MISSING if v is None or not np.isfinite(v) else format(v, spec)


def _rows_at(table: pd.DataFrame, condition: str, frequency_hz: float) -> pd.DataFrame:
    """The rows of ``table`` for one condition and frequency (frequency_hz as text or number)."""
    f = pd.to_numeric(table["frequency_hz"], errors="coerce").to_numpy(float)
    return table[(table["condition"] == condition).to_numpy() & np.isclose(f, frequency_hz)]


def _mean(means: pd.DataFrame, condition: str, frequency_hz: float, column: str):
    """The mean over subjects of ``column`` from swing_means.csv (None: no subject there)."""
    values = pd.to_numeric(_rows_at(means, condition, frequency_hz)[column], errors="coerce")
    return float(values.iloc[0]) if len(values) else None


def traces_figure(
    traces: pd.DataFrame, subject: str, conditions: Sequence[str], frequencies: Sequence[float]
) -> Figure | None:
    """Motor and arm angle (deg) vs time (s) of ``subject``: one panel per frequency (row) and
    condition (column); None when the subject has no trace."""
    mine = traces[traces["subject"] == subject]
    if mine.empty or not frequencies or not conditions:
        return None
    height = _PANEL_H * len(frequencies) + 0.7
    fig = Figure(figsize=(JOURNAL_WIDTH_IN, height))
    fig.subplots_adjust(
        left=0.08, right=0.98, bottom=0.45 / height, top=1 - 0.25 / height, hspace=0.6
    )
    axes = fig.subplots(len(frequencies), len(conditions), squeeze=False)
    for i, f in enumerate(frequencies):
        for j, c in enumerate(conditions):
            ax = axes[i][j]
            tr = _rows_at(mine, c, f)
            if not tr.empty:
                ax.plot(tr["t_s"], tr["motor_deg"], lw=1.0, label="motor")
                ax.plot(tr["t_s"], tr["arm_deg"], lw=1.0, label="arm")
            ax.set_title(f"{CONDITION_TITLES.get(c, c)}, {f:.2f} Hz", fontsize=7)
            ax.set_ylabel("angle (°)", fontsize=7)
            ax.tick_params(labelsize=6, length=2, pad=1.5)
            if i == len(frequencies) - 1:
                ax.set_xlabel("time (s)", fontsize=7)
    axes[0][0].legend(fontsize=6, loc="upper right")
    return fig


def _table_ii(means: pd.DataFrame, conditions, freqs):
    columns = ["frequency"]
    for c in conditions:
        t = CONDITION_TITLES.get(c, c)
        columns += [f"{t} r", f"{t} r, paper", f"{t} lag (s)", f"{t} lag, paper (s)"]
    rows = []
    for f in freqs:
        row = [f"{f:.2f} Hz"]
        for c in conditions:
            p = paper.lookup(paper.TABLE_II, c, f)
            row += [
                _fmt(_mean(means, c, f, "r"), ".4f"),
                _fmt(p[0] if p else None, ".2f"),
                _fmt(_mean(means, c, f, "lag_s"), ".4f"),
                _fmt(p[1] if p else None, ".2f"),
            ]
        rows.append(row)
    return make_view(
        "Table II: cross-correlation between motor and arm angle (mean over subjects)",
        columns,
        rows,
        table_id="table-xcorr",
        note="r: Pearson correlation at the lag of largest |r| (the arm IMU measures the swing in "
        "the opposite sense, so r < 0). lag > 0: the arm follows the motor; Bloom et al. print "
        "their lags negative, read here as the same delay with the opposite sign convention. "
        "paper: Bloom et al. Table II.",
    )


def _table_iii(means: pd.DataFrame, conditions, freqs):
    titles = [CONDITION_TITLES.get(c, c) for c in conditions]
    columns = ["frequency"]
    columns += [x for t in titles for x in (f"{t} ROM (°)", f"{t} ROM, paper (°)")]
    columns += [x for t in titles for x in (f"{t} torque (N·m)", f"{t} torque, paper (N·m)")]
    rows = []
    for f in freqs:
        rom, tau = [], []
        for c in conditions:
            p = paper.lookup(paper.TABLE_III, c, f)
            rom += [_fmt(_mean(means, c, f, "rom_deg"), ".1f"), _fmt(p and p[0], ".1f")]
            tau += [
                _fmt(_mean(means, c, f, "peak_torque_nm"), ".2f"),
                _fmt(p and p[1], ".2f"),
            ]
        rows.append([f"{f:.2f} Hz", *rom, *tau])
    return make_view(
        "Table III: range of motion and maximum torque of the passive arm (mean over subjects)",
        columns,
        rows,
        table_id="table-rom-torque",
        note="paper: Bloom et al. Table III.",
    )


def _methods(protocol) -> tuple[str, ...]:
    a, arm = protocol.analysis, protocol.arm
    derivative = (
        f"a zero-lag {a.lowpass_order}th-order Butterworth low-pass at {a.lowpass_hz} Hz and "
        "central differences"
        if a.derivative == "butterworth"
        else f"a Savitzky-Golay filter ({a.savgol_window} samples, order {a.savgol_polyorder})"
    )
    return (
        f"Motor and arm angles from the two IMUs ({protocol.devices.imu.rate_hz} Hz), the arm "
        "interpolated onto the motor's samples; the last "
        f"{protocol.induction.cycles} full-amplitude motor cycles of each trial were analysed "
        "(docs/armswing.md).",
        "ROM: mean over the analysed cycles of each cycle's range of the low-passed arm angle. "
        f"Torque: one-DOF pendulum τ = I θ̈ + m g l sin θ (m = {arm.mass_kg} kg, "
        f"l = {arm.com_distance_m} m, I = {arm.inertia_kgm2} kg·m²), θ̈ by {derivative}; mean "
        f"of each cycle's max |τ|. {arm.source}",
    )


def armswing_report(
    tables: Mapping[str, pd.DataFrame],
    protocol,
    *,
    study_name: str,
    subjects: Sequence[str],
    provenance: Mapping,
) -> rb.Report:
    """The arm-swing report of ``tables`` as a ``builder.Report``; the figure shows the first
    subject (sort order) with traces."""
    conditions = list(protocol.induction.conditions)
    freqs = list(protocol.induction.frequencies_hz)
    traces = tables.get("swing_traces.csv")
    if traces is None:
        traces = pd.DataFrame(columns=list(SWING_TRACES_COLUMNS))
    shown = min(traces["subject"].astype(str), default="")
    figure = ReportFigure(
        FIGURE_ID,
        "9",
        f"Motor and arm angles ({shown or 'no subject'})",
        f"The first {TRACE_CYCLES} analysed cycles of each trial (swing_traces.csv), angles as "
        "each IMU measures them (after Bloom et al. Fig. 9).",
        partial(traces_figure, traces, shown, conditions, freqs),
    )
    qc = tables["qc.csv"]
    exclusions = qc_views.exclusions_view(qc)
    lead = (
        rb.Callout("good", "Nothing was excluded:", "qc.csv has no error rows.", "excluded")
        if exclusions.empty
        else rb.Callout("bad", f"Excluded: {len(exclusions.rows)} item(s).", "", "excluded")
    )
    facts = (
        ("Study", study_name, ""),
        ("Protocol", f"{protocol.name} version {protocol.version}", ""),
        ("Protocol sha256", protocol.sha256 or MISSING, "code"),
        (f"Subjects ({len(subjects)})", ", ".join(subjects) or "none", ""),
        ("Trials analysed", str(len(tables["xcorr.csv"])), ""),
    )
    sections = (
        rb.Section("summary", "Summary", (lead, rb.Facts(facts))),
        rb.Section("methods", "Methods", (rb.Paragraphs(_methods(protocol)),), "methods"),
        rb.Section(
            "tables",
            "Tables",
            (
                rb.Table(_table_ii(tables["swing_means.csv"], conditions, freqs)),
                rb.Table(_table_iii(tables["swing_means.csv"], conditions, freqs)),
            ),
        ),
        rb.Section("figures", "Figures", (rb.FigureRef(FIGURE_ID),), "figures"),
        rb.Section("qc", "Quality control", (rb.Table(qc_views.qc_view(qc)),)),
        provenance_section(provenance, manifest=None),
    )
    return rb.Report(
        title=f"{study_name}: arm-swing induction",
        meta=f"Protocol {protocol.name} {protocol.version} · {len(subjects)} subject(s) "
        f"(bench sessions) · {protocol.induction.cycles} cycles per trial",
        sections=sections,
        figures=(figure,),
        footer="exocompat arm-swing report",
    )


def build_armswing_report(
    tables: Mapping[str, pd.DataFrame],
    protocol,
    out_dir: str | os.PathLike,
    *,
    study_name: str,
    subjects: Sequence[str],
    provenance: Mapping,
    jobs: int = 1,
) -> rb.ReportPaths:
    """Write OUT/report.html, OUT/report.pdf and OUT/figures/ of the arm-swing study."""
    report = armswing_report(
        tables, protocol, study_name=study_name, subjects=subjects, provenance=provenance
    )
    return rb.write_report(report, out_dir, jobs=jobs)
