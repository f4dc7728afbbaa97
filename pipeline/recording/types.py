"""Typed, read-only views of one recording: streams as numpy arrays on their device clocks."""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from html import escape
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from pipeline.core.clock import to_reference_time_s
from pipeline.core.errors import RecordingError
from pipeline.core.html_table import table_html

if TYPE_CHECKING:
    import pandas as pd

#: Stream kinds and the MCAP topics they normally use.
KINDS = ("joints", "trigger", "pose", "emg", "digital", "marker")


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
    data: (n, c) array; float64, except EMG which stays float32 (V) as written, and markers
        (n, 1) of str.
    channels, units: c names and c unit strings, in column order.
    nominal_rate_hz: the device's nominal sample rate; None for event streams (trigger, marker).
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

    def to_dataframe(self) -> pd.DataFrame:
        """The samples as a DataFrame: index ``time_s`` (s), one column per channel, ``valid``."""
        import pandas as pd

        frame = pd.DataFrame(self.data, columns=list(self.channels))
        frame.index = pd.Index(self.time_s, name="time_s")
        frame["valid"] = self.valid
        return frame

    def crop(self, t0_s: float, t1_s: float) -> Stream:
        """The samples with ``t0_s <= time_s <= t1_s`` (s, this stream's clock), and the gaps
        that overlap that interval."""
        if t1_s < t0_s:
            raise ValueError(f"{self.topic}: crop end {t1_s} s is before its start {t0_s} s")
        keep = (self.time_s >= t0_s) & (self.time_s <= t1_s)
        gaps = tuple(g for g in self.gaps if g.t_end_s >= t0_s and g.t_start_s <= t1_s)
        return replace(
            self, time_s=self.time_s[keep], data=self.data[keep], valid=self.valid[keep], gaps=gaps
        )

    def to_reference_clock(
        self, offset_s: float, drift_ppm: float = 0.0, target_start_s: float | None = None
    ) -> Stream:
        """This stream with its times (and gap times) mapped onto a reference clock.

        Uses the sync.csv convention (``pipeline.core.clock``): ``t_reference = t_target +
        offset_s + drift_ppm * 1e-6 * (t_target - target_start_s)``, where ``target_start_s``
        (s, this stream's clock) defaults to its first sample, as in sync.csv.
        """
        if target_start_s is not None:
            start = target_start_s
        else:  # an empty stream has no times to map: any start will do
            start = float(self.time_s[0]) if self.n_samples else 0.0
        ends = to_reference_time_s(
            [[g.t_start_s, g.t_end_s] for g in self.gaps], offset_s, drift_ppm, start
        )
        gaps = tuple(
            replace(g, t_start_s=float(a), t_end_s=float(b))
            for g, (a, b) in zip(self.gaps, ends.reshape(-1, 2), strict=True)
        )
        times = to_reference_time_s(self.time_s, offset_s, drift_ppm, start)
        return replace(self, time_s=times, gaps=gaps)

    def _repr_html_(self) -> str:
        """Topic, kind, samples, rate, time span, gaps, then the channels and their units."""
        title = (
            f"<p><b>{escape(self.topic)}</b> ({escape(self.kind)}): {self.n_samples} samples, "
            f"{escape(_rate_text(self))}, {escape(_span_text(self))}, {len(self.gaps)} gap(s), "
            f"{int((~self.valid).sum())} invalid sample(s)</p>"
        )
        return title + table_html(
            ["channel", "unit"], [list(cu) for cu in zip(self.channels, self.units, strict=True)]
        )


def _span_text(stream: Stream) -> str:
    if not stream.n_samples:
        return "empty"
    t = stream.time_s
    return f"{t[0]:.3f} to {t[-1]:.3f} s ({t[-1] - t[0]:.3f} s)"


def _rate_text(stream: Stream) -> str:
    return "events" if stream.nominal_rate_hz is None else f"{stream.nominal_rate_hz:g} Hz"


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

    def _repr_html_(self) -> str:
        """File, trial metadata, problems and one row per stream (every value escaped)."""
        trial = ", ".join(f"{k}={v}" for k, v in sorted(self.trial.items()))
        rows = [
            [
                s.topic,
                s.kind,
                s.n_samples,
                _rate_text(s),
                _span_text(s),
                ", ".join(s.channels),
                len(s.gaps),
            ]
            for s in self.streams.values()
        ]
        problems = "".join(f"<li>{escape(p)}</li>" for p in self.problems)
        return (
            f"<p><b>{escape(str(self.path))}</b>{' (recovered)' if self.recovered else ''}<br>"
            f"{escape(trial)}</p>"
            + table_html(["topic", "kind", "samples", "rate", "time", "channels", "gaps"], rows)
            + (f"<ul>{problems}</ul>" if problems else "")
        )
