"""The ``StudyKind`` interface: everything the one runner needs to know about a kind of study.

A kind is a small dataclass of functions. The runner (``pipeline.runner.study``) does the rest
for every kind alike: discovery, hashing, the manifest, the executor, the error guard and the
cache (``pipeline.runner.trial``), atomic writing and Parquet.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd

from pipeline.results.tables import TableSpec
from pipeline.runner.plan import Task


@dataclass(frozen=True)
class CohortInputs:
    """What a cohort step may use besides the tables: a cached call and the study folder.

    ``cached(name, table_names, fn)`` returns ``fn()`` or its stored result, keyed by the CSV
    text of the named tables (so an unchanged input reuses the statistics).
    ``tables_ready(tables)``: the step calls it with the tables so far after each part, so a
    report started early (``StudyKind.start_report``) can draw what they suffice for.
    ``map(fn, items)``: ``[fn(item) for item in items]`` in the items' order, computed on the
    run's workers (``pipeline.runner.execute.map_on``); ``fn`` and the items must pickle.
    """

    study_root: Path
    cached: Callable[[str, tuple[str, ...], Callable[[], Any]], Any]
    tables_ready: Callable[[dict[str, pd.DataFrame]], None] = lambda tables: None
    map: Callable[[Callable[[Any], Any], Sequence[Any]], list] = lambda fn, items: [
        fn(item) for item in items
    ]


@dataclass(frozen=True)
class ReportInputs:
    """What a report may use besides the tables and protocol.

    ``result`` is the run's ``RunResult`` (study, inputs' sha256); the rest are the run's
    options; ``started`` is what ``StudyKind.start_report`` returned (or None);
    ``table_sha256``: the sha256 of each table's CSV text as written (None: made again when
    needed). A report is a function of the tables: task payloads are not passed to it.
    """

    result: Any
    representative: str | None = None
    command: list[str] | None = None
    use_cache: bool = True
    jobs: int = 1
    started: Any = None
    table_sha256: dict[str, str] | None = None


def _no_inputs(protocol) -> dict[str, Path]:
    return {}


def _no_check(protocol) -> None:
    return None


def _no_summary(result) -> list[str]:
    return []


def _no_recording_check(recording, protocol) -> None:
    return None


@dataclass(frozen=True)
class Interchange:
    """The channels of a kind's recordings that files of other software map onto (``exocompat
    import``) and that the exports write (``exocompat export``): the EMG muscles and the
    tracker's sensors, the calibration probe's last."""

    muscles: tuple[str, ...]
    tracker_sensors: tuple[str, ...]


@dataclass(frozen=True)
class StudyKind:
    """One kind of study, named by a protocol's ``[protocol] kind``.

    - ``load_protocol(file, table)``: the validated protocol dataclass built from the parsed
      TOML (schema and cross-field rules; ``ProtocolError`` naming ``file:key``).
    - ``expected_trials(protocol, subject) -> [TrialId]`` and ``required_topics(protocol,
      trial) -> (topic, ...)``: what a study folder must hold.
    - ``plan(protocol, subject, trials, file_hashes, cache_root) -> [Task]``: one subject's
      trial tasks and subject steps (``pipeline.runner.plan``); ``trials`` maps each found
      trial to its file, ``file_hashes`` each file (str) to its sha256.
    - ``tables``: the tables its tasks' rows fill, always written (``qc.csv`` among them);
      ``make_table(name, rows) -> DataFrame`` builds one with its columns and row order.
    - ``table_specs``: {table: ``TableSpec``} of every table it writes (``qc.csv``:
      ``pipeline.results.tables.QC_TABLE``), declared in the kind's own package: columns, sort
      keys and, for a documented table, each column's type, unit and description (the data
      dictionary: Parquet metadata, docs/results-tables.schema.json).
    - ``cohort(tables, protocol, CohortInputs) -> (new tables, qc rows)``: the statistics;
      ``cohort_tables`` the names it may add.
    - ``report(tables, protocol, out_dir, ReportInputs)``: writes OUT/report.html and .pdf.
    - ``start_report(tables, protocol, study, representative, jobs)``: optional; begins the
      report's figures in ``jobs`` worker processes while the cohort step runs (runs with a
      report and more than one job); its handle goes to ``report`` as ``ReportInputs.started``.
    - ``input_files(protocol) -> {label: path}``: files besides the recordings and the
      protocol that the outputs depend on (recorded in the manifest).
    - ``check(protocol)``: raises ``ProtocolError`` before any trial runs when a file the
      protocol names cannot be used.
    - ``check_recording(recording, protocol)``: raises ``StageError`` for a loaded recording
      its analysis will refuse (``exocompat validate`` reports it before a run).
    - ``summary(result) -> [line]``: the kind's lines of the run summary.
    - ``generate(spec, n_subjects, seed, out, *, force, jobs, progress)``: optional synthetic
      study generator (``exocompat synth``), ``None`` when the kind has none.
    - ``wide_tables``: {wide table: (long table, measure columns, value column, unit)} of the
      JASP/SPSS copies written beside the tables (``pipeline.results.wide``).
    - ``interchange(protocol) -> Interchange``: optional; the channel names that imported files
      map onto and exports write; ``None`` when the kind's studies are neither imported nor
      exported (``pipeline.importers``, ``pipeline.export``).
    - ``streamed_tables``: {table: {column: Table Schema type}} of the tables written subject
      by subject as each is done (``pipeline.runner.stream``), never held whole; their rows
      must sort by subject first in ``make_table``.
    """

    name: str
    load_protocol: Callable[[Path, dict], Any]
    expected_trials: Callable[..., list]
    required_topics: Callable[..., tuple[str, ...]]
    plan: Callable[..., list[Task]]
    tables: tuple[str, ...]
    make_table: Callable[[str, list[dict]], pd.DataFrame]
    cohort: Callable[..., tuple[dict[str, pd.DataFrame], list[dict]]]
    report: Callable[..., None]
    cohort_tables: tuple[str, ...] = ()
    input_files: Callable[[Any], dict[str, Path]] = _no_inputs
    check: Callable[[Any], None] = _no_check
    check_recording: Callable[[Any, Any], None] = _no_recording_check
    summary: Callable[[Any], list[str]] = _no_summary
    generate: Callable[..., Any] | None = None
    start_report: Callable[..., Any] | None = None
    interchange: Callable[[Any], Interchange] | None = None
    streamed_tables: Mapping[str, Mapping[str, str]] = field(default_factory=dict)
    wide_tables: Mapping[str, tuple] = field(default_factory=dict)
    table_specs: Mapping[str, TableSpec] = field(default_factory=dict)
