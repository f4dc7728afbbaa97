"""The study report: one self-contained HTML file and a PDF made from the same HTML.

``build_report`` renders ``templates/report.html.j2`` with Jinja2 (autoescape on: subject labels
and qc messages are data, not markup), embeds the figures (every source registered in
``figure_registry``, drawn once by ``figure_output``) as SVG and the stylesheet inline,
prints the same HTML to PDF with WeasyPrint, and writes both atomically. Sections: summary (what
was excluded first), methods generated from the protocol, figures (Figs. 8-10 of Pan et al. first), group results
tables, QC, provenance.

Robust to missing pieces: a table absent from ``tables`` (or lacking columns) is taken as empty
with the contract's columns, so an empty study still gives a report that says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jinja2
import pandas as pd
from markupsafe import Markup

from pipeline import __version__ as _pkg_version
from pipeline.atomic import write_bytes, write_text
from pipeline.protocol import Protocol
from pipeline.report import cor_tracking, qc, results
from pipeline.report.figure_output import RenderedFigure, render_all, write_figure_files
from pipeline.report.figure_registry import FigureContext, ReportFigure, report_figures
from pipeline.report.methods import methods_paragraphs
from pipeline.report.pdf_figures import render_pdf
from pipeline.report.provenance_view import facts as provenance_facts
from pipeline.report.provenance_view import inputs_view
from pipeline.report.representative import choose_representative
from pipeline.report.spm import spm_paragraph, spm_view
from pipeline.tables import COLUMNS

TEMPLATE = "report.html.j2"
STYLESHEET = "report.css"


@dataclass(frozen=True)
class ReportPaths:
    """Where the report was written."""

    html: Path
    pdf: Path


def _table(tables: Mapping[str, pd.DataFrame], name: str) -> pd.DataFrame:
    """``tables[name]`` with every contract column present (empty table when absent)."""
    frame = tables.get(name)
    columns = list(COLUMNS[name])
    if frame is None:
        return pd.DataFrame({c: pd.Series(dtype=object) for c in columns})
    frame = frame.copy()
    for c in columns:
        if c not in frame.columns:
            frame[c] = pd.Series(dtype=object) if frame.empty else ""
    return frame


def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("pipeline.report", "templates"),
        autoescape=True,  # every value is data; only the stylesheet is marked safe
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def _stylesheet() -> Markup:
    text = resources.files("pipeline.report.templates").joinpath(STYLESHEET).read_text("utf-8")
    return Markup(text)  # our own file, inlined in <style>: not data


def _figures(
    t: Mapping[str, pd.DataFrame], protocol: Protocol, subjects: list[str], rep
) -> list[ReportFigure]:
    context = FigureContext(t, protocol, tuple(subjects), rep.subject, rep.reason)
    return report_figures(context)


def _prepare(tables: Mapping[str, pd.DataFrame], subjects: list[str], representative):
    """(tables with every contract column, the representative subject's choice)."""
    t = {name: _table(tables, name) for name in COLUMNS}
    rep = choose_representative(
        list(subjects), t["kinematics.csv"], t["trajectories.csv"], representative
    )
    return t, rep


def draw_figures(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    subjects: list[str],
    representative: str | None = None,
    jobs: int = 1,
) -> list[RenderedFigure]:
    """Every registered report figure, drawn once (SVG, PDF, PNG), in ``jobs`` processes."""
    t, rep = _prepare(tables, subjects, representative)
    return render_all(_figures(t, protocol, subjects, rep), jobs)


def render_html(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    study_name: str,
    subjects: list[str],
    provenance: Mapping,
    representative: str | None = None,
    figures: Sequence[RenderedFigure] | None = None,
) -> str:
    """The report as one self-contained HTML document (figures as SVG and CSS inline).

    ``figures``: the drawn figures (``draw_figures``) when they are also written to files;
    None draws them here.
    """
    t, rep = _prepare(tables, subjects, representative)
    if figures is None:
        figures = render_all(_figures(t, protocol, subjects, rep))
    replication = tables.get("replication.csv")
    qc_table = t["qc.csv"]
    context = {
        "study_name": study_name,
        "protocol": protocol,
        "subjects": list(subjects),
        "representative": rep,
        "qc_counts": qc.qc_counts(qc_table),
        "exclusions": qc.exclusions_view(qc_table),
        "methods": [*methods_paragraphs(protocol), *filter(None, [spm_paragraph(protocol)])],
        "figures": figures,
        "kinematics": results.kinematics_view(
            t["kinematics.csv"], t["stats_kinematics.csv"], protocol.tasks, protocol.conditions
        ),
        "emg": results.emg_view(
            t["emg_peaks.csv"],
            t["stats_emg.csv"],
            protocol.tasks,
            protocol.devices.emg.muscles,
            protocol.conditions,
        ),
        "cor_tracking": cor_tracking.cor_tracking_view(
            t["cor_tracking.csv"], t["stats_cor_tracking.csv"], protocol.tasks, protocol.conditions
        ),
        "replication": results.replication_view(replication),
        "spm": spm_view(t["spm_clusters.csv"]) if "spm_clusters.csv" in tables else None,
        "sync": qc.sync_view(t["sync.csv"], protocol.tasks, protocol.conditions),
        "calibration": qc.calibration_view(t["calibration.csv"], list(subjects)),
        "qc": qc.qc_view(qc_table),
        "provenance": provenance_facts(provenance),
        "inputs": inputs_view(provenance),
        "generator": f"exocompat {_pkg_version}",
        "css": _stylesheet(),
    }
    return _environment().get_template(TEMPLATE).render(**context)


def build_report(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    study_name: str,
    subjects: list[str],
    out_dir: Path,
    provenance: Mapping,
    representative: str | None = None,
    jobs: int = 1,
) -> ReportPaths:
    """Render and write ``out_dir/report.html``, ``out_dir/report.pdf`` and every figure as
    ``out_dir/figures/<id>.svg|.pdf|.png|.txt`` (atomically), each figure drawn once."""
    drawn = draw_figures(
        tables, protocol, subjects=subjects, representative=representative, jobs=jobs
    )
    html = render_html(
        tables,
        protocol,
        study_name=study_name,
        subjects=subjects,
        provenance=provenance,
        representative=representative,
        figures=drawn,
    )
    pdf = render_pdf(html, drawn)
    out_dir = Path(out_dir)
    paths = ReportPaths(html=out_dir / "report.html", pdf=out_dir / "report.pdf")
    write_figure_files(out_dir / "figures", drawn)
    write_text(paths.html, html)
    write_bytes(paths.pdf, pdf)
    return paths
