"""Rendering and files of the report figures: SVG (HTML and PDF report), PDF and 300-dpi PNG.

Any ``ReportFigure`` (``pipeline.report.figure_registry``) goes through here: ``render`` draws it
once and saves the same ``Figure`` three ways; the SVG is embedded in report.html and, as
vectors, in report.pdf; ``write_figure_files`` writes ``OUT/figures/<id>.svg|.pdf|.png`` and the
caption as ``<id>.txt``. Text is kept as text in the SVG (DejaVu Sans, searchable, small) and as
embedded TrueType (Type 42) fonts in the PDF, which journals ask for. No dates or tool versions
in the files, so the same tables give the same bytes.
"""

from __future__ import annotations

import base64
import io
import os
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import matplotlib
from matplotlib.figure import Figure

from pipeline.atomic import write_bytes, write_text
from pipeline.report.figure_registry import ReportFigure

PNG_DPI = 300
_RC = {
    "svg.fonttype": "none",  # text stays text: a quarter of the size of glyph paths
    "svg.hashsalt": "exocompat",  # fixed element ids: reproducible bytes
    "pdf.fonttype": 42,  # TrueType, not Type 3
    "font.family": "DejaVu Sans",
}
_METADATA = {
    "svg": {"Date": None, "Creator": None},
    "pdf": {"CreationDate": None, "Creator": None, "Producer": None},
    "png": {"Software": None},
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
    def data_uri(self) -> str:
        """The SVG as a ``data:`` URI for an ``<img>`` (self-contained HTML)."""
        return "data:image/svg+xml;base64," + base64.b64encode(self.svg or b"").decode("ascii")

    @property
    def caption_text(self) -> str:
        """``Figure N. Title. Caption.``: the text written beside the figure files."""
        return f"Figure {self.number}. {self.title}. {self.caption}\n"


#: What write_figure_files writes per figure.
FILE_SUFFIXES = (".svg", ".pdf", ".png", ".txt")


def _save(fig: Figure, fmt: str) -> bytes:
    buf = io.BytesIO()
    dpi = PNG_DPI if fmt == "png" else 72
    fig.savefig(buf, format=fmt, dpi=dpi, metadata=_METADATA[fmt])
    return buf.getvalue()


def render(figure: ReportFigure) -> RenderedFigure:
    """Draw ``figure`` once and save it as SVG, PDF and PNG (all None when it has no data)."""
    with matplotlib.rc_context(_RC):
        fig = figure.draw()
        files = {fmt: _save(fig, fmt) if fig is not None else None for fmt in _METADATA}
    width, height = fig.get_size_inches() if fig is not None else (0.0, 0.0)
    return RenderedFigure(
        figure.fig_id,
        figure.number,
        figure.title,
        figure.caption,
        **files,
        width_in=float(width),
        height_in=float(height),
    )


def render_all(figures: Sequence[ReportFigure], jobs: int = 1) -> list[RenderedFigure]:
    """``render`` every figure, in ``jobs`` worker processes when more than one (same order)."""
    if jobs <= 1 or len(figures) <= 1:
        return [render(f) for f in figures]
    with ProcessPoolExecutor(max_workers=min(jobs, len(figures))) as pool:
        return list(pool.map(render, figures))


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
