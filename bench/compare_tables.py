"""Compare two folders of results tables: byte-identical, or equal once parsed.

    .venv/bin/python bench/compare_tables.py OLD_TABLES NEW_TABLES

For each CSV in OLD: ``identical`` (same bytes), ``parsed-equal`` (different text, every cell
parses to the same value: floats exactly: pandas 3 parses round-trip) or ``DIFFERENT`` (with the
first differing column). Exit 1 if any table differs or is missing.
"""

from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd


def _read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def compare(old: Path, new: Path) -> str:
    """``identical``, ``parsed-equal``, ``missing`` or ``DIFFERENT (column ...)``."""
    if not new.is_file():
        return "missing"
    if old.read_bytes() == new.read_bytes():
        return "identical"
    a, b = _read(old), _read(new)
    if list(a.columns) != list(b.columns) or a.shape != b.shape:
        return f"DIFFERENT (shape {a.shape} vs {b.shape})"
    for col in a.columns:
        if not a[col].equals(b[col]):
            return f"DIFFERENT (column {col})"
    return "parsed-equal"


def main() -> int:
    old, new = Path(sys.argv[1]), Path(sys.argv[2])
    bad = 0
    for path in sorted(old.glob("*.csv")):
        verdict = compare(path, new / path.name)
        bad += verdict not in ("identical", "parsed-equal")
        print(f"{path.name}: {verdict}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
