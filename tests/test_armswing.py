"""Arm-swing induction study end to end: protocol errors, the synthetic bench, accuracy against
its ground truth, the `exocompat synth` / `exocompat run` commands, determinism."""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.core.errors import ProtocolError
from pipeline.kinds import load_protocol
from pipeline.kinds.armswing.analysis import SWING_TRACES_COLUMNS, TRACE_CYCLES, analyse_trial
from pipeline.kinds.armswing.protocol import parse_filename, task_frequency, task_label
from pipeline.kinds.armswing.report import armswing_report
from pipeline.reporting.builder import draw_figures, render_html

REPO = Path(__file__).resolve().parents[1]
PROTOCOL = REPO / "pipeline/kinds/armswing/protocols/armswing-induction.toml"
BENCH = REPO / "pipeline/kinds/armswing/cohorts/armswing-bench.toml"
KEYS = ["subject", "condition", "frequency_hz"]


@pytest.fixture(scope="module")
def bench(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("armswing") / "bench"
    assert main(["synth", "--cohort", str(BENCH), "--seed", "7", "--out", str(out)]) == 0
    return out


@pytest.fixture(scope="module")
def run_out(bench, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("armswing-out")
    assert main(["run", str(bench), "--out", str(out), "--quiet"]) == 0
    return out


@pytest.fixture
def no_pdf(monkeypatch):
    """CLI runs whose test reads only the tables: skip rendering the PDF (run_out checks it)."""
    monkeypatch.setattr("pipeline.reporting.builder.print_pdf", lambda html: None)
    monkeypatch.setattr("pipeline.reporting.builder.finish_pdf", lambda layout, figures: b"%PDF-")


def _joined(run_out: Path, bench: Path, name: str) -> pd.DataFrame:
    got = pd.read_csv(run_out / "tables" / name)
    truth = pd.read_csv(bench / "ground_truth" / name)
    return got.merge(truth, on=KEYS, suffixes=("", "_true"), validate="one_to_one")


# -- protocol ---------------------------------------------------------------------------------


def test_protocol_loads_with_paper_values():
    p = load_protocol("armswing-induction")
    assert p.protocol.kind == "armswing-induction"
    assert p.arm.mass_kg == 1.95
    assert p.induction.frequencies_hz == (0.67, 0.80, 1.10)
    assert p.induction.amplitude_deg == 25.0 and p.induction.cycles == 20
    assert p.devices.imu.rate_hz == 60.0
    names = [t.filename for t in p.trials("sub-01")]
    assert names[0] == "sub-01_cond-inplane_task-swing-0p67hz.mcap"
    assert len(names) == 6
    assert parse_filename(names[-1]).frequency_hz == 1.10
    assert task_frequency(task_label(0.8)) == 0.8 and task_frequency("cor") is None


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    text = PROTOCOL.read_text("utf-8")
    assert old in text
    path = tmp_path / "armswing-induction.toml"
    path.write_text(text.replace(old, new, 1), "utf-8")
    return path


@pytest.mark.parametrize(
    ("old", "new", "key"),
    [
        ("amplitude_deg = 25.0", "amplitude_deg = -25.0", "induction.amplitude_deg"),
        ("lowpass_hz = 4.0", "lowpass_hz = 45.0", "analysis.lowpass_hz"),
        ("inertia_kgm2 = 0.60", "inertia_kgm2 = 0.10", "arm.inertia_kgm2"),
        ("savgol_window = 29", "savgol_window = 28", "analysis.savgol_window"),
        ('"inplane", "outofplane"]', '"inplane", "sideways"]', "induction.conditions[1]"),
        ("cycles = 20", 'cycles = "20"', "induction.cycles"),
        ("mass_kg = 1.95", "mass_kg = 1.95\nweight_kg = 2", "arm.weight_kg"),
    ],
)
def test_bad_protocol_value_names_file_and_key(tmp_path, old, new, key):
    path = _edited(tmp_path, old, new)
    with pytest.raises(ProtocolError) as exc:
        load_protocol(path)
    assert f"{path}:{key}:" in str(exc.value)


# -- bench and analysis -------------------------------------------------------------------------


@pytest.mark.slow
def test_bench_layout_and_truth(bench):
    files = sorted(p.name for p in (bench / "sub-01").glob("*.mcap"))
    assert len(files) == 6 and all(parse_filename(f) for f in files)
    rt = pd.read_csv(bench / "ground_truth" / "rom_torque.csv")
    for _, g in rt.groupby("condition"):
        g = g.sort_values("frequency_hz")
        # ROM and torque grow with frequency: the physics of the arm on its cable
        assert np.all(np.diff(g["rom_deg"]) > 0) and np.all(np.diff(g["peak_torque_nm"]) > 0)
    inplane = rt[rt["condition"] == "inplane"].set_index("frequency_hz")["rom_deg"]
    assert inplane[0.67] == pytest.approx(34.8, abs=1.5)  # tuned to Bloom et al. Table III
    assert inplane[1.10] == pytest.approx(69.6, abs=2.0)
    lag = pd.read_csv(bench / "ground_truth" / "xcorr.csv")["lag_s"]
    assert lag.between(0.01, 0.1).all()


@pytest.mark.slow
def test_run_recovers_the_truth(bench, run_out):
    assert (run_out / "report.html").stat().st_size > 10_000
    assert (run_out / "report.pdf").read_bytes()[:5] == b"%PDF-"
    qc = pd.read_csv(run_out / "tables" / "qc.csv")
    assert (qc["severity"] == "error").sum() == 0
    x = _joined(run_out, bench, "xcorr.csv")
    assert len(x) == 6
    assert np.all(np.abs(x["lag_s"] - x["lag_s_true"]) < 0.002)
    assert np.all(x["r"] < -0.9)  # paper sign: the arm IMU measures the opposite sense
    rt = _joined(run_out, bench, "rom_torque.csv")
    assert np.all(np.abs(rt["rom_deg"] - rt["rom_deg_true"]) < 0.5)
    assert np.all(np.abs(rt["peak_torque_nm"] / rt["peak_torque_nm_true"] - 1) < 0.05)
    for _, g in rt.groupby("condition"):
        g = g.sort_values("frequency_hz")
        assert np.all(np.diff(g["rom_deg"]) > 0) and np.all(np.diff(g["peak_torque_nm"]) > 0)
    html = (run_out / "report.html").read_text("utf-8")
    assert "Table II" in html and "Table III" in html and "data:image/svg+xml;base64" in html
    assert "69.6" in html  # the paper's value beside ours
    assert {p.suffix for p in (run_out / "figures").glob("fig-9.*")} == {
        ".svg",
        ".pdf",
        ".png",
        ".txt",
    }


@pytest.mark.slow
def test_swing_traces_table_and_a_report_drawn_from_the_tables_alone(bench, run_out):
    traces = pd.read_csv(run_out / "tables" / "swing_traces.csv")
    assert tuple(traces.columns) == SWING_TRACES_COLUMNS
    p = load_protocol("armswing-induction")
    for (_, _, f), g in traces.groupby(KEYS):
        # the first TRACE_CYCLES analysed cycles from the window's start, the motor at ±25°
        dt = 1 / p.devices.imu.rate_hz
        assert 0 <= g["t_s"].iloc[0] < dt and np.all(np.diff(g["t_s"]) > 0)
        assert g["t_s"].iloc[-1] == pytest.approx(TRACE_CYCLES / f, abs=2 * dt)
        assert g["motor_deg"].abs().max() == pytest.approx(p.induction.amplitude_deg, rel=0.05)
    assert len(traces.groupby(KEYS)) == 6
    tables = {
        name: pd.read_csv(run_out / "tables" / name, keep_default_na=False, na_values=[""])
        for name in ("xcorr.csv", "swing_means.csv", "swing_traces.csv", "qc.csv")
    }
    report = armswing_report(tables, p, study_name="bench", subjects=["sub-01"], provenance={})
    [figure] = draw_figures(report)
    assert figure.svg == (run_out / "figures" / "fig-9.svg").read_bytes()
    # Tables II-III print swing_means.csv (the cohort step's means), not a mean of their own
    html = render_html(report, [figure])
    assert f"{tables['swing_means.csv']['r'].iloc[0]:.4f}" in html and "-0.1234" not in html
    tables["swing_means.csv"].loc[0, "r"] = -0.1234
    edited = armswing_report(tables, p, study_name="bench", subjects=["sub-01"], provenance={})
    assert "-0.1234" in render_html(edited, [figure])


@pytest.mark.slow
def test_savgol_derivative_also_within_tolerance(bench):
    p = load_protocol("armswing-induction")
    p = replace(p, analysis=replace(p.analysis, derivative="savgol"))
    truth = pd.read_csv(bench / "ground_truth" / "rom_torque.csv")
    for trial in p.trials("sub-01"):
        res = analyse_trial(trial.path(bench), trial, p)
        row = truth[
            (truth["condition"] == trial.condition)
            & np.isclose(truth["frequency_hz"], trial.frequency_hz)
        ].iloc[0]
        assert res.peak_torque_nm == pytest.approx(row["peak_torque_nm"], rel=0.05)


@pytest.mark.slow
def test_missing_trial_is_a_qc_error_and_exit_1(bench, tmp_path, no_pdf):
    copy = tmp_path / "study"
    shutil.copytree(bench, copy)
    (copy / "sub-01" / "sub-01_cond-outofplane_task-swing-0p80hz.mcap").unlink()
    (copy / "sub-01" / "notes.mcap").write_bytes(b"not a recording")
    assert main(["run", str(copy), "--out", str(tmp_path / "out"), "--quiet"]) == 1
    qc = pd.read_csv(tmp_path / "out" / "tables" / "qc.csv").fillna("")
    err = qc[qc["severity"] == "error"]
    assert list(err["code"]) == ["missing-trial"]
    assert err.iloc[0]["task"] == "swing-0p80hz" and err.iloc[0]["condition"] == "outofplane"
    assert "unexpected-file" in set(qc["code"])
    assert len(pd.read_csv(tmp_path / "out" / "tables" / "xcorr.csv")) == 5


@pytest.mark.slow
def test_same_seed_same_bytes(bench, run_out, tmp_path, no_pdf):
    again = tmp_path / "again"
    assert main(["synth", "--cohort", str(BENCH), "--seed", "7", "--out", str(again)]) == 0
    for p in sorted(bench.rglob("*")):
        if p.is_file():
            rel = p.relative_to(bench)
            assert (again / rel).read_bytes() == p.read_bytes(), rel
    out2 = tmp_path / "out2"
    assert main(["run", str(again), "--out", str(out2), "--quiet"]) == 0
    for name in ("xcorr.csv", "rom_torque.csv", "qc.csv"):
        assert (out2 / "tables" / name).read_bytes() == (run_out / "tables" / name).read_bytes()
    other = tmp_path / "other"
    assert main(["synth", "--cohort", str(BENCH), "--seed", "8", "--out", str(other)]) == 0
    f = "sub-01/sub-01_cond-inplane_task-swing-0p67hz.mcap"
    assert (other / f).read_bytes() != (bench / f).read_bytes()


def test_swing_means_are_the_means_over_subjects():
    """swing_means.csv against a direct mean per condition x frequency (NaN skipped)."""
    from pipeline.kinds.armswing.means import swing_means

    xcorr = pd.DataFrame(
        {
            "subject": ["sub-01", "sub-02", "sub-01", "sub-02"],
            "condition": ["inplane", "inplane", "outofplane", "inplane"],
            "frequency_hz": ["0.80", "0.80", "0.67", "1.10"],
            "r": [-0.9, -0.7, -0.5, float("nan")],
            "lag_s": [0.1, 0.3, 0.2, 0.4],
        }
    )
    rom = xcorr[["subject", "condition", "frequency_hz"]].assign(
        rom_deg=[10.0, 20.0, 30.0, 40.0], peak_torque_nm=[1.0, 2.0, 3.0, 4.0]
    )
    m = swing_means(xcorr, rom)
    assert list(m["condition"]) == ["inplane", "inplane", "outofplane"]
    assert list(m["frequency_hz"]) == ["0.80", "1.10", "0.67"]
    assert list(m["n_subjects"]) == [2, 1, 1]
    assert m["r"].iloc[0] == pytest.approx(-0.8) and np.isnan(m["r"].iloc[1])
    assert list(m["rom_deg"]) == [15.0, 40.0, 30.0]
    assert m["lag_s"].iloc[0] == pytest.approx(0.2)
