"""The protocol's [statistics.spm] table: parsing, its rules, and absence (no SPM step)."""

from __future__ import annotations

from pathlib import Path

import pytest

from pipeline.core.errors import ProtocolError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.protocol import PROTOCOLS_DIR

BASE = (PROTOCOLS_DIR / "nesm-gamma.toml").read_text()
SPM_TABLE = BASE[BASE.index("[statistics.spm]") :]


def _variant(tmp_path: Path, text: str):
    path = tmp_path / "variant.toml"
    path.write_text(text)
    return load_protocol(path)


def test_reference_protocol_enables_spm():
    s = load_protocol("nesm-gamma").statistics.spm
    assert (s.enabled, s.correction, s.permutations, s.seed) == (True, "sidak", 1000, 0)


def test_absent_table_means_no_spm(tmp_path):
    assert _variant(tmp_path, BASE.replace(SPM_TABLE, "")).statistics.spm is None


@pytest.mark.parametrize(
    ("old", "new", "key", "rule"),
    [
        ("enabled = true", "enabled = 1", "enabled", "must be true or false"),
        ('correction = "sidak"', 'correction = "holm"', "correction", "must be one of"),
        ("permutations = 1000", "permutations = 50", "permutations", "must be >= 100"),
        ("permutations = 1000", "permutations = 20000", "permutations", "must be <= 10000"),
        ("permutations = 1000", "permutations = 1e3", "permutations", "must be an integer"),
        ("seed = 0", "seed = -1", "seed", "must be >= 0"),
        ("seed = 0", "seed = 0\nseeds = 1", "seeds", "unknown key"),
        ("seed = 0", "", "seed", "missing key"),
    ],
)
def test_each_rule_names_file_key_and_rule(tmp_path, old, new, key, rule):
    text = BASE.replace(SPM_TABLE, SPM_TABLE.replace(old, new, 1))
    with pytest.raises(ProtocolError) as err:
        _variant(tmp_path, text)
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'variant.toml'}:statistics.spm.{key}: "), msg
    assert rule in msg


def test_too_few_permutations_for_the_corrected_alpha_is_a_protocol_error(tmp_path):
    """spm1d refuses fewer random permutations than 1 / α′ (a traceback in the cohort step
    before): α = 0.005 with Šidák over 3 pairs gives α′ = 0.00167, so 100 draws are too few."""
    text = BASE.replace("alpha = 0.05", "alpha = 0.005", 1)
    text = text.replace("permutations = 1000", "permutations = 100", 1)
    with pytest.raises(ProtocolError, match=r"statistics.spm.permutations: must be >= 599"):
        _variant(tmp_path, text)
    assert _variant(tmp_path, text.replace("permutations = 100", "permutations = 599"))
