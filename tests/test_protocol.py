"""Protocol loading and validation: every rule gives one message naming file:key and the rule."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from pipeline.config.study import load_study
from pipeline.core.errors import ProtocolError, StudyError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR

BASE = (PROTOCOLS_DIR / "nesm-gamma.toml").read_text()


def test_reference_protocol_values_from_seed():
    p = load_protocol("nesm-gamma")
    assert p.devices.robot.rate_hz == 100.0
    assert p.devices.aurora.rate_hz == 40.0
    assert p.devices.emg.rate_hz == 1000.0
    assert p.devices.aurora.sensors == ("SC", "UA", "AM")
    assert p.devices.emg.muscles == ("TD", "MD", "AD", "PD", "PM")
    assert (p.movement.repetitions, p.movement.analysed_repetitions) == (12, 10)
    assert p.movement.metronome_bpm == 24.0
    assert p.movement.repetition_s == pytest.approx(5.0)
    assert (p.mvc.contractions, p.mvc.contraction_s) == (3, 5.0)
    assert p.emg.bandpass_hz == (20.0, 450.0)
    assert p.statistics.alpha == 0.05
    assert p.mvc_tasks() == ("mvc-TD", "mvc-MD", "mvc-AD", "mvc-PD", "mvc-PM")
    assert [link.method for link in p.sync.links_for("unlocked")] == ["trigger", "abrupt-movement"]
    assert [link.reference for link in p.sync.links_for("baseline")] == ["emg"]
    assert len(p.sha256) == 64
    assert p.robot_model_path.name == "nesm-gamma.toml"


def _load_variant(tmp_path: Path, old: str, new: str):
    assert old in BASE, f"test fixture out of date: {old!r} not in the protocol"
    path = tmp_path / "variant.toml"
    path.write_text(BASE.replace(old, new, 1))
    (tmp_path / "devices").mkdir(exist_ok=True)
    return load_protocol(path)


@pytest.mark.parametrize(
    ("old", "new", "key", "rule"),
    [
        ("notch_q = 30.0", "notch_q = 30.0\nnotch_qq = 1", "emg.notch_qq", "unknown key"),
        ("rate_hz = 40.0", 'rate_hz = "forty"', "devices.aurora.rate_hz", "must be a number"),
        ("repetitions = 12", "repetitions = 12.5", "movement.repetitions", "must be an integer"),
        (
            "analysed_repetitions = 10",
            "analysed_repetitions = 13",
            "movement.analysed_repetitions",
            "must be <= movement.repetitions (12)",
        ),
        (
            "bandpass_hz = [20.0, 450.0]",
            "bandpass_hz = [20.0, 500.0]",
            "emg.bandpass_hz",
            "below the Nyquist frequency 500 Hz",
        ),
        (
            "bandpass_hz = [20.0, 450.0]",
            "bandpass_hz = [300.0, 200.0]",
            "emg.bandpass_hz",
            "low edge must be below the high edge",
        ),
        (
            "bandpass_hz = [20.0, 450.0]",
            "bandpass_hz = [20.0]",
            "emg.bandpass_hz",
            "must be a list of 2 values",
        ),
        ("alpha = 0.05", "alpha = 1.5", "statistics.alpha", "must be < 1"),
        ('adjust = "bonf"', 'adjust = "fdr"', "statistics.adjust", "must be one of 'bonf', 'holm'"),
        ("refine = true", "refine = 1", "gh_fit.refine", "must be true or false"),
        ("off_fraction = 0.15", "off_fraction = 0.4", "mvc.off_fraction", "below mvc.on_fraction"),
        ("min_rms_v = 1e-6", "min_rms_v = 1e-6\nmax_rms_v = 1", "emg_qc.max_rms_v", "unknown key"),
        (
            "zero_pose_window_s = [0.5, 2.5]",
            "zero_pose_window_s = [2.5, 0.5]",
            "movement.zero_pose_window_s",
            "window start must be before its end",
        ),
        ("metronome_bpm = 24.0", "metronome_bpm = 0.0", "movement.metronome_bpm", "must be > 0"),
        (
            'arm_sensor = "UA"',
            'arm_sensor = "XX"',
            "devices.aurora.arm_sensor",
            "'XX' is not one of the sensors",
        ),
        ('tasks = ["abd-frontal"', 'tasks = ["abd-lateral"', "tasks[0]", "must be one of"),
        (
            "envelope_window_s = 0.1",
            "envelope_window_s = 0.0001",
            "emg.envelope_window_s",
            "must span at least one sample",
        ),
        ('method = "trigger"', 'method = "magic"', "sync.links[0].method", "must be one of"),
        (
            "[0.0,  0.0, 0.0, 1.0],\n]",
            "[0.0,  0.0, 1.0, 0.0],\n]",
            "calibration.T_B_O",
            "bottom row must be 0 0 0 1",
        ),
        ("[0.0, -1.0, 0.0, 0.300]", "[0.0, -2.0, 0.0, 0.300]", "calibration.T_B_O", "orthonormal"),
        (
            'conditions = ["baseline"]\nreference = "emg"',
            'conditions = ["nobody"]\nreference = "emg"',
            "sync.links[2].conditions",
            "'nobody' is not one of the conditions",
        ),
    ],
)
def test_each_rule_names_file_key_and_rule(tmp_path, old, new, key, rule):
    with pytest.raises(ProtocolError) as err:
        _load_variant(tmp_path, old, new)
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'variant.toml'}:{key}: "), msg
    assert rule in msg


def test_missing_key_and_bad_toml(tmp_path):
    with pytest.raises(ProtocolError, match=r"variant\.toml:mvc\.rest_s: missing key"):
        _load_variant(tmp_path, "rest_s = 5.0\n", "")
    bad = tmp_path / "bad.toml"
    bad.write_text("[protocol\nname=")
    with pytest.raises(ProtocolError, match="not valid TOML"):
        load_protocol(bad)
    with pytest.raises(ProtocolError, match="no such protocol file.*nesm-gamma"):
        load_protocol("no-such-protocol")


def _write_study(tmp_path: Path, subjects: str) -> Path:
    (tmp_path / "study.toml").write_text(
        f'[study]\nname = "t"\nprotocol = "nesm-gamma"\nsubjects = {subjects}\n'
    )
    return tmp_path


def test_study_subjects_and_rejected_labels(tmp_path):
    study = load_study(
        _write_study(tmp_path, '["sub-01", "<script>x</script>", "../etc", "sub-02"]')
    )
    assert study.subjects == ("sub-01", "sub-02")
    labels = [label for label, _ in study.rejected_subjects]
    assert labels == ["<script>x</script>", "../etc"]
    assert all(re.search(r"study\.subjects\[\d\]", why) for _, why in study.rejected_subjects)
    assert study.protocol_ref == "nesm-gamma"


@pytest.mark.parametrize(
    ("content", "match"),
    [
        (None, "study.toml: missing"),
        ("[study]\nprotocol = 'nesm-gamma'\n", r"study\.subjects: missing key"),
        ("[study]\nprotocol='x'\nsubjects=[]\n", "non-empty list"),
        ("[study]\nprotocol='x'\nsubjects=['sub-01','sub-01']\n", "duplicate subject"),
        ("[study]\nprotocol='x'\nsubjects=['sub-01']\ncolour='red'\n", r"study\.colour: unknown"),
        ("not toml ==", "not valid TOML"),
    ],
)
def test_study_errors(tmp_path, content, match):
    if content is not None:
        (tmp_path / "study.toml").write_text(content)
    with pytest.raises(StudyError, match=match):
        load_study(tmp_path)
