"""The data dictionary of the results tables: type, unit and meaning of every column.

The dictionary is the ``fields`` of the kinds' ``TableSpec``\\ s (``pipeline.results.tables``;
each kind declares its own in ``pipeline/kinds/<kind>/tables.py``). One source for three
outputs: the units kept in each Parquet file's schema metadata (``pipeline.results.parquet``),
the Frictionless Table Schema data package ``docs/results-tables.schema.json`` (rendered here,
written by ``python -m pipeline.kinds.tables_doc``) and the prose of ``docs/results-tables.md``
(a test checks that the three agree).
"""

from __future__ import annotations

import json
from collections.abc import Iterable

from pipeline.results.tables import TableSpec


def units(spec: TableSpec) -> dict[str, str]:
    """Column name -> unit (``""`` none, ``"unit column"`` per row) of a documented table."""
    return {c: f.unit for c, f in spec.fields.items()}


def table_schema(spec: TableSpec) -> dict:
    """The Frictionless Table Schema of a documented table: its fields; empty cells are
    missing values."""
    return {
        "fields": [
            {"name": c, "type": f.type, "description": f.description}
            | ({"unit": f.unit} if f.unit else {})
            for c, f in spec.fields.items()
        ],
        "missingValues": [""],
    }


def data_package(specs: Iterable[TableSpec]) -> dict:
    """A Frictionless tabular data package describing ``OUT/tables/*.csv``: one resource per
    documented spec, in the order given."""
    return {
        "profile": "tabular-data-package",
        "name": "exocompat-results",
        "title": "exocompat results tables",
        "description": "Columns, types and units of OUT/tables/*.csv (docs/results-tables.md).",
        "resources": [
            {
                "name": s.name.removesuffix(".csv").replace("_", "-"),
                "path": f"tables/{s.name}",
                "profile": "tabular-data-resource",
                "format": "csv",
                "mediatype": "text/csv",
                "encoding": "utf-8",
                "schema": table_schema(s),
            }
            for s in specs
            if s.fields
        ],
    }


def data_package_text(specs: Iterable[TableSpec]) -> str:
    """``data_package(specs)`` as the JSON text stored in docs/results-tables.schema.json."""
    return json.dumps(data_package(specs), indent=2, ensure_ascii=False) + "\n"
