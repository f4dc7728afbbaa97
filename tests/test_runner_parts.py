"""Per-subject parts in the store: found again under the same inputs only."""

import pytest

from pipeline.runner.cache import Cache
from pipeline.runner.parts import SubjectPart, find_parts, part_of, save_part
from pipeline.runner.plan import TaskResult

SITE_A = {"sub-01_task-calib.mcap": "a" * 64, "sub-01_task-cor.mcap": "b" * 64}
SITE_B = {"sub-01_task-calib.mcap": "c" * 64, "sub-01_task-cor.mcap": "b" * 64}


def test_a_part_is_the_subjects_rows_in_plan_order():
    results = {
        "sub-01/a": TaskResult(rows={"qc.csv": [{"n": 1}], "kinematics.csv": [{"n": 2}]}),
        "sub-01/b": TaskResult(rows={"qc.csv": [{"n": 3}]}, payload=4.5, tracebacks=["tb"]),
    }
    part = part_of("sub-01", results)
    assert part.rows == {"qc.csv": [{"n": 1}, {"n": 3}], "kinematics.csv": [{"n": 2}]}
    assert part.tracebacks == ["tb"]


def test_parts_are_found_only_under_unchanged_inputs(tmp_path):
    """Two sites' ``sub-01`` (other bytes) in one store never answer for each other."""
    cache = Cache(tmp_path, protocol_sha256="p")
    part_a = SubjectPart("sub-01", {"kinematics.csv": [{"value": 1.5}]}, [])
    save_part(cache, part_a, SITE_A)
    assert find_parts(cache, {"sub-01": SITE_A}, ["sub-01"]) == {"sub-01": part_a}
    assert find_parts(cache, {"sub-01": SITE_B}, ["sub-01"]) == {}
    assert find_parts(Cache(tmp_path, protocol_sha256="q"), {"sub-01": SITE_A}, ["sub-01"]) == {}
    save_part(cache, SubjectPart("sub-01", {"kinematics.csv": [{"value": 2.5}]}, []), SITE_B)
    assert find_parts(cache, {"sub-01": SITE_A}, ["sub-01"]) == {"sub-01": part_a}


def test_a_damaged_part_counts_as_absent_and_is_reported(tmp_path):
    cache = Cache(tmp_path, protocol_sha256="p")
    save_part(cache, SubjectPart("sub-01", {}, []), SITE_A)
    (entry,) = (tmp_path / "store").rglob("*.json")
    entry.write_bytes(b"{}")
    assert find_parts(cache, {"sub-01": SITE_A}, ["sub-01"]) == {}
    assert len(cache.corrupt) == 1 and str(entry) in cache.corrupt[0]


def test_stored_parts_are_read_at_their_turn_and_not_kept(tmp_path, monkeypatch):
    """Selecting the stored parts only checks their hashes; composing reads each one when its
    turn comes, so the run holds one stored part at a time (docs/scale.md)."""
    from pipeline.runner import codec
    from pipeline.runner.parts import in_subject_order, select

    cache = Cache(tmp_path, protocol_sha256="p")
    subjects = ["sub-01", "sub-02", "sub-03"]
    trials = {s: {f"{s}_task-calib.mcap": s[-1] * 64} for s in subjects}
    parts = {s: SubjectPart(s, {"kinematics.csv": [{"subject": s}]}, []) for s in subjects[1:]}
    for s, part in parts.items():
        save_part(cache, part, trials[s])
    decoded = []
    loads = codec.loads
    monkeypatch.setattr(codec, "loads", lambda data: decoded.append(1) or loads(data))

    sel = select(cache, subjects, ["sub-01"], trials)
    assert (sel.selected, sorted(sel.stored), sel.absent) == (["sub-01"], subjects[1:], [])
    assert decoded == []  # found by hash, not read

    composed = []
    for part in in_subject_order(iter([SubjectPart("sub-01")]), sel.stored, sel.present):
        composed.append((part.subject, len(decoded)))
    assert composed == [("sub-01", 0), ("sub-02", 1), ("sub-03", 2)]
    assert [sel.stored[s] for s in subjects[1:]] == list(parts.values())
    assert len(decoded) == 4  # read again: not kept


def test_a_stored_part_gone_after_the_run_began_is_a_clear_error(tmp_path):
    from pipeline.core.errors import StudyError
    from pipeline.runner.parts import select

    cache = Cache(tmp_path, protocol_sha256="p")
    trials = {"sub-01": SITE_A, "sub-02": SITE_B}
    save_part(cache, SubjectPart("sub-02"), SITE_B)
    sel = select(cache, ["sub-01", "sub-02"], ["sub-01"], trials)
    for f in (tmp_path / "store").rglob("*.json"):
        f.unlink()
    with pytest.raises(StudyError, match="sub-02: its stored part changed"):
        sel.stored["sub-02"]
