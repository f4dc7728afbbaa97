"""Import and export ask the study's kind for the channels they map (``StudyKind.interchange``):
the shoulder's muscles and Aurora sensors; a kind without them is refused in one line."""

from __future__ import annotations

import tomllib

from pipeline.cli import main
from pipeline.kinds import interchange, load_protocol
from pipeline.kinds.base import Interchange


def test_the_shoulder_kind_names_the_protocol_files_muscles_and_tracker_sensors():
    """Against the protocol file as TOML (not the dataclass the kind reads it through)."""
    protocol = load_protocol("nesm-gamma")
    toml = tomllib.loads(protocol.path.read_text())["devices"]
    assert interchange(protocol, "take imported files") == Interchange(
        tuple(toml["emg"]["muscles"]),
        (*toml["aurora"]["sensors"], toml["aurora"]["calibration_sensor"]),
    )
    assert toml["emg"]["muscles"] == ["TD", "MD", "AD", "PD", "PM"]


def test_a_kind_without_interchange_is_refused_by_import_and_export(tmp_path, capsys):
    source = tmp_path / "trial.xdf"
    source.write_bytes(b"not read: the kind is refused first")
    study = tmp_path / "study"
    argv = ["import", str(source), "--subject", "sub-01", "--task", "swing-0p67hz"]
    argv += ["--condition", "inplane", "--out", str(study), "--protocol", "armswing-induction"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert "'armswing-induction' is of kind 'armswing-induction'" in err
    assert "whose studies cannot take imported files" in err
    assert not (study / "sub-01").exists()

    study.mkdir(exist_ok=True)
    (study / "study.toml").write_text(
        '[study]\nname = "bench"\nprotocol = "armswing-induction"\nsubjects = ["sub-01"]\n'
    )
    assert main(["export", str(study), "--to", "bids", str(tmp_path / "bids")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "whose studies cannot be exported" in err
    assert not (tmp_path / "bids").exists()
