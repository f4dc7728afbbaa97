"""The general figure path: any registered figure source reaches the HTML, the PDF and OUT/figures;
table widths and splits so that no printed table is cut."""

from __future__ import annotations

import io
from functools import partial

import pandas as pd
import pytest
from matplotlib.figure import Figure
from matplotlib.text import Text

from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.report import build as report_build
from pipeline.kinds.shoulder.report.build import _figures, build_report
from pipeline.reporting import builder, figure_registry
from pipeline.reporting.figure_output import (
    NO_LIGATURES,
    FigurePool,
    RenderedFigure,
    draw,
    figure_key,
    render,
    render_all,
    write_figure_files,
)
from pipeline.reporting.figure_registry import FigureContext, ReportFigure
from pipeline.reporting.table_layout import PAGE_WIDTH_PT, column_widths, split_table

LABEL = "zqxcustomlabel"


def _custom_figure(n_points: int) -> Figure:
    fig = Figure(figsize=(3.5, 2.0))  # single journal column
    ax = fig.subplots()
    ax.plot(range(n_points), range(n_points))
    ax.set_xlabel(LABEL)
    return fig


def custom_source(context: FigureContext) -> list[ReportFigure]:
    """A figure source as another module would register it."""
    return [
        ReportFigure("fig-custom", "S1", "A custom figure", f"n = {len(context.subjects)}.",
                     partial(_custom_figure, 5)),
        ReportFigure("fig-empty", "S2", "Nothing to draw", "none.", partial(lambda: None)),
    ]  # fmt: skip


@pytest.mark.slow
def test_a_registered_source_gets_files_svg_and_vector_pdf(tmp_path, monkeypatch):
    from pypdf import PdfReader

    monkeypatch.setattr(report_build, "FIGURE_SOURCES", (f"{__name__}:custom_source",))
    paths = build_report(
        {}, load_protocol("nesm-gamma"), study_name="s", subjects=["a", "b"], out_dir=tmp_path,
        provenance={},
    )  # fmt: skip
    files = sorted(p.name for p in (tmp_path / "figures").iterdir())
    assert files == ["fig-custom.pdf", "fig-custom.png", "fig-custom.svg", "fig-custom.txt"]
    assert (tmp_path / "figures" / "fig-custom.txt").read_text() == (
        "Figure S1. A custom figure. n = 2.\n"
    )
    html = paths.html.read_text("utf-8")
    assert '<div class="pdf-slot" id="slot-fig-custom" style="width: 3.5in; height: 2.0in">' in html
    assert "Figure S2. Nothing to draw." in html and "No data to draw." in html
    reader = PdfReader(paths.pdf)
    text = "\n".join(p.extract_text() for p in reader.pages)
    assert LABEL in text  # the figure's own text, stamped as vectors
    assert all(not p.images for p in reader.pages)


def test_unique_figure_ids():
    twice = (f"{__name__}:custom_source", f"{__name__}:custom_source")
    with pytest.raises(ValueError, match="not unique"):
        figure_registry.report_figures(FigureContext({}, None, ("a",), None, ""), twice)


@pytest.mark.slow
def test_parallel_rendering_gives_the_same_bytes():
    figs = [ReportFigure(f"f{n}", str(n), "t", "c", partial(_custom_figure, n)) for n in (3, 4, 5)]
    one = render_all(figs, jobs=1)
    two = render_all(figs, jobs=2)
    assert [(f.svg, f.pdf, f.png) for f in one] == [(f.svg, f.pdf, f.png) for f in two]
    assert [f.fig_id for f in two] == ["f3", "f4", "f5"]


def _table_figure(table: pd.DataFrame) -> Figure:
    return _custom_figure(len(table) + 2)


@pytest.mark.slow
def test_pool_gives_the_serial_bytes_and_starts_a_figure_once_its_tables_exist():
    figs = [ReportFigure(f"f{n}", str(n), "t", "c", partial(_custom_figure, n)) for n in (3, 4)]
    waiting = ReportFigure("w", "3", "t", "c", partial(_table_figure, pd.DataFrame()))
    pool = FigurePool(2)
    pool.submit_ready([*figs, waiting])  # the empty table keeps "w" waiting
    started = pool.start(figs)
    assert started == pool.start(figs)  # the same futures: nothing is drawn twice
    assert len(pool.start([waiting])) == 1 and not pool.start([figs[0]])[0].cancelled()
    drawn = pool.render([*figs, waiting])
    serial = render_all([*figs, waiting])
    assert [(f.svg, f.pdf, f.png) for f in drawn] == [(f.svg, f.pdf, f.png) for f in serial]
    assert figure_key(figs[0]) != figure_key(figs[1])


@pytest.mark.slow
def test_pdf_is_laid_out_again_when_a_figure_is_not_its_announced_size(monkeypatch):
    layouts = []
    monkeypatch.setattr(builder, "print_pdf", lambda html: layouts.append(html) or html)

    def announced(f, future):  # as if the layout started before the figure was drawn
        return RenderedFigure(f.fig_id, f.number, f.title, f.caption, b"", None, None, *f.size_in)

    monkeypatch.setattr(builder, "expected", announced)
    wrong = ReportFigure("f", "1", "t", "c", partial(_custom_figure, 3), size_in=(7.0, 9.0))
    right = ReportFigure("g", "2", "t", "c", partial(_custom_figure, 4), size_in=(3.5, 2.0))
    for fig, n_layouts in ((right, 1), (wrong, 2)):
        layouts.clear()
        report = builder.Report(
            "r", "", (builder.Section("s", "S", (builder.FigureRef(fig.fig_id),)),), (fig,)
        )
        drawn, html = builder._drawn_and_layout(report, 2, None)
        assert len(layouts) == n_layouts
        assert 'style="width: 3.5in; height: 2.0in"' in html and "<img" not in html
        assert drawn[0].svg == render(fig).svg


def test_rendering_an_empty_figure():
    empty = render(ReportFigure("e", "1", "t", "c", partial(lambda: None)))
    assert (empty.svg, empty.pdf, empty.png, empty.width_in) == (None, None, None, 0.0)


def test_a_figure_no_longer_drawn_leaves_no_files(tmp_path):
    figs = [ReportFigure(f"f{n}", str(n), "t", "c", partial(_custom_figure, n)) for n in (3, 4)]
    write_figure_files(tmp_path, render_all(figs))
    (tmp_path / "notes.md").write_text("kept")  # not a figure file
    write_figure_files(tmp_path, render_all(figs[:1]))
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "f3.pdf", "f3.png", "f3.svg", "f3.txt", "notes.md",
    ]  # fmt: skip


# -- table widths ------------------------------------------------------------------------------


def test_narrow_table_is_one_part_with_widths_summing_to_100():
    (part,) = split_table(["a", "b"], [["1", "2"], ["3", "4"]])
    assert part.index == (0, 1) and part.label == "" and part.id_suffix == ""
    assert sum(part.widths_pct) == pytest.approx(100, abs=0.05)


def test_wide_table_splits_with_the_key_column_repeated():
    columns = ["comparison_id"] + [f"pipeline_significant_{i}" for i in range(12)]
    rows = [["K1"] + ["True"] * 12]
    parts = split_table(columns, rows, keys=1)
    assert len(parts) > 1
    assert all(p.index[0] == 0 for p in parts)  # the key column in every part
    assert sorted({j for p in parts for j in p.index}) == list(range(13))  # every column shown
    assert [p.label for p in parts][-1] == f" (part {len(parts)} of {len(parts)})"
    widths = column_widths(columns, rows)
    for p in parts:  # each part's minimum widths fit the page
        assert sum(widths[j][0] for j in p.index) <= PAGE_WIDTH_PT


def test_minimum_width_is_the_longest_unbreakable_word():
    (lo, _), (lo_h, _) = column_widths(["x", "y"], [["sub-01_cond-locked_task-a", "a b"]])
    # "cond-" may break after the hyphen, "sub-01" may not: longest piece "sub-01_cond-" (12)
    assert lo == column_widths(["x"], [["sub-01_cond-"]])[0][0]
    assert lo_h == column_widths(["y"], [["a"]])[0][0]


class _RecordingPool:
    """Stands in for FigurePool: records the figures a run would start."""

    def __init__(self):
        self.submitted: list[str] = []

    def submit_ready(self, figures):
        self.submitted += [f.fig_id for f in figures]


@pytest.mark.slow
def test_representative_figures_wait_for_the_subject_scores(paper_run):
    """Before the cohort step has scored the subjects, the representative subject is
    provisional: its figures (Figs. 8 and 10a) are not started, the others are."""
    from pipeline.kinds.shoulder.report.build import start_figures

    _, result = paper_run
    protocol, subjects = result.protocol, list(result.study.subjects)
    unscored = {k: v for k, v in result.tables.items() if k != "representative.csv"}
    early, scored, chosen = _RecordingPool(), _RecordingPool(), _RecordingPool()
    start_figures(early, unscored, protocol, subjects=subjects)
    start_figures(scored, result.tables, protocol, subjects=subjects)
    start_figures(chosen, unscored, protocol, subjects=subjects, representative=subjects[-1])
    assert {"fig-8", "fig-10a"} <= set(scored.submitted)
    assert set(scored.submitted) - set(early.submitted) >= {"fig-8", "fig-10a"}
    assert "fig-9" in early.submitted
    assert set(chosen.submitted) == set(scored.submitted)  # --representative: nothing to wait for


@pytest.mark.slow
def test_every_report_figure_announces_the_size_it_is_drawn_at(paper_run):
    """The PDF is laid out while the figures are drawn, from their announced sizes: on the
    paper cohort every figure announces one, and it is the size of its PDF (one layout)."""
    from pypdf import PdfReader

    out, result = paper_run
    figs = _figures(result.tables, result.protocol, list(result.study.subjects), None)
    assert len(figs) == 8
    for f in figs:
        box = PdfReader(out / "figures" / f"{f.fig_id}.pdf").pages[0].mediabox
        assert f.size_in == pytest.approx((box.width / 72, box.height / 72), abs=1e-3), f.fig_id


def test_a_figure_without_data_announces_no_size():
    """With no tables there is nothing to draw: no size is announced (the layout waits for the
    figure instead of reserving a slot it would not fill)."""
    protocol = load_protocol("nesm-gamma")
    figs = _figures({}, protocol, ["sub-01"], None)
    assert [f.fig_id for f in figs if f.size_in is not None] == []
    assert len(figs) == 5 and all(render(f).svg is None for f in figs)


def _titled_figure(title: str) -> Figure:
    fig = Figure(figsize=(3.0, 2.0))
    ax = fig.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_title(title, fontweight="bold")
    ax.set_xlabel(title)
    return fig


def test_figure_text_has_no_ligatures_and_one_font_subset_per_font():
    import pypdf

    fig = ReportFigure("t", "1", "t", "c", partial(_titled_figure, "flex-sagittal fit"))
    pdf = pypdf.PdfReader(io.BytesIO(render(fig).pdf))
    fonts = pdf.pages[0]["/Resources"]["/Font"]
    names = sorted(str(f.get_object()["/BaseFont"]).split("+")[-1] for f in fonts.values())
    # regular and bold once each; with ligatures "fl" and "fi" would need a second subset each
    assert names == ["DejaVuSans", "DejaVuSans-Bold"], names
    assert "flex-sagittal fit" in pdf.pages[0].extract_text()
    assert all(t.get_fontfeatures() == NO_LIGATURES for t in draw(fig).findobj(Text))


def test_figure_workers_run_at_lower_priority():
    import os

    from pipeline.reporting.figure_output import FIGURE_NICE, _figure_workers

    with _figure_workers(1) as pool:
        assert pool.submit(os.nice, 0).result() == min(19, os.nice(0) + FIGURE_NICE)


def test_fixed_title_position_draws_what_automatic_placement_draws():
    """``_RC`` fixes the titles at the top of their axes (no per-save measuring of tick labels);
    a report-style grid with titles, a suptitle and bottom tick labels saves to the same SVG
    bytes as with matplotlib's automatic placement."""
    import matplotlib

    from pipeline.kinds.shoulder.report.figures import _grid
    from pipeline.reporting.figure_output import _RC, _save

    def svg(rc):
        with matplotlib.rc_context(rc):
            fig, axes = _grid(2, 3, title=True)
            for ax in axes.flat:
                ax.plot([0, 50, 100], [1.0, -2.5, 3.0])
                ax.set_title("flex-sagittal (deg)", fontsize=7)
            fig.suptitle("task: SPM of the mean cycles", fontsize=9, y=0.995, va="top")
            return _save(fig, "svg")

    assert _RC["axes.titley"] == 1.0
    assert svg(_RC) == svg({**_RC, "axes.titley": None})


def _busy_figure() -> Figure:
    """A report-style grid with every kind of artist the report figures use: lines, bands,
    boxes, dots, brackets with marks, rotated and multi-line text, annotations and a legend;
    and an image and a rasterised line, which no report figure has yet."""
    import numpy as np

    from pipeline.kinds.shoulder.report.figures import _grid

    fig, axes = _grid(2, 2, title=True)
    x = np.linspace(0.0, 100.0, 51)
    for i, ax in enumerate(axes.flat):
        ax.fill_between(x, np.sin(x / 9) - 0.3, np.sin(x / 9) + 0.3, alpha=0.2, linewidth=0)
        ax.plot(x, np.sin(x / 9 + i), linewidth=1.0)
        ax.boxplot([np.arange(5.0) + i], positions=[50], widths=20, patch_artist=True)
        ax.scatter([20, 40, 60], [0.1, -0.2, 0.3], s=6, linewidths=0)
        ax.text(50, 1.2, "**", ha="center", va="bottom", fontsize=7)
        ax.set_title(f"RMSE ΔP_GH {i}\n(mm)", fontsize=7)
        ax.set_xticks([0, 50, 100], ["baseline", "unlocked", "locked"], rotation=35, ha="right")
    axes[0, 0].annotate(
        "abd-frontal",
        xy=(0, 0.5),
        xycoords="axes fraction",
        xytext=(-22, 0),
        textcoords="offset points",
        rotation=90,
        ha="right",
        va="center",
    )
    axes[1, 1].pcolormesh(np.arange(16.0).reshape(4, 4) * 10.0, alpha=0.3)  # an image
    axes[1, 1].plot(x, np.cos(x / 9), rasterized=True)  # a raster inside the vectors
    fig.suptitle("Representative subject sub-01", fontsize=8, y=0.995, va="top")
    fig.legend(["a", "b"], loc="lower center", ncols=2, fontsize=7, frameon=False)
    return fig  # fmt: skip


def test_one_draw_gives_the_pdf_bytes_and_the_svg_of_separate_saves(monkeypatch):
    """``save_svg_and_pdf`` draws the figure once (``Figure.draw`` runs once) and gives the
    PDF bytes of a PDF save and the SVG of an SVG save: the same elements and text, numbers
    equal but for text placed by the PDF's text metrics (< 0.05 pt apart: a fifth of a pixel at
    300 dpi)."""
    import re

    import matplotlib

    from pipeline.reporting.figure_output import _RC, _save, save_svg_and_pdf

    with matplotlib.rc_context(_RC):
        fig = _busy_figure()
        svg_alone, pdf_alone = _save(fig, "svg"), _save(fig, "pdf")
        draws = []
        original = Figure.draw
        monkeypatch.setattr(Figure, "draw", lambda self, r: draws.append(r) or original(self, r))
        svg, pdf = save_svg_and_pdf(fig)
    assert len(draws) == 1
    assert pdf == pdf_alone
    number = re.compile(rb"-?\d+\.?\d*(?:e-?\d+)?")
    assert number.sub(b"#", svg) == number.sub(b"#", svg_alone)  # same elements, same text
    a, b = ([float(v) for v in number.findall(s)] for s in (svg, svg_alone))
    assert len(a) == len(b) and max(abs(u - v) for u, v in zip(a, b, strict=True)) < 0.05
    assert svg.count(b"<text") == svg_alone.count(b"<text") > 20  # text stays text


def test_font_subsets_without_shaping_tables_draw_the_same_pixels():
    """The figure PDF's fonts carry no shaping tables (``SHAPING_TABLES``), and PDFium draws
    it pixel for pixel as matplotlib's own PDF save, whose fonts keep them."""
    import matplotlib
    import numpy as np
    import pypdf
    from PIL import Image

    from pipeline.reporting.figure_output import _RC, SHAPING_TABLES, save_svg_and_pdf
    from pipeline.reporting.raster import pixel_size, png_from_pdf

    def table_tags(pdf: bytes) -> set[str]:
        from fontTools.ttLib import TTFont

        tags = set()
        for font in pypdf.PdfReader(io.BytesIO(pdf)).pages[0]["/Resources"]["/Font"].values():
            descendant = font.get_object()["/DescendantFonts"][0].get_object()
            data = descendant["/FontDescriptor"].get_object()["/FontFile2"].get_object()
            tags |= set(TTFont(io.BytesIO(data.get_data())).keys())
        return tags

    with matplotlib.rc_context(_RC):
        fig = _busy_figure()
        stock = io.BytesIO()
        fig.savefig(stock, format="pdf", dpi=72)
        _, ours = save_svg_and_pdf(fig)
    assert {"GSUB", "GPOS", "GDEF"} <= table_tags(stock.getvalue())  # DejaVu has them
    assert not table_tags(ours) & set(SHAPING_TABLES)
    size = pixel_size(*fig.get_size_inches(), 300)
    a, b = (
        np.asarray(Image.open(io.BytesIO(png_from_pdf(p, size, 300))))
        for p in (stock.getvalue(), ours)
    )
    assert a.shape == b.shape and (a != 255).any()
    assert np.array_equal(a, b)
