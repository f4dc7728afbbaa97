"""docs/reliability.md shows the matrix exactly as the tests define it."""

from __future__ import annotations

from pathlib import Path

from .doc_table import BEGIN, END, all_cases, markdown

DOC = Path(__file__).resolve().parents[2] / "docs" / "reliability.md"


def test_the_page_lists_the_matrix_as_it_is() -> None:
    text = DOC.read_text(encoding="utf-8")
    table = text[text.index(BEGIN) : text.index(END) + len(END)]
    assert table == markdown(), (
        "docs/reliability.md is out of date: regenerate its matrix with "
        "`.venv/bin/python -m tests.hostile.doc_table`"
    )


def test_the_matrix_has_at_least_150_cases_with_unique_ids() -> None:
    ids = [c.id for c in all_cases()]
    assert len(ids) >= 150 and len(set(ids)) == len(ids)
