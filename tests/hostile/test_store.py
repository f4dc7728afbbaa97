"""The result store and the run manifest against hostile content (unit level).

The codec is checked against the real entries of the base run (every payload kind the stages
return) and hand-made values; the store against damage, foreign classes, concurrent writers and
two studies sharing one folder; the manifest against each input it must record.
"""

from __future__ import annotations

import hashlib
import multiprocessing
import threading
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pipeline.config.study import load_study
from pipeline.kinds import load_protocol
from pipeline.runner import codec, manifest
from pipeline.runner.cache import Cache, CorruptEntry, Store, file_sha256
from pipeline.runner.study import _manifest_key


@pytest.mark.slow
def test_every_stored_result_of_a_run_round_trips_bit_exactly(base) -> None:
    """Decoding then encoding each of the base run's entries gives back the same bytes."""
    _, out = base
    entries = sorted((out / "cache" / "store").rglob("*.json"))
    assert len(entries) >= 17  # 16 trials and the statistics
    kinds = set()
    for path in entries:
        value = codec.loads(path.read_bytes())
        kinds.add(type(getattr(value, "payload", value)).__name__)
        assert codec.dumps(value).encode() == path.read_bytes(), path
    assert {"TrackerCalibration", "SphereFit", "MvcResult", "TaskSummary", "tuple"} <= kinds


def test_values_round_trip_with_their_types() -> None:
    frame = pd.DataFrame(
        {
            "task": ["a", "b", ""],
            "n": np.array([1, 2, 3], dtype=np.int64),
            "p": [0.1, np.nan, np.inf],
            "ok": [True, False, True],
            "mixed": ["x", np.nan, None],
        }
    )
    value = {
        ("sub-01", "locked"): (np.float64(1.5), np.int32(-2), np.arange(6.0).reshape(2, 3)),
        "f32": np.array([1.25, np.nan], dtype=np.float32),
        "frame": frame,
        "nested": [None, True, 3, 2.5e-300, "é"],
    }
    back = codec.loads(codec.dumps(value))
    assert back.keys() == value.keys()
    k = ("sub-01", "locked")
    assert type(back[k][0]) is np.float64 and back[k][0] == 1.5
    assert type(back[k][1]) is np.int32 and back[k][1] == -2
    assert np.array_equal(back[k][2], value[k][2])
    assert back["f32"].dtype == np.float32 and back["f32"].tobytes() == value["f32"].tobytes()
    pd.testing.assert_frame_equal(back["frame"], frame)
    assert back["nested"] == value["nested"]


def _same(a, b) -> bool:
    """Equal values of equal types, recursively (NaN equal to NaN)."""
    if type(a) is not type(b):
        return False
    if isinstance(a, dict):
        return list(a) == list(b) and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and a != a:
        return b != b
    return bool(a == b)


def test_table_rows_are_written_once_per_key_and_round_trip_with_their_types() -> None:
    rows = [
        {"subject": "sub-01", "n": 3, "value": 0.1, "ok": True, "note": None},
        {"subject": "sub-02", "n": -1, "value": np.float64(2.5), "ok": False, "note": "x"},
        {"subject": "é", "n": 0, "value": float("nan"), "ok": True, "note": [1, (2, 3)]},
    ]
    text = codec.dumps({"kinematics.csv": rows})
    assert text.count('"value"') == 1  # the keys once, not once per row
    assert _same(codec.loads(text), {"kinematics.csv": rows})
    # not rows of one table: other keys, another order, a non-str key, a non-dict item
    for other in (
        [rows[0], {"subject": "sub-03"}],
        [rows[0], dict(reversed(rows[0].items()))],
        [{1: "a"}, {1: "b"}],
        [rows[0], "text"],
    ):
        assert '"$rows"' not in codec.dumps(other)
        assert _same(codec.loads(codec.dumps(other)), other)


@pytest.mark.parametrize(
    "doc",
    [
        '{"$dc": "os:system", "fields": {"command": "true"}}',
        '{"$dc": "subprocess:Popen", "fields": {}}',
        '{"$dc": "pipeline.runner.cache:file_sha256", "fields": {}}',
        '{"$dc": "pipeline.stages.ghfit:SphereFit", "fields": {"center_m": 1}}',
        '{"$nd": "|O", "shape": [1], "b64": "AA=="}',
        '{"$what": 1}',
        "not json",
    ],
)
def test_decoding_refuses_anything_it_did_not_write(doc: str) -> None:
    with pytest.raises(codec.DecodeError):
        codec.loads(doc)


def test_store_verifies_each_entry_and_never_evicts_another_key(tmp_path) -> None:
    store = Store(tmp_path)
    store.put("a" * 64, {"v": 1.0})
    store.put("b" * 64, {"v": 2.0})
    assert store.get("a" * 64) == {"v": 1.0} and store.get("b" * 64) == {"v": 2.0}
    with pytest.raises(KeyError):
        store.get("c" * 64)
    entry = tmp_path / "aa" / f"{'a' * 64}.json"
    entry.write_bytes(entry.read_bytes().replace(b"1.0", b"9.0"))
    with pytest.raises(CorruptEntry, match="does not match its recorded sha256"):
        store.get("a" * 64)
    assert store.get("b" * 64) == {"v": 2.0}


def test_two_studies_sharing_a_cache_folder_keep_both_results(tmp_path) -> None:
    """Same trial file name, different studies (inputs): both entries stay, both are hits."""
    computed = []

    def fn(tag):
        return lambda: computed.append(tag) or {"study": tag}

    for _ in range(2):
        for tag, digest in (("A", "1" * 64), ("B", "2" * 64)):
            cache = Cache(tmp_path, protocol_sha256="p")
            assert cache.get_or_compute("task", [digest], fn(tag)) == {"study": tag}
    assert computed == ["A", "B"]


def test_a_corrupt_entry_is_recomputed_and_reported(tmp_path) -> None:
    cache = Cache(tmp_path, protocol_sha256="p")
    cache.get_or_compute("task", ["x"], lambda: [1.0])
    (entry,) = (tmp_path / "store").rglob("*.json")
    entry.write_bytes(b"[2.0]")
    cache = Cache(tmp_path, protocol_sha256="p")
    assert cache.get_or_compute("task", ["x"], lambda: [1.0]) == [1.0]
    assert cache.misses == 1 and len(cache.corrupt) == 1 and str(entry) in cache.corrupt[0]
    assert Cache(tmp_path, "p").get_or_compute("task", ["x"], lambda: [3.0]) == [1.0]


@pytest.mark.slow
def test_concurrent_writers_of_one_key_leave_a_verifying_entry(tmp_path) -> None:
    store, key = Store(tmp_path), "d" * 64
    value = {"rows": list(np.linspace(0, 1, 2000))}
    seen = []

    def write():
        for _ in range(20):
            store.put(key, value)

    def read():
        for _ in range(200):
            try:
                seen.append(store.get(key) == value)
            except (KeyError, CorruptEntry):
                seen.append(None)  # absent, or caught between entry and hash: recomputed

    threads = [threading.Thread(target=f) for f in (write, write, read)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert False not in seen  # a reader never got a wrong value
    assert store.get(key) == value
    assert not list(tmp_path.rglob("*.tmp"))


VALUE = {"rows": np.linspace(0, 1, 200_000)}  # 1.6 MB: long enough writes to overlap


def _put_many(root: str, key: str, start, times: int) -> None:
    """A writer process: wait for ``start``, then store the same value ``times`` times."""
    store = Store(Path(root))
    start.wait()
    for _ in range(times):
        store.put(key, VALUE)


@pytest.mark.slow
def test_two_processes_writing_one_key_leave_one_verifying_entry(tmp_path) -> None:
    """Two writer processes (as on two machines sharing OUT/cache) race on one key."""
    ctx = multiprocessing.get_context("spawn")
    key, start = "e" * 64, ctx.Event()
    writers = [ctx.Process(target=_put_many, args=(str(tmp_path), key, start, 20)) for _ in "ab"]
    for w in writers:
        w.start()
    start.set()
    seen = set()
    while any(w.is_alive() for w in writers):
        try:  # same key, same bytes: a reader may find no entry yet, never a damaged one
            seen.add(np.array_equal(Store(tmp_path).get(key)["rows"], VALUE["rows"]))
        except KeyError:
            pass
    for w in writers:
        w.join(60)
    assert [w.exitcode for w in writers] == [0, 0]
    assert seen == {True}
    assert sorted(p.name for p in tmp_path.rglob("*") if p.is_file()) == [
        f"{key}.json",
        f"{key}.sha256",
    ]
    assert np.array_equal(Store(tmp_path).get(key)["rows"], VALUE["rows"])


def test_the_manifest_records_every_input_of_a_run(base) -> None:
    study_root, out = base
    study = load_study(study_root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    files = {str(p): "h" for p in sorted(study_root.glob("sub-01/*.mcap"))}
    inputs, options = _manifest_key(study, protocol, files, [], False, None)
    assert {"study.toml", "protocol", "reference_results", "robot_model"} <= set(inputs)
    assert "ground_truth/kinematics.csv" in inputs
    assert sum(k.startswith("recording/sub-01/") for k in inputs) == 16
    assert (
        inputs["reference_results"]
        == hashlib.sha256(protocol.reference_results_path.read_bytes()).hexdigest()
    )
    real = {str(p): file_sha256(p) for p in sorted(study_root.glob("sub-01/*.mcap"))}
    recorded = manifest.reusable_outputs(
        out, *_manifest_key(study, protocol, real, [], False, None)
    )
    assert recorded is not None and "tables/qc.csv" in recorded
    assert manifest.reusable_outputs(out, {**inputs, "reference_results": "x"}, options) is None
