"""Benchmark of the study report: its share of a full 8-subject run, and where its time goes.

Workload: the 8-subject paper cohort (generated under /tmp by bench/run.py's ``cohort`` and
reused). A full run (``run_study``, no cache, 2 workers) is timed with and without the report;
the report's share is (with - without) / with, target <= 30 %. Then, on that run's tables, the
report's parts: figures (drawn once, saved as SVG + PDF + 300-dpi PNG) with 1 and 2 worker
processes, the HTML, and the PDF (WeasyPrint layout + vector figures stamped in). All figures
are medians of ``--runs``; the machine's load average is printed, since on a shared machine it
moves every number.

    .venv/bin/python bench/report.py [--runs 3] [--out /tmp/exocompat-bench-report]
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

from pipeline.atomic import write_bytes, write_text
from pipeline.provenance import run_provenance
from pipeline.report.build import draw_figures, render_html
from pipeline.report.pdf_figures import render_pdf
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

    with_s, _ = _median(lambda: full(True), args.runs)
    without_s, result = _median(lambda: full(False), args.runs)
    report_s = with_s - without_s
    print(
        f"full run, 8 subjects: {with_s:.1f} s with the report, {without_s:.1f} s without; "
        f"report {report_s:.1f} s = {100 * report_s / with_s:.0f} % of the run (target <= 30 %)"
    )

    subjects = list(result.study.subjects)
    provenance = run_provenance(result, ["bench/report.py"])
    kw = {"subjects": subjects}
    fig1_s, drawn = _median(lambda: draw_figures(result.tables, result.protocol, **kw), args.runs)
    fig2_s, _ = _median(
        lambda: draw_figures(result.tables, result.protocol, **kw, jobs=2), args.runs
    )

    def html():
        return render_html(
            result.tables,
            result.protocol,
            study_name=result.study.name,
            subjects=subjects,
            provenance=provenance,
            figures=drawn,
        )

    html_s, text = _median(html, args.runs)
    pdf_s, pdf = _median(lambda: render_pdf(text, drawn), args.runs)
    write_text(args.out / "report.html", text)
    write_bytes(args.out / "report.pdf", pdf)
    from pypdf import PdfReader

    pages = len(PdfReader(args.out / "report.pdf").pages)
    print(
        f"report parts: figures {fig1_s:.2f} s with 1 process, {fig2_s:.2f} s with 2 "
        f"(x{fig1_s / fig2_s:.2f}); HTML {html_s:.2f} s ({len(text) / 1e6:.2f} MB); "
        f"PDF {pdf_s:.2f} s ({len(pdf) / 1e6:.2f} MB, {pages} pages)"
    )
    print(f"load average after: {os.getloadavg()[0]:.1f}; written to {args.out}")


if __name__ == "__main__":
    main()
