"""pipeline.core.toml_write against tomllib, the stdlib's reader, as the independent reference."""

from __future__ import annotations

import datetime
import tomllib
from pathlib import Path

import pytest

from pipeline.core.toml_write import dumps

REPO = Path(__file__).resolve().parents[1]


def test_values_that_need_escaping_read_back_equal() -> None:
    doc = {
        "study": {
            "name": 'quote " backslash \\ tab \t newline \n DEL \x7f NUL \x00 é ]',
            "subjects": ["sub-01", "sub-02"],
        },
        "a key with spaces": {"x.y": 1, "": -0.5, "big": 1e300, "flag": False},
        "when": {
            "at": datetime.datetime(1979, 5, 27, 7, 32, tzinfo=datetime.UTC),
            "day": datetime.date(2026, 12, 23),
            "time": datetime.time(7, 32, 1),
        },  # fmt: skip
        "nested": {"inner": {"deeper": {"v": [[1, 2], ["a"]]}}},
        "rows": [{"k": 1, "sub": {"z": True}}, {"k": 2, "inline": [{"p": 1}]}],
        "empty": {},
    }
    assert tomllib.loads(dumps(doc)) == doc


@pytest.mark.parametrize(
    "path",
    sorted(p for p in (REPO / "pipeline").rglob("*.toml")),
    ids=lambda p: p.name,
)
def test_every_toml_file_of_the_project_reads_back_equal(path: Path) -> None:
    doc = tomllib.loads(path.read_text(encoding="utf-8"))
    assert tomllib.loads(dumps(doc)) == doc


def test_a_value_toml_cannot_hold_is_refused() -> None:
    with pytest.raises(ValueError, match="cannot write NoneType"):
        dumps({"study": {"name": None}})
