"""Typed, read-only views of one recording: streams as numpy arrays on their device clocks."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pipeline.errors import RecordingError

#: Stream kinds and the MCAP topics they normally use.
KINDS = ("joints", "trigger", "pose", "emg", "digital")


@dataclass(frozen=True)
class Gap:
    """Blocks missing from a stream, detected by a jump in the per-topic sequence number.

    ``after_sequence`` is the last sequence number received before the jump and
    ``missing_blocks`` how many numbers were skipped. ``t_start_s`` is the device time (s) of
    the last sample received before the gap and ``t_end_s`` that of the first sample after it.
    """

    after_sequence: int
    missing_blocks: int
    t_start_s: float
    t_end_s: float


@dataclass(frozen=True)
class Stream:
    """One topic of a recording, all blocks concatenated in sequence order.

    time_s: (n,) float64, device time of each sample (s, the device's own clock).
    data: (n, c) array; float64, except EMG which stays float32 (V) as written.
    channels, units: c names and c unit strings, in column order.
    nominal_rate_hz: the device's nominal sample rate; None for event streams (trigger).
    valid: (n,) bool, False where the device flagged the sample missing.
    gaps: dropped blocks, in time order.
    n_messages: number of MCAP messages (blocks or events) the stream was read from.
    """

    topic: str
    kind: str
    time_s: np.ndarray
    data: np.ndarray
    channels: tuple[str, ...]
    units: tuple[str, ...]
    nominal_rate_hz: float | None
    valid: np.ndarray
    gaps: tuple[Gap, ...]
    n_messages: int = 0

    @property
    def n_samples(self) -> int:
        return int(self.time_s.shape[0])

    def column(self, channel: str) -> np.ndarray:
        """The (n,) column of ``channel``; KeyError naming the available channels."""
        try:
            return self.data[:, self.channels.index(channel)]
        except ValueError:
            raise KeyError(
                f"{self.topic}: no channel {channel!r} (channels: {', '.join(self.channels)})"
            ) from None


@dataclass(frozen=True)
class Recording:
    """One trial's MCAP file, decoded.

    metadata: every MCAP metadata record, name -> {key: value} (strings as stored).
    streams: topic -> Stream.
    recovered: True when the file was not finished (no footer) and was read chunk by chunk.
    recovered_messages: messages read from such a file (0 for a finished file).
    problems: human-readable findings (gaps, non-monotonic time, skipped data).
    corrupt_chunks: byte offsets of chunks that failed decompression or their CRC and were
        skipped (their messages are lost, so the trial is incomplete).
    """

    path: Path
    metadata: dict[str, dict[str, str]]
    streams: dict[str, Stream]
    recovered: bool
    recovered_messages: int
    problems: tuple[str, ...]
    corrupt_chunks: tuple[int, ...] = ()

    def stream(self, topic: str) -> Stream:
        """The stream on ``topic``; RecordingError naming the file, the topic and what exists."""
        try:
            return self.streams[topic]
        except KeyError:
            have = ", ".join(sorted(self.streams)) or "none"
            raise RecordingError(
                self.path, f"no such topic in the recording (topics: {have})", stream=topic
            ) from None

    @property
    def trial(self) -> dict[str, str]:
        """The ``trial`` metadata: subject, condition, task, run, protocol, protocol_version.

        ``subject`` may be written ``01`` or ``sub-01`` (docs/recording-format.md); it is
        returned in the file-name form ``sub-01``.
        """
        trial = dict(self.metadata.get("trial", {}))
        subject = trial.get("subject", "")
        if subject and not subject.startswith("sub-"):
            trial["subject"] = f"sub-{subject}"
        return trial

    @property
    def devices(self) -> dict[str, dict]:
        """The ``devices`` metadata with each device's JSON value parsed."""
        return {name: json.loads(value) for name, value in self.metadata.get("devices", {}).items()}
