"""The study report: the NESM-γ study's tables as a ``builder.Report`` (HTML + PDF).

``study_report`` turns the tables into sections: summary (what was excluded first), methods
generated from the protocol, figures (every source registered in ``figure_registry``; Figs.
8-10 of Pan et al., IEEE TNSRE 2023, first), group results tables, QC and provenance.
``build_report`` writes it with ``builder.write_report``. The report is a pure function of the
tables, the protocol and the provenance: it computes no statistic (medians, tests and changes
come from the cohort step's tables) and marks significance at the protocol's α.

Robust to missing pieces: a table absent from ``tables`` (or lacking columns) is taken as empty
with the contract's columns, so an empty study still gives a report that says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.shoulder.report import cor_tracking, results
from pipeline.kinds.shoulder.report.methods import methods_paragraphs
from pipeline.kinds.shoulder.report.representative import choose_representative
from pipeline.kinds.shoulder.report.spm import spm_paragraph, spm_view
from pipeline.kinds.shoulder.tables import TABLES
from pipeline.reporting import builder, qc
from pipeline.reporting.builder import (
    Callout,
    Facts,
    FigureRef,
    Heading,
    Note,
    Paragraphs,
    Report,
    ReportPaths,
    Section,
    Table,
)
from pipeline.reporting.figure_output import FigurePool, RenderedFigure, bound_arguments, render_all
from pipeline.reporting.figure_registry import FigureContext, ReportFigure, report_figures
from pipeline.reporting.pdf_figures import render_pdf
from pipeline.reporting.provenance_view import provenance_section

__all__ = ["ReportPaths", "build_report", "draw_figures", "render_html", "render_pdf"]

#: The report's figure sources, in the order their figures appear.
FIGURE_SOURCES: tuple[str, ...] = (
    "pipeline.kinds.shoulder.report.paper_figures:paper_figures",
    "pipeline.kinds.shoulder.report.cor_tracking:cor_tracking_figures",
    "pipeline.kinds.shoulder.report.spm:spm_figures",
)


def _table(tables: Mapping[str, pd.DataFrame], name: str) -> pd.DataFrame:
    """``tables[name]`` with every contract column present (empty table when absent)."""
    frame = tables.get(name)
    columns = list(TABLES[name].columns)
    if frame is None:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in columns})
    frame = frame.copy()
    for c in columns:
        if c not in frame.columns:
            frame[c] = pd.Series(dtype=object) if frame.empty else ""
    return frame


def _summary(t, protocol: Protocol, subjects: list[str], rep, study_name: str) -> Section:
    exclusions = qc.exclusions_view(t["qc.csv"])
    counts = qc.qc_counts(t["qc.csv"])
    if exclusions.empty:
        lead = [Callout("good", "Nothing was excluded:", "qc.csv has no error rows.", "excluded")]
    else:
        lead = [
            Callout(
                "bad",
                f"Excluded: {len(exclusions.rows)} item(s).",
                "Each row below is a trial, cycles or a channel left out of the results, with "
                "the reason.",
                "excluded",
            ),
            Table(exclusions),
        ]
    description = protocol.protocol.description
    facts = (
        ("Study", study_name, ""),
        (
            "Protocol",
            f"{protocol.name} version {protocol.version}"
            + (f" ({description})" if description else ""),
            "",
        ),
        ("Protocol sha256", protocol.sha256 or "–", "code"),
        (f"Subjects ({len(subjects)})", ", ".join(subjects) if subjects else "none", ""),
        ("Conditions", ", ".join(protocol.conditions), ""),
        ("Tasks", ", ".join(protocol.tasks), ""),
        ("Muscles", ", ".join(protocol.devices.emg.muscles), ""),
        ("Representative subject", f"{rep.subject or 'none'} ({rep.reason})", ""),
        (
            "QC rows",
            f"{counts['error']} error(s), {counts['warning']} warning(s), {counts['info']} info",
            "",
        ),
    )
    return Section("summary", "Summary", (*lead, Facts(facts)))


def _results(t, tables: Mapping[str, pd.DataFrame], protocol: Protocol) -> Section:
    alpha = protocol.statistics.alpha
    tasks, conditions = protocol.tasks, protocol.conditions
    blocks = [
        Heading("Kinematics"),
        Table(
            results.kinematics_view(
                results.described(t["descriptives.csv"], "kinematics"),
                t["stats_kinematics.csv"],
                tasks,
                conditions,
                alpha,
            )
        ),
        Heading("EMG"),
        Table(
            results.emg_view(
                results.described(t["descriptives.csv"], "emg_peaks"),
                t["stats_emg.csv"],
                t["emg_changes.csv"],
                tasks,
                protocol.devices.emg.muscles,
                conditions,
                alpha,
            )
        ),
        Heading("CoR tracking"),
        Table(
            cor_tracking.cor_tracking_view(
                results.described(t["descriptives.csv"], "cor_tracking"),
                t["stats_cor_tracking.csv"],
                tasks,
                conditions,
                alpha,
            )
        ),
    ]
    if "spm_clusters.csv" in tables:
        blocks += [Heading("Waveform statistics"), Table(spm_view(t["spm_clusters.csv"]))]
    replication = results.replication_view(tables.get("replication.csv"))
    if replication is not None:
        blocks += [Heading("Replication"), Table(replication)]
    return Section("tables", "Tables", tuple(blocks), "new-page")


def _quality(t, protocol: Protocol, subjects: list[str]) -> Section:
    return Section(
        "qc",
        "Quality control",
        (
            Heading("Synchronisation"),
            Table(qc.sync_view(t["sync.csv"], protocol.tasks, protocol.conditions)),
            Note("Every subject's and trial's offset, drift and quality:", qc.SYNC_CSV, "."),
            Heading("Calibration and GH-centre fit"),
            Table(qc.calibration_view(t["calibration.csv"], subjects)),
            Heading("Warnings and errors"),
            Table(qc.qc_view(t["qc.csv"])),
        ),
        "new-page",
    )


def study_report(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    study_name: str,
    subjects: Sequence[str],
    provenance: Mapping,
    representative: str | None = None,
) -> Report:
    """The study report of ``tables`` (docs/results-tables.md) as a ``builder.Report``."""
    subjects = list(subjects)
    t, rep, figures = _figure_context(tables, protocol, subjects, representative)
    methods = [*methods_paragraphs(protocol), *filter(None, [spm_paragraph(protocol)])]
    sections = (
        _summary(t, protocol, subjects, rep, study_name),
        Section("methods", "Methods", (Paragraphs(tuple(methods)),), "methods"),
        Section("figures", "Figures", tuple(FigureRef(f.fig_id) for f in figures), "figures"),
        _results(t, tables, protocol),
        _quality(t, protocol, subjects),
        provenance_section(provenance),
    )
    return Report(
        title=f"{study_name}: kinematic compatibility study report",
        meta=f"Protocol {protocol.name} {protocol.version} · {len(subjects)} subject(s) · "
        f"generated by {builder.GENERATOR}",
        sections=sections,
        figures=tuple(figures),
        footer="exocompat study report",
    )


def _figure_context(tables, protocol: Protocol, subjects: list[str], representative):
    """(tables with every contract column, the representative subject, the report's figures)."""
    t = {name: _table(tables, name) for name in TABLES}
    rep = choose_representative(
        subjects, t["representative.csv"], t["trajectories.csv"], representative
    )
    figures = report_figures(
        FigureContext(t, protocol, tuple(subjects), rep.subject, rep.reason), FIGURE_SOURCES
    )
    return t, rep, figures


def _figures(tables, protocol: Protocol, subjects, representative) -> list[ReportFigure]:
    """The study report's figures (before drawing) for these tables."""
    return _figure_context(tables, protocol, list(subjects), representative)[2]


def draw_figures(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    subjects: list[str],
    representative: str | None = None,
    jobs: int = 1,
) -> list[RenderedFigure]:
    """Every figure of the study report, drawn once (SVG, PDF, PNG), in ``jobs`` processes."""
    return render_all(_figures(tables, protocol, subjects, representative), jobs)


def render_html(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    figures: Sequence[RenderedFigure] | None = None,
    **report_args,
) -> str:
    """The study report as one self-contained HTML document (``builder.render_html``).

    ``report_args``: the keyword arguments of ``study_report``; ``figures``: the drawn figures
    (``draw_figures``), None draws them here.
    """
    return builder.render_html(study_report(tables, protocol, **report_args), figures)


def start_figures(
    pool: FigurePool,
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    subjects: list[str],
    representative: str | None = None,
) -> None:
    """Start in ``pool`` the report figures that ``tables`` (so far) suffice for; a run calls
    this before and between its cohort steps.

    Until the cohort step has scored the subjects (representative.csv), the representative is
    provisional: the figures of that subject wait, or they would be drawn twice.
    """
    _, rep, figures = _figure_context(tables, protocol, list(subjects), representative)
    scored = "representative.csv" in tables and not tables["representative.csv"].empty
    if representative is None and not scored:
        figures = [f for f in figures if not _draws_subject(f, rep.subject)]
    pool.submit_ready(figures)


def _draws_subject(figure, subject: str | None) -> bool:
    """True when ``figure``'s drawing function is bound to ``subject`` (a figure of one subject)."""
    return any(isinstance(a, str) and a == subject for a in bound_arguments(figure) or ())


def build_report(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    out_dir: Path,
    jobs: int = 1,
    pool: FigurePool | None = None,
    **report_args,
) -> ReportPaths:
    """Write ``out_dir/report.html``, ``report.pdf`` and ``figures/`` (``builder.write_report``;
    ``pool``: figures started during the run); ``report_args``: those of ``study_report``."""
    report = study_report(tables, protocol, **report_args)
    return builder.write_report(report, out_dir, jobs=jobs, pool=pool)
