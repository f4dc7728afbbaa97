"""What each stream kind looks like on the wire: protobuf message, fields, channels and units.

The message definitions live in ``proto/exocompat_recording.proto`` (compiled to
``proto/exocompat_recording_pb2.py``). This module only names them and fixes the column layout
the writer and reader share; the FileDescriptorSet embedded in every MCAP file comes from the
compiled descriptor, so the schema a tool sees is exactly the one the code was built from.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

from google.protobuf import descriptor_pb2

from pipeline.recording.proto import exocompat_recording_pb2 as pb

#: Recording format version, written as the MCAP header's library string.
FORMAT = "exocompat-recording/1"
PACKAGE = "exocompat.recording.v1"

JOINT_CHANNELS = (
    "theta1",
    "theta2",
    "theta3",
    "theta4",
    "p1",
    "theta_p2",
    "theta_p3",
    "theta_p4",
    "p7",
)
JOINT_UNITS = ("rad", "rad", "rad", "rad", "m", "rad", "rad", "rad", "m")
POSE_CHANNELS = ("x", "y", "z", "qw", "qx", "qy", "qz", "error")
POSE_UNITS = ("m", "m", "m", "1", "1", "1", "1", "mm")
TRIGGER_CHANNELS = ("level",)
TRIGGER_UNITS = ("1",)
MARKER_CHANNELS = ("text",)
MARKER_UNITS = ("",)

# Field numbers shared by every block message (see the .proto).
F_SEQUENCE, F_T0, F_PERIOD, F_TIME, F_MISSING = 1, 2, 3, 4, 5
# Named-column kinds: column j is field FIRST_COLUMN + j (packed doubles).
FIRST_COLUMN = 8
# Channel-array kinds (emg, digital): names and sample-major values; float64 EMG values.
F_NAMES, F_VALUES, F_VALUES64 = 8, 9, 10
# TriggerEvent fields.
F_EVENT_TIME, F_EVENT_LEVEL = 2, 3
# MarkerEvent fields (sequence and time as in TriggerEvent).
F_EVENT_TEXT = 3


@dataclass(frozen=True)
class KindSpec:
    """Wire layout of one stream kind.

    message: full protobuf message name (the MCAP schema name).
    layout: "columns" (one packed double field per fixed channel), "float32" (EMG),
    "levels" (packed varint 0/1), "event" (one message per event) or "text" (one string marker
    per message). An EMG channel whose metadata says ``sample_format`` "float64" is read with
    ``EMG_FLOAT64`` (layout "float64": the ``samples_f64`` field).
    channels, units: fixed channel names and default units (None: chosen by the writer).
    """

    kind: str
    message: str
    layout: str
    channels: tuple[str, ...] | None
    units: tuple[str, ...] | None


KIND_SPECS = {
    "joints": KindSpec("joints", f"{PACKAGE}.JointsBlock", "columns", JOINT_CHANNELS, JOINT_UNITS),
    "pose": KindSpec("pose", f"{PACKAGE}.PoseBlock", "columns", POSE_CHANNELS, POSE_UNITS),
    "emg": KindSpec("emg", f"{PACKAGE}.EmgBlock", "float32", None, None),
    "digital": KindSpec("digital", f"{PACKAGE}.DigitalBlock", "levels", None, None),
    "trigger": KindSpec(
        "trigger", f"{PACKAGE}.TriggerEvent", "event", TRIGGER_CHANNELS, TRIGGER_UNITS
    ),
    "marker": KindSpec("marker", f"{PACKAGE}.MarkerEvent", "text", MARKER_CHANNELS, MARKER_UNITS),
}
SPEC_BY_MESSAGE = {spec.message: spec for spec in KIND_SPECS.values()}
#: An EMG stream stored as float64 (an imported double64 / int32 source), same message.
EMG_FLOAT64 = KindSpec("emg", f"{PACKAGE}.EmgBlock", "float64", None, None)
#: Sample formats of a channel's ``sample_format`` metadata (absent: the kind's own layout).
SAMPLE_FORMATS = ("float32", "float64")

#: Python classes of the compiled messages, by full name (used by the slow decoding path).
MESSAGE_CLASSES = {
    f"{PACKAGE}.JointsBlock": pb.JointsBlock,
    f"{PACKAGE}.PoseBlock": pb.PoseBlock,
    f"{PACKAGE}.EmgBlock": pb.EmgBlock,
    f"{PACKAGE}.DigitalBlock": pb.DigitalBlock,
    f"{PACKAGE}.TriggerEvent": pb.TriggerEvent,
    f"{PACKAGE}.MarkerEvent": pb.MarkerEvent,
}


@cache
def file_descriptor_set() -> bytes:
    """Serialized ``google.protobuf.FileDescriptorSet`` holding the recording schemas.

    This is the MCAP schema data (encoding "protobuf") of every channel; it is self-contained
    (the .proto imports nothing).
    """
    fds = descriptor_pb2.FileDescriptorSet()
    fds.file.add().ParseFromString(pb.DESCRIPTOR.serialized_pb)
    return fds.SerializeToString(deterministic=True)
