"""Write docs/results-tables.schema.json, the data dictionary of every kind's results tables.

``python -m pipeline.kinds.tables_doc [TARGET]`` (default ``docs/results-tables.schema.json``).
Each shipped kind declares its tables in its own package (``StudyKind.table_specs``); the data
package holds every documented one, kind by kind in registry order, a table several kinds write
(qc.csv) once. tests/test_table_outputs.py keeps the committed file equal to this output.
"""

from __future__ import annotations

import sys
from pathlib import Path

from pipeline import kinds
from pipeline.core.atomic import write_text
from pipeline.results.dictionary import data_package_text
from pipeline.results.tables import TableSpec


def documented_tables() -> dict[str, TableSpec]:
    """Table name -> spec of every documented table of the shipped kinds, in registry order.
    ``ValueError`` when two kinds document one table name differently."""
    out: dict[str, TableSpec] = {}
    for name in kinds.names():
        for table, spec in kinds.get(name).table_specs.items():
            if not spec.fields:
                continue
            if out.setdefault(table, spec) != spec:
                raise ValueError(f"{table}: kind {name} documents it unlike an earlier kind")
    return out


def schema_text() -> str:
    """The text of docs/results-tables.schema.json."""
    return data_package_text(documented_tables().values())


if __name__ == "__main__":
    target = Path(sys.argv[1] if len(sys.argv) > 1 else "docs/results-tables.schema.json")
    write_text(target, schema_text())
    print(f"wrote {target}")
