"""Table outputs: shortest round-trip CSV floats, Parquet with units, wide tables, data dictionary.

Unit tests on small hand-made frames; the end-to-end run (tables of a generated cohort) is in
tests/test_publication.py.
"""

from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.commands.run import table_formats
from pipeline.core.atomic import csv_text
from pipeline.core.errors import UsageError
from pipeline.kinds.shoulder.tables import COLUMNS
from pipeline.kinds.tables_doc import documented_tables, schema_text
from pipeline.results import dictionary
from pipeline.results.tables import TYPES, Field, TableSpec, table_spec
from pipeline.results.wide import variable_name, wide_table

REPO = Path(__file__).resolve().parents[1]
pa = pytest.importorskip("pyarrow", reason="pyarrow (the parquet extra) is not installed")
pq = pytest.importorskip("pyarrow.parquet")


# -- CSV floats ------------------------------------------------------------------------------


def test_csv_floats_are_the_shortest_round_trip_text():
    frame = pd.DataFrame({"x": [1.1, 0.1 + 0.2, 1e-20, 3.0, np.nan, -2.5e300], "k": list("abcdef")})
    lines = [line.split(",")[0] for line in csv_text(frame).splitlines()]
    assert lines == ["x", "1.1", "0.30000000000000004", "1e-20", "3.0", "", "-2.5e+300"]
    assert f"{1.1:.17g}" == "1.1000000000000001"  # what the old format wrote


def test_csv_floats_parse_back_exactly():
    rng = np.random.default_rng(3)
    values = np.concatenate(
        [rng.normal(0, 1, 500), rng.normal(0, 1e6, 500), 10.0 ** -rng.uniform(0, 300, 500)]
    )
    frame = pd.DataFrame({"v": values})
    text = csv_text(frame)
    parsed = pd.read_csv(io.StringIO(text))["v"].to_numpy()
    assert np.array_equal(parsed, values)  # bit for bit
    assert [float(s) for s in text.splitlines()[1:]] == values.tolist()
    old = frame.to_csv(index=False, float_format="%.17g")
    assert np.array_equal(pd.read_csv(io.StringIO(old))["v"].to_numpy(), parsed)
    assert len(text) < len(old)


# -- --format --------------------------------------------------------------------------------


def test_format_option():
    assert table_formats("csv") == ("csv",)
    assert table_formats("csv, parquet") == ("csv", "parquet")
    with pytest.raises(UsageError, match="choose from csv, parquet"):
        table_formats("csv,xlsx")
    with pytest.raises(UsageError):
        table_formats(",")


# -- Parquet ---------------------------------------------------------------------------------


def test_parquet_keeps_values_and_units(tmp_path):
    from pipeline.results.parquet import read_units, write_parquet

    frame = pd.DataFrame(
        {
            "subject": ["sub-01", "sub-02"],
            "offset_s": [0.5, np.nan],
            "n": [3, 4],
            "ok": [True, False],
        }
    )
    target = tmp_path / "t.parquet"
    write_parquet(target, frame, {"offset_s": "s"}, {"offset_s": "offset at the first sample"})
    back = pd.read_parquet(target)
    pd.testing.assert_frame_equal(back, frame)
    assert read_units(target) == {"subject": "", "offset_s": "s", "n": "", "ok": ""}
    field = pq.read_schema(target).field("offset_s")
    assert field.metadata == {b"unit": b"s", b"description": b"offset at the first sample"}
    assert pq.read_schema(target).field("subject").metadata is None
    assert [p.name for p in tmp_path.iterdir()] == ["t.parquet"]  # no temporary left


# -- wide tables -----------------------------------------------------------------------------


def _long_kinematics() -> pd.DataFrame:
    rows = []
    for s, base in (("sub-01", 1.0), ("sub-02", 2.0)):
        for c, add in (("unlocked", 0.0), ("locked", 0.5)):
            rows.append((s, "abd-frontal", c, "gh_rmse", "x", base + add, "mm"))
            rows.append((s, "abd-frontal", c, "limb_angle_rmse", "", 10 * base + add, "deg"))
    rows.append(("sub-03", "abd-frontal", "locked", "gh_rmse", "x", 9.0, "mm"))
    return pd.DataFrame(rows, columns=COLUMNS["kinematics.csv"])


def test_wide_table_one_row_per_subject_one_column_per_condition_and_measure():
    wide, units = wide_table(_long_kinematics(), ("task", "metric", "axis"), "value")
    assert list(wide.columns) == [
        "subject",
        "abd_frontal_gh_rmse_x_locked",
        "abd_frontal_gh_rmse_x_unlocked",
        "abd_frontal_limb_angle_rmse_locked",
        "abd_frontal_limb_angle_rmse_unlocked",
    ]
    assert wide["subject"].tolist() == ["sub-01", "sub-02", "sub-03"]
    assert wide.loc[1, "abd_frontal_gh_rmse_x_locked"] == 2.5
    assert wide.loc[0, "abd_frontal_limb_angle_rmse_unlocked"] == 10.0
    assert np.isnan(wide.loc[2, "abd_frontal_gh_rmse_x_unlocked"])  # sub-03 has locked only
    assert units["abd_frontal_gh_rmse_x_locked"] == "mm"
    assert units["abd_frontal_limb_angle_rmse_locked"] == "deg"
    # every long value is in the wide table, unchanged
    assert np.nansum(wide.iloc[:, 1:].to_numpy()) == _long_kinematics()["value"].sum()


def test_wide_names_are_spss_variable_names_and_distinct():
    for name in wide_table(_long_kinematics(), ("task", "metric", "axis"), "value")[0].columns:
        assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]{0,63}", name), name
    assert (
        variable_name(["flex-sagittal", "gh_rmse", "", "locked"]) == "flex_sagittal_gh_rmse_locked"
    )
    clash = _long_kinematics()
    clash.loc[0, "task"] = "abd_frontal"  # same variable name as abd-frontal
    with pytest.raises(ValueError, match="distinct"):
        wide_table(clash, ("task", "metric", "axis"), "value")


def test_wide_table_of_an_empty_table():
    wide, units = wide_table(
        pd.DataFrame(columns=COLUMNS["emg_peaks.csv"]), ("task", "muscle"), "peak_pct_mvc", "% MVC"
    )
    assert list(wide.columns) == ["subject"] and wide.empty and units == {"subject": ""}


# -- data dictionary -------------------------------------------------------------------------


def test_dictionary_covers_every_column_of_every_documented_table():
    specs = documented_tables()
    assert set(COLUMNS) | {"qc.csv", "replication.csv"} <= set(specs)
    for table, spec in specs.items():
        assert tuple(spec.fields) == spec.columns
        assert all(x.type in TYPES and x.description for x in spec.fields.values()), table


def test_a_spec_refuses_keys_or_fields_that_are_not_its_columns():
    label = Field("string", "", "a label")
    with pytest.raises(ValueError, match="t.csv: keys"):
        TableSpec("t.csv", ("a", "b"), ("c",))
    with pytest.raises(ValueError, match="t.csv: fields"):
        TableSpec("t.csv", ("a", "b"), ("a",), {"b": label, "a": label})
    with pytest.raises(ValueError, match="field type"):
        Field("text", "", "x")
    spec = table_spec("t.csv", ("a", "b"), ("a",), {"b": Field("number", "s", "b")}, {"a": label})
    assert spec.fields == {"a": label, "b": Field("number", "s", "b")}
    assert dictionary.units(spec) == {"a": "", "b": "s"}


def test_schema_json_in_docs_is_generated_from_the_dictionary():
    stored = (REPO / "docs" / "results-tables.schema.json").read_text("utf-8")
    assert stored == schema_text(), "run: python -m pipeline.kinds.tables_doc"
    package = json.loads(stored)
    assert package["profile"] == "tabular-data-package"
    for resource in package["resources"]:
        assert re.fullmatch(r"[a-z0-9._-]+", resource["name"])  # Data Package name rule
        for field in resource["schema"]["fields"]:
            assert set(field) <= {"name", "type", "description", "unit"}


def _md_sections() -> dict[str, str]:
    """Markdown section text of docs/results-tables.md per table named in its ``##`` heading."""
    text = (REPO / "docs" / "results-tables.md").read_text("utf-8")
    sections = {}
    for block in re.split(r"^## ", text, flags=re.M)[1:]:
        heading = block.splitlines()[0]
        for name in re.findall(r"[a-z_]+\.csv", heading):
            sections[name] = block
    return sections


def test_markdown_and_dictionary_agree():
    sections = _md_sections()
    for table, spec in documented_tables().items():
        assert table in sections, f"docs/results-tables.md has no section for {table}"
        block = sections[table]
        for column in spec.columns:
            assert column in block, f"{table}: column {column} not in its docs section"
        # where the docs give a "| column | unit | meaning |" table, its units are the dictionary's
        for name, unit in _column_units(block):
            if name in spec.fields and unit != "0–1":
                assert dictionary.units(spec)[name] == unit, (table, name)


def _column_units(block: str) -> list[tuple[str, str]]:
    """(column, unit) rows of the ``| column | unit | meaning |`` tables of a docs section."""
    rows, inside = [], False
    for line in block.splitlines():
        if line.startswith("| column | unit |"):
            inside = True
        elif not line.startswith("|"):
            inside = False
        elif inside and not line.startswith("| ---"):
            cells = [c.strip() for c in line.strip("|").split("|")]
            rows.append((cells[0], cells[1]))
    return rows


def test_parquet_without_pyarrow_is_a_one_line_usage_error(monkeypatch):
    import sys

    monkeypatch.setitem(sys.modules, "pyarrow", None)  # import now raises ModuleNotFoundError
    monkeypatch.setitem(sys.modules, "pyarrow.parquet", None)
    with pytest.raises(UsageError, match=r"needs pyarrow: pip install 'exocompat\[parquet\]'"):
        table_formats("csv,parquet")
    assert table_formats("csv") == ("csv",)  # CSV alone never needs it
