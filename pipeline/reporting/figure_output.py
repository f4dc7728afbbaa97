"""Rendering and files of the report figures: SVG (HTML report), PDF (PDF report), 300-dpi PNG.

Any ``ReportFigure`` (``pipeline.reporting.figure_registry``) goes through here: ``render``
makes its ``Figure`` and draws it ONCE into both its SVG and its PDF (``vector_pair``), then
rasterises that PDF as the PNG (no further draw). The SVG is embedded in report.html; the PDF is
stamped, as vectors, into report.pdf (``pdf_figures``); ``write_figure_files`` writes these three
as ``OUT/figures/<id>.svg|.pdf|.png`` and the caption as ``<id>.txt``. Text is kept as text in
the SVG (DejaVu Sans, searchable, small) and as embedded TrueType (Type 42) fonts in the PDF,
which journals ask for. No dates or tool versions in the files, so the same tables give the same
bytes.
"""

from __future__ import annotations

import base64
import hashlib
import io
import os
import pickle
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from functools import partial
from pathlib import Path

import matplotlib
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.text import Text

from pipeline.core.atomic import write_bytes, write_text
from pipeline.reporting import vector_pair
from pipeline.reporting.figure_registry import ReportFigure
from pipeline.reporting.raster import pixel_size, png_from_pdf

JOURNAL_WIDTH_IN = 7.16  # figure width: IEEE Transactions double column (182 mm); single 3.5 in

PNG_DPI = 300
#: Added to the niceness of the figure worker processes: the figures are drawn while the run's
#: critical path (the statistics, then the PDF layout in the main process) goes on, and on a
#: machine with as many busy processes as cores they would otherwise take a share of its core.
FIGURE_NICE = 10
_RC = {
    "svg.fonttype": "none",  # text stays text: a quarter of the size of glyph paths
    "svg.hashsalt": "exocompat",  # fixed element ids: reproducible bytes
    "pdf.fonttype": 42,  # TrueType, not Type 3
    # matplotlib sizes the PDF's font subsets by ps.fonttype: at 3 (256 glyphs) the characters
    # beyond Latin-1 (θ, Δ, −) make a second subset of the same font, subset again by fontTools
    "ps.fonttype": 42,
    "font.family": "DejaVu Sans",
    # Titles at the top of their axes, where matplotlib's automatic placement puts them when no
    # tick labels are on top (no report figure has any): the automatic placement measures every
    # tick label of every panel at each save, 4 % of a figure's CPU time.
    "axes.titley": 1.0,
}
#: HarfBuzz features off in every figure text: no ligatures ("fl" in flex-sagittal), whose
#: glyphs matplotlib puts in a second subset of the same font (fontTools subsets DejaVu Sans
#: once more per figure), and which editors and text search see as one odd character.
NO_LIGATURES = ("-liga",)
#: TrueType tables that only text shaping reads (glyph substitution and positioning, kerning,
#: justification, baselines). matplotlib has placed every glyph before it writes the PDF, and a
#: PDF viewer draws each glyph where the page puts it, so the font subset a figure embeds needs
#: none of them; fontTools parsed and subset them anew for every figure and font, 60 % of the
#: subsetting time (tests/test_figure_output.py renders both alike).
SHAPING_TABLES = ("GSUB", "GPOS", "GDEF", "kern", "JSTF", "BASE")
_METADATA = {
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "Creator": None, "Producer": None},
}


@dataclass(frozen=True)
class RenderedFigure:
    """A figure drawn: the registry entry's text, its SVG, PDF and PNG bytes (None: no data)
    and its size in inches (0 when there is no figure)."""

    fig_id: str
    number: str
    title: str
    caption: str
    svg: bytes | None
    pdf: bytes | None
    png: bytes | None
    width_in: float = 0.0
    height_in: float = 0.0

    @property
    def has_data(self) -> bool:
        """False for a figure with nothing to draw."""
        return self.svg is not None

    @property
    def shape(self) -> tuple[bool, float, float]:
        """(has data, width, height): what the PDF layout depends on."""
        return self.has_data, round(self.width_in, 4), round(self.height_in, 4)

    def placeholder(self) -> RenderedFigure:
        """The same text and size without the files: enough to lay the PDF out."""
        return replace(self, svg=b"" if self.has_data else None, pdf=None, png=None)

    @property
    def data_uri(self) -> str:
        """The SVG as a ``data:`` URI for an ``<img>`` (self-contained HTML)."""
        return "data:image/svg+xml;base64," + base64.b64encode(self.svg or b"").decode("ascii")

    @property
    def caption_text(self) -> str:
        """``Figure N. Title. Caption.``: the text written beside the figure files."""
        return f"Figure {self.number}. {self.title}. {self.caption}\n"


#: What write_figure_files writes per figure.
FILE_SUFFIXES = (".svg", ".pdf", ".png", ".txt")


@contextmanager
def _font_subsets_without_shaping() -> Iterator[None]:
    """While in this context, fontTools' subsetting (which matplotlib's PDF backend calls for
    each embedded font) drops ``SHAPING_TABLES`` as well as its own defaults. The figures are
    drawn in single-threaded processes, so the class default is changed only while one
    figure is saved."""
    from fontTools import subset

    default = subset.Options._drop_tables_default
    subset.Options._drop_tables_default = [*default, *SHAPING_TABLES]
    try:
        yield
    finally:
        subset.Options._drop_tables_default = default


def _save(fig: Figure, fmt: str) -> bytes:
    """``fig`` saved as ``fmt`` alone (a draw of its own): what ``save_svg_and_pdf`` does in one
    draw for both, kept for its tests and bench/report.py's comparison."""
    buf = io.BytesIO()
    with _font_subsets_without_shaping():
        fig.savefig(buf, format=fmt, dpi=72, metadata=_METADATA[fmt])
    return buf.getvalue()


def draw(figure: ReportFigure) -> Figure | None:
    """``figure.draw()`` with ``NO_LIGATURES`` on each of its texts (call within ``_RC``)."""
    fig = figure.draw()
    if fig is not None:
        for text in fig.findobj(Text):
            text.set_fontfeatures(NO_LIGATURES)
    return fig


def save_svg_and_pdf(fig: Figure) -> tuple[bytes, bytes]:
    """(SVG, PDF) bytes of ``fig`` from one draw (``vector_pair``; call within ``_RC``)."""
    pdf, svg = io.BytesIO(), io.BytesIO()
    with _font_subsets_without_shaping():
        fig.savefig(
            pdf,
            format="pdf",
            backend=vector_pair.BACKEND,
            dpi=72,
            metadata=_METADATA["pdf"],
            svg_file=svg,
            svg_metadata=_METADATA["svg"],
        )
    return svg.getvalue(), pdf.getvalue()


def render(figure: ReportFigure) -> RenderedFigure:
    """Draw ``figure`` once into its SVG and PDF (``save_svg_and_pdf``), and rasterise that PDF
    as a ``PNG_DPI`` PNG (``raster.png_from_pdf``); all None when it has no data."""
    with matplotlib.rc_context(_RC):
        fig = draw(figure)
        svg, pdf = save_svg_and_pdf(fig) if fig is not None else (None, None)
    width, height = fig.get_size_inches() if fig is not None else (0.0, 0.0)
    png = None
    if pdf is not None:
        png = png_from_pdf(pdf, pixel_size(width, height, PNG_DPI), PNG_DPI)
    return RenderedFigure(
        figure.fig_id,
        figure.number,
        figure.title,
        figure.caption,
        svg,
        pdf,
        png,
        width_in=float(width),
        height_in=float(height),
    )


def _lower_priority() -> None:
    """Initializer of a figure worker process: lower its CPU priority by ``FIGURE_NICE``
    (where the OS has niceness: not on Windows)."""
    if hasattr(os, "nice"):
        os.nice(FIGURE_NICE)


def _figure_workers(jobs: int) -> ProcessPoolExecutor:
    """``jobs`` worker processes for figures, at lower priority than the main process."""
    return ProcessPoolExecutor(max_workers=jobs, initializer=_lower_priority)


def render_all(figures: Sequence[ReportFigure], jobs: int = 1) -> list[RenderedFigure]:
    """``render`` every figure, in ``jobs`` worker processes when more than one (same order)."""
    if jobs <= 1 or len(figures) <= 1:
        return [render(f) for f in figures]
    with _figure_workers(min(jobs, len(figures))) as pool:
        return list(pool.map(render, figures))


def figure_key(figure: ReportFigure) -> str:
    """sha256 of everything a figure depends on: its text and its pickled ``draw`` (the function
    with the tables and settings bound to it). Equal keys draw equal bytes."""
    return hashlib.sha256(pickle.dumps(figure, protocol=5)).hexdigest()


def expected(figure: ReportFigure, future: Future) -> RenderedFigure:
    """A placeholder of ``figure`` for the PDF layout: from its result when drawn, from its
    ``size_in`` while still drawn (waiting for the result when it has none)."""
    if figure.size_in is None or future.done():
        return future.result().placeholder()
    return RenderedFigure(
        figure.fig_id, figure.number, figure.title, figure.caption, b"", None, None, *figure.size_in
    )


def bound_arguments(figure: ReportFigure) -> list | None:
    """The arguments bound to ``figure``'s drawing function (None: not a ``partial``)."""
    draw = figure.draw
    return [*draw.args, *draw.keywords.values()] if isinstance(draw, partial) else None


def _waits_for_tables(figure: ReportFigure) -> bool:
    """True when ``figure`` reads a table not yet filled (empty), or cannot be inspected."""
    bound = bound_arguments(figure)
    return bound is None or any(isinstance(a, pd.DataFrame) and a.empty for a in bound)


class FigurePool:
    """Report figures rendered in worker processes while the run goes on.

    ``submit_ready`` starts every figure whose tables exist already (a run calls it as soon as
    the per-subject tables are made, and again after each cohort step), so the figures are
    drawn while the statistics run instead of after them. ``render`` returns a report's
    figures, reusing a started one only when its ``figure_key`` is unchanged, and shuts the
    pool down. Same bytes as ``render_all``.
    """

    def __init__(self, jobs: int) -> None:
        self._pool = _figure_workers(jobs)
        self._started: dict[str, Future] = {}

    def submit_ready(self, figures: Sequence[ReportFigure]) -> None:
        """Start each figure that reads no empty table and has not been started."""
        for f in figures:
            if not _waits_for_tables(f):
                self._submit(f)

    def _submit(self, figure: ReportFigure) -> Future:
        key = figure_key(figure)
        if key not in self._started:
            self._started[key] = self._pool.submit(render, figure)
        return self._started[key]

    def start(self, figures: Sequence[ReportFigure]) -> list[Future]:
        """Start every figure of ``figures`` not started yet; their futures, in order."""
        return [self._submit(f) for f in figures]

    def render(self, figures: Sequence[ReportFigure]) -> list[RenderedFigure]:
        """Every figure of ``figures`` (same order), then the pool is shut down."""
        try:
            return [f.result() for f in self.start(figures)]
        finally:
            self.close()

    def close(self) -> None:
        """Stop the workers; figures not yet drawn are dropped."""
        self._pool.shutdown(wait=True, cancel_futures=True)


def write_figure_files(folder: str | os.PathLike, figures: Sequence[RenderedFigure]) -> list[Path]:
    """Write ``folder/<id>.svg``, ``.pdf``, ``.png`` and ``.txt`` (caption) of each drawn figure
    (atomically); figures without data get no files. Figure files of an earlier report that this
    one no longer has are removed, so the folder holds exactly this report's figures. Returns the
    paths written."""
    folder = Path(folder)
    written = []
    for f in figures:
        if f.svg is None:
            continue
        for ext, data in (("svg", f.svg), ("pdf", f.pdf), ("png", f.png)):
            write_bytes(folder / f"{f.fig_id}.{ext}", data)
            written.append(folder / f"{f.fig_id}.{ext}")
        write_text(folder / f"{f.fig_id}.txt", f.caption_text)
        written.append(folder / f"{f.fig_id}.txt")
    for stale in set(_figure_files(folder)) - set(written):
        stale.unlink()
    return written


def _figure_files(folder: Path) -> list[Path]:
    """The figure files (svg, pdf, png, txt) in ``folder``; none if it does not exist."""
    return [p for p in folder.glob("*") if p.is_file() and p.suffix in FILE_SUFFIXES]
