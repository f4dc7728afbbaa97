"""The machinery of the results tables (docs/results-tables.md): table specs, ``make_table``, qc.

A kind declares each table it writes as a ``TableSpec`` (its columns in order, the key columns
rows sort on and, for a documented table, a ``Field`` per column) in its own package and hands
them to the runner through ``StudyKind.table_specs``. Every table is long format, one row per
observation. ``make_table`` fixes the column order and sorts rows on the key columns, so the
same results always give the same bytes. qc.csv is every kind's: ``QC_TABLE`` and ``qc_row``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import pandas as pd

#: A unit of ``ROW_UNIT`` means the table is long and each row's unit is in its ``unit`` column;
#: ``""`` means the column has none (labels, counts, flags).
ROW_UNIT = "unit column"
#: Table Schema field types used here (https://specs.frictionlessdata.io/table-schema/).
TYPES = ("string", "number", "integer", "boolean")


@dataclass(frozen=True)
class Field:
    """One column: Table Schema ``type``, unit (``""``: none) and a one-line description."""

    type: str
    unit: str
    description: str

    def __post_init__(self) -> None:
        if self.type not in TYPES:
            raise ValueError(f"field type must be one of {TYPES}, got {self.type!r}")


@dataclass(frozen=True)
class TableSpec:
    """One results table: file ``name``, ``columns`` in order, the ``keys`` rows sort on (none:
    rows stay in the order given) and ``fields`` (column -> ``Field``, in column order) when the
    data dictionary documents it (empty: an undocumented table, written without units)."""

    name: str
    columns: tuple[str, ...]
    keys: tuple[str, ...]
    fields: Mapping[str, Field] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not set(self.keys) <= set(self.columns):
            raise ValueError(f"{self.name}: keys {self.keys} not among its columns")
        if self.fields and tuple(self.fields) != self.columns:
            raise ValueError(f"{self.name}: fields {tuple(self.fields)} are not its columns")


def table_spec(
    name: str,
    columns: tuple[str, ...],
    keys: tuple[str, ...],
    own: Mapping[str, Field] | None = None,
    labels: Mapping[str, Field] | None = None,
) -> TableSpec:
    """A ``TableSpec`` whose fields are ``own``'s, else the shared ``labels``' (a kind's label
    and statistics columns); ``own`` None: an undocumented table."""
    if own is None:
        return TableSpec(name, columns, keys)
    shared = labels or {}
    return TableSpec(name, columns, keys, {c: own.get(c) or shared[c] for c in columns})


def make_table(spec: TableSpec, rows: Iterable[Mapping] | pd.DataFrame) -> pd.DataFrame:
    """A table with ``spec``'s columns in order and rows sorted by its key columns.

    Missing string keys become empty strings (e.g. ``axis`` for scalar metrics, ``condition``
    for trials without one); extra columns are an error, so a typo cannot slip into a table.
    """
    columns = spec.columns
    frame = rows.copy() if isinstance(rows, pd.DataFrame) else pd.DataFrame(list(rows))
    extra = set(frame.columns) - set(columns)
    if extra:
        raise ValueError(f"{spec.name}: unexpected columns {sorted(extra)}")
    for col in columns:
        if col not in frame.columns:
            frame[col] = ""
    frame = frame.loc[:, list(columns)]
    keys = list(spec.keys)
    for col in keys:
        if frame[col].dtype == object:
            frame[col] = frame[col].fillna("").astype(str)
    if keys:
        frame = frame.sort_values(keys, kind="mergesort")
    return frame.reset_index(drop=True)


QC_SEVERITIES = ("info", "warning", "error")

_QC_COLUMNS = ("subject", "task", "condition", "stage", "severity", "code", "message")
#: qc.csv, every kind's: everything that was checked, warned or excluded.
QC_TABLE = TableSpec(
    "qc.csv",
    _QC_COLUMNS,
    _QC_COLUMNS,
    {
        "subject": Field("string", "", "subject label of study.toml"),
        "task": Field("string", "", "task label of the protocol"),
        "condition": Field("string", "", "condition label of the protocol; empty: none"),
        "stage": Field("string", "", "pipeline stage that wrote the row"),
        "severity": Field("string", "", "info, warning or error (error: excluded)"),
        "code": Field("string", "", "short stable identifier"),
        "message": Field("string", "", "what happened and where"),
    },
)


def qc_row(
    subject: str,
    task: str,
    condition: str,
    stage: str,
    severity: str,
    code: str,
    message: str,
) -> dict[str, str]:
    """One row of qc.csv; ``severity`` error means the trial, cycle or channel was excluded."""
    if severity not in QC_SEVERITIES:
        raise ValueError(f"qc severity must be one of {QC_SEVERITIES}, got {severity!r}")
    return {
        "subject": subject,
        "task": task,
        "condition": condition,
        "stage": stage,
        "severity": severity,
        "code": code,
        "message": message,
    }
