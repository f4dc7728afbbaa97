"""HTML summaries of recordings, streams and study runs for Jupyter (``_repr_html_``).

Every value is escaped: labels and metadata come from files and may hold markup.
"""

from __future__ import annotations

from html import escape
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pipeline.recording.types import Recording, Stream
    from pipeline.study import RunResult


def _table(headers: list[str], rows: list[list[object]]) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = "".join(
        "<tr>" + "".join(f"<td>{escape(str(v))}</td>" for v in row) + "</tr>" for row in rows
    )
    return f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _span_s(stream: Stream) -> str:
    if not stream.n_samples:
        return "empty"
    t = stream.time_s
    return f"{t[0]:.3f} to {t[-1]:.3f} s ({t[-1] - t[0]:.3f} s)"


def _rate(stream: Stream) -> str:
    return "events" if stream.nominal_rate_hz is None else f"{stream.nominal_rate_hz:g} Hz"


def stream_html(stream: Stream) -> str:
    """One stream: topic, kind, samples, rate, time span, gaps, then its channels and units."""
    title = (
        f"<p><b>{escape(stream.topic)}</b> ({escape(stream.kind)}): {stream.n_samples} samples, "
        f"{escape(_rate(stream))}, {escape(_span_s(stream))}, {len(stream.gaps)} gap(s), "
        f"{int((~stream.valid).sum())} invalid sample(s)</p>"
    )
    return title + _table(
        ["channel", "unit"], [list(cu) for cu in zip(stream.channels, stream.units, strict=True)]
    )


def recording_html(rec: Recording) -> str:
    """One recording: file, trial metadata, problems and one row per stream."""
    trial = ", ".join(f"{k}={v}" for k, v in sorted(rec.trial.items()))
    rows = [
        [s.topic, s.kind, s.n_samples, _rate(s), _span_s(s), ", ".join(s.channels), len(s.gaps)]
        for s in rec.streams.values()
    ]
    problems = "".join(f"<li>{escape(p)}</li>" for p in rec.problems)
    return (
        f"<p><b>{escape(str(rec.path))}</b>{' (recovered)' if rec.recovered else ''}<br>"
        f"{escape(trial)}</p>"
        + _table(["topic", "kind", "samples", "rate", "time", "channels", "gaps"], rows)
        + (f"<ul>{problems}</ul>" if problems else "")
    )


def run_html(result: RunResult) -> str:
    """One study run: study, protocol, excluded count, cache use and each table's row count."""
    rows = [[name, len(table)] for name, table in result.tables.items()]
    return (
        f"<p><b>{escape(str(result.study.root))}</b>: protocol {escape(result.protocol.name)}, "
        f"{len(result.study.subjects)} subject(s), {result.n_errors} qc error row(s), "
        f"{len(result.input_sha256)} input file(s), cache {result.cache_hits} hit(s) / "
        f"{result.cache_misses} miss(es)</p>" + _table(["table", "rows"], rows)
    )
