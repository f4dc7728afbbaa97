"""Import one trial: its source files, in any mix of formats, into one recording of a study.

The recording gets the study's file name (docs/recording-format.md); run 1 keeps the plain name
the analysis reads, a repeated run N > 1 is kept apart as ``..._run-N.mcap``. The subject is
added to ``STUDY/study.toml``, which is created (protocol ``pipeline.kinds.DEFAULT_PROTOCOL``, the reference study's, unless told) when absent.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from pipeline import kinds
from pipeline.config.layout import TrialId, check_inside
from pipeline.config.schema import ProtocolFile
from pipeline.config.study import load_study
from pipeline.core import toml_write
from pipeline.core.atomic import write_bytes
from pipeline.importers.common import Part, SourceError, detect_format, write_trial
from pipeline.kinds import DEFAULT_PROTOCOL, load_protocol
from pipeline.kinds.base import Interchange
from pipeline.kinds.trials import check_trial, required_topics
from pipeline.recording.writer import trial_metadata


@dataclass(frozen=True)
class Imported:
    """What one trial import wrote and found."""

    path: Path
    topics: tuple[str, ...]
    unmapped: tuple[str, ...]
    notes: tuple[str, ...]


def read_source(
    path: Path, fmt: str, cfg: dict, channels: Interchange, allow_missing: bool = False
) -> Part:
    """One source file as a Part, by its format's importer (imported only when used), its
    channels mapped onto ``channels`` (the study kind's, ``interchange``).

    allow_missing: a C3D muscle without a channel is a note, not an error (a foreign file)."""
    if fmt == "xdf":
        from pipeline.importers.xdf import read_xdf

        return read_xdf(path, cfg, channels.muscles)
    if fmt == "ndi-csv":
        from pipeline.importers.ndi_csv import read_ndi_csv

        return read_ndi_csv(path, cfg, channels.tracker_sensors)
    if fmt == "c3d":
        from pipeline.importers.c3d import read_c3d

        return read_c3d(path, cfg, channels.muscles, allow_missing=allow_missing)
    from pipeline.importers.csv_table import read_csv

    return read_csv(path, cfg)


def trial_path(study_dir: Path, trial: TrialId, run: int) -> Path:
    """Where the trial's recording goes; runs after the first get a ``_run-N`` suffix."""
    path = trial.path(study_dir)
    return path if run == 1 else path.with_name(f"{path.stem}_run-{run}.mcap")


def study_protocol(study_dir: Path, default: str) -> tuple[ProtocolFile, str]:
    """The study's protocol (from study.toml, else ``default``) and the name to record."""
    if (study_dir / "study.toml").is_file():
        ref = load_study(study_dir).protocol_ref
        return load_protocol(ref, study_dir), ref
    return load_protocol(default), default


def add_subject(study_dir: Path, subject: str, protocol_ref: str) -> None:
    """List ``subject`` in STUDY/study.toml, creating the file if absent.

    The file is parsed (``tomllib``) and written back whole and atomically with every key it
    had (``pipeline.core.toml_write``; comments are not kept), never edited as text: a ``]`` in a
    comment or ``study`` written as an inline table cannot misplace the subject.
    """
    path = study_dir / "study.toml"
    if not path.is_file():
        document = {
            "study": {
                "name": study_dir.resolve().name,
                "protocol": protocol_ref,
                "subjects": [subject],
            }
        }
        write_bytes(path, toml_write.dumps(document).encode())
        return
    load_study(study_dir)  # StudyError naming file:key when [study] is unusable
    document = tomllib.loads(path.read_text(encoding="utf-8"))
    subjects = document["study"]["subjects"]
    if subject in subjects:
        return
    labels = [s for s in subjects if isinstance(s, str)]
    in_order = len(labels) == len(subjects) and labels == sorted(labels)
    document["study"]["subjects"] = sorted([*labels, subject]) if in_order else [*subjects, subject]
    try:
        text = toml_write.dumps(document)
    except ValueError as exc:
        raise SourceError(f"{path}: cannot add {subject} to study.subjects ({exc})") from None
    write_bytes(path, text.encode())


def import_trial(
    sources: list[tuple[Path, str | None]],
    trial: TrialId,
    run: int,
    study_dir: Path,
    maps: dict[str, dict],
    *,
    protocol: str = DEFAULT_PROTOCOL,
    overwrite: bool = False,
    allow_missing: bool = False,
    where=lambda key: key,
) -> Imported:
    """Convert ``sources`` ((file, format or None to detect it)) into the trial's recording.

    maps: format -> map (``common.maps_by_format``). allow_missing: write the recording even
    when a topic the trial's analysis needs is absent (e.g. to inspect foreign data).
    where: label key -> how the caller gave it, for the message of a label the protocol or
    ``pipeline.core.labels`` refuses (``UsageError``, before any source is read).
    """
    proto, ref = study_protocol(study_dir, protocol)
    check_trial(proto, trial, run, where)
    channels = kinds.interchange(proto, "take imported files")
    out = trial_path(study_dir, trial, run)
    check_inside(study_dir, out)
    parts = []
    for path, fmt in sources:
        if not path.is_file():
            raise SourceError(f"{path}: no such source file")
        fmt = fmt or detect_format(path)
        parts.append(read_source(path, fmt, maps[fmt], channels, allow_missing))
    info = trial_metadata(trial, run, proto, imported="true")
    out.parent.mkdir(parents=True, exist_ok=True)
    required = () if allow_missing else required_topics(proto, trial)
    topics = write_trial(out, info, parts, required, overwrite=overwrite, root=study_dir)
    add_subject(study_dir, trial.subject, ref)
    return Imported(
        out,
        tuple(t.topic for t in topics),
        tuple(f"{p.source.name}: {u}" for p in parts for u in p.unmapped),
        tuple(f"{p.source.name}: {n}" for p in parts for n in p.notes),
    )
