"""Tables written subject by subject (pipeline.runner.stream) equal the whole table built at once."""

from __future__ import annotations

import hashlib

import numpy as np
import pandas as pd
import pytest

from pipeline.core.atomic import csv_text
from pipeline.kinds.shoulder.tables import TABLES, make_table
from pipeline.runner.parts import SubjectPart, in_subject_order
from pipeline.runner.stream import TableStream, read_table, typed

NAME = "trajectories.csv"
TYPES = {c: f.type for c, f in TABLES[NAME].fields.items()}


def _rows(subject: str, g: np.random.Generator, *, sd: bool = True) -> list[dict]:
    """One subject's trajectory rows, in no particular order; ``sd=False``: rows without sd."""
    rows = []
    for condition in ("locked", "baseline"):
        for axis in ("z", "x"):
            for point in (2, 0, 1):
                row = {
                    "subject": subject,
                    "task": "abd-frontal",
                    "condition": condition,
                    "quantity": "delta_gh",
                    "axis": axis,
                    "point": point,
                    "mean": float(g.normal()),
                    "unit": "mm",
                }
                if sd:
                    row["sd"] = float(g.normal())
                rows.append(row)
    rows.append({**rows[0], "quantity": "limb_angle", "axis": None, "unit": "deg", "mean": 3})
    return rows


def _chunks() -> dict[str, list[dict]]:
    """Subjects whose rows differ in what a whole-table build infers from: an int among the
    floats, a NaN, a subject without any sd, one without rows."""
    g = np.random.default_rng(4)
    chunks = {s: _rows(s, g) for s in ("sub-01", "sub-02", "sub-10")}
    chunks["sub-02"][3]["sd"] = float("nan")
    chunks["sub-03"] = _rows("sub-03", g, sd=False)
    chunks["sub-04"] = []
    chunks["sub-05"] = [{**r, "mean": i} for i, r in enumerate(_rows("sub-05", g))]  # all int
    return chunks


def test_streamed_table_equals_the_whole_table_byte_for_byte(tmp_path):
    chunks = _chunks()
    whole = csv_text(make_table(NAME, [r for rows in chunks.values() for r in rows]))
    stream = TableStream(tmp_path / NAME, make_table, TYPES)
    for subject in sorted(chunks):
        stream.add(chunks[subject])
    sha = stream.close()
    text = (tmp_path / NAME).read_text()
    assert text == whole
    assert sha == hashlib.sha256(whole.encode()).hexdigest()
    assert stream.rows == len(whole.splitlines()) - 1
    back = read_table(tmp_path / NAME)
    assert (back["axis"] == "").sum() == 5 and back["sd"].isna().sum() == 14
    assert csv_text(back) == whole
    held = stream.read()  # what the run holds: labels as categoricals, parsed in chunks
    strings = [c for c, kind in TYPES.items() if kind == "string"]
    assert all(isinstance(held[c].dtype, pd.CategoricalDtype) for c in strings)
    plain = held.astype({c: held[c].cat.categories.dtype for c in strings})
    pd.testing.assert_frame_equal(plain, back)
    assert csv_text(held) == whole


def test_stream_read_back_in_several_chunks(tmp_path, monkeypatch):
    """Chunks smaller than the table: the arrays are filled chunk after chunk."""
    monkeypatch.setattr("pipeline.runner.stream.READ_ROWS", 7)
    chunks = _chunks()
    stream = TableStream(tmp_path / NAME, make_table, TYPES)
    for subject in sorted(chunks):
        stream.add(chunks[subject])
    stream.close()
    assert stream.rows > 7 * 3
    held = stream.read()
    assert len(held) == stream.rows
    assert csv_text(held) == (tmp_path / NAME).read_text()


def test_stream_of_no_rows_is_the_header_and_an_aborted_one_leaves_nothing(tmp_path):
    stream = TableStream(tmp_path / NAME, make_table, TYPES)
    stream.add([])
    stream.close()
    assert (tmp_path / NAME).read_text() == csv_text(make_table(NAME, []))
    (tmp_path / "aborted").mkdir()
    aborted = TableStream(tmp_path / "aborted" / NAME, make_table, TYPES)
    aborted.add(_chunks()["sub-01"])
    aborted.abort()
    assert list((tmp_path / "aborted").iterdir()) == []


def test_typed_refuses_values_that_break_the_declared_types():
    frame = pd.DataFrame(_chunks()["sub-01"])
    with pytest.raises(ValueError, match="'point' \\(integer\\) has missing"):
        typed(frame.assign(point=[None] + list(frame["point"][1:])), TYPES, NAME)
    with pytest.raises(ValueError, match="'mean' is not number"):
        typed(frame.assign(mean="a"), TYPES, NAME)
    with pytest.raises(ValueError, match="unexpected columns \\['extra'\\]"):
        typed(frame.assign(extra=1), TYPES, NAME)


def test_parts_come_in_sorted_subject_order_each_held_until_its_turn():
    def part(s):
        return SubjectPart(s)

    seen = []

    def done():
        for s in ("sub-10", "sub-02", "sub-01"):  # study order, not sorted
            seen.append(s)
            yield part(s)

    stored = {"sub-03": part("sub-03")}
    order = []
    for p in in_subject_order(done(), stored, ["sub-10", "sub-02", "sub-01", "sub-03"]):
        order.append((p.subject, len(seen)))
    # sub-01 and sub-02 go out as soon as sub-01 is done; sub-03 (stored) right after them
    assert order == [("sub-01", 3), ("sub-02", 3), ("sub-03", 3), ("sub-10", 3)]
    seen.clear()

    def sorted_done():
        for s in ("sub-01", "sub-02"):
            seen.append(s)
            yield part(s)

    order = [
        (p.subject, len(seen)) for p in in_subject_order(sorted_done(), {}, ["sub-01", "sub-02"])
    ]
    assert order == [("sub-01", 1), ("sub-02", 2)]  # in order: none waits
