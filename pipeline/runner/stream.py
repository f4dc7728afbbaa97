"""Large tables written subject by subject, so the parent never holds a whole cohort's rows.

The per-cycle tables (``trajectories.csv``, ``emg_profiles.csv``) grow with the cohort: about
0.7 MB of CSV per subject. A kind names them in ``StudyKind.streamed_tables`` with each column's
Table Schema type; the runner then appends each subject's rows to the CSV as the subject is
done (``TableStream.add``) and keeps only the text's sha256, its row count and the values of
its label columns (for reading it back compactly, ``TableStream.read``).

The bytes equal those of the whole table built at once (``make_table`` of every row, then
``csv_text``) because:

- each chunk's columns get the declared dtypes (``typed``), not dtypes inferred from the
  chunk's values, so every chunk formats a column alike;
- the table's rows sort by subject first: the kind's ``make_table`` sorts each chunk, and the
  runner adds the chunks in sorted subject order;
- ``DataFrame.to_csv`` formats a value without looking at its neighbours.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np
import pandas as pd
from pandas.api.types import CategoricalDtype

from pipeline.core.atomic import atomic_path, csv_text

#: Label columns whose empty cells are empty strings, not missing values, when read back.
LABEL_COLUMNS = ("subject", "task", "condition", "axis", "muscle")
#: Rows parsed at a time when a streamed table is read back.
READ_ROWS = 20_000
#: Table Schema type -> pandas dtype of a streamed column.
DTYPES = {"number": "float64", "integer": "int64", "string": object, "boolean": bool}


def typed(frame: pd.DataFrame, types: Mapping[str, str], table: str) -> pd.DataFrame:
    """``frame`` with each column of ``types`` (column -> Table Schema type) as its dtype; a
    column the rows lack is missing (NaN). ValueError naming ``table`` and the column when a
    value does not fit its type (a missing integer or boolean included)."""
    extra = sorted(set(frame.columns) - set(types))
    if extra:
        raise ValueError(f"{table}: unexpected columns {extra}")
    out = {}
    for col, kind in types.items():
        values = frame[col] if col in frame.columns else pd.Series(np.nan, index=frame.index)
        dtype = DTYPES[kind]
        if dtype is not object and values.isna().any():
            if kind != "number":
                raise ValueError(f"{table}: column {col!r} ({kind}) has missing values")
        try:
            out[col] = values.astype(dtype)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{table}: column {col!r} is not {kind}: {exc}") from None
    return pd.DataFrame(out, index=frame.index)


class TableStream:
    """One table written chunk by chunk to ``path`` (renamed into place by ``close``).

    ``make_table(name, frame)`` is the kind's: it orders the columns and sorts the rows;
    ``types``: column -> Table Schema type of every column.
    """

    def __init__(
        self, path: Path, make_table: Callable[[str, pd.DataFrame], pd.DataFrame], types: Mapping
    ):
        self.path = Path(path)
        self.name = self.path.name
        self._make_table = make_table
        self._types = dict(types)
        self._sha256 = hashlib.sha256()
        self._atomic = atomic_path(self.path)
        self._file = open(self._atomic.__enter__(), "w", encoding="utf-8", newline="")  # noqa: SIM115
        self._header = True
        self.rows = 0
        #: string column -> the values written (the categories when the table is read back)
        self.labels: dict[str, set] = {
            c: set() for c, kind in self._types.items() if kind == "string"
        }

    def add(self, rows: list[dict]) -> None:
        """Append one subject's rows (their subject sorts after every earlier chunk's); the
        header comes with the first rows, or from ``close``."""
        if not rows:
            return
        table = self._make_table(self.name, typed(pd.DataFrame(rows), self._types, self.name))
        text = csv_text(table)
        self._write(text if self._header else text[text.index("\n") + 1 :])
        self._header = False
        self.rows += len(table)
        for col, seen in self.labels.items():
            seen.update(table[col].dropna().unique())

    def close(self) -> str:
        """Finish the file (header only when no rows came) and rename it into place; the sha256
        of its text."""
        if self._header:
            empty = self._make_table(self.name, typed(pd.DataFrame(), self._types, self.name))
            self._write(csv_text(empty))
        self._file.flush()
        os.fsync(self._file.fileno())
        self._file.close()
        self._atomic.__exit__(None, None, None)
        return self._sha256.hexdigest()

    def read(self) -> pd.DataFrame:
        """The closed table read back, as ``read_table`` would but with its string columns as
        categoricals of the values written: a quarter of the memory of strings for these long
        tables of few labels. Parsed in chunks into arrays of the table's length, so neither
        the text nor a second copy of the table is ever held (at 64 subjects the table is
        16 MB; parsing it at once kept 80 MB in the heap)."""
        missing = {c: [""] for c in self._types if c not in LABEL_COLUMNS}  # labels: "" stays
        dtypes = {
            c: CategoricalDtype(sorted(v for v in seen if v != "" or c not in missing))
            for c, seen in self.labels.items()
        }
        arrays: dict[str, np.ndarray] = {}
        start = 0
        reader = pd.read_csv(
            self.path, keep_default_na=False, na_values=missing, dtype=dtypes, chunksize=READ_ROWS
        )
        for chunk in reader:
            for col in chunk.columns:
                values = chunk[col].cat.codes if col in dtypes else chunk[col]
                out = arrays.setdefault(col, np.empty(self.rows, values.dtype))
                out[start : start + len(chunk)] = values.to_numpy()
            start += len(chunk)
        if not arrays:  # no rows
            return pd.read_csv(self.path, dtype=dtypes)
        return pd.DataFrame(
            {
                col: pd.Categorical.from_codes(values, dtype=dtypes[col])
                if col in dtypes
                else values
                for col, values in arrays.items()
            }
        )

    def abort(self) -> None:
        """Drop the partial file (the run failed)."""
        self._file.close()
        self._atomic.__exit__(ValueError, ValueError("aborted"), None)

    def _write(self, text: str) -> None:
        self._file.write(text)
        self._sha256.update(text.encode("utf-8"))


def read_table(path: Path) -> pd.DataFrame:
    """A table written by the runner, read back: floats parse to the same doubles (they were
    written by ``repr``), and empty label cells are ``""`` as in the table built in memory."""
    table = pd.read_csv(path, keep_default_na=False, na_values=[""])
    return table.fillna({c: "" for c in LABEL_COLUMNS if c in table.columns})
