"""The figure PNG rasterised from the figure's PDF by PDFium (pipeline.reporting.raster): 300 dpi,
matplotlib's pixel size, and the same picture as matplotlib's own Agg PNG (the independent
reference it replaces)."""

from __future__ import annotations

import io
from functools import partial

import matplotlib
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from pipeline.reporting.figure_output import _RC, PNG_DPI, render
from pipeline.reporting.figure_registry import ReportFigure
from pipeline.reporting.raster import pixel_size, png_from_pdf


def _panel_figure() -> Figure:
    """Two panels with lines, a band, text and a bold label: what the report figures hold."""
    fig = Figure(figsize=(7.16, 2.05))  # journal double column; 2.05 in: not a whole pixel
    for i, ax in enumerate(fig.subplots(1, 2)):
        x = np.linspace(0, 100, 200)
        ax.fill_between(x, np.sin(x / 16) - 0.2, np.sin(x / 16) + 0.2, alpha=0.2)
        ax.plot(x, np.sin(x / 16 + i), color="#d62728")
        ax.set_title(f"ΔP_GH x (mm) {i}", fontsize=7)
        ax.set_ylabel("θ_lb (deg)", fontsize=7, fontweight="bold")
    return fig


def _pixels(png: bytes) -> np.ndarray:
    with Image.open(io.BytesIO(png)) as image:
        return np.asarray(image.convert("RGB"), dtype=float)


def _agg_png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=PNG_DPI)
    return buf.getvalue()


def test_the_png_has_300_dpi_and_matplotlibs_pixel_size():
    drawn = render(ReportFigure("f", "1", "t", "c", partial(_panel_figure)))
    with Image.open(io.BytesIO(drawn.png)) as image:
        assert image.format == "PNG" and image.mode == "RGB"
        assert image.info["dpi"] == pytest.approx((PNG_DPI, PNG_DPI), abs=0.01)
        assert image.size == (2148, 615)  # 7.16 in x 2.05 in at 300 dpi, truncated
    with matplotlib.rc_context(_RC):
        assert image.size == Image.open(io.BytesIO(_agg_png(_panel_figure()))).size


def test_the_png_shows_what_matplotlib_draws():
    """Against matplotlib's own 300-dpi PNG of the same figure: not blank, the same ink in the
    same places (anti-aliasing aside)."""
    with matplotlib.rc_context(_RC):
        fig = _panel_figure()
        pdf = io.BytesIO()
        fig.savefig(pdf, format="pdf", dpi=72)
        reference = _pixels(_agg_png(fig))
    ours = _pixels(png_from_pdf(pdf.getvalue(), pixel_size(7.16, 2.05, PNG_DPI), PNG_DPI))
    assert ours.shape == reference.shape
    ink, reference_ink = ours.min(axis=2) < 128, reference.min(axis=2) < 128
    assert ink.mean() > 0.01  # not blank
    assert ink.mean() == pytest.approx(reference_ink.mean(), rel=0.15)
    assert np.abs(ours - reference).mean() < 8  # of 255: anti-aliased edges differ, nothing else
    red = (ours[..., 0] > 180) & (ours[..., 1] < 80)  # the #d62728 line is where it was drawn
    reference_red = (reference[..., 0] > 180) & (reference[..., 1] < 80)
    assert (red & reference_red).sum() > 0.7 * reference_red.sum()


def test_a_page_smaller_than_the_size_asked_for_is_an_error():
    with matplotlib.rc_context(_RC):
        pdf = io.BytesIO()
        _panel_figure().savefig(pdf, format="pdf")
    with pytest.raises(ValueError, match="smaller than"):
        png_from_pdf(pdf.getvalue(), (3000, 615), PNG_DPI)


def _zlib_level(png: bytes) -> int:
    """FLEVEL of the first IDAT chunk's zlib header: 0 fastest (level 1) ... 2 default, 3 best."""
    start = png.index(b"IDAT") + 4
    return png[start + 1] >> 6


def test_the_png_is_compressed_at_the_fast_level_and_holds_pdfiums_pixels_exactly():
    import pypdfium2 as pdfium

    with matplotlib.rc_context(_RC):
        pdf = io.BytesIO()
        _panel_figure().savefig(pdf, format="pdf", dpi=72)
    width, height = pixel_size(7.16, 2.05, PNG_DPI)
    png = png_from_pdf(pdf.getvalue(), (width, height), PNG_DPI)
    assert _zlib_level(png) == 0
    document = pdfium.PdfDocument(pdf.getvalue())
    try:
        rendered = document[0].render(scale=PNG_DPI / 72, rev_byteorder=True).to_numpy()
    finally:
        document.close()
    assert np.array_equal(_pixels(png), rendered[:height, :width].astype(float))
    default = io.BytesIO()
    Image.fromarray(rendered).save(default, format="png")
    assert _zlib_level(default.getvalue()) == 2  # PIL's default level (6), for contrast
