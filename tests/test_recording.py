"""Recording format: round trip, wire compatibility, gaps, determinism and bad files."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory
from mcap.reader import make_reader
from mcap.writer import Writer

from pipeline.cli import main
from pipeline.core.errors import RecordingError
from pipeline.recording import sample, wire
from pipeline.recording.proto import exocompat_recording_pb2 as pb
from pipeline.recording.reader import load_recording
from pipeline.recording.schema import KIND_SPECS, POSE_CHANNELS, file_descriptor_set
from pipeline.recording.writer import RecordingWriter


def same_bits(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.fixture(scope="module")
def example(tmp_path_factory):
    path = tmp_path_factory.mktemp("rec") / "sub-01_cond-unlocked_task-abd-frontal.mcap"
    arrays = sample.write(path, sample.streams(duration_s=3.0, seed=1), block_s=0.05)
    return path, arrays


def test_marker_events_round_trip(tmp_path):
    """String markers (kind marker, MarkerEvent): times bit-exact, texts as written, in order."""
    path = tmp_path / "m.mcap"
    t = np.array([0.25, 1.0 / 3.0, 2.0])
    texts = np.array([["start"], ["Zürich ✓"], [""]], dtype=object)
    with RecordingWriter(path, trial=sample.TRIAL, devices=sample.devices()) as w:
        w.add_stream("/markers/session", kind="marker")
        w.write_stream("/markers/session", t, texts)
    st = load_recording(path).stream("/markers/session")
    assert st.kind == "marker" and st.nominal_rate_hz is None and st.channels == ("text",)
    assert same_bits(st.time_s, t) and st.data[:, 0].tolist() == ["start", "Zürich ✓", ""]


def test_round_trip_is_bit_exact_for_every_kind(example):
    path, arrays = example
    rec = load_recording(path)
    assert rec.problems == ()
    assert not rec.recovered and rec.recovered_messages == 0
    assert set(rec.streams) == set(arrays)
    assert {s.kind for s in rec.streams.values()} == set(KIND_SPECS) - {"marker"}  # see below
    for topic, src in arrays.items():
        st = rec.stream(topic)
        assert st.kind == src["kind"]
        assert same_bits(st.time_s, src["time_s"]), topic
        data = np.asarray(src["data"])
        data = data.reshape(len(data), -1)
        assert same_bits(st.data, data), topic  # NaN payloads of missing samples included
        valid = src.get("valid", np.ones(len(data), bool))
        assert same_bits(st.valid, valid), topic
        assert st.gaps == ()
    emg = rec.stream("/emg/raw")
    assert emg.data.dtype == np.float32
    assert emg.channels == sample.MUSCLES and emg.units == ("V",) * 5
    assert emg.nominal_rate_hz == 1000.0
    assert rec.stream("/aurora/UA").channels == POSE_CHANNELS
    assert rec.stream("/robot/trigger").nominal_rate_hz is None
    # 3 s of EMG in 50 ms blocks: 60 messages.
    assert emg.n_messages == 60
    assert not emg.data.flags.writeable


def test_metadata_and_missing_topic(example):
    path, _ = example
    rec = load_recording(path)
    assert rec.metadata["trial"] == sample.TRIAL  # as written: subject "01"
    assert rec.trial == {**sample.TRIAL, "subject": "sub-01"}  # the file-name form
    assert rec.devices == json.loads(json.dumps(sample.devices()))
    assert set(rec.metadata) == {"trial", "devices"}
    with pytest.raises(RecordingError) as err:
        rec.stream("/aurora/XX")
    assert str(path) in str(err.value) and "/aurora/XX" in str(err.value)


def test_plain_mcap_reader_sees_every_channel_with_an_embedded_schema(example):
    path, arrays = example
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert {c.topic for c in summary.channels.values()} == set(arrays)
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert schema.encoding == "protobuf" and channel.message_encoding == "protobuf"
            assert schema.name == KIND_SPECS[channel.metadata["kind"]].message
        # Decode with a class built only from the embedded FileDescriptorSet, as a tool would.
        fds = descriptor_pb2.FileDescriptorSet.FromString(summary.schemas[1].data)
        pool = descriptor_pool.DescriptorPool()
        for fd in fds.file:
            pool.Add(fd)
        counts: dict[str, int] = {}
        first: dict[str, object] = {}
        for schema, channel, message in reader.iter_messages():
            cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
            msg = cls.FromString(message.data)
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            first.setdefault(channel.topic, msg)
            assert message.sequence == msg.sequence
        assert summary.statistics.message_count == sum(counts.values())
    emg0 = first["/emg/raw"]
    assert list(emg0.channel_names) == list(sample.MUSCLES)
    expected = arrays["/emg/raw"]["data"][:50].reshape(-1)
    assert same_bits(np.asarray(emg0.samples, dtype=np.float32), expected)
    assert emg0.t0_s == arrays["/emg/raw"]["time_s"][0]
    assert counts["/robot/trigger"] == 3


def test_hand_encoding_matches_protobuf_serialization(tmp_path):
    """The writer's bytes are exactly what the compiled classes serialize."""
    path = tmp_path / "enc.mcap"
    t = np.array([0.25, 0.5, 0.875])
    joints = np.arange(27, dtype=np.float64).reshape(3, 9) / 7
    with RecordingWriter(path, trial=sample.TRIAL, devices={}) as w:
        w.add_stream("/robot/joints", kind="joints", nominal_rate_hz=100)
        w.add_stream(
            "/emg/raw", kind="emg", channels=("TD", "MD"), units=("V", "V"), nominal_rate_hz=1000
        )
        w.write_block(
            "/robot/joints",
            time_s=t,
            data=joints,
            log_time_ns=5,
            valid=np.array([True, False, True]),
            sequence=7,
        )
        w.write_block("/emg/raw", time_s=t, data=np.ones((3, 2), np.float32), log_time_ns=6)
    with open(path, "rb") as f:
        msgs = [m for _, _, m in make_reader(f).iter_messages()]
    expected_joints = pb.JointsBlock(
        sequence=7,
        t0_s=0.25,
        period_s=0.01,
        time_s=t,
        missing=[False, True, False],
        **{name: joints[:, j] for j, name in enumerate(KIND_SPECS["joints"].channels)},
    )
    assert msgs[0].data == expected_joints.SerializeToString()
    expected_emg = pb.EmgBlock(
        sequence=0,
        t0_s=0.25,
        period_s=0.001,
        time_s=t,
        channel_names=["TD", "MD"],
        samples=[1.0] * 6,
    )
    assert msgs[1].data == expected_emg.SerializeToString()
    assert (msgs[0].sequence, msgs[0].log_time) == (7, 5)


def test_regular_blocks_store_no_per_sample_time(tmp_path):
    # 1024 Hz from a dyadic start: t0 + i / 1024 is exact, so blocks need no time_s field.
    t = 0.5 + np.arange(300) / 1024.0
    data = np.arange(300, dtype=np.float32)[:, None]
    path = tmp_path / "regular.mcap"
    with RecordingWriter(path, trial=sample.TRIAL, devices={}, block_s=0.05) as w:
        w.add_stream("/emg/raw", kind="emg", channels=("TD",), units=("V",), nominal_rate_hz=1024)
        w.write_stream("/emg/raw", t, data)
    with open(path, "rb") as f:
        msgs = [pb.EmgBlock.FromString(m.data) for _, _, m in make_reader(f).iter_messages()]
    assert len(msgs) == 6 and all(len(m.time_s) == 0 for m in msgs)  # 51 samples per block
    assert msgs[1].t0_s == t[51] and msgs[1].period_s == 1 / 1024
    st = load_recording(path).stream("/emg/raw")
    assert same_bits(st.time_s, t) and same_bits(st.data, data)


def test_gaps_from_dropped_blocks(tmp_path):
    arrays = sample.streams(duration_s=2.0, seed=2, sensors=("UA",))
    arrays["/emg/raw"]["drop_blocks"] = [3, 4, 10]  # 50 ms blocks of 50 samples
    arrays["/robot/trigger"]["drop_blocks"] = [1]
    path = tmp_path / "gaps.mcap"
    sample.write(path, arrays, block_s=0.05)
    rec = load_recording(path)
    emg = rec.stream("/emg/raw")
    t = arrays["/emg/raw"]["time_s"]
    assert [(g.after_sequence, g.missing_blocks) for g in emg.gaps] == [(2, 2), (9, 1)]
    assert emg.gaps[0].t_start_s == t[149] and emg.gaps[0].t_end_s == t[250]
    assert emg.gaps[1].t_start_s == t[499] and emg.gaps[1].t_end_s == t[550]
    assert emg.n_samples == 2000 - 150
    kept = np.ones(2000, bool)
    kept[150:250] = kept[500:550] = False
    assert same_bits(emg.data, arrays["/emg/raw"]["data"][kept])
    trig = rec.stream("/robot/trigger")
    assert [(g.after_sequence, g.missing_blocks) for g in trig.gaps] == [(0, 1)]
    assert any("/emg/raw" in p and "gap" in p for p in rec.problems)
    assert rec.stream("/aurora/UA").gaps == ()
    assert main(["inspect", str(path)]) == 1


def test_explicit_sequence_numbers_and_time_going_backwards(tmp_path):
    path = tmp_path / "seq.mcap"
    with RecordingWriter(path, trial=sample.TRIAL, devices={}) as w:
        w.add_stream("/aurora/UA", kind="pose", nominal_rate_hz=40)
        block = np.zeros((2, 8))
        w.write_block("/aurora/UA", time_s=[1.0, 1.025], data=block, log_time_ns=1)
        w.write_block("/aurora/UA", time_s=[1.05, 1.075], data=block, log_time_ns=2, sequence=5)
        w.write_block("/aurora/UA", time_s=[1.06, 1.1], data=block, log_time_ns=3)
        with pytest.raises(ValueError, match="sequence"):
            w.write_block("/aurora/UA", time_s=[2.0], data=block[:1], log_time_ns=4, sequence=2)
    rec = load_recording(path)
    st = rec.stream("/aurora/UA")
    assert st.gaps[0].after_sequence == 0 and st.gaps[0].missing_blocks == 4
    assert (st.gaps[0].t_start_s, st.gaps[0].t_end_s) == (1.025, 1.05)
    assert any("not increasing" in p and "sample 3" in p for p in rec.problems)


def test_same_input_gives_same_bytes(tmp_path):
    arrays = sample.streams(duration_s=1.0, seed=3)
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    sample.write(a, arrays, chunk_size=20_000)
    sample.write(b, arrays, chunk_size=20_000)
    assert a.read_bytes() == b.read_bytes()
    sample.write(b, sample.streams(duration_s=1.0, seed=4), chunk_size=20_000)
    assert a.read_bytes() != b.read_bytes()


def test_unpacked_encoding_from_another_writer_is_decoded(tmp_path):
    """A producer may encode repeated scalars unpacked (legal protobuf): same result."""
    path = tmp_path / "other.mcap"
    t = [2.0, 2.025]
    cols = np.arange(16, dtype=np.float64).reshape(2, 8)
    payload = wire.fixed64_field(1, 0)  # sequence 0 (omitted)
    payload += b"".join(wire.tag(4, wire.WT_I64) + struct.pack("<d", x) for x in t)
    for j in range(8):
        payload += b"".join(wire.tag(8 + j, wire.WT_I64) + struct.pack("<d", x) for x in cols[:, j])
    assert list(pb.PoseBlock.FromString(payload).qw) == list(cols[:, 3])
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("trial", sample.TRIAL)
        w.add_metadata("devices", {})
        sid = w.register_schema(
            "exocompat.recording.v1.PoseBlock", "protobuf", file_descriptor_set()
        )
        cid = w.register_channel("/aurora/UA", "protobuf", sid, {"kind": "pose"})
        w.add_message(cid, log_time=1, data=payload, publish_time=1)
        w.finish()
    st = load_recording(path).stream("/aurora/UA")
    assert same_bits(st.time_s, np.array(t)) and same_bits(st.data, cols)
    assert st.channels == POSE_CHANNELS and st.valid.all()


@pytest.mark.parametrize(
    "content, reason",
    [
        (b"", "empty file"),
        (bytes(np.random.default_rng(0).integers(0, 256, 5000, dtype=np.uint8)), "not an MCAP"),
        (b"subject,task\n01,abd-frontal\n", "not an MCAP"),
        (b"\x89MCAP0\r\n\x01\x20", "cut short"),
    ],
)
def test_unusable_files_raise_recording_error(tmp_path, capsys, content, reason):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(RecordingError, match=reason) as err:
        load_recording(path)
    assert err.value.path == str(path)
    assert main(["inspect", str(path)]) == 1
    captured = capsys.readouterr()
    assert reason in captured.err and "Traceback" not in captured.err


def test_truncated_file_is_recovered_or_refused(tmp_path):
    src = tmp_path / "full.mcap"
    arrays = sample.write(src, sample.streams(duration_s=4.0, seed=5), chunk_size=30_000)
    raw = src.read_bytes()
    # Cut inside the first chunk: nothing usable after the metadata.
    head = tmp_path / "head.mcap"
    head.write_bytes(raw[:400])
    with pytest.raises(RecordingError, match="before its first complete chunk"):
        load_recording(head)
    # Cut in the middle: a prefix of every stream survives, bit-exact.
    half = tmp_path / "half.mcap"
    half.write_bytes(raw[: len(raw) // 2])
    rec = load_recording(half)
    assert rec.recovered and rec.recovered_messages > 0
    assert "not finished" in rec.problems[0]
    emg = rec.stream("/emg/raw")
    n = emg.n_samples
    assert 0 < n < 4000
    assert same_bits(emg.data, arrays["/emg/raw"]["data"][:n])
    assert same_bits(emg.time_s, arrays["/emg/raw"]["time_s"][:n])


def test_file_without_required_metadata_is_refused(tmp_path):
    path = tmp_path / "nometa.mcap"
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.add_metadata("trial", {"subject": "01"})
        w.finish()
    with pytest.raises(RecordingError, match="lacks condition, task, run"):
        load_recording(path)
    with open(path, "wb") as f:
        w = Writer(f)
        w.start()
        w.finish()
    with pytest.raises(RecordingError, match="missing the 'trial' metadata"):
        load_recording(path)


def test_writer_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="lacks condition, task, run, protocol, protocol_version"):
        RecordingWriter(tmp_path / "x.mcap", trial={"subject": "01"}, devices={})
    path = tmp_path / "y.mcap"
    with RecordingWriter(path, trial=sample.TRIAL, devices={}) as w:
        with pytest.raises(ValueError, match="fixed channels"):
            w.add_stream("/robot/joints", kind="joints", channels=("a",), nominal_rate_hz=100)
        w.add_stream(
            "/emg/digital", kind="digital", channels=("d",), units=("1",), nominal_rate_hz=1000
        )
        with pytest.raises(ValueError, match="0 or 1"):
            w.write_block("/emg/digital", time_s=[0.0], data=[[2.0]], log_time_ns=0)
        with pytest.raises(ValueError, match="shape"):
            w.write_block("/emg/digital", time_s=[0.0, 1.0], data=[[1.0]], log_time_ns=0)
        with pytest.raises(ValueError, match=">= 0"):
            w.write_stream("/emg/digital", np.array([-1.0]), np.array([[1.0]]))
    with pytest.raises(FileExistsError):  # raw recordings are never overwritten by default
        RecordingWriter(path, trial=sample.TRIAL, devices={})


def test_exception_inside_writer_leaves_an_unfinished_file(tmp_path):
    path = tmp_path / "aborted.mcap"
    arrays = sample.streams(duration_s=1.0, seed=6)
    emg = arrays["/emg/raw"]
    with (
        pytest.raises(RuntimeError),
        RecordingWriter(path, trial=sample.TRIAL, devices={}, block_s=0.05) as w,
    ):
        w.add_stream(
            "/emg/raw", kind="emg", channels=sample.MUSCLES, units=("V",) * 5, nominal_rate_hz=1000
        )
        w.write_stream("/emg/raw", emg["time_s"], emg["data"])
        raise RuntimeError("acquisition failed")
    rec = load_recording(path)
    assert rec.recovered and rec.recovered_messages == 20
    assert same_bits(rec.stream("/emg/raw").data, emg["data"])


def test_corrupt_chunk_in_the_middle_is_skipped_and_reported(tmp_path):
    path = tmp_path / "flip.mcap"
    arrays = sample.streams(duration_s=4.0, seed=8, sensors=("UA",))
    sample.write(path, arrays, chunk_size=30_000, block_s=0.05)
    with open(path, "rb") as f:
        chunks = make_reader(f).get_summary().chunk_indexes
    assert len(chunks) >= 3
    raw = bytearray(path.read_bytes())
    victim = chunks[1]
    raw[victim.chunk_start_offset + victim.chunk_length - 10] ^= 0xFF  # inside its zstd data
    path.write_bytes(bytes(raw))
    rec = load_recording(path)
    assert not rec.recovered
    assert any("skipped a corrupt record" in p for p in rec.problems)
    emg = rec.stream("/emg/raw")
    assert emg.gaps and 0 < emg.n_samples < 4000  # the lost chunk shows as a sequence gap
    t = arrays["/emg/raw"]["time_s"]
    keep = np.isin(t, emg.time_s)
    assert same_bits(emg.data, arrays["/emg/raw"]["data"][keep])


def test_file_without_message_indexes_reads_the_same(example, tmp_path):
    """Another tool may write chunks without message indexes: the reader walks them instead."""
    from mcap.writer import IndexType

    path, _ = example
    copy = tmp_path / "noindex.mcap"
    with open(path, "rb") as f, open(copy, "wb") as g:
        reader = make_reader(f)
        w = Writer(g, chunk_size=50_000, index_types=IndexType.NONE)
        w.start()
        for m in reader.iter_metadata():
            w.add_metadata(m.name, m.metadata)
        summary = reader.get_summary()
        for s in summary.schemas.values():
            w.register_schema(s.name, s.encoding, s.data)
        for c in summary.channels.values():
            w.register_channel(c.topic, c.message_encoding, c.schema_id, c.metadata)
        for _, c, m in reader.iter_messages(log_time_order=False):
            w.add_message(c.id, m.log_time, m.data, m.publish_time, m.sequence)
        w.finish()
    a, b = load_recording(path), load_recording(copy)
    assert b.problems == () and set(a.streams) == set(b.streams)
    for topic, sa in a.streams.items():
        sb = b.streams[topic]
        assert same_bits(sa.time_s, sb.time_s) and same_bits(sa.data, sb.data), topic
        assert same_bits(sa.valid, sb.valid) and sa.n_messages == sb.n_messages
