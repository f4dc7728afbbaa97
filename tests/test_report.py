"""The study report (pipeline.reporting): sections, figures, escaping, PDF text, methods, robustness.

Tables are a small hand-made fixture (3 subjects, 21-point cycles); the pipeline is not run.
"""

from __future__ import annotations

import base64
import math
import re
import shutil
import subprocess
from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.report import figures
from pipeline.kinds.shoulder.report.build import ReportPaths, build_report, render_html, render_pdf
from pipeline.kinds.shoulder.report.methods import bandpass_orders, methods_paragraphs
from pipeline.kinds.shoulder.report.representative import choose_representative
from pipeline.kinds.shoulder.report.results import described, emg_view, kinematics_view
from pipeline.kinds.shoulder.statistics.emg import emg_changes
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.tables import make_table
from pipeline.reporting import views
from pipeline.reporting.figure_output import render
from pipeline.reporting.figure_registry import ReportFigure
from pipeline.reporting.views import fmt_p, median_iqr
from pipeline.stats.descriptives import group_descriptives, summary
from pipeline.stats.representative import median_distance_scores

TASKS = ("abd-frontal", "flex-sagittal", "flex-horizontal")
CONDITIONS = ("baseline", "unlocked", "locked")
MUSCLES = ("TD", "MD", "AD", "PD", "PM")
SUBJECTS = ["sub-01", "sub-02", "sub-03"]
POINTS = 21
SECTIONS = ("summary", "methods", "figures", "tables", "qc", "provenance")
FIGURE_IDS = ("fig-8", "fig-9", "fig-10a", "fig-10b", "fig-11")
EVIL = "<script>alert(1)</script>"


def hand_tables(subjects: list[str]) -> dict[str, pd.DataFrame]:
    """Small deterministic tables: subject i adds i to every metric (sub-02 sits at the medians)."""
    x = np.linspace(0.0, 1.0, POINTS)
    traj, prof, kin, peaks, sync, cal, qc = [], [], [], [], [], [], []
    for i, s in enumerate(subjects):
        for task in TASKS:
            for c_i, c in enumerate(CONDITIONS):
                for quantity, axes, unit, amp in (
                    ("limb_angle", [""], "deg", 90.0),
                    ("delta_gh", ["x", "y", "z"], "mm", 10.0 * (c_i + 1)),
                    ("delta_trunk", ["x", "y", "z"], "mm", 5.0 * (c_i + 1)),
                    ("delta_cor", ["x", "y", "z"] if c != "baseline" else [], "mm", 8.0 * c_i),
                ):
                    for axis in axes:
                        for k in range(POINTS):
                            traj.append(
                                {
                                    "subject": s,
                                    "task": task,
                                    "condition": c,
                                    "quantity": quantity,
                                    "axis": axis,
                                    "point": k,
                                    "mean": amp * math.sin(math.pi * x[k]),
                                    "sd": 1.0,
                                    "unit": unit,
                                }
                            )
                for m_i, muscle in enumerate(MUSCLES):
                    for k in range(POINTS):
                        prof.append(
                            {
                                "subject": s,
                                "task": task,
                                "condition": c,
                                "muscle": muscle,
                                "point": k,
                                "mean_pct_mvc": 20.0 * (1 + c_i) * math.sin(math.pi * x[k]) ** 2,
                                "sd_pct_mvc": 2.0,
                            }
                        )
                    peaks.append(
                        {
                            "subject": s,
                            "task": task,
                            "condition": c,
                            "muscle": muscle,
                            "peak_pct_mvc": 20.0 + 10.0 * c_i + m_i + i,
                        }
                    )
                kin.append(_kin(s, task, c, "limb_angle_rom", "", 80.0 + i, "deg"))
                if c != "baseline":
                    kin.append(_kin(s, task, c, "limb_angle_rmse", "", 4.0 + c_i + i, "deg"))
                    for metric in ("gh_rmse", "trunk_rmse"):
                        for axis in "xyz":
                            kin.append(_kin(s, task, c, metric, axis, 5.0 * c_i + i, "mm"))
                ref = "emg" if c == "baseline" else "robot"
                sync.append(
                    {
                        "subject": s,
                        "task": task,
                        "condition": c,
                        "reference": ref,
                        "target": "aurora",
                        "method": "abrupt-movement",
                        "offset_s": 0.0125,
                        "drift_ppm": 2.0,
                        "quality": 0.9,
                    }
                )
        for q, v, unit in (("gh_center_z", -30.0, "mm"), ("cor_residual_rms", 1.5, "mm")):
            cal.append({"subject": s, "quantity": q, "value": v + i, "unit": unit})
    qc.append(
        {
            "subject": subjects[0],
            "task": "flex-sagittal",
            "condition": "locked",
            "stage": "segment",
            "severity": "error",
            "code": "cycle-excluded-dropout",
            "message": "3 of 10 cycles excluded: they touch a tracker dropout",
        }
    )
    qc.append(
        {
            "subject": subjects[-1],
            "task": "abd-frontal",
            "condition": "baseline",
            "stage": "emg",
            "severity": "warning",
            "code": "emg-mains",
            "message": "PM: mains <b>ratio</b> 0.2",
        }
    )
    stats_k = [
        {
            "task": "abd-frontal",
            "metric": "gh_rmse",
            "axis": "z",
            "n": 3,
            "normality_p": 0.5,
            "test": "paired-t",
            "statistic": 4.25,
            "p": 0.03,
            "effect_size": 2.45,
            "effect_size_name": "cohen_dz",
            "median_unlocked": 6.0,
            "median_locked": 11.0,
            "change_pct": 83.3333,
        }
    ]
    stats_e = [
        {
            "task": "abd-frontal",
            "muscle": "TD",
            "comparison": comparison,
            "n": 3,
            "normality_p": 0.4,
            "test": test,
            "statistic": stat,
            "p": p,
            "p_adj": p_adj,
            "effect_size": 0.9,
            "effect_size_name": name,
        }
        for comparison, test, stat, p, p_adj, name in (
            ("omnibus", "rm-anova", 12.0, 0.02, 0.02, "eta2_partial"),
            ("baseline-unlocked", "paired-t", 2.0, 0.1, 0.3, "cohen_dz"),
            ("baseline-locked", "paired-t", 9.0, 0.002, 0.006, "cohen_dz"),
            ("unlocked-locked", "paired-t", 5.0, 0.015, 0.045, "cohen_dz"),
        )
    ]
    rows = {
        "trajectories.csv": traj,
        "emg_profiles.csv": prof,
        "kinematics.csv": kin,
        "emg_peaks.csv": peaks,
        "sync.csv": sync,
        "calibration.csv": cal,
        "emg_mvc.csv": [
            {"subject": s, "muscle": m, "mvc_v": 1e-3} for s in subjects for m in MUSCLES
        ],
        "qc.csv": qc,
        "stats_kinematics.csv": stats_k,
        "stats_emg.csv": stats_e,
    }
    return with_cohort_tables({name: make_table(name, r) for name, r in rows.items()})


def with_cohort_tables(tables: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """``tables`` plus the cohort step's descriptives.csv and representative.csv of their
    per-subject tables."""
    cor = tables.get("cor_tracking.csv", make_table("cor_tracking.csv", []))
    desc = group_descriptives(
        tables["kinematics.csv"], tables["emg_peaks.csv"], cor, vocabulary=PAPER
    )
    scores = median_distance_scores(tables["kinematics.csv"])
    return {
        **tables,
        "descriptives.csv": make_table("descriptives.csv", desc),
        "representative.csv": make_table("representative.csv", scores),
    }


def _kin(subject, task, condition, metric, axis, value, unit) -> dict:
    return {
        "subject": subject,
        "task": task,
        "condition": condition,
        "metric": metric,
        "axis": axis,
        "value": value,
        "unit": unit,
    }


PROVENANCE = {
    "versions": {"exocompat": "0.1.0", "numpy": "2.4.6"},
    "protocol_sha256": "f" * 64,
    "inputs_sha256": {"/study/sub-01/sub-01_task-cor.mcap": "a" * 64},
    "command": "exocompat run study --out out",
    "synthetic_seed": 7,
}


@pytest.fixture(scope="module")
def protocol():
    return load_protocol("nesm-gamma")


@pytest.fixture(scope="module")
def tables():
    return hand_tables(SUBJECTS)


@pytest.fixture(scope="module")
def built(tmp_path_factory, protocol, tables) -> ReportPaths:
    out = tmp_path_factory.mktemp("report")
    return build_report(
        tables,
        protocol,
        study_name="Hand study",
        subjects=SUBJECTS,
        out_dir=out,
        provenance=PROVENANCE,
    )


@pytest.fixture(scope="module")
def html(built) -> str:
    return built.html.read_text("utf-8")


# -- structure -------------------------------------------------------------------------------


@pytest.mark.slow  # renders the whole report (HTML and PDF) once per module
def test_html_has_every_section_in_order(html):
    positions = [html.find(f'<section id="{s}"') for s in SECTIONS]
    assert all(p >= 0 for p in positions), dict(zip(SECTIONS, positions, strict=True))
    assert positions == sorted(positions)


@pytest.mark.slow  # renders the whole report (HTML and PDF) once per module
def test_html_embeds_every_figure_as_svg(html):
    for fig_id in FIGURE_IDS:
        block = re.search(rf'<figure id="{fig_id}">(.*?)</figure>', html, re.S)
        assert block, fig_id
        svg = re.search(
            r'<img class="figure-svg" src="data:image/svg\+xml;base64,([A-Za-z0-9+/=]{100,})"',
            block.group(1),
        )
        assert svg and base64.b64decode(svg.group(1)).lstrip().startswith(b"<?xml"), fig_id
    assert html.count("<img ") == len(FIGURE_IDS)
    # Self-contained: no external resource is referenced.
    assert not re.search(r'(src|href)="(https?:|file:|/)', html)


@pytest.mark.slow  # renders the whole report (HTML and PDF) once per module
def test_summary_lists_exclusions_first(html):
    summary_html = html[html.find('<section id="summary"') : html.find('<section id="methods"')]
    excl = summary_html.find('id="table-exclusions"')
    assert 0 <= excl < summary_html.find('class="facts"')
    assert "cycle-excluded-dropout" in summary_html
    assert "3 of 10 cycles excluded" in summary_html
    assert "Excluded: 1 item(s)" in summary_html
    # The warning is not an exclusion; it appears in the QC section only.
    assert "emg-mains" not in summary_html
    assert "emg-mains" in html[html.find('<section id="qc"') :]


@pytest.mark.slow  # renders the whole report (HTML and PDF) once per module
def test_tables_qc_and_provenance_rendered(html):
    for table_id in (
        "table-kinematics",
        "table-emg",
        "table-sync",
        "table-calibration",
        "table-qc",
        "table-provenance",
    ):
        assert f'<table id="{table_id}"' in html, table_id
    # sync offset 0.0125 s shown in ms, calibration residual of sub-03 = 1.5 + 2
    assert "<td>12.50</td>" in html
    assert "<td>3.50</td>" in html
    # sync.csv (every trial) is linked beside its summary
    assert '<a href="tables/sync.csv">tables/sync.csv</a>' in html
    # inputs: one row per folder (files, size); every file with its hash is in manifest.json
    inputs = html[html.find('<table id="table-inputs"') :]
    assert "<td>/study/sub-01</td><td>1</td><td>–</td>" in inputs
    assert "aaaa" not in inputs and '<a href="manifest.json">' in html
    assert "<td>synthetic_seed</td>" in html
    assert "replication" not in html.lower().split('<section id="tables"')[1].split("</section>")[0]


@pytest.fixture
def no_figures(monkeypatch):
    """Skip drawing (the slow part) in tests about the text of the report."""
    for name in ("representative_kinematics", "rmse_boxes", "representative_emg", "emg_peak_boxes"):
        monkeypatch.setattr(figures, name, lambda *a, **k: None)


@pytest.mark.slow
def test_replication_table_when_given(protocol, tables, no_figures):
    rep = pd.DataFrame(
        {
            "comparison_id": ["abd-gh-z", "abd-td"],
            "pipeline_value": [193.3, 12.0],
            "agree": [True, False],
        }
    )
    html = render_html(
        {**tables, "replication.csv": rep},
        protocol,
        study_name="s",
        subjects=SUBJECTS,
        provenance={},
    )
    section = html[html.find('<section id="tables"') : html.find('<section id="qc"')]
    assert '<table id="table-replication"' in section
    assert "abd-gh-z" in section and "<td>193.3</td>" in section
    assert '<tr class="warning"><td>abd-td</td>' in section


# -- escaping --------------------------------------------------------------------------------


@pytest.mark.slow
def test_subject_label_and_messages_are_escaped(protocol):
    subjects = ["sub-01", EVIL, "sub-03"]
    t = hand_tables(subjects)
    html = render_html(
        t,
        protocol,
        study_name=f"Study {EVIL}",
        subjects=subjects,
        provenance={"command": EVIL},
        representative=EVIL,
    )
    assert "<script" not in html.lower()
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in html
    assert "<b>ratio</b>" not in html and "&lt;b&gt;ratio&lt;/b&gt;" in html
    assert html.count("<img ") == len(FIGURE_IDS)  # the label in a figure title does not break it


# -- PDF -------------------------------------------------------------------------------------


def _pdf_text(path: Path) -> str:
    try:
        import pypdf
    except ImportError:
        pypdf = None
    if pypdf is not None:
        return "\n".join(page.extract_text() for page in pypdf.PdfReader(path).pages)
    if shutil.which("pdftotext"):
        out = subprocess.run(["pdftotext", str(path), "-"], capture_output=True, check=True)
        return out.stdout.decode("utf-8")
    pytest.skip("no PDF text extractor: install pypdf (dev dependency) or poppler's pdftotext")


@pytest.mark.slow  # renders the whole report (HTML and PDF) once per module
def test_pdf_exists_and_its_text_is_extractable(built):
    data = built.pdf.read_bytes()
    assert data.startswith(b"%PDF-")
    text = _pdf_text(built.pdf)
    for expected in (
        "Hand study",
        "1. Summary",
        "2. Methods",
        "3. Figures",
        "4. Tables",
        "5. Quality control",
        "6. Provenance",
        "cycle-excluded-dropout",
        "sub-02",
        "20 and 450 Hz",
    ):
        assert expected in text, expected


@pytest.mark.slow  # renders the whole report (HTML and PDF) once per module
def test_outputs_written_atomically(built):
    assert built.html.name == "report.html" and built.pdf.name == "report.pdf"
    leftovers = [p.name for p in built.html.parent.iterdir() if p.name.endswith(".tmp")]
    assert leftovers == []


# -- methods ---------------------------------------------------------------------------------


def test_methods_state_the_protocol_values(protocol):
    text = " ".join(methods_paragraphs(protocol))
    for expected in (
        "between 20 and 450 Hz",
        "design order 2 (4th-order transfer function)",
        "effective order 8",
        "notch filtered at 50 Hz",
        "Q = 30",
        "100 ms moving average (101 samples)",
        "3 contractions of 5 s",
        "top 5 %",
        "12 back-and-forth repetitions",
        "the last 10 repetitions were analysed",
        "101 points",
        "α = 0.05",
        "Bonferroni method",
        "every condition's values were normal",
        "In baseline trials, the EM tracker clock was aligned to the EMG clock by an abrupt",
        "electromechanical delay of 50 ms",
        "In HIL-unlocked and HIL-locked trials, the EMG clock was aligned to the robot clock by "
        "the wired digital trigger",
        "up to 5 samples (125 ms)",
    ):
        assert expected in text, expected


def test_methods_follow_a_modified_protocol_file(tmp_path, protocol, no_figures):
    src = Path(protocol.path).read_text("utf-8")
    changed = (
        src.replace("bandpass_hz = [20.0, 450.0]", "bandpass_hz = [10.0, 400.0]")
        .replace("bandpass_order = 2", "bandpass_order = 3")
        .replace("envelope_window_s = 0.1 ", "envelope_window_s = 0.15")
        .replace("alpha = 0.05", "alpha = 0.01")
        .replace('adjust = "bonf"', 'adjust = "holm"')
        .replace("analysed_repetitions = 10", "analysed_repetitions = 8")
    )
    assert changed.count("0.15") >= 1 and changed != src
    (tmp_path / "devices").mkdir()
    path = tmp_path / "modified.toml"
    path.write_text(changed, "utf-8")
    modified = load_protocol(path)
    text = " ".join(methods_paragraphs(modified))
    for expected in (
        "between 10 and 400 Hz",
        "design order 3 (6th-order transfer function)",
        "effective order 12",
        "150 ms moving average (151 samples)",
        "α = 0.01",
        "Holm–Bonferroni method",
        "the last 8 repetitions were analysed",
    ):
        assert expected in text, expected
    assert "20 and 450 Hz" not in text
    # ... and the report's Methods section says so too.
    html = render_html({}, modified, study_name="s", subjects=[], provenance={})
    assert "between 10 and 400 Hz" in html and "α = 0.01" in html


def test_bandpass_orders():
    # design order N -> 2N-order band-pass transfer function -> 4N effective (forward-backward)
    assert bandpass_orders(2) == (4, 8)
    assert bandpass_orders(1) == (2, 4)


def test_methods_name_the_residual_normality_rule(protocol):
    p = replace(protocol, statistics=replace(protocol.statistics, emg_normality="residuals"))
    assert "the model residuals were normal" in " ".join(methods_paragraphs(p))


# -- representative subject --------------------------------------------------------------------


def test_representative_is_closest_to_group_medians(tables):
    # sub-0i adds i to every metric: sub-02 is at every median (distance 0), others at 1 IQR.
    rep = choose_representative(SUBJECTS, tables["representative.csv"], tables["trajectories.csv"])
    assert rep.subject == "sub-02"
    assert rep.scores["sub-02"] == pytest.approx(0.0)
    assert rep.scores["sub-01"] == pytest.approx(1.0)
    assert "closest to the group medians" in rep.reason


def test_representative_requested_and_fallback(tables):
    k, t = tables["representative.csv"], tables["trajectories.csv"]
    assert choose_representative(SUBJECTS, k, t, "sub-03").subject == "sub-03"
    rep = choose_representative(SUBJECTS, k, t, "sub-99")
    assert rep.subject == "sub-02" and "'sub-99' has no data" in rep.reason


@pytest.mark.slow
def test_report_representative_comes_from_representative_csv(protocol, tables, no_figures):
    # an edited representative.csv changes the subject the report names: it scores none itself
    scores = tables["representative.csv"].copy()
    scores["score"] = [0.0 if s == "sub-03" else 5.0 for s in scores["subject"]]
    args = dict(study_name="s", subjects=SUBJECTS, provenance={})
    html = render_html({**tables, "representative.csv": scores}, protocol, **args)
    assert "sub-03 (chosen by rule" in html and "score 0.00" in html
    assert "sub-02 (chosen by rule" in render_html(tables, protocol, **args)


def test_representative_prefers_complete_trajectories(tables):
    t = tables["trajectories.csv"]
    t = t[~((t["subject"] == "sub-02") & (t["condition"] == "locked"))]
    rep = choose_representative(SUBJECTS, tables["representative.csv"], t)
    assert rep.subject == "sub-01"  # tied at 1.0 with sub-03: first label wins


# -- formats and result tables -----------------------------------------------------------------


def test_significance_stars_and_p_format():
    ps = (0.05, 0.0501, 0.01, 0.0011, 0.001, math.nan)
    assert [views.stars(p, 0.05) for p in ps] == ["*", "", "**", "**", "***", ""]
    # the marks scale with the protocol's alpha: * <= alpha, ** <= alpha/5, *** <= alpha/50
    assert [views.stars(p, 0.01) for p in ps] == ["", "", "*", "**", "**", ""]
    assert views.stars_legend(0.01) == "* p ≤ 0.01, ** p ≤ 0.002, *** p ≤ 0.0002"
    assert fmt_p(0.0282, 0.05) == "0.0282 *"
    assert fmt_p(0.0282, 0.01) == "0.0282"
    assert fmt_p(0.0004, 0.05) == "<0.001 ***"
    assert fmt_p(float("nan"), 0.05) == "–"


def _marks_drawn(fig) -> list[str]:
    return [t.get_text() for ax in fig.axes for t in ax.texts if set(t.get_text()) == {"*"}]


@pytest.mark.slow
def test_protocol_alpha_decides_the_marks(protocol, tables, no_figures):
    # abd-frontal RMSE ΔP_GH z has p = 0.03: significant at alpha 0.05, not at 0.01
    strict = replace(protocol, statistics=replace(protocol.statistics, alpha=0.01))
    html = {
        a: render_html(tables, p, study_name="s", subjects=SUBJECTS, provenance={})
        for a, p in ((0.05, protocol), (0.01, strict))
    }
    assert "<td>0.0300 *</td>" in html[0.05] and "<td>0.0300</td>" in html[0.01]
    assert "Rows with p ≤ 0.01 are highlighted" in html[0.01]
    assert html[0.05].count('<tr class="sig">') > html[0.01].count('<tr class="sig">')


def test_protocol_alpha_decides_the_figure_marks(tables):
    args = (tables["kinematics.csv"], tables["stats_kinematics.csv"], TASKS[:1])
    lenient, strict_fig = (figures.rmse_boxes(*args, a) for a in (0.05, 0.01))
    assert "*" in _marks_drawn(lenient) and "*" not in _marks_drawn(strict_fig)


def test_median_iqr_uses_linear_quartiles():
    # [0, 10, 20, 30]: median 15, q1 = 7.5, q3 = 22.5 (numpy "linear", R type 7)
    assert median_iqr(summary(np.array([0.0, 10.0, 20.0, 30.0]))) == "15.0 [7.5–22.5]"
    assert median_iqr(summary(np.array([]))) == "–"


def test_kinematics_view_joins_medians_and_test(tables):
    desc = described(tables["descriptives.csv"], "kinematics")
    view = kinematics_view(desc, tables["stats_kinematics.csv"], TASKS, CONDITIONS, 0.05)
    rows = {(r[0], r[1], r[2]): r for r in view.rows}
    cols = view.columns
    row = rows[("abd-frontal", "RMSE ΔP_GH", "z")]
    # unlocked values 5*1 + i = 5, 6, 7 -> 6.0 [5.5–6.5]; locked 10, 11, 12 -> 11.0 [10.5–11.5]
    assert row[cols.index("unlocked median [IQR]")] == "6.0 [5.5–6.5]"
    assert row[cols.index("locked median [IQR]")] == "11.0 [10.5–11.5]"
    assert row[cols.index("baseline median [IQR]")] == "–"
    assert row[cols.index("p")] == "0.0300 *"
    assert row[cols.index("effect size")] == "d_z = 2.45"
    assert row[cols.index("Δ median (%)")] == "83.3"
    # a group without a stats row is listed with its medians and "no test"
    rom = rows[("flex-horizontal", "ROM θ_lb", "–")]
    assert rom[cols.index("test (unlocked vs locked)")] == "no test"
    assert rom[cols.index("baseline median [IQR]")] == "81.0 [80.5–81.5]"


@pytest.mark.slow
def test_report_medians_come_from_descriptives(protocol, tables, no_figures):
    # an edited descriptives.csv changes the rendered median: the report computes none itself
    desc = tables["descriptives.csv"].copy()
    row = (
        (desc["source"] == "kinematics")
        & (desc["task"] == "abd-frontal")
        & (desc["quantity"] == "gh_rmse")
        & (desc["axis"] == "z")
        & (desc["condition"] == "unlocked")
    )
    assert row.sum() == 1
    desc.loc[row, ["median", "q1", "q3"]] = [99.0, 98.0, 100.0]
    args = dict(study_name="s", subjects=SUBJECTS, provenance={})
    before = render_html(tables, protocol, **args)
    after = render_html({**tables, "descriptives.csv": desc}, protocol, **args)
    old, new = "<td>6.0 [5.5–6.5]</td>", "<td>99.0 [98.0–100.0]</td>"
    assert new not in before and after.count(new) == 1
    assert after.count(old) == before.count(old) - 1


def test_emg_view_rows_per_comparison(tables):
    changes = emg_changes(tables["emg_peaks.csv"])  # the cohort step's emg_changes.csv
    desc = described(tables["descriptives.csv"], "emg_peaks")
    view = emg_view(desc, tables["stats_emg.csv"], changes, TASKS, MUSCLES, CONDITIONS, 0.05)
    cols = view.columns
    td = [r for r in view.rows if r[0] == "abd-frontal" and r[1] == "TD"]
    assert [r[2] for r in td] == [
        "omnibus",
        "baseline-unlocked",
        "baseline-locked",
        "unlocked-locked",
    ]
    b_l = td[2]
    # TD peaks: baseline 20 + i, locked 40 + i -> medians 21 and 41; change 100*(41-21)/21
    assert b_l[cols.index("baseline median [IQR] (% MVC)")] == "21.0 [20.5–21.5]"
    assert b_l[cols.index("unlocked median [IQR] (% MVC)")] == ""
    assert b_l[cols.index("p adjusted")] == "0.0060 **"
    assert b_l[cols.index("Δ median (%)")] == f"{100 * 20 / 21:.1f}"
    assert td[0][cols.index("p")] == "0.0200 *"
    other = [r for r in view.rows if r[0] == "flex-sagittal" and r[1] == "PM"]
    assert len(other) == 1 and other[0][2] == "no test"


# -- robustness --------------------------------------------------------------------------------


@pytest.mark.slow
def test_empty_tables_still_give_a_report(tmp_path, protocol):
    paths = build_report(
        {},
        protocol,
        study_name="Empty",
        subjects=[],
        out_dir=tmp_path,
        provenance={},
    )
    html = paths.html.read_text("utf-8")
    assert "Nothing was excluded" in html
    assert "<img " not in html and html.count("No data to draw.") == len(FIGURE_IDS)
    assert "No provenance was given." in html
    assert paths.pdf.read_bytes().startswith(b"%PDF-")


@pytest.mark.slow
def test_missing_conditions_nan_values_and_no_stats(protocol, tables):
    t = {k: v.copy() for k, v in tables.items()}
    for name in ("trajectories.csv", "emg_profiles.csv", "emg_peaks.csv", "kinematics.csv"):
        frame = t[name]
        t[name] = frame[~((frame["subject"] == "sub-03") & (frame["condition"] == "locked"))]
    t["kinematics.csv"].loc[t["kinematics.csv"].index[:5], "value"] = np.nan
    t["trajectories.csv"].loc[t["trajectories.csv"].index[:40], "mean"] = np.nan
    t["emg_peaks.csv"].loc[t["emg_peaks.csv"].index[:3], "peak_pct_mvc"] = np.nan
    t["sync.csv"].loc[t["sync.csv"].index[0], "quality"] = np.nan
    t["stats_kinematics.csv"] = t["stats_kinematics.csv"].iloc[0:0]
    del t["stats_emg.csv"]
    html = render_html(
        with_cohort_tables(t), protocol, study_name="s", subjects=SUBJECTS, provenance={}
    )
    assert html.count("<img ") == len(FIGURE_IDS)
    assert "no test" in html
    assert render_pdf(html).startswith(b"%PDF-")


def test_figures_none_without_data():
    empty = pd.DataFrame(columns=["subject", "task", "condition", "quantity", "axis", "point"])
    assert figures.representative_kinematics(empty, "sub-01", TASKS, CONDITIONS) is None
    assert figures.representative_kinematics(empty, None, TASKS, CONDITIONS) is None


@pytest.mark.slow
def test_same_tables_same_figure_bytes(tables):
    # the strip-plot jitter is seeded per panel, and no file carries a date or version
    args = (tables["kinematics.csv"], tables["stats_kinematics.csv"], TASKS[:1], 0.05)
    figure = ReportFigure("fig-9", "9", "t", "c", partial(figures.rmse_boxes, *args))
    first, second = render(figure), render(figure)
    assert first.png.startswith(b"\x89PNG") and first.pdf.startswith(b"%PDF-")
    assert (first.svg, first.pdf, first.png) == (second.svg, second.pdf, second.png)


# -- headless browser --------------------------------------------------------------------------


@pytest.mark.slow
@pytest.mark.browser
def test_chromium_loads_the_report(built):
    exe = shutil.which("chromium")
    if exe is None:
        pytest.skip("chromium is not on the PATH (install it to run the browser test)")
    out = subprocess.run(
        [
            exe,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--dump-dom",
            built.html.as_uri(),
        ],
        capture_output=True,
        timeout=120,
        check=True,
    )
    dom = out.stdout.decode("utf-8")
    for s in SECTIONS:
        assert f'<section id="{s}"' in dom, s
    assert len(re.findall(r'<img class="figure-svg" src="data:image/svg\+xml;base64,', dom)) == len(
        FIGURE_IDS
    )
    assert "<script" not in dom.lower()
    assert '<table id="table-kinematics"' in dom


def test_dollar_in_a_label_is_not_mathtext(tables):
    # between two "$" matplotlib would parse mathtext and fail on the unknown command
    label = r"sub-$\nosuchcommand$"
    t = tables["trajectories.csv"].replace({"subject": {"sub-01": label}})
    figure = ReportFigure(
        "f",
        "1",
        "t",
        "c",
        partial(figures.representative_kinematics, t, label, TASKS[:1], CONDITIONS),
    )
    assert render(figure).png.startswith(b"\x89PNG")


@pytest.mark.slow
def test_the_report_key_from_the_runs_table_hashes_is_the_key_from_the_tables(paper_run, tmp_path):
    """A run hands the report the sha256 of the CSV text it wrote for each table (instead of
    writing every table to CSV again for the report's up-to-date key; the per-cycle tables were
    streamed to disk): the key it stamped is the one the tables themselves give, so the report
    of the same tables counts as up to date."""
    from pipeline.kinds.shoulder.kind import write_report

    out, result = paper_run
    for name in ("report.html", "report.pdf", "cache/report.sha256"):
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(out / name, tmp_path / name)
    assert write_report(result, tmp_path, table_sha256=None) is False  # up to date: not redrawn


def test_sync_view_summarises_each_link_over_the_subjects():
    from pipeline.reporting.qc import sync_view

    rng = np.random.default_rng(3)
    rows = [
        {
            "subject": s,
            "task": t,
            "condition": c,
            "reference": ref,
            "target": tgt,
            "method": method,
            "offset_s": rng.uniform(-2.0, 2.0),
            "drift_ppm": rng.uniform(-50.0, 50.0) if method == "trigger" else 0.0,
            "quality": rng.uniform(0.5, 1.0),
        }
        for s in ("sub-02", "sub-01")
        for t in TASKS
        for c in CONDITIONS
        for ref, tgt, method in (
            [("emg", "aurora", "abrupt-movement")]
            if c == "baseline"
            else [("robot", "aurora", "abrupt-movement"), ("robot", "emg", "trigger")]
        )
    ]
    sync = pd.DataFrame(rows)
    view = sync_view(sync, TASKS, CONDITIONS)
    assert len(view.rows) == 3  # links, not the 2 subjects x links or the 30 trials
    expected = sync.groupby(["reference", "target", "method"])
    for row, ((ref, tgt, method), g) in zip(view.rows, expected, strict=True):
        worst = g.loc[g["quality"].idxmin()]
        offsets = g["offset_s"] * 1000.0
        assert row[:4] == (f"{ref} ← {tgt}", method, "2", str(len(g)))
        assert row[4] == f"{offsets.min():.2f} – {offsets.max():.2f}"
        assert row[6] == f"{g['quality'].min():.3g}"
        assert row[7] == f"{worst['subject']} {worst['task']} {worst['condition']}"
        assert row[5] == (
            "0.0"
            if method != "trigger"
            else f"{g['drift_ppm'].min():.1f} – {g['drift_ppm'].max():.1f}"
        )
    assert sync_view(sync.iloc[:0], TASKS, CONDITIONS).rows == ()
    # a tie (trigger quality 1 in every trial) names the first subject's first trial in protocol
    # order, also when sync.csv lists the trials alphabetically (locked before unlocked,
    # flex-h before flex-s)
    tied = sync.assign(quality=1.0).sort_values(["subject", "task", "condition"], ascending=False)
    by_link = {r[0]: r[7] for r in sync_view(tied, TASKS, CONDITIONS).rows}
    assert by_link["robot ← emg"] == "sub-01 abd-frontal unlocked"
    assert by_link["robot ← aurora"] == "sub-01 abd-frontal unlocked"
    assert by_link["emg ← aurora"] == "sub-01 abd-frontal baseline"
