"""The 300-dpi PNG of a figure, rasterised from the figure's own PDF by PDFium (pypdfium2).

Saving the ``Figure`` a third time through matplotlib's Agg backend redraws every artist in
Python; PDFium draws the PDF page (vectors and embedded fonts, the same file as
OUT/figures/<id>.pdf) in C in about a third of the time, and the PNG shows exactly what the PDF
does. The pixel size is the one matplotlib gives a figure of that size at that dpi.
"""

from __future__ import annotations

import io

_PT_PER_IN = 72.0
#: zlib level of the PNG: 1 encodes the report's 8 figures in 0.73 s of CPU instead of 1.17 s
#: (PIL's default, 6) for 11 % more bytes; PNG is lossless at every level.
PNG_COMPRESS_LEVEL = 1


def pixel_size(width_in: float, height_in: float, dpi: float) -> tuple[int, int]:
    """(width, height) in pixels of a ``width_in`` x ``height_in`` figure at ``dpi``, truncated
    as matplotlib's Agg canvas does."""
    return int(width_in * dpi), int(height_in * dpi)


def png_from_pdf(pdf: bytes, size_px: tuple[int, int], dpi: float) -> bytes:
    """The first page of ``pdf`` as an opaque RGB PNG of ``size_px`` (width, height) pixels at
    ``dpi`` (written into the PNG), on white. The page is rendered at ``dpi`` and cut to
    ``size_px``: the page box, stored in single precision, can round up to one more pixel."""
    import pypdfium2 as pdfium  # imported here: only a figure's worker process needs it
    from PIL import Image

    document = pdfium.PdfDocument(pdf)
    try:
        bitmap = document[0].render(scale=dpi / _PT_PER_IN, rev_byteorder=True)
        pixels = bitmap.to_numpy()  # (height, width, 3) uint8, RGB
    finally:
        document.close()
    width, height = size_px
    if pixels.shape[0] < height or pixels.shape[1] < width:
        raise ValueError(
            f"PDF page is {pixels.shape[1]}x{pixels.shape[0]} px at {dpi} dpi, "
            f"smaller than {width}x{height}"
        )
    out = io.BytesIO()
    Image.fromarray(pixels[:height, :width].copy()).save(
        out, format="png", dpi=(dpi, dpi), compress_level=PNG_COMPRESS_LEVEL
    )
    return out.getvalue()
