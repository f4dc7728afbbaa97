"""Metadata of one protocol key: its meaning, its unit and the range its numbers must lie in.

Every field of the protocol schema (``pipeline.kinds.shoulder.protocol``, ``pipeline.kinds.armswing.protocol`` and the
stage settings they contain) is declared ``field(metadata=about("meaning", "unit", lo, hi))``. The
loader checks ``range``; ``python -m pipeline.kinds.protocol_doc`` writes docs/protocol.md from ``doc``
and ``unit``, so the reference page and the schema cannot drift apart.
"""

from __future__ import annotations


def about(
    doc: str,
    unit: str = "",
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    optional: bool = False,
) -> dict:
    """Field metadata: ``doc`` (one line), ``unit`` ("" when none), the numeric range
    ``[lo, hi]`` (``lo_open`` / ``hi_open`` exclude an end; None: unbounded) checked on every
    number of the field, and ``optional`` for a table the protocol may leave out."""
    meta: dict = {"doc": doc, "unit": unit}
    if lo is not None or hi is not None:
        meta["range"] = (lo, hi, lo_open, hi_open)
    if optional:
        meta["optional"] = True
    return meta
