"""The study report: one self-contained HTML file and a PDF made from the same HTML.

``build_report`` renders ``templates/report.html.j2`` with Jinja2 (autoescape on: subject labels
and qc messages are data, not markup), embeds the figures as base64 PNG and the stylesheet inline,
prints the same HTML to PDF with WeasyPrint, and writes both atomically. Sections: summary (what
was excluded first), methods generated from the protocol, Figs. 8-10 of seed 000, group results
tables, QC, provenance.

Robust to missing pieces: a table absent from ``tables`` (or lacking columns) is taken as empty
with the contract's columns, so an empty study still gives a report that says so.
"""

from __future__ import annotations

import base64
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import jinja2
import pandas as pd
from markupsafe import Markup

from pipeline import __version__ as _pkg_version
from pipeline.atomic import write_bytes, write_text
from pipeline.protocol import Protocol
from pipeline.report import cor_tracking, figures, qc, results
from pipeline.report.methods import methods_paragraphs
from pipeline.report.representative import choose_representative
from pipeline.report.spm import spm_figure, spm_paragraph, spm_view
from pipeline.report.views import flatten_provenance
from pipeline.tables import COLUMNS

TEMPLATE = "report.html.j2"
STYLESHEET = "report.css"


@dataclass(frozen=True)
class ReportPaths:
    """Where the report was written."""

    html: Path
    pdf: Path


@dataclass(frozen=True)
class FigureView:
    """One figure of the report: its number, caption and PNG (None: nothing to draw)."""

    fig_id: str
    number: str
    title: str
    caption: str
    png: bytes | None

    @property
    def data_uri(self) -> str:
        return "data:image/png;base64," + base64.b64encode(self.png or b"").decode("ascii")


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
    t: Mapping[str, pd.DataFrame], protocol: Protocol, subject: str | None, reason: str
) -> list[FigureView]:
    tasks, conds, muscles = protocol.tasks, protocol.conditions, protocol.devices.emg.muscles
    who = f"subject {subject}" if subject else "no subject"
    return [
        FigureView(
            "fig-8",
            "8",
            "Kinematics of a representative subject",
            f"Mean (line) ± SD (band) over the analysed cycles of θ_lb, ΔP_GH and ΔP_Trk (offset "
            f"by their first point) for each condition; one row per task. Shown: {who} ({reason}).",
            figures.representative_kinematics(t["trajectories.csv"], subject, tasks, conds),
        ),
        FigureView(
            "fig-9",
            "9",
            "RMSE against baseline across subjects",
            "RMSE of each HIL condition's mean trajectory against the baseline's, for θ_lb and "
            "each axis of ΔP_GH and ΔP_Trk: box (median, IQR, whiskers to 1.5 IQR) and one dot "
            "per subject. Unlocked vs locked test (stats_kinematics): * p ≤ 0.05, ** p ≤ 0.01, "
            "*** p ≤ 0.001.",
            figures.rmse_boxes(t["kinematics.csv"], t["stats_kinematics.csv"], tasks),
        ),
        FigureView(
            "fig-10a",
            "10a",
            "EMG envelopes of the representative subject",
            f"Mean ± SD over the analysed cycles of the MVC-normalised envelope of each muscle "
            f"and condition; one row per task. Shown: {who}.",
            figures.representative_emg(t["emg_profiles.csv"], subject, tasks, muscles, conds),
        ),
        FigureView(
            "fig-10b",
            "10b",
            "EMG peaks across subjects",
            "Peak % MVC (mean over the analysed cycles of the top-fraction mean) per muscle, task "
            "and condition, one dot per subject. Brackets: post hoc pairs with adjusted p "
            "(stats_emg p_adj): * ≤ 0.05, ** ≤ 0.01, *** ≤ 0.001.",
            figures.emg_peak_boxes(t["emg_peaks.csv"], t["stats_emg.csv"], tasks, muscles, conds),
        ),
        FigureView(
            "fig-cor-tracking",
            "11",
            "CoR tracking of a representative subject",
            "Robot CoR (solid; passive encoders) and GH centre (dashed; tracker) over the mean "
            "cycle in the vertical and horizontal planes, both from the GH path's first point, "
            f"unlocked against locked (a frozen chain is a point); one row per task. Shown: {who}.",
            _png_or_none(cor_tracking.cor_tracking_figure(t["trajectories.csv"], subject, tasks)),
        ),
        *_spm_figures(t, tasks, muscles, conds),
    ]


def _png_or_none(fig) -> bytes | None:
    return figures._png(fig) if fig is not None else None


def _spm_figures(t: Mapping[str, pd.DataFrame], tasks, muscles, conds) -> list[FigureView]:
    """Figure 12a, b, ...: one SPM figure per task with SPM results (pipeline.report.spm)."""
    out = []
    for i, task in enumerate(tasks):
        fig = spm_figure(
            task,
            t["trajectories.csv"],
            t["emg_profiles.csv"],
            t["spm_clusters.csv"],
            t["spm_curves.csv"],
            muscles,
            conds,
        )
        if fig is not None:
            out.append(
                FigureView(
                    f"fig-12{chr(97 + i)}",
                    f"12{chr(97 + i)}",
                    f"Waveform statistics (SPM), {task}",
                    "Upper rows: mean ± SD over subjects of the mean cycles (kinematics: "
                    "HIL-unlocked and HIL-locked; EMG: the three conditions). Lower rows: the "
                    "unlocked-locked SPM{t} (kinematics) or the rm-ANOVA SPM{F} (EMG) with the "
                    "critical threshold (dashed); supra-threshold clusters shaded and labelled "
                    "with their p (spm_clusters.csv).",
                    figures._png(fig),
                )
            )
    return out


def render_html(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    study_name: str,
    subjects: list[str],
    provenance: Mapping,
    representative: str | None = None,
) -> str:
    """The report as one self-contained HTML document (figures and CSS inline)."""
    t = {name: _table(tables, name) for name in COLUMNS}
    replication = tables.get("replication.csv")
    rep = choose_representative(
        list(subjects), t["kinematics.csv"], t["trajectories.csv"], representative
    )
    qc_table = t["qc.csv"]
    context = {
        "study_name": study_name,
        "protocol": protocol,
        "subjects": list(subjects),
        "representative": rep,
        "qc_counts": qc.qc_counts(qc_table),
        "exclusions": qc.exclusions_view(qc_table),
        "methods": [*methods_paragraphs(protocol), *filter(None, [spm_paragraph(protocol)])],
        "figures": _figures(t, protocol, rep.subject, rep.reason),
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
        "provenance": flatten_provenance(provenance),
        "generator": f"exocompat {_pkg_version}",
        "css": _stylesheet(),
    }
    return _environment().get_template(TEMPLATE).render(**context)


def render_pdf(html: str) -> bytes:
    """The same HTML printed to PDF by WeasyPrint (no network: everything is inline)."""
    from weasyprint import HTML  # imported here: loading its fonts is slow

    return HTML(string=html, base_url=None).write_pdf()


def build_report(
    tables: Mapping[str, pd.DataFrame],
    protocol: Protocol,
    *,
    study_name: str,
    subjects: list[str],
    out_dir: Path,
    provenance: Mapping,
    representative: str | None = None,
) -> ReportPaths:
    """Render and write ``out_dir/report.html`` and ``out_dir/report.pdf`` (atomically)."""
    html = render_html(
        tables,
        protocol,
        study_name=study_name,
        subjects=subjects,
        provenance=provenance,
        representative=representative,
    )
    pdf = render_pdf(html)
    out_dir = Path(out_dir)
    paths = ReportPaths(html=out_dir / "report.html", pdf=out_dir / "report.pdf")
    write_text(paths.html, html)
    write_bytes(paths.pdf, pdf)
    return paths
