"""docs/protocol.md is generated from the schema's metadata and stays equal to it."""

from __future__ import annotations

import tomllib
from dataclasses import fields
from pathlib import Path

from test_protocol_keys import schema_classes

from pipeline.kinds import protocol_doc, resolve_protocol_path
from pipeline.kinds.armswing.protocol import ArmswingProtocol
from pipeline.kinds.shoulder.protocol import Protocol

PAGE = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"

#: The unit a key's name promises by its suffix.
SUFFIX_UNITS = {"_s": "s", "_hz": "Hz", "_deg": "deg", "_m": "m", "_mm": "mm", "_v": "V"}


def test_committed_page_is_the_generated_one():
    assert PAGE.read_text() == protocol_doc.page(), (
        "docs/protocol.md is stale: run .venv/bin/python -m pipeline.kinds.protocol_doc"
    )


def test_every_key_has_a_meaning_and_the_unit_its_name_says():
    for cls in schema_classes(Protocol, ArmswingProtocol):
        for f in fields(cls):
            if f.metadata.get("internal"):
                continue
            where = f"{cls.__name__}.{f.name}"
            assert f.metadata.get("doc", "").strip(), f"{where}: no meaning in its metadata"
            for suffix, unit in SUFFIX_UNITS.items():
                if f.name.endswith(suffix):
                    assert f.metadata.get("unit") == unit, f"{where}: unit must be {unit}"


def test_every_key_of_the_shipped_files_is_on_the_page():
    page = PAGE.read_text()

    def check(table: dict, prefix: str) -> None:
        for k, v in table.items():
            path = f"{prefix}{k}"
            items = v if isinstance(v, list) and v and isinstance(v[0], dict) else [v]
            if isinstance(items[0], dict):  # a table, an array of tables or a table of tables
                assert f"[{path}]" in page or f"[{path}." in page, path
                for item in items:
                    check(item, f"{path}.")
            else:
                assert f"| `{k}` |" in page, path

    for name in ("nesm-gamma", "armswing-induction"):
        check(tomllib.loads(resolve_protocol_path(name).read_text()), "")
