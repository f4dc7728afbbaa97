"""The vectorised block decoder against the compiled protobuf class on a stream whose blocks
take many layouts: blocks of two lengths interleaved, an unknown field between two columns
in some, a re-sent block (its sequence number repeated) and a time field in others."""

from __future__ import annotations

import json

import numpy as np
from mcap.writer import CompressionType, Writer

from pipeline.recording import sample, wire
from pipeline.recording.proto import exocompat_recording_pb2 as pb
from pipeline.recording.reader import load_recording
from pipeline.recording.schema import JOINT_CHANNELS, KIND_SPECS, file_descriptor_set
from pipeline.recording.writer import DEVICE_KEYS


def _block(seq: int, t0: float, data: np.ndarray, odd: bool, times: bool) -> bytes:
    """A JointsBlock as another writer might lay it out (fields in number order, except an
    unknown field 60 after column 3 when ``odd``)."""
    parts = [wire.fixed64_field(1, seq), wire.double_field(2, t0), wire.double_field(3, 0.01)]
    if times:
        parts.append(wire.bytes_field(4, wire.packed_f64(t0 + 0.0101 * np.arange(len(data)))))
    for j in range(data.shape[1]):
        parts.append(wire.bytes_field(8 + j, wire.packed_f64(data[:, j])))
        if odd and j == 3:
            parts.append(wire.bytes_field(60, b"other writer"))
    return b"".join(parts)


def test_many_layouts_decode_as_the_protobuf_class_does(tmp_path):
    rng = np.random.default_rng(3)
    payloads = []
    for b in range(40):
        k = 6 if b % 5 == 4 else 10
        payloads.append(
            _block(b, 0.1 * b, rng.normal(size=(k, len(JOINT_CHANNELS))), b % 3 == 0, b % 4 == 1)
        )
    sent = payloads[:25] + [payloads[7]] + payloads[25:]  # block 7 sent again, out of order
    path = tmp_path / "layouts.mcap"
    with open(path, "wb") as f:
        w = Writer(f, compression=CompressionType.ZSTD, chunk_size=4000)
        w.start(profile="", library="test")
        sid = w.register_schema(
            name=KIND_SPECS["joints"].message, encoding="protobuf", data=file_descriptor_set()
        )
        cid = w.register_channel(
            topic="/robot/joints",
            message_encoding="protobuf",
            schema_id=sid,
            metadata={"kind": "joints", "nominal_rate_hz": "100"},
        )
        for i, payload in enumerate(sent):
            w.add_message(channel_id=cid, log_time=i, publish_time=i, data=payload, sequence=i)
        w.add_metadata("trial", sample.TRIAL)
        w.add_metadata("devices", {"robot": json.dumps({k: "x" for k in DEVICE_KEYS})})
        w.finish()

    blocks = [pb.JointsBlock.FromString(p) for p in payloads]  # in sequence order, no repeat
    cols = [[np.asarray(getattr(m, c)) for c in JOINT_CHANNELS] for m in blocks]
    data = np.concatenate([np.stack(c, axis=1) for c in cols])
    time_s = np.concatenate(
        [
            np.asarray(m.time_s)
            if len(m.time_s)
            else m.t0_s + np.arange(len(m.theta1)) * m.period_s
            for m in blocks
        ]
    )
    rec = load_recording(path)
    stream = rec.stream("/robot/joints")
    assert stream.data.tobytes() == data.tobytes() and stream.data.shape == data.shape
    assert stream.time_s.tobytes() == time_s.tobytes()
    assert stream.valid.all() and stream.n_messages == 41
    assert rec.problems == ("/robot/joints: dropped 1 block(s) repeating a sequence number",)
