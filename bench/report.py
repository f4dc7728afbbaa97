"""Benchmark of the study report: its share of a full 8-subject run, and where its time goes.

Workload: the 8-subject paper cohort (generated under /tmp by bench/run.py's ``cohort`` and
reused). A full run (``run_study``, no cache, 2 workers) is timed with and without the report;
the report's share is (with - without) / with, target <= 30 %. In a run the figures are drawn in
worker processes while the statistics run, and the PDF is laid out while the last figures are
drawn (docs/report.md), so the report costs the run less than its parts add up to. Then, on
that run's tables, the report alone (``build_report``, 2 processes) and its parts: figures
(drawn once, saved as SVG + PDF + 300-dpi PNG) with 1 and 2 worker processes and their CPU
time per format, the HTML, and the PDF (WeasyPrint layout, then writing with the vector
figures stamped in). All figures are medians of ``--runs``; the machine's load average is
printed, since on a shared machine it moves every number.

    .venv/bin/python bench/report.py [--runs 3] [--out /tmp/exocompat-bench-report]
"""

from __future__ import annotations

import argparse
import io
import os
import resource
import statistics
import sys
import time
from pathlib import Path

import matplotlib

from pipeline.atomic import write_bytes, write_text
from pipeline.provenance import run_provenance
from pipeline.report.build import build_report, draw_figures, render_html, study_report
from pipeline.report.builder import render_html as builder_html
from pipeline.report.figure_output import _RC, PNG_DPI, _save
from pipeline.report.pdf_figures import finish_pdf, layout_pdf
from pipeline.report.raster import pixel_size, png_from_pdf
from pipeline.study import run_study

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import WORK, cohort  # noqa: E402  (same generated cohort as bench/run.py)


def _median(fn, runs: int) -> tuple[float, object]:
    """(median seconds of ``runs`` calls of ``fn``, the last result)."""
    times, result = [], None
    for _ in range(runs):
        t0 = time.perf_counter()
        result = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), result


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process and of its finished child processes."""
    own, children = (
        resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)
    )
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _figure_cpu(figures) -> dict[str, float]:
    """CPU seconds of each step of drawing the figures, summed over them: creating the
    ``Figure``, saving it as SVG and PDF (each save draws it again), and its 300-dpi PNG two
    ways: rasterised from that PDF by PDFium (what the report does) and, for comparison, saved
    by matplotlib's Agg backend (what it did before)."""
    out = dict.fromkeys(("draw", "svg", "pdf", "png PDFium", "png Agg (before)"), 0.0)
    for f in figures:
        with matplotlib.rc_context(_RC):
            t0 = time.process_time()
            fig = f.draw()
            out["draw"] += time.process_time() - t0
            if fig is None:
                continue
            saved = {}
            for fmt in ("svg", "pdf"):
                t0 = time.process_time()
                saved[fmt] = _save(fig, fmt)
                out[fmt] += time.process_time() - t0
            t0 = time.process_time()
            png_from_pdf(saved["pdf"], pixel_size(*fig.get_size_inches(), PNG_DPI), PNG_DPI)
            out["png PDFium"] += time.process_time() - t0
            t0 = time.process_time()
            fig.savefig(io.BytesIO(), format="png", dpi=PNG_DPI)
            out["png Agg (before)"] += time.process_time() - t0
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("/tmp/exocompat-bench-report"))
    args = ap.parse_args()
    study = cohort(8)
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")

    def full(report: bool):
        out = WORK / ("out-report-with" if report else "out-report-without")
        return run_study(study, out, jobs=2, use_cache=False, report=report)

    times: dict[bool, list[float]] = {True: [], False: []}
    cpu: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(args.runs):  # interleaved, so a change of load hits both alike
        for report in (True, False):
            t0, c0 = time.perf_counter(), _cpu_s()
            result = full(report)
            times[report].append(time.perf_counter() - t0)
            cpu[report].append(_cpu_s() - c0)
    with_s, without_s = statistics.median(times[True]), statistics.median(times[False])
    with_cpu, without_cpu = statistics.median(cpu[True]), statistics.median(cpu[False])
    report_s = with_s - without_s
    print(
        f"full run, 8 subjects: {with_s:.1f} s with the report, {without_s:.1f} s without; "
        f"report {report_s:.1f} s = {100 * report_s / with_s:.0f} % of the run (target <= 30 %)"
    )
    print(
        f"CPU time (this process and its workers): {with_cpu:.1f} s with the report, "
        f"{without_cpu:.1f} s without; report {100 * (with_cpu - without_cpu) / with_cpu:.0f} % "
        "(what the share tends to when the machine has no idle core)"
    )

    subjects = list(result.study.subjects)
    provenance = run_provenance(result, ["bench/report.py"])
    kw = {"subjects": subjects}
    report_kw = {"study_name": result.study.name, "subjects": subjects, "provenance": provenance}
    alone_s, _ = _median(
        lambda: build_report(
            result.tables, result.protocol, out_dir=args.out / "alone", jobs=2, **report_kw
        ),
        args.runs,
    )
    print(f"report alone (build_report, 2 processes): {alone_s:.1f} s")
    fig1_s, drawn = _median(lambda: draw_figures(result.tables, result.protocol, **kw), args.runs)
    fig2_s, _ = _median(
        lambda: draw_figures(result.tables, result.protocol, **kw, jobs=2), args.runs
    )
    html_s, text = _median(
        lambda: render_html(result.tables, result.protocol, figures=drawn, **report_kw), args.runs
    )
    report = study_report(result.tables, result.protocol, **report_kw)
    placeholders = [f.placeholder() for f in drawn]
    print_html = builder_html(report, placeholders, for_print=True)
    layout_s, layout = _median(lambda: layout_pdf(print_html), args.runs)
    finish_s, pdf = _median(lambda: finish_pdf(layout_pdf(print_html), drawn), args.runs)
    finish_s -= layout_s
    write_text(args.out / "report.html", text)
    write_bytes(args.out / "report.pdf", pdf)
    from pypdf import PdfReader

    pages = len(PdfReader(args.out / "report.pdf").pages)
    print(
        f"report parts: figures {fig1_s:.2f} s with 1 process, {fig2_s:.2f} s with 2 "
        f"(x{fig1_s / fig2_s:.2f}); HTML {html_s:.2f} s ({len(text) / 1e6:.2f} MB); "
        f"PDF layout {layout_s:.2f} s ({len(print_html) / 1e3:.0f} kB of HTML), writing and "
        f"stamping {finish_s:.2f} s ({len(pdf) / 1e6:.2f} MB, {pages} pages)"
    )
    cpu = _figure_cpu(report.figures)
    print(
        "figure CPU by step (s, all figures): "
        + ", ".join(f"{k} {v:.2f}" for k, v in cpu.items())
        + f"; total {sum(cpu.values()) - cpu['png Agg (before)']:.2f} "
        f"(PNG x{cpu['png Agg (before)'] / cpu['png PDFium']:.1f} faster from the PDF)"
    )
    print(f"load average after: {os.getloadavg()[0]:.1f}; written to {args.out}")


if __name__ == "__main__":
    main()
