"""Hostile OUT folders: unusable output paths, and a previous run's state tampered with.

A tampered result store entry must be recomputed (qc ``cache-entry-corrupt``) and never run
code; a hand-edited, emptied or deleted table, a broken manifest or an input changed since the
last run must force a recomputation whose tables equal the untouched run's, byte for byte.
"""

from __future__ import annotations

import hashlib
import json
import os
import pickle
import shutil

import pytest

from .matrix import Case, World, check, params

RUN = lambda w: ["run", str(w.study), "--out", str(w.out), "--jobs", "1", "--quiet", "--no-report"]  # noqa: E731
# As the base run was made (tables only): a verified manifest may be reused.
RERUN = RUN
MARKER = "/tmp/exocompat-hostile-pickle-ran"


def _run_to(path_of):
    return lambda w: ["run", str(w.study), "--out", str(path_of(w)), "--jobs", "1", "--quiet"]


def _previous(w: World) -> None:
    """OUT holds the base run's tables, manifest and store (hard links: only replaced)."""
    shutil.copytree(w.base_out, w.out, copy_function=os.link)


def _then(*steps):
    def setup(w: World) -> None:
        for step in steps:
            step(w)

    return setup


def _entries(w: World) -> list:
    return sorted((w.out / "cache" / "store").rglob("*.json"))


def _trial_entries(w: World) -> list:
    """The per-trial store entries: not the subjects' parts (pipeline.runner.parts), which a
    run over every subject writes but does not read, so damage to them is not met there."""
    return [p for p in _entries(w) if "SubjectPart" not in p.read_text()]


def _entry_with(w: World, text: str):
    """The first per-trial store entry whose JSON contains ``text``."""
    return next(p for p in _trial_entries(w) if text in p.read_text())


def _flip_entry(w: World) -> None:
    path = _trial_entries(w)[0]
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0x01
    w.replace(path, bytes(data))


def _edit_value(w: World) -> None:
    """A value changed in a stored task result (as the 12345 % MVC edit did), hash kept."""
    path = _entry_with(w, "peak_pct_mvc")
    w.replace(path, json.dumps(_bump(json.loads(path.read_text()))))


def _bump(node):
    """The document with its first float set to 12345.0 (hash left as it was)."""
    done = [False]

    def walk(v):
        if isinstance(v, float) and not done[0]:
            done[0] = True
            return 12345.0
        if isinstance(v, list):
            return [walk(x) for x in v]
        if isinstance(v, dict):
            return {k: walk(x) for k, x in v.items()}
        return v

    return walk(node)


def _crafted_class(w: World) -> None:
    """An entry naming a callable outside pipeline, with a matching sha256 beside it."""
    path = _trial_entries(w)[0]
    data = json.dumps({"$dc": "os:system", "fields": {"command": f"touch {MARKER}"}}).encode()
    w.replace(path, data)
    w.replace(path.with_suffix(".sha256"), hashlib.sha256(data).hexdigest() + "\n")


class _Planted:
    def __reduce__(self):
        return (os.system, (f"touch {MARKER}",))


def _pickle(w: World) -> None:
    """A pickle that runs code when loaded, under every name the old cache used."""
    payload = pickle.dumps(_Planted())
    for path in _entries(w):
        w.replace(path.parent.parent / f"{path.stem}.pkl", payload)
        w.replace(path.parent.parent / f"sub-01_task-calib.{path.stem[:24]}.pkl", payload)


def _no_marker(w: World) -> None:
    assert not os.path.exists(MARKER), "code planted in the cache ran"


def _drop_hash(w: World) -> None:
    _trial_entries(w)[0].with_suffix(".sha256").unlink()


def _table(name: str, data: bytes | None):
    def setup(w: World) -> None:
        path = w.out / "tables" / name
        if data is None:
            path.unlink()
        else:
            w.replace(path, data)

    return setup


def _hand_edit(w: World) -> None:
    path = w.out / "tables" / "kinematics.csv"
    lines = path.read_text().splitlines()
    cells = lines[1].split(",")
    cells[5] = "99.5"
    w.replace(path, "\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")


def _manifest(text: str | None):
    def setup(w: World) -> None:
        path = w.out / "manifest.json"
        if text is None:
            path.unlink()
        else:
            w.replace(path, text)

    return setup


def _truth_edit(w: World) -> None:
    path = w.study / "ground_truth" / "kinematics.csv"
    lines = path.read_text().splitlines()
    cells = lines[1].split(",")
    cells[-2] = "77.0"
    w.replace(path, "\n".join([lines[0], ",".join(cells), *lines[2:]]) + "\n")


def _same_tables(*, skip=()):
    def after(w: World) -> None:
        base = w.base_out / "tables"
        for table in sorted(base.glob("*.csv")):
            if table.name not in skip:
                assert (w.out / "tables" / table.name).read_bytes() == table.read_bytes(), (
                    table.name
                )

    return after


def _inode(w: World, root) -> int:
    return os.stat(root / "tables" / "kinematics.csv").st_ino


def _reused(w: World) -> None:
    """Every input and output verified: the tables were not even rewritten."""
    assert _inode(w, w.out) == _inode(w, w.base_out)


def _not_reused(w: World) -> None:
    """The tampered state was not trusted: the tables were rewritten, equal to the base run's."""
    assert _inode(w, w.out) != _inode(w, w.base_out)
    _same_tables()(w)


def _truth_recomputed(w: World) -> None:
    assert _inode(w, w.out) != _inode(w, w.base_out)
    _same_tables(skip=("replication.csv",))(w)


SAME = _same_tables()
SAME_BUT_QC = _same_tables(skip=("qc.csv",))
WARM = True

CASES = [
    Case(
        "out-file",
        "OUT state",
        "OUT is a file",
        RUN,
        2,
        "exists and is not a folder",
        setup=lambda w: w.out.write_text("x"),
    ),
    Case(
        "out-dev-null",
        "OUT state",
        "OUT is /dev/null/x",
        _run_to(lambda w: "/dev/null/x"),
        2,
        "cannot write the output folder",
    ),
    Case(
        "out-proc",
        "OUT state",
        "OUT is /proc/x",
        _run_to(lambda w: "/proc/x"),
        2,
        "cannot write the output folder",
    ),
    Case(
        "out-sys",
        "OUT state",
        "OUT is /sys/x",
        _run_to(lambda w: "/sys/x"),
        2,
        "cannot write the output folder",
    ),
    Case(
        "out-is-study",
        "OUT state",
        "OUT is the study folder",
        _run_to(lambda w: w.study),
        2,
        "must not be or contain the study folder",
    ),
    Case(
        "out-contains-study",
        "OUT state",
        "OUT contains the study folder",
        _run_to(lambda w: w.root),
        2,
        "must not be or contain the study folder",
    ),
    Case(
        "out-in-study",
        "OUT state",
        "OUT is STUDY/results",
        _run_to(lambda w: w.study / "results"),
        2,
        "inside the study folder",
    ),
    Case(
        "out-in-subject",
        "OUT state",
        "OUT is STUDY/sub-02",
        _run_to(lambda w: w.study / "sub-02"),
        2,
        "inside the study folder",
    ),
    Case(
        "out-deep-in-study",
        "OUT state",
        "OUT is STUDY/sub-01/a/b",
        _run_to(lambda w: w.study / "sub-01" / "a" / "b"),
        2,
        "inside the study folder",
    ),
    Case(
        "out-symlink-into-study",
        "OUT state",
        "OUT a symlink to a folder inside the study",
        RUN,
        2,
        "inside the study folder",
        setup=lambda w: (w.study / "x").mkdir() or os.symlink(w.study / "x", w.out),
    ),
    Case(
        "out-cache-is-file",
        "OUT state",
        "OUT/cache is a file",
        RUN,
        2,
        "cache",
        setup=lambda w: w.out.mkdir() or (w.out / "cache").write_text("x"),
    ),
    Case(
        "out-tables-is-file",
        "OUT state",
        "OUT/tables is a file",
        RUN,
        2,
        "tables",
        setup=lambda w: w.out.mkdir() or (w.out / "tables").write_text("x"),
    ),
    Case(
        "cache-flipped-byte",
        "OUT state",
        "a store entry with one flipped byte",
        RUN,
        0,
        qc="cache-entry-corrupt",
        setup=_flip_entry,
        warm=WARM,
        after=SAME_BUT_QC,
    ),
    Case(
        "cache-edited-value",
        "OUT state",
        "a stored value edited to 12345 (hash kept)",
        RUN,
        0,
        qc="cache-entry-corrupt",
        setup=_edit_value,
        warm=WARM,
        after=SAME_BUT_QC,
    ),
    Case(
        "cache-crafted-class",
        "OUT state",
        "an entry naming os:system, hash matching",
        RUN,
        0,
        qc="cache-entry-corrupt",
        setup=_crafted_class,
        warm=WARM,
        after=lambda w: (_no_marker(w), SAME_BUT_QC(w)),
    ),
    Case(
        "cache-planted-pickle",
        "OUT state",
        "pickles that run code, under the old names",
        RUN,
        0,
        setup=_pickle,
        warm=WARM,
        after=lambda w: (_no_marker(w), SAME(w)),
    ),
    Case(
        "cache-hash-missing",
        "OUT state",
        "a store entry without its sha256 file",
        RUN,
        0,
        setup=_drop_hash,
        warm=WARM,
        after=SAME,
    ),
    Case(
        "manifest-garbage",
        "OUT state",
        "manifest.json not JSON",
        RERUN,
        0,
        setup=_then(_previous, _manifest("{")),
        after=_not_reused,
    ),
    Case(
        "manifest-missing",
        "OUT state",
        "a killed run: tables of other inputs, no manifest",
        RERUN,
        0,
        setup=_then(_previous, _hand_edit, _manifest(None)),
        after=_not_reused,
    ),
    Case(
        "manifest-other-inputs",
        "OUT state",
        "manifest of another run (inputs differ)",
        RERUN,
        0,
        setup=_then(
            _previous,
            _manifest(
                '{"format": 1, "inputs": {}, "options": {}, "outputs": {"tables/qc.csv": "0"}}'
            ),
        ),
        after=_not_reused,
    ),
    Case(
        "table-hand-edited",
        "OUT state",
        "a value in kinematics.csv edited by hand",
        RERUN,
        0,
        setup=_then(_previous, _hand_edit),
        after=_not_reused,
    ),
    Case(
        "table-emptied",
        "OUT state",
        "kinematics.csv truncated to 0 bytes",
        RERUN,
        0,
        setup=_then(_previous, _table("kinematics.csv", b"")),
        after=_not_reused,
    ),
    Case(
        "table-header-only",
        "OUT state",
        "qc.csv reduced to its header",
        RERUN,
        0,
        setup=_then(_previous, _table("qc.csv", b"subject\n")),
        after=_not_reused,
    ),
    Case(
        "table-deleted",
        "OUT state",
        "qc.csv deleted",
        RERUN,
        0,
        setup=_then(_previous, _table("qc.csv", None)),
        after=_not_reused,
    ),
    Case(
        "truth-edited",
        "OUT state",
        "ground_truth/kinematics.csv edited after the run",
        RERUN,
        0,
        setup=_then(_previous, _truth_edit),
        after=_truth_recomputed,
    ),
    Case(
        "manifest-verifies",
        "OUT state",
        "nothing changed since the last run",
        RERUN,
        0,
        setup=_previous,
        after=_reused,
    ),
    Case(
        "force-with-corrupt-cache",
        "OUT state",
        "--force with a damaged store entry",
        lambda w: [*RUN(w), "--force"],
        0,
        setup=_flip_entry,
        warm=WARM,
        after=SAME,
    ),
]


@pytest.fixture(autouse=True)
def _no_stale_marker():
    if os.path.exists(MARKER):
        os.unlink(MARKER)
    yield


@pytest.mark.parametrize("case", params(CASES))
def test_out_state(case: Case, world: World) -> None:
    check(case, world)
