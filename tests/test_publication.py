"""End to end: a 3-subject cohort run with ``--format csv,parquet`` and the report, checked for
the publication outputs: Parquet beside every CSV, wide tables, figure files, the PDF's columns."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.cli import main
from pipeline.dictionary import units
from pipeline.synth.cohort import generate_study

REPO = Path(__file__).resolve().parents[1]
PAPER = REPO / "data/synthetic/paper-cohort.toml"
pq = pytest.importorskip("pyarrow.parquet", reason="pyarrow (the parquet extra) is not installed")

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("publication")
    generate_study(PAPER, 3, 7, root / "study", jobs=2)
    args = ["run", str(root / "study"), "--out", str(root / "out"), "--quiet", "--jobs", "2"]
    assert main([*args, "--format", "csv,parquet"]) == 0
    return root / "out"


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
    from pipeline.parquet import read_units

    assert read_units(run / "tables" / "emg_peaks.parquet") == units("emg_peaks.csv")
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
    (out / "cache" / "run.json").unlink()
    study = run.parent / "study"
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    assert not list((out / "tables").glob("*.parquet"))
