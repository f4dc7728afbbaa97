"""End to end: a 3-subject cohort run with ``--format csv,parquet`` and the report, checked for
the publication outputs: Parquet beside every CSV, wide tables, figure files, the PDF's columns."""

from __future__ import annotations

import re
import shutil
import subprocess
from html import unescape
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.kinds.shoulder.tables import TABLES
from pipeline.results.dictionary import units

REPO = Path(__file__).resolve().parents[1]
pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow (the parquet extra) is not installed")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(paper_run) -> Path:
    """OUT of the session's 3-subject paper cohort, run with csv,parquet (conftest.py)."""
    out, result = paper_run
    assert result.n_errors == 0
    return out


def _csv(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def test_parquet_beside_every_csv_with_the_same_values(run):
    csvs = sorted((run / "tables").glob("*.csv"))
    assert {"wide_kinematics.csv", "wide_emg_peaks.csv", "replication.csv"} <= {
        p.name for p in csvs
    }
    for path in csvs:
        parquet = path.with_suffix(".parquet")
        assert parquet.is_file(), parquet.name
        a, b = _csv(path), pd.read_parquet(parquet)
        assert list(a.columns) == list(b.columns), path.name
        for col in a.columns:
            if pd.api.types.is_numeric_dtype(b[col]) and not pd.api.types.is_bool_dtype(b[col]):
                assert np.array_equal(
                    a[col].to_numpy(float), b[col].to_numpy(float), equal_nan=True
                )
            else:
                assert a[col].fillna("").astype(str).tolist() == b[col].astype(str).tolist()


def test_parquet_schema_has_the_dictionarys_units(run):
    schema = pq.read_schema(run / "tables" / "sync.parquet")
    assert schema.field("offset_s").metadata[b"unit"] == b"s"
    assert schema.field("drift_ppm").metadata[b"unit"] == b"ppm"
    from pipeline.results.parquet import read_units

    assert read_units(run / "tables" / "emg_peaks.parquet") == units(TABLES["emg_peaks.csv"])
    wide = read_units(run / "tables" / "wide_kinematics.parquet")
    assert wide["abd_frontal_gh_rmse_z_locked"] == "mm"
    assert wide["abd_frontal_limb_angle_rmse_locked"] == "deg"


def test_wide_tables_match_the_long_tables(run):
    long = _csv(run / "tables" / "kinematics.csv").fillna({"axis": ""})
    wide = _csv(run / "tables" / "wide_kinematics.csv").set_index("subject")
    assert len(wide) == 3 and wide.shape[1] == len(long) / 3  # every subject has every value
    for row in long.itertuples():
        name = "_".join(p for p in (row.task, row.metric, row.axis, row.condition) if p)
        assert wide.loc[row.subject, name.replace("-", "_")] == row.value
    peaks = _csv(run / "tables" / "emg_peaks.csv")
    wide_emg = _csv(run / "tables" / "wide_emg_peaks.csv")
    assert np.isclose(wide_emg.iloc[:, 1:].to_numpy().sum(), peaks["peak_pct_mvc"].sum(), rtol=0)


def test_a_csv_only_rerun_removes_stale_parquet(run, tmp_path):
    out = tmp_path / "out"
    shutil.copytree(run, out)  # with its cache: only the tables are written again
    assert (out / "tables" / "qc.parquet").is_file()
    (out / "manifest.json").unlink()  # no run-level reuse: the tables are written again
    study = run.parent / "study"  # beside OUT in the session fixture
    assert main(["run", str(study), "--out", str(out), "--no-report", "--quiet"]) == 0
    assert not list((out / "tables").glob("*.parquet"))


# -- figures and the PDF ---------------------------------------------------------------------

FIGURE_IDS = ("fig-8", "fig-9", "fig-10a", "fig-10b", "fig-11", "fig-12a", "fig-12b", "fig-12c")


def test_every_figure_is_written_as_svg_pdf_png_and_caption(run):
    from PIL import Image
    from pypdf import PdfReader

    from pipeline.reporting.figure_output import JOURNAL_WIDTH_IN

    folder = run / "figures"
    assert sorted(p.name for p in folder.iterdir()) == sorted(
        f"{f}.{ext}" for f in FIGURE_IDS for ext in ("svg", "pdf", "png", "txt")
    )
    for fig_id in FIGURE_IDS:
        svg = (folder / f"{fig_id}.svg").read_text("utf-8")
        root = re.search(r"<svg [^>]*>", svg).group(0)
        assert f'width="{JOURNAL_WIDTH_IN * 72:g}pt"' in root
        page = PdfReader(folder / f"{fig_id}.pdf").pages[0]
        assert float(page.mediabox.width) == pytest.approx(JOURNAL_WIDTH_IN * 72)
        with Image.open(folder / f"{fig_id}.png") as png:
            assert png.size[0] == round(JOURNAL_WIDTH_IN * 300)
            assert png.info["dpi"] == pytest.approx((300, 300), abs=0.01)
        caption = (folder / f"{fig_id}.txt").read_text("utf-8")
        assert caption.startswith(f"Figure {fig_id.removeprefix('fig-')}. ")
        html = (run / "report.html").read_text("utf-8")
        assert caption.split(". ", 2)[1] in html  # the title, as in the report


def test_report_pdf_figures_are_vectors(run):
    from pypdf import PdfReader

    reader = PdfReader(run / "report.pdf")
    assert all(not page.images for page in reader.pages)  # no raster image anywhere
    text = "\n".join(page.extract_text() for page in reader.pages)
    assert text.count("cycle (%)") >= 2 * 5  # axis labels of Figs. 8 and 10a are PDF text


def _pdftotext(path: Path) -> str:
    exe = shutil.which("pdftotext")
    if exe is None:
        pytest.skip("pdftotext (poppler-utils) is not installed: apt-get install poppler-utils")
    # pdftotext keeps only what is on the page: a column run off the edge is lost
    return subprocess.run([exe, str(path), "-"], capture_output=True, check=True).stdout.decode()


def _pdfium_text(path: Path) -> str:
    """The text within each page's box by PDFium (a base dependency, so this check always
    runs): like pdftotext, it leaves out text run off the page's edge."""
    import pypdfium2 as pdfium

    return "\n".join(page.get_textpage().get_text_bounded() for page in pdfium.PdfDocument(path))


def test_off_page_text_is_not_extracted(tmp_path):
    """The column check below can fail: text beyond the page's edge is not read back."""
    from weasyprint import HTML

    html = (
        "<style>@page { size: 200px 200px; margin: 10px } div { white-space: nowrap }</style>"
        f"<div>visible-start {'x ' * 60} offpage-end</div>"
    )
    HTML(string=html).write_pdf(tmp_path / "cut.pdf")
    text = _pdfium_text(tmp_path / "cut.pdf")
    assert "visible-start" in text and "offpage-end" not in text


@pytest.mark.parametrize("extract", [_pdfium_text, _pdftotext], ids=["pdfium", "pdftotext"])
def test_pdf_has_every_column_header_of_every_table(run, extract):
    html = (run / "report.html").read_text("utf-8")
    text = " ".join(extract(run / "report.pdf").split())
    headers = {
        table_id: [unescape(h) for h in re.findall(r"<th>(.*?)</th>", body)]
        for table_id, body in re.findall(r'<table id="([^"]+)"[^>]*>(.*?)</table>', html, re.S)
    }
    assert {"table-replication", "table-kinematics", "table-emg", "table-inputs"} <= set(headers)
    missing = [
        (table_id, h)
        for table_id, hs in headers.items()
        for h in hs
        if " ".join(h.split()) not in text and not all(w in text for w in h.split())
    ]
    assert missing == []
    for column in ("pipeline_direction", "pipeline_significant", "truth_value", "agree"):
        assert column in text  # the four the issue found cut off


def test_pdf_provenance_is_compact_and_links_the_manifest(run):
    html = (run / "report.html").read_text("utf-8")
    inputs = re.search(r'<table id="table-inputs".*?</table>', html, re.S).group(0)
    folders = {p.parent for p in (run.parent / "study").rglob("*.mcap")}
    assert inputs.count("<tr") == 1 + len(folders)  # one row per subject's folder
    assert not re.search(r"[0-9a-f]{12}", inputs)  # no hashes: they are in the manifest
    assert '<a href="manifest.json">manifest.json</a>' in html


def test_every_linked_file_exists_and_sync_csv_has_every_trial(run):
    html = (run / "report.html").read_text("utf-8")
    links = re.findall(r'<a href="([^"#][^"]*)"', html)
    assert "tables/sync.csv" in links and "manifest.json" in links
    assert all((run / link).is_file() for link in links), links
    sync = pd.read_csv(run / "tables" / "sync.csv")
    summary = re.search(r'<table id="table-sync".*?</table>', html, re.S).group(0)
    trials = [
        int(n)
        for n in re.findall(r"<tr><td>[^<]*</td><td>[^<]*</td><td>\d+</td><td>(\d+)</td>", summary)
    ]
    assert sum(trials) == len(sync) > 0  # the summary counts every trial of the linked CSV
