"""Show what one recording holds: topics, counts, rates, duration, gaps, metadata, recovery.

Exit status: 0 when the file reads cleanly; 1 when problems were found (sequence gaps,
non-increasing time, a recovered unfinished file, or an unreadable file); 2 for usage errors.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from pipeline.core.errors import UsageError

HELP = "show the topics, counts, rates, gaps and metadata of one MCAP recording"


def add_arguments(parser) -> None:
    parser.add_argument("file", type=Path, help="the recording (.mcap)")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead")


def run(args) -> int:
    from pipeline.recording.reader import load_recording

    if not args.file.exists():
        raise UsageError(f"{args.file}: no such file")
    recording = load_recording(args.file)  # RecordingError -> cli prints it, exit 1
    summary = summarize(recording)
    if args.json:
        print(json.dumps(summary, indent=2, sort_keys=False))
    else:
        print(format_text(summary))
    return 1 if summary["problems"] else 0


def stream_summary(stream) -> dict:
    """Counts, measured rate and duration of one Stream (rates in Hz, times in s)."""
    n = stream.n_samples
    t = stream.time_s
    duration = float(t[-1] - t[0]) if n > 1 else 0.0
    periodic = stream.nominal_rate_hz is not None
    measured = (n - 1) / duration if periodic and n > 1 and duration > 0 else None
    return {
        "topic": stream.topic,
        "kind": stream.kind,
        "messages": stream.n_messages,
        "samples": n,
        "channels": list(stream.channels),
        "units": list(stream.units),
        "nominal_rate_hz": stream.nominal_rate_hz,
        "measured_rate_hz": measured,
        "t_first_s": float(t[0]) if n else None,
        "t_last_s": float(t[-1]) if n else None,
        "duration_s": duration,
        "missing_samples": int(np.count_nonzero(~stream.valid)),
        "gaps": [
            {
                "after_sequence": g.after_sequence,
                "missing_blocks": g.missing_blocks,
                "t_start_s": g.t_start_s,
                "t_end_s": g.t_end_s,
            }
            for g in stream.gaps
        ],
    }


def summarize(recording) -> dict:
    """A JSON-ready description of a Recording."""
    return {
        "file": str(recording.path),
        "recovered": recording.recovered,
        "recovered_messages": recording.recovered_messages,
        "metadata": {"trial": recording.trial, "devices": recording.devices}
        | {k: v for k, v in recording.metadata.items() if k not in ("trial", "devices")},
        "streams": [stream_summary(s) for _, s in sorted(recording.streams.items())],
        "problems": list(recording.problems),
    }


def _num(value, digits: int = 3) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "-"
    return f"{value:.{digits}f}"


def format_text(summary: dict) -> str:
    lines = [f"file: {summary['file']}"]
    if summary["recovered"]:
        lines.append(
            f"RECOVERED: unfinished file, {summary['recovered_messages']} messages read "
            "from its complete chunks"
        )
    trial = summary["metadata"]["trial"]
    lines.append("trial: " + ", ".join(f"{k}={v!r}" for k, v in trial.items()))
    for name, desc in summary["metadata"]["devices"].items():
        lines.append(
            f"device {name}: {desc.get('model', '?')} serial {desc.get('serial', '?')}, "
            f"{desc.get('nominal_rate_hz', '?')} Hz"
        )
    header = (
        f"{'topic':<18} {'kind':<8} {'messages':>8} {'samples':>9} {'nominal Hz':>10} "
        f"{'measured Hz':>11} {'duration s':>10} {'missing':>7} {'gaps':>5}"
    )
    lines += ["", header, "-" * len(header)]
    for s in summary["streams"]:
        lines.append(
            f"{s['topic']:<18} {s['kind']:<8} {s['messages']:>8} {s['samples']:>9} "
            f"{_num(s['nominal_rate_hz'], 1):>10} {_num(s['measured_rate_hz'], 2):>11} "
            f"{_num(s['duration_s'], 2):>10} {s['missing_samples']:>7} {len(s['gaps']):>5}"
        )
    for s in summary["streams"]:
        for g in s["gaps"]:
            lines.append(
                f"gap {s['topic']}: {g['missing_blocks']} block(s) after #{g['after_sequence']} "
                f"({_num(g['t_start_s'])} s to {_num(g['t_end_s'])} s)"
            )
    lines.append("")
    if summary["problems"]:
        lines.append(f"problems ({len(summary['problems'])}):")
        lines += [f"  - {p}" for p in summary["problems"]]
    else:
        lines.append("no problems found")
    return "\n".join(lines)
