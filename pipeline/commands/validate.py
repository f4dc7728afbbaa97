"""Check a study folder against its protocol before running it.

Lists every problem: trials the protocol expects that are missing, files that are not part of the
protocol, recordings that cannot be read, whose metadata names another subject, task, condition
or protocol, or that lack a topic their analysis needs. Recordings are opened read-only.
Exit 0 when the study is complete and readable, 1 when problems were found, 2 when the study
folder or its protocol cannot be used at all.
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path

from pipeline import kinds
from pipeline.config.layout import TrialId
from pipeline.config.study import load_study
from pipeline.core.errors import RecordingError, StageError
from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder.preflight import reference_claims
from pipeline.kinds.shoulder.protocol import Protocol
from pipeline.kinds.trials import discover_trials, required_topics
from pipeline.recording.reader import load_recording

HELP = "check a study folder against its protocol (missing, unexpected, unreadable trials)"


@dataclass(frozen=True)
class Finding:
    severity: str  # "error" or "warning"
    where: str
    message: str


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("study", type=Path, help="study folder containing study.toml")


def check_recording(path: Path, trial: TrialId, protocol: Protocol) -> list[Finding]:
    """Findings for one recording: readability, metadata, required topics, gaps, recovery."""
    where = str(path)
    try:
        rec = load_recording(path)
    except RecordingError as exc:
        return [Finding("error", where, f"unreadable: {exc.reason}")]
    found: list[Finding] = [
        Finding("error", where, f"recording-corrupt-chunk: chunk at byte {b} fails its CRC")
        for b in rec.corrupt_chunks
    ]
    try:  # the kind's own rule on a whole recording (the reference study's rates), as run applies it
        kinds.of(protocol).check_recording(rec, protocol)
    except StageError as exc:
        found.append(Finding("error", where, f"{exc.code}: {exc}"))
    meta = rec.trial
    expect = {
        "subject": trial.subject,
        "task": trial.task,
        "condition": trial.condition,
        "protocol": protocol.name,
    }
    for key, value in expect.items():
        if meta.get(key, "") != value:
            found.append(
                Finding(
                    "error", where, f"metadata trial.{key} is {meta.get(key)!r}, expected {value!r}"
                )
            )
    for topic in required_topics(protocol, trial):
        if topic not in rec.streams:
            found.append(
                Finding("error", where, f"topic {topic} missing (needed for {trial.task})")
            )
    if rec.recovered:
        found.append(
            Finding(
                "warning",
                where,
                f"file was not closed cleanly; {rec.recovered_messages} messages recovered",
            )
        )
    for topic, stream in sorted(rec.streams.items()):
        for gap in stream.gaps:
            found.append(
                Finding(
                    "warning",
                    f"{where} [{topic}]",
                    f"{gap.missing_blocks} dropped block(s) after sequence {gap.after_sequence} "
                    f"({gap.t_start_s:.3f}-{gap.t_end_s:.3f} s)",
                )
            )
    found += [Finding("warning", where, p) for p in rec.problems]
    return found


def validate_study(root: Path) -> list[Finding]:
    """Every finding for a study folder; raises StudyError/ProtocolError if it is unusable."""
    study = load_study(root)
    protocol = load_protocol(study.protocol_ref, base=study.root)
    reference_claims(protocol)  # run would reject it before processing: so does validate
    # ``why`` reads "STUDY/study.toml:study.subjects[i]: reason": print its place once.
    findings = [Finding("error", *why.split(": ", 1)) for _, why in study.rejected_subjects]
    disc = discover_trials(study.root, protocol, study.subjects)
    findings += [
        Finding("error", str(t.path(study.root)), "missing (expected by the protocol)")
        for t in disc.missing
    ]
    findings += [
        Finding("warning", str(p), "not a trial of this protocol; ignored") for p in disc.unexpected
    ]
    for trial, path in sorted(disc.found.items()):
        findings += check_recording(path, trial, protocol)
    return findings


def run(args: argparse.Namespace) -> int:
    findings = validate_study(args.study)
    for f in findings:
        print(f"{f.severity}: {f.where}: {f.message}")
    errors = sum(f.severity == "error" for f in findings)
    warnings = len(findings) - errors
    print(f"{errors} error(s), {warnings} warning(s)", file=sys.stderr)
    return 1 if errors else 0
