"""Parquet copies of the results tables, with each column's unit in the Parquet schema metadata.

Written beside the CSV (``exocompat run --format csv,parquet``) by pyarrow (the ``parquet``
extra). Each field carries ``unit`` and ``description`` in its metadata; the schema metadata key
``exocompat.units`` holds the column -> unit map as JSON, so the units survive any Parquet reader
(pandas, R arrow, DuckDB, Polars) without the docs.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping

import pandas as pd

from pipeline.core.atomic import atomic_path
from pipeline.core.errors import UsageError
from pipeline.results.tables import TableSpec

UNITS_KEY = b"exocompat.units"


def require_pyarrow():
    """``(pyarrow, pyarrow.parquet)``; UsageError naming the extra when pyarrow is missing."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        raise UsageError(
            "--format parquet needs pyarrow: pip install 'exocompat[parquet]'"
        ) from None
    return pa, pq


def parquet_table(table: pd.DataFrame, units: Mapping[str, str], descriptions: Mapping[str, str]):
    """``table`` as a ``pyarrow.Table``; ``units`` / ``descriptions``: column -> text (``""``:
    none) stored in each field's metadata and, for units, as JSON in the schema metadata."""
    pa, _ = require_pyarrow()
    # Categoricals (how the runner holds the per-cycle tables' labels) are written as plain
    # values: the file's schema does not depend on how the table was held in memory.
    plain = {
        c: t.categories.dtype for c, t in table.dtypes.items() if isinstance(t, pd.CategoricalDtype)
    }
    arrow = pa.Table.from_pandas(table.astype(plain) if plain else table, preserve_index=False)
    fields = []
    for field in arrow.schema:
        meta = {"unit": units.get(field.name, ""), "description": descriptions.get(field.name, "")}
        fields.append(field.with_metadata({k: v for k, v in meta.items() if v}))
    meta = dict(arrow.schema.metadata or {})
    meta[UNITS_KEY] = json.dumps({c: units.get(c, "") for c in table.columns}).encode()
    return arrow.cast(pa.schema(fields, metadata=meta))


def write_parquet(
    target: str | os.PathLike,
    table: pd.DataFrame,
    units: Mapping[str, str],
    descriptions: Mapping[str, str] | None = None,
) -> None:
    """Atomically write ``table`` as Parquet to ``target`` with ``units`` in its metadata."""
    _, pq = require_pyarrow()
    arrow = parquet_table(table, units, descriptions or {})
    with atomic_path(target) as tmp:
        pq.write_table(arrow, tmp)


def read_units(path: str | os.PathLike) -> dict[str, str]:
    """Column -> unit of a Parquet file written by ``write_parquet``."""
    _, pq = require_pyarrow()
    return json.loads(pq.read_schema(path).metadata[UNITS_KEY])


def typed(table: pd.DataFrame, types: Mapping[str, str]) -> pd.DataFrame:
    """``table`` with its ``number`` / ``integer`` columns (Table Schema ``types``) numeric.

    A column that mixes numbers with empty cells (e.g. spm_clusters.csv's ``cluster`` where a
    test has no cluster) is an object column in pandas; Parquet needs one type, so empty cells
    become nulls (nullable Int64 for integers). Any other non-number is an error, not a null.
    """
    out = table.copy()
    for column, kind in types.items():
        if kind not in ("number", "integer") or column not in out or out[column].dtype != object:
            continue
        values = pd.to_numeric(out[column].replace("", pd.NA))
        out[column] = values.astype("Int64" if kind == "integer" else "float64")
    return out


def write_parquet_tables(
    folder: str | os.PathLike,
    tables: Mapping[str, pd.DataFrame],
    specs: Mapping[str, TableSpec],
    extra_units: Mapping[str, Mapping[str, str]],
) -> None:
    """Write ``folder/NAME.parquet`` beside each ``NAME.csv`` of ``tables``.

    Units, descriptions and types come from the data dictionary (the ``fields`` of the kind's
    ``specs``: table -> ``TableSpec``) for the documented tables and from ``extra_units``
    (table -> column -> unit) for the others.
    """
    for name, table in tables.items():
        spec = specs.get(name)
        if spec is not None and spec.fields:
            units = {c: f.unit for c, f in spec.fields.items()}
            descriptions = {c: f.description for c, f in spec.fields.items()}
            table = typed(table, {c: f.type for c, f in spec.fields.items()})
        else:
            units, descriptions = dict(extra_units.get(name, {})), {}
        target = os.path.join(folder, name.removesuffix(".csv") + ".parquet")
        write_parquet(target, table, units, descriptions)
