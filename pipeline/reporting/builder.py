"""One report builder for every exocompat report: sections of blocks -> HTML and PDF.

A ``Report`` is a title, a line under it, numbered sections and the figures the sections show.
A section holds blocks: ``Heading``, ``Paragraphs``, ``Callout``, ``Facts``, ``Table`` (a
``TableView``), ``KeyValues``, ``Note``, ``Empty`` and ``FigureRef`` (one of the report's
figures). ``templates/report.html.j2`` renders them with autoescape on (every value is data)
and ``templates/report.css`` inline. ``write_report`` draws every figure once
(``figure_output``: SVG, PDF and 300-dpi PNG, caption beside them in OUT/figures/), embeds the
SVGs in report.html, prints report.pdf from the same HTML with the figures stamped in as vectors
(``pdf_figures``) and writes everything atomically.

Used by the study report (``pipeline.kinds.shoulder.report.build``), the arm-swing report
(``pipeline.kinds.armswing.report``) and the device kinematics report (``pipeline.robot.report``).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import ClassVar

import jinja2
from markupsafe import Markup

from pipeline._version import __version__ as _pkg_version
from pipeline.core.atomic import write_bytes, write_text
from pipeline.reporting.figure_output import (
    FigurePool,
    RenderedFigure,
    expected,
    render_all,
    write_figure_files,
)
from pipeline.reporting.figure_registry import ReportFigure
from pipeline.reporting.pdf_figures import PrintedPdf, finish_pdf, print_pdf
from pipeline.reporting.views import TableView

TEMPLATE = "report.html.j2"
STYLESHEET = "report.css"
GENERATOR = f"exocompat {_pkg_version}"


@dataclass(frozen=True)
class Heading:
    """A sub-heading (``h3``) inside a section."""

    text: str
    kind: ClassVar[str] = "heading"


@dataclass(frozen=True)
class Paragraphs:
    """Plain paragraphs of text."""

    texts: tuple[str, ...]
    kind: ClassVar[str] = "paragraphs"


@dataclass(frozen=True)
class Callout:
    """A highlighted box: ``tone`` ``good`` or ``bad``, a bold lead and the rest of the text."""

    tone: str
    strong: str
    text: str
    block_id: str = ""
    kind: ClassVar[str] = "callout"


@dataclass(frozen=True)
class Facts:
    """A definition list of (term, value, css class of the value) rows."""

    rows: tuple[tuple[str, str, str], ...]
    kind: ClassVar[str] = "facts"


@dataclass(frozen=True)
class Table:
    """A ``TableView``, split into parts that fit the printed page (``table_layout``)."""

    view: TableView
    kind: ClassVar[str] = "table"


@dataclass(frozen=True)
class KeyValues:
    """A two-column table of (item, value) rows, values in the code font."""

    table_id: str
    caption: str
    rows: tuple[tuple[str, str], ...]
    headers: tuple[str, str] = ("item", "value")
    kind: ClassVar[str] = "key_values"


@dataclass(frozen=True)
class Note:
    """A small note: ``text``, then an optional link to ``href`` (a file beside the report)
    shown as its own name, then ``after``."""

    text: str
    href: str = ""
    after: str = ""
    kind: ClassVar[str] = "note"


@dataclass(frozen=True)
class Empty:
    """What a section shows when it has nothing (in italics)."""

    text: str
    block_id: str = ""
    kind: ClassVar[str] = "empty"


@dataclass(frozen=True)
class FigureRef:
    """The place of the report's figure ``fig_id``: SVG in the HTML, vectors in the PDF."""

    fig_id: str
    kind: ClassVar[str] = "figure"


Block = Heading | Paragraphs | Callout | Facts | Table | KeyValues | Note | Empty | FigureRef


@dataclass(frozen=True)
class Section:
    """A numbered section: HTML id, title and blocks; ``css`` classes of the section
    (``new-page``: starts a printed page; ``figures``: every figure after the first starts one)."""

    section_id: str
    title: str
    blocks: tuple[Block, ...]
    css: str = ""


@dataclass(frozen=True)
class Report:
    """A whole report: title, the line under it, sections and the figures they refer to (in
    numbering order); ``footer``: the text at the bottom of every printed page."""

    title: str
    meta: str
    sections: tuple[Section, ...]
    figures: tuple[ReportFigure, ...] = ()
    footer: str = "exocompat report"
    generator: str = GENERATOR


@dataclass(frozen=True)
class ReportPaths:
    """Where a report was written."""

    html: Path
    pdf: Path
    figures: tuple[Path, ...] = field(default=())


def _environment() -> jinja2.Environment:
    return jinja2.Environment(
        loader=jinja2.PackageLoader("pipeline.reporting", "templates"),
        autoescape=True,  # every value is data; only the stylesheet is marked safe
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def _stylesheet() -> Markup:
    text = resources.files("pipeline.reporting.templates").joinpath(STYLESHEET).read_text("utf-8")
    return Markup(text)  # our own file, inlined in <style>: not data


def draw_figures(report: Report, jobs: int = 1) -> list[RenderedFigure]:
    """Every figure of ``report`` drawn once (SVG, PDF, PNG), in ``jobs`` processes."""
    return render_all(report.figures, jobs)


def render_html(
    report: Report, figures: Sequence[RenderedFigure] | None = None, *, for_print: bool = False
) -> str:
    """``report`` as one self-contained HTML document (figures as SVG, CSS inline).

    ``figures``: the drawn figures (``draw_figures``); None draws them here. ``for_print``:
    the document WeasyPrint lays out, each figure only its slot (``pdf_figures``): no SVG to
    parse, and placeholders (``RenderedFigure.placeholder``) are enough.
    """
    drawn = draw_figures(report) if figures is None else figures
    missing = {ref.fig_id for s in report.sections for ref in s.blocks if ref.kind == "figure"}
    missing -= {f.fig_id for f in drawn}
    if missing:
        raise ValueError(f"report sections refer to figures not drawn: {sorted(missing)}")
    return (
        _environment()
        .get_template(TEMPLATE)
        .render(
            report=report,
            figures={f.fig_id: f for f in drawn},
            for_print=for_print,
            css=_stylesheet(),
            footer=report.footer.replace('"', "'"),  # a CSS string in the stylesheet
        )
    )


def _layout(report: Report, figures: Sequence[RenderedFigure]) -> PrintedPdf:
    placeholders = [f.placeholder() for f in figures]
    return print_pdf(render_html(report, placeholders, for_print=True))


def _drawn_and_layout(
    report: Report, jobs: int, pool: FigurePool | None
) -> tuple[list[RenderedFigure], PrintedPdf]:
    """The drawn figures and the PDF printed with empty figure slots. With a pool the PDF is
    laid out and written here while the workers draw the figures whose size is known in
    advance (``ReportFigure.size_in``); a figure that comes out otherwise makes a second
    layout."""
    if pool is None and jobs > 1 and report.figures:
        pool = FigurePool(jobs)
    if pool is None:
        drawn = draw_figures(report)
        return drawn, _layout(report, drawn)
    try:
        futures = pool.start(report.figures)
        guessed = [expected(f, future) for f, future in zip(report.figures, futures, strict=True)]
        layout = _layout(report, guessed)
        drawn = [future.result() for future in futures]
    finally:
        pool.close()
    if [f.shape for f in guessed] != [f.shape for f in drawn]:
        layout = _layout(report, drawn)
    return drawn, layout


def write_report(
    report: Report,
    out_dir: str | os.PathLike,
    *,
    jobs: int = 1,
    pool: FigurePool | None = None,
) -> ReportPaths:
    """Write ``out_dir/report.html``, ``out_dir/report.pdf`` and every figure as
    ``out_dir/figures/<id>.svg|.pdf|.png|.txt`` (atomically), each figure drawn once: by
    ``pool`` when given (figures it started earlier are reused; it is closed), else in
    ``jobs`` processes."""
    drawn, layout = _drawn_and_layout(report, jobs, pool)
    html = render_html(report, drawn)
    pdf = finish_pdf(layout, drawn)
    out_dir = Path(out_dir)
    written = write_figure_files(out_dir / "figures", drawn)
    paths = ReportPaths(out_dir / "report.html", out_dir / "report.pdf", tuple(written))
    write_text(paths.html, html)
    write_bytes(paths.pdf, pdf)
    return paths
