"""Benchmark of the study report: its share of a full 8-subject run, and where its time goes.

Workload: the 8-subject paper cohort (generated under /tmp by bench/run.py's ``cohort`` and
reused). A full run (``run_study``, no cache, 2 workers, in a child process) is timed with and
without the report; the report's share is (with - without) / with, target <= 30 %. With
``--before REV`` the same runs of git revision REV's code (exported to a temporary folder and
put first on the child's PYTHONPATH) are interleaved with this code's and printed beside them.
In a run the figures are drawn in worker processes while the statistics run, and the PDF is
laid out while the last figures are drawn (docs/report.md), so the report costs the run less
than its parts add up to. Then, on that run's tables, the report alone (``build_report``, 2
processes) and its parts: figures (each drawn once into its SVG and PDF, the PDF rasterised as
the 300-dpi PNG) with 1 and 2 worker processes and their CPU time per step, the HTML, and the PDF
(WeasyPrint layout, then writing with the vector figures stamped in). Last, the least time the
report can add to a run on this machine's cores, given what waits for what (the figures for the
statistics, the SPM figures and the PDF for the SPM), and the share of the run that leaves it.
All figures are medians of ``--runs``; the machine's load average is printed, since on a shared
machine it moves every number (CPU seconds move least).

    .venv/bin/python bench/report.py [--runs 3] [--before main] [--out /tmp/exocompat-bench-report]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pipeline.runner.study import run_study

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import REPO, WORK, cohort  # noqa: E402  (same generated cohort as bench/run.py)

#: Figure steps timed for comparison only (not what the report does).
_COMPARED = (
    "svg alone (before)",
    "pdf alone (before)",
    "png Agg (before)",
    "pdf Type 42 again",
    "pdf Type 3 (not used)",
)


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


def _figure_cpu(figures) -> tuple[dict[str, float], dict[str, float]]:
    """CPU seconds of each step of drawing the figures, summed over them, and of each figure
    (fig_id -> seconds of the steps the report does). The steps: creating the ``Figure``,
    drawing it once into both its SVG and its PDF, and its 300-dpi PNG rasterised from that PDF
    by PDFium. For comparison (not in the per-figure seconds): the SVG and the PDF each saved
    alone (a draw each, what the report did before), the PNG saved by matplotlib's Agg backend,
    and the PDF saved again with TrueType (Type 42) fonts and with Type 3 fonts, which
    submission systems refuse (the difference is the cost of subsetting TrueType)."""
    import matplotlib

    from pipeline.reporting.figure_output import _RC, PNG_DPI, _save, draw, save_svg_and_pdf
    from pipeline.reporting.raster import pixel_size, png_from_pdf

    out = dict.fromkeys(("draw", "svg + pdf (one draw)", "png PDFium", *_COMPARED), 0.0)
    per_figure = {}
    for f in figures:
        with matplotlib.rc_context(_RC):
            t0 = time.process_time()
            fig = draw(f)
            out["draw"] += time.process_time() - t0
            if fig is None:
                per_figure[f.fig_id] = time.process_time() - t0
                continue
            t1 = time.process_time()
            _, pdf = save_svg_and_pdf(fig)
            out["svg + pdf (one draw)"] += time.process_time() - t1
            t1 = time.process_time()
            png_from_pdf(pdf, pixel_size(*fig.get_size_inches(), PNG_DPI), PNG_DPI)
            out["png PDFium"] += time.process_time() - t1
            per_figure[f.fig_id] = time.process_time() - t0
            for fmt in ("svg", "pdf"):
                t1 = time.process_time()
                _save(fig, fmt)
                out[f"{fmt} alone (before)"] += time.process_time() - t1
            t0 = time.process_time()
            fig.savefig(io.BytesIO(), format="png", dpi=PNG_DPI)
            out["png Agg (before)"] += time.process_time() - t0
        for fonttype, key in ((42, "pdf Type 42 again"), (3, "pdf Type 3 (not used)")):
            rc = {**_RC, "pdf.fonttype": fonttype, "ps.fonttype": fonttype}  # ps: subset sizes
            with matplotlib.rc_context(rc):  # both re-saves
                t0 = time.process_time()
                _save(fig, "pdf")
                out[key] += time.process_time() - t0
    return out, per_figure


def _one_run(report: bool) -> None:
    """One full run (no cache, 2 workers) with or without the report; prints its wall and CPU
    seconds as JSON (run in a child process, so the code under test is the one on its path)."""
    study = cohort(8)
    out = WORK / f"out-report-{'with' if report else 'without'}-{os.getpid()}"
    t0, c0 = time.perf_counter(), _cpu_s()
    run_study(study, out, jobs=2, use_cache=False, report=report)
    print(json.dumps({"wall_s": time.perf_counter() - t0, "cpu_s": _cpu_s() - c0}))
    shutil.rmtree(out)


def _child_run(tree: Path | None, report: bool) -> dict[str, float]:
    """``_one_run`` in a child process importing ``pipeline`` from ``tree`` (None: this one)."""
    env = dict(os.environ)
    if tree is not None:
        env["PYTHONPATH"] = str(tree)
    flag = "with" if report else "without"
    cmd = [sys.executable, __file__, "--one-run", flag]
    done = subprocess.run(cmd, env=env, check=True, capture_output=True, text=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def _full_runs(before: str | None, runs: int) -> float:
    """Print the full run's wall and CPU time with and without the report, and the report's
    share, for this code and (``before``: a git revision) that revision's, interleaved; return
    this code's median wall seconds without the report."""
    trees: dict[str, Path | None] = {"after": None}
    with tempfile.TemporaryDirectory() as tmp:
        if before:
            export = subprocess.run(
                ["git", "archive", before], cwd=REPO, check=True, capture_output=True
            )
            subprocess.run(["tar", "-x", "-C", tmp], input=export.stdout, check=True)
            trees = {"before": Path(tmp), "after": None}
        samples = {(name, r): [] for name in trees for r in (True, False)}
        for _ in range(runs):  # interleaved, so a change of load hits every variant alike
            for name, tree in trees.items():
                for report in (True, False):
                    samples[name, report].append(_child_run(tree, report))
    print(f"full run, 8 subjects, 2 workers (median of {runs}; load now {os.getloadavg()[0]:.1f})")
    print(f"{'':>34}" + "".join(f"{name:>10}" for name in trees))
    rows = {}
    for name in trees:
        med = {
            (r, k): statistics.median(x[k] for x in samples[name, r])
            for r in (True, False)
            for k in ("wall_s", "cpu_s")
        }
        rows.setdefault("wall with the report (s)", []).append(med[True, "wall_s"])
        rows.setdefault("wall without (s)", []).append(med[False, "wall_s"])
        report_s = med[True, "wall_s"] - med[False, "wall_s"]
        rows.setdefault("report's share of wall (%)", []).append(
            100 * report_s / med[True, "wall_s"]
        )
        rows.setdefault("CPU with the report (s)", []).append(med[True, "cpu_s"])
        rows.setdefault("CPU without (s)", []).append(med[False, "cpu_s"])
        rows.setdefault("report CPU (s)", []).append(med[True, "cpu_s"] - med[False, "cpu_s"])
    for label, values in rows.items():
        print(f"{label:>34}" + "".join(f"{v:>10.1f}" for v in values))
    print("target: the report's share of wall <= 30 %")
    return rows["wall without (s)"][-1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--out", type=Path, default=Path("/tmp/exocompat-bench-report"))
    ap.add_argument("--before", help="git revision to compare the full run with (e.g. main)")
    ap.add_argument("--one-run", choices=("with", "without"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.one_run:
        return _one_run(args.one_run == "with")
    study = cohort(8)
    print(f"load average before: {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    without_s = _full_runs(args.before, args.runs)
    _parts(args, run_study(study, WORK / "out-report-tables", jobs=2, report=False), without_s)


def _parts(args, result, without_s: float) -> None:
    """The report alone and its parts, on ``result``'s tables."""
    from pipeline.core.atomic import write_bytes, write_text
    from pipeline.kinds.shoulder.report.build import (
        build_report,
        draw_figures,
        render_html,
        study_report,
    )
    from pipeline.reporting.builder import render_html as builder_html
    from pipeline.reporting.pdf_figures import finish_pdf, layout_pdf, print_pdf
    from pipeline.runner.provenance import run_provenance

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
    print_s, printed = _median(lambda: print_pdf(print_html), args.runs)
    stamp_s, pdf = _median(lambda: finish_pdf(printed, drawn), args.runs)
    write_text(args.out / "report.html", text)
    write_bytes(args.out / "report.pdf", pdf)
    from pypdf import PdfReader

    pages = len(PdfReader(args.out / "report.pdf").pages)
    print(
        f"report parts: figures {fig1_s:.2f} s with 1 process, {fig2_s:.2f} s with 2 "
        f"(x{fig1_s / fig2_s:.2f}); HTML {html_s:.2f} s ({len(text) / 1e6:.2f} MB); "
        f"PDF layout {layout_s:.2f} s ({len(print_html) / 1e3:.0f} kB of HTML), writing "
        f"{print_s - layout_s:.2f} s, stamping the figures {stamp_s:.2f} s "
        f"({len(pdf) / 1e6:.2f} MB, {pages} pages)"
    )
    cpu, per_figure = _figure_cpu(report.figures)
    alone = cpu["svg alone (before)"] + cpu["pdf alone (before)"]
    one_draw = alone / cpu["svg + pdf (one draw)"]
    print(
        "figure CPU by step (s, all figures): "
        + ", ".join(f"{k} {v:.2f}" for k, v in cpu.items())
        + f"; total {sum(v for k, v in cpu.items() if k not in _COMPARED):.2f} "
        f"(one draw for SVG + PDF x{one_draw:.2f} faster than a save each; "
        f"PNG x{cpu['png Agg (before)'] / cpu['png PDFium']:.1f} faster from the PDF; "
        f"TrueType subsetting {cpu['pdf Type 42 again'] - cpu['pdf Type 3 (not used)']:.2f} s)"
    )
    _least_report_time(result, per_figure, layout_s, print_s - layout_s, without_s)
    print(f"load average after: {os.getloadavg()[0]:.1f}; written to {args.out}")


def _least_report_time(
    result, per_figure: dict[str, float], layout_s: float, write_s: float, without_s: float
) -> None:
    """Print the least time the report can add to a run on this machine's cores, and the
    share of the run that leaves it.

    The run starts the figures once the statistics are done (each figure reads one of their
    tables, or the representative subject they choose); the run without the report then has
    only the SPM left (``spm_s``, in the main process). The report has to draw every figure
    (``per_figure``, CPU seconds), those that read the SPM's tables after it, and lay out and
    write the PDF (which needs every table). On ``cores`` cores (at most 3: two figure workers
    and the main process) it adds at least the largest of: all that work and the SPM over the
    cores, less the SPM; the SPM figures and the PDF over the cores; the PDF alone.
    """
    from pipeline.kinds.shoulder import trial as analysis
    from pipeline.kinds.shoulder.report.build import _figures
    from pipeline.reporting.figure_output import _waits_for_tables, figure_key

    t0 = time.process_time()
    spm_tables, _ = analysis.cohort_spm(result.tables, result.protocol)
    spm_s = time.process_time() - t0
    subjects = list(result.study.subjects)
    early = {n: t for n, t in result.tables.items() if n not in spm_tables}
    started = {
        figure_key(f)
        for f in _figures(early, result.protocol, subjects, None)
        if not _waits_for_tables(f)
    }
    late = [
        f.fig_id
        for f in _figures(result.tables, result.protocol, subjects, None)
        if figure_key(f) not in started
    ]
    figures_s, late_s = sum(per_figure.values()), sum(per_figure.get(i, 0.0) for i in late)
    pdf_s = layout_s + write_s
    cores = min(os.cpu_count() or 1, 3)
    least = max((figures_s + pdf_s + spm_s) / cores - spm_s, (late_s + pdf_s) / cores, pdf_s)
    print(
        f"least the report can add here: SPM {spm_s:.2f} s; figures {figures_s:.2f} s of CPU "
        f"(after the SPM: {', '.join(late) or 'none'}, {late_s:.2f} s); PDF layout and "
        f"writing {pdf_s:.2f} s: at least {least:.1f} s on {cores} cores, a share of at least "
        f"{100 * least / (without_s + least):.1f} % of a run that takes {without_s:.1f} s "
        "without the report"
    )


if __name__ == "__main__":
    main()
