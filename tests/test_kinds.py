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
from pipeline.results import dictionary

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


def test_the_shoulder_contract_is_the_documented_tables():
    """Its tables and cohort tables are those of docs/results-tables.md (the wide tables are
    the runner's, for any kind), apart from the arm-swing traces the report draws."""
    kind = kinds.get("shoulder-compatibility")
    shoulder = set(kind.tables) | set(kind.cohort_tables)
    assert set(dictionary.tables()) - shoulder == {"swing_traces.csv", "swing_means.csv"}
    assert shoulder <= set(dictionary.tables())
    assert "swing_traces.csv" in kinds.get("armswing-induction").tables
    assert "qc.csv" in kind.tables and kinds.get("armswing-induction").tables[-1] == "qc.csv"
