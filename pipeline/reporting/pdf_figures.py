"""The report PDF with the figures as vectors: WeasyPrint lays out the page, matplotlib draws.

WeasyPrint draws SVG in Python, one node at a time, and took longer for four figures than for
the rest of the report. So in the PDF each figure's ``<img>`` is swapped for an empty slot of
the figure's size (``PRINT_CSS``); WeasyPrint lays the document out and reports where each slot
landed (``Page.anchors``, CSS px from the page's top-left corner); then pypdf stamps the
figure's own matplotlib PDF page (the same bytes as OUT/figures/<id>.pdf) into that rectangle.
The figure stays vector with its embedded fonts, and is drawn once for the HTML and the PDF.
Layout and writing (``print_pdf``) need only the slots' sizes, so both run while the figures
are drawn; ``finish_pdf`` then stamps them in.
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass

from pipeline.reporting.figure_output import RenderedFigure

#: Print-only swap: hide the SVG images, show the slots (``!important``: the user stylesheet
#: is weaker than the report's own).
PRINT_CSS = (
    "img.figure-svg { display: none !important; } div.pdf-slot { display: block !important; }"
)
SLOT_PREFIX = "slot-"
_PT_PER_PX = 0.75  # CSS px are 1/96 in, PDF points 1/72 in


def slot_id(fig_id: str) -> str:
    """The HTML id of a figure's slot in the PDF layout."""
    return SLOT_PREFIX + fig_id


@dataclass(frozen=True)
class PdfLayout:
    """A document laid out by WeasyPrint: its pages and where each figure slot landed
    ({html id: (page number, (x0, y0, x1, y1) in CSS px)})."""

    document: object
    slots: dict


def layout_pdf(html: str) -> PdfLayout:
    """Lay ``html`` out for print (the slow part of the PDF); figures are only their slots, so
    this can run while the figures are still drawn."""
    from weasyprint import CSS, HTML  # imported here: loading its fonts is slow

    document = HTML(string=html, base_url=None).render(stylesheets=[CSS(string=PRINT_CSS)])
    slots = {
        name: (number, box)
        for number, page in enumerate(document.pages)
        for name, box in page.anchors.items()
        if name.startswith(SLOT_PREFIX)
    }
    return PdfLayout(document, slots)


@dataclass(frozen=True)
class PrintedPdf:
    """The document written as PDF with empty figure slots: its bytes and the slots as in
    ``PdfLayout.slots``."""

    pdf: bytes
    slots: dict


def print_pdf(html: str) -> PrintedPdf:
    """``html`` laid out (``layout_pdf``) and written as PDF, its figure slots still empty."""
    layout = layout_pdf(html)
    return PrintedPdf(layout.document.write_pdf(), layout.slots)


def finish_pdf(printed: PrintedPdf, figures: Sequence[RenderedFigure] = ()) -> bytes:
    """The printed PDF with each figure of ``figures`` drawn as vectors into its slot."""
    slots = printed.slots
    drawn = [f for f in figures if f.pdf and slot_id(f.fig_id) in slots]
    if not drawn:
        return printed.pdf
    from pypdf import PdfReader, PdfWriter

    writer = PdfWriter(clone_from=PdfReader(io.BytesIO(printed.pdf)))
    for f in drawn:
        number, (x0, y0, x1, _) = slots[slot_id(f.fig_id)]
        _stamp(writer, number, f, (x0 * _PT_PER_PX, y0 * _PT_PER_PX, x1 * _PT_PER_PX))
    out = io.BytesIO()
    writer.write(out)
    return out.getvalue()


def render_pdf(html: str, figures: Sequence[RenderedFigure] = ()) -> bytes:
    """``html`` printed to PDF, each figure of ``figures`` drawn as vectors into its slot."""
    return finish_pdf(print_pdf(html), figures)


def _stamp(writer, number: int, figure: RenderedFigure, box_pt: tuple[float, float, float]) -> None:
    """Draw ``figure``'s PDF page on page ``number`` as a form XObject, its top-left corner at
    (``box_pt[0]``, ``box_pt[1]``) from the page's top-left, scaled to end at ``box_pt[2]``.

    A form XObject keeps the figure's content stream as it is (compressed, not parsed), which
    is what makes this fast; the figure's fonts and resources are copied with it.
    """
    from pypdf import PdfReader
    from pypdf.generic import (
        ArrayObject,
        DecodedStreamObject,
        DictionaryObject,
        FloatObject,
        NameObject,
    )

    source = PdfReader(io.BytesIO(figure.pdf)).pages[0]
    contents = source["/Contents"].get_object()
    if isinstance(contents, ArrayObject):  # matplotlib writes one stream; be safe with several
        data = b"\n".join(c.get_object().get_data() for c in contents)
        form = DecodedStreamObject()
        form.set_data(data)
    else:
        form = contents
    form[NameObject("/Type")] = NameObject("/XObject")
    form[NameObject("/Subtype")] = NameObject("/Form")
    form[NameObject("/BBox")] = ArrayObject(FloatObject(v) for v in source.mediabox)
    form[NameObject("/Resources")] = source["/Resources"]
    form_ref = writer._add_object(form.clone(writer))
    page = writer.pages[number]
    resources = page.setdefault(NameObject("/Resources"), DictionaryObject()).get_object()
    xobjects = resources.setdefault(NameObject("/XObject"), DictionaryObject()).get_object()
    name = NameObject(f"/exocompat{figure.fig_id.replace('-', '')}")
    xobjects[name] = form_ref
    x0, top, x1 = box_pt
    scale = (x1 - x0) / float(source.mediabox.width)
    bottom = float(page.mediabox.height) - top - float(source.mediabox.height) * scale
    # The page's own content leaves its coordinate system changed: wrap it in q ... Q first.
    existing = page["/Contents"]
    streams = existing.get_object()
    streams = list(streams) if isinstance(streams, ArrayObject) else [existing]
    command = f"Q q {scale:.6f} 0 0 {scale:.6f} {x0:.4f} {bottom:.4f} cm {name} Do Q"
    page[NameObject("/Contents")] = ArrayObject(
        [_stream(writer, b"q"), *streams, _stream(writer, command.encode())]
    )


def _stream(writer, data: bytes):
    """A new content stream holding ``data``, added to ``writer``; its reference."""
    from pypdf.generic import DecodedStreamObject

    stream = DecodedStreamObject()
    stream.set_data(data)
    return writer._add_object(stream)
