"""SVG and PDF of a matplotlib ``Figure`` from ONE draw: a matplotlib backend for both at once.

``savefig`` draws the whole figure (every artist's transforms, tick placement and text layout,
in Python) for each format, so saving SVG and then PDF drew each report figure twice. Here
``savefig(pdf_file, format="pdf", backend=BACKEND, svg_file=...)`` goes through matplotlib's
usual saving (dpi, face colour, ``is_saving``), and ``FigureCanvas.print_pdf`` draws the figure
once into a renderer (``_Both``) that hands every drawing call to matplotlib's own PDF renderer
and to its own SVG renderer. Each file is written by its own backend, so the bytes are those of
two separate saves (tests/test_figure_output.py compares them).
"""

from __future__ import annotations

import codecs

from matplotlib.backend_bases import RendererBase
from matplotlib.backends.backend_mixed import MixedModeRenderer
from matplotlib.backends.backend_pdf import FigureCanvasPdf, PdfFile, RendererPdf
from matplotlib.backends.backend_svg import RendererSVG

#: The ``backend`` argument of ``Figure.savefig`` that selects this module.
BACKEND = "module://pipeline.reporting.vector_pair"
#: Renderer calls that draw (or open and close drawing state): sent to both renderers. Every
#: other call (text metrics, canvas size, options, a new graphics context) is a question,
#: answered by the PDF renderer: both renderers answer them alike at 72 dpi (same font files,
#: same units), which the byte comparison with separate saves checks. The one that differs,
#: ``flipy`` (SVG's y runs down), only ``Text.draw`` asks: ``_Both.draw_text`` corrects it.
#: (``_Both``'s own methods, such as ``draw_text``, are found before ``__getattr__``.)
_DRAWING = frozenset(
    [name for name in dir(RendererBase) if name.startswith("draw_")]
    + ["open_group", "close_group", "start_rasterizing", "stop_rasterizing"]
    + ["start_filter", "stop_filter", "finalize"]
)


class _Both:
    """A renderer that sends each drawing call to ``first`` and then ``second`` (both
    ``MixedModeRenderer``) and asks ``first`` everything else."""

    # State that ``Artist.draw`` keeps on the renderer it is given (artist.py,
    # ``allow_rasterization``): kept here, the two renderers get start/stop_rasterizing.
    _raster_depth = 0
    _rasterizing = False

    def __init__(self, first: MixedModeRenderer, second: MixedModeRenderer) -> None:
        self._first, self._second = first, second

    def __getattr__(self, name: str):
        attr = getattr(self._first, name)
        if name not in _DRAWING:
            return attr
        other = getattr(self._second, name)

        def both(*args, **kwargs):
            result = attr(*args, **kwargs)
            other(*args, **kwargs)
            return result

        return both

    def draw_text(self, gc, x, y, s, prop, angle, ismath=False, mtext=None):
        """Text at (x, y) in ``first``'s frame: ``Text.draw`` asks ``flipy`` (here: the PDF
        renderer, y up) and flips y itself for a renderer with y down (SVG); so for a second
        renderer of the other kind, y is flipped here."""
        self._first.draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)
        if self._second.flipy() != self._first.flipy():
            y = self._second.get_canvas_width_height()[1] - y
        self._second.draw_text(gc, x, y, s, prop, angle, ismath=ismath, mtext=mtext)


class FigureCanvas(FigureCanvasPdf):
    """The PDF canvas whose ``print_pdf`` also writes the SVG (``svg_file``) from the same
    draw."""

    def print_pdf(
        self,
        filename,
        *,
        svg_file,
        bbox_inches_restore=None,
        metadata=None,
        svg_metadata=None,
        **_ignored,
    ):
        """Write the PDF to ``filename`` and the SVG (text) to ``svg_file`` (a binary file),
        with ``metadata`` and ``svg_metadata`` as each backend's own ``metadata``.

        ``_ignored``: what ``print_figure`` passes to every backend (dpi, facecolor, edgecolor,
        orientation); it has set them on the figure already, and matplotlib's own PDF and SVG
        backends are not given them either (a module outside matplotlib gets them all).
        """
        dpi = self.figure.dpi
        self.figure.dpi = 72  # PDF points and SVG user units are 1/72 in
        width, height = self.figure.get_size_inches()
        pdf = PdfFile(filename, metadata=metadata)
        text = codecs.getwriter("utf-8")(svg_file)
        try:
            pdf.newPage(width, height)
            pdf_renderer = MixedModeRenderer(
                self.figure,
                width,
                height,
                dpi,
                RendererPdf(pdf, dpi, height, width),
                bbox_inches_restore=bbox_inches_restore,
            )
            svg = RendererSVG(width * 72, height * 72, text, image_dpi=dpi, metadata=svg_metadata)
            svg_renderer = MixedModeRenderer(
                self.figure, width, height, dpi, svg, bbox_inches_restore=bbox_inches_restore
            )
            renderer = _Both(pdf_renderer, svg_renderer)
            self.figure.draw(renderer)
            renderer.finalize()
            pdf.finalize()
        finally:
            pdf.close()
