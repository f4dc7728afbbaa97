"""A trial written from docs/recording-format.md alone: the plain ``mcap`` writer and protobuf.

No project code writes the file: the PoseBlock message is declared here as the docs print it
(package ``exocompat.recording.v1``), its descriptor set is the schema data, and the trial
metadata uses ``subject = "01"`` as in the docs' example. The project then reads it.
"""

from __future__ import annotations

import json

import numpy as np
from google.protobuf import descriptor_pb2, message_factory
from mcap.writer import CompressionType, Writer

from pipeline.commands.validate import check_recording
from pipeline.config.layout import TrialId
from pipeline.kinds import load_protocol
from pipeline.recording.reader import load_recording

PACKAGE = "exocompat.recording.v1"
POSE_FIELDS = ["x", "y", "z", "qw", "qx", "qy", "qz", "error"]  # fields 8-15, repeated double


def _pose_block_class():
    """PoseBlock as docs/recording-format.md declares it, and its FileDescriptorSet bytes."""
    f = descriptor_pb2.FileDescriptorProto(
        name="exocompat_recording.proto", package=PACKAGE, syntax="proto3"
    )
    m = f.message_type.add(name="PoseBlock")
    F = descriptor_pb2.FieldDescriptorProto
    head = [("sequence", 1, F.TYPE_FIXED64, F.LABEL_OPTIONAL),
            ("t0_s", 2, F.TYPE_DOUBLE, F.LABEL_OPTIONAL),
            ("period_s", 3, F.TYPE_DOUBLE, F.LABEL_OPTIONAL),
            ("time_s", 4, F.TYPE_DOUBLE, F.LABEL_REPEATED),
            ("missing", 5, F.TYPE_BOOL, F.LABEL_REPEATED)]  # fmt: skip
    head += [(n, 8 + i, F.TYPE_DOUBLE, F.LABEL_REPEATED) for i, n in enumerate(POSE_FIELDS)]
    for name, number, type_, label in head:
        m.field.add(name=name, number=number, type=type_, label=label)
    fds = descriptor_pb2.FileDescriptorSet(file=[f])
    classes = message_factory.GetMessages([f])
    return classes[f"{PACKAGE}.PoseBlock"], fds.SerializeToString()


def _write_calib(path) -> None:
    """A 12 s calib trial of a still CAL sensor at 40 Hz, in 100 ms blocks."""
    cls, fds = _pose_block_class()
    with open(path, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library="exocompat-recording/1")
        w.add_metadata(
            "trial",
            {"subject": "01", "condition": "", "task": "calib", "run": "1",
             "protocol": "nesm-gamma", "protocol_version": "1.0.0"},
        )  # fmt: skip
        device = {"model": "NDI Aurora", "serial": "X1", "nominal_rate_hz": 40.0,
                  "channels": POSE_FIELDS, "units": ["m"] * 3 + ["1"] * 4 + ["mm"]}  # fmt: skip
        w.add_metadata("devices", {"aurora": json.dumps(device)})
        schema = w.register_schema(name=f"{PACKAGE}.PoseBlock", encoding="protobuf", data=fds)
        channel = w.register_channel(
            topic="/aurora/CAL",
            message_encoding="protobuf",
            schema_id=schema,
            metadata={
                "kind": "pose",
                "channels": json.dumps(POSE_FIELDS),
                "units": json.dumps(device["units"]),
                "nominal_rate_hz": "40",
            },
        )
        for seq in range(120):  # 480 samples, 4 per block
            t0 = seq * 0.1
            block = cls(sequence=seq, t0_s=t0, period_s=0.025)
            for name, value in zip(POSE_FIELDS, (0.1, 0.2, 0.3, 1, 0, 0, 0, 0.1), strict=True):
                getattr(block, name).extend([value] * 4)
            log_ns = round((t0 + 0.1) * 1e9)
            w.add_message(channel, log_time=log_ns, data=block.SerializeToString(),
                          publish_time=log_ns, sequence=seq)  # fmt: skip
        w.finish()


def test_a_trial_written_from_the_docs_alone_is_read(tmp_path) -> None:
    path = tmp_path / "sub-01_task-calib.mcap"
    _write_calib(path)
    rec = load_recording(path)
    assert rec.metadata["trial"]["subject"] == "01"
    assert rec.trial["subject"] == "sub-01"
    cal = rec.stream("/aurora/CAL")
    assert cal.n_samples == 480 and cal.nominal_rate_hz == 40.0
    assert np.allclose(cal.time_s[:3], [0.0, 0.025, 0.05])
    assert np.all(cal.data[:, 3] == 1.0) and cal.valid.all()
    assert rec.problems == ()
    findings = check_recording(path, TrialId("sub-01", "calib"), load_protocol("nesm-gamma"))
    assert [f for f in findings if f.severity == "error"] == []
