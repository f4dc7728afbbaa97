"""The study-kind registry: protocols and synthetic specs pick their kind by name, an unknown
name is one clear error, and each shipped kind's table contract is the tables it writes."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline import kinds
from pipeline.cli import main
from pipeline.core.errors import ProtocolError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR
from pipeline.results.tables import QC_TABLE

REPO = Path(__file__).resolve().parents[1]


def test_each_protocol_loads_through_its_kind():
    shipped = {"nesm-gamma": "shoulder-compatibility", "armswing-induction": "armswing-induction"}
    for name, kind in shipped.items():
        protocol = load_protocol(name)
        assert kinds.of(protocol) is kinds.get(kind) and kinds.of(protocol).name == kind


def test_an_unknown_kind_is_one_protocol_error(tmp_path):
    text = (PROTOCOLS_DIR / "nesm-gamma.toml").read_text()
    path = tmp_path / "p.toml"
    path.write_text(text.replace('kind = "shoulder-compatibility"', 'kind = "knee-brace"', 1))
    with pytest.raises(ProtocolError) as err:
        load_protocol(path)
    assert str(err.value) == (
        f"{path}:protocol.kind: must be one of 'shoulder-compatibility', 'armswing-induction', "
        "got 'knee-brace'"
    )
    with pytest.raises(KeyError, match="unknown study kind 'knee-brace'"):
        kinds.get("knee-brace")


def test_synth_refuses_a_spec_of_an_unknown_kind(tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    text = (REPO / "pipeline/kinds/armswing/cohorts/armswing-bench.toml").read_text()
    spec.write_text(text.replace('kind = "armswing-induction"', 'kind = "knee-brace"', 1))
    assert main(["synth", "--cohort", str(spec), "--out", str(tmp_path / "s")]) == 2
    assert f"{spec}:cohort.kind: unknown study kind 'knee-brace'" in capsys.readouterr().err


def test_each_kind_declares_every_table_it_writes():
    """A kind's table specs are exactly its tables and cohort tables (the wide tables are the
    runner's, for any kind); the shoulder kind documents all of its own, the arm-swing kind
    the two of docs/results-tables.md, and both write the shared qc.csv."""
    for name in kinds.names():
        kind = kinds.get(name)
        assert set(kind.table_specs) == set(kind.tables) | set(kind.cohort_tables), name
        assert kind.table_specs["qc.csv"] is QC_TABLE and kind.tables[-1] == "qc.csv"
        assert all(spec.name == table for table, spec in kind.table_specs.items())
    shoulder = kinds.get("shoulder-compatibility").table_specs
    assert all(spec.fields for spec in shoulder.values())
    armswing = kinds.get("armswing-induction").table_specs
    documented = {t for t, spec in armswing.items() if spec.fields}
    assert documented == {"swing_traces.csv", "swing_means.csv", "qc.csv"}
