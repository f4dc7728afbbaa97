"""Which figures the report has: one entry per figure source, each giving ``ReportFigure``s.

A figure source is a function ``source(context: FigureContext) -> list[ReportFigure]`` named as
``"module:function"`` (imported only when the report is built) in a kind's list of sources (the
shoulder report's ``FIGURE_SOURCES``, ``pipeline.kinds.shoulder.report.build``). To add figures
to a report, write a source in a module of its own and add its name to that list: the figures
then get the report's numbering order, SVG in the HTML, vectors in the PDF and SVG + PDF + PNG +
caption files in OUT/figures/ (``pipeline.reporting.figure_output``) with no other change.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import pandas as pd
from matplotlib.figure import Figure

from pipeline.config.schema import ProtocolFile


@dataclass(frozen=True)
class ReportFigure:
    """A report figure before drawing: id (file stem), number, title, caption and ``draw``,
    which returns the ``Figure`` (None: nothing to draw). ``draw`` must be picklable (a
    module-level function or a ``functools.partial`` of one) so figures can render in parallel.
    ``size_in``: (width, height) in inches that ``draw`` will return, when the source knows it;
    the PDF is then laid out while the figure is still drawn (a figure that comes out
    otherwise, or None, costs a second layout)."""

    fig_id: str
    number: str
    title: str
    caption: str
    draw: Callable[[], Figure | None]
    size_in: tuple[float, float] | None = None


@dataclass(frozen=True)
class FigureContext:
    """What a figure source may use: the tables (every contract table present, possibly empty),
    the protocol, the subjects and the representative subject (None: none) with the reason."""

    tables: Mapping[str, pd.DataFrame]
    protocol: ProtocolFile
    subjects: tuple[str, ...]
    representative: str | None
    representative_reason: str


def _source(name: str) -> Callable[[FigureContext], list[ReportFigure]]:
    module, _, function = name.partition(":")
    return getattr(importlib.import_module(module), function)


def report_figures(context: FigureContext, sources: Sequence[str]) -> list[ReportFigure]:
    """Every source's figures (``"module:function"`` names), in order; ids must be unique."""
    out = [f for name in sources for f in _source(name)(context)]
    ids = [f.fig_id for f in out]
    if len(set(ids)) != len(ids):
        raise ValueError(f"report figure ids are not unique: {ids}")
    return out
