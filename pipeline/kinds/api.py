"""Everything a kind author imports: the kind's record, its tasks, its protocol schema tools.

A study kind is one package (``pipeline.kinds.shoulder``, ``pipeline.kinds.armswing``; a test's
toy kind in ``tests/test_toy_kind.py``) whose ``KIND`` is a ``StudyKind``. Its protocol is a
``ProtocolFile`` dataclass built by ``build`` (every key required, ``file:key: rule`` errors via
``fail``); its plan is a list of ``Task``\\ s whose trial tasks run through ``run_trial`` (cached
by ``task_key`` and the settings they read, ``settings_sha256``) and return ``TaskResult``\\ s.
Its tables are ``TableSpec``\\ s declared in its own package (``table_spec`` with its columns'
``Field``\\ s; qc.csv is ``QC_TABLE``, its rows ``qc_row``), built by ``make_table``.
Beyond these, a kind uses the libraries below it (stages, stats, recording, reporting, synth),
never another kind.
"""

from __future__ import annotations

from pipeline.config.layout import TrialId
from pipeline.config.schema import (
    MAX_COUNT,
    MAX_CYCLE_POINTS,
    MAX_RATE_HZ,
    ProtocolFile,
    ProtocolInfo,
    build,
    fail,
    load_file,
    resolve_path,
)
from pipeline.kinds.base import CohortInputs, Interchange, ReportInputs, StudyKind
from pipeline.results.tables import (
    QC_TABLE,
    ROW_UNIT,
    Field,
    TableSpec,
    make_table,
    qc_row,
    table_spec,
)
from pipeline.runner.cache import code_fingerprint, settings_sha256
from pipeline.runner.plan import Task, TaskResult
from pipeline.runner.trial import TrialInput, error_row, run_trial, task_key

__all__ = [
    "MAX_COUNT",
    "MAX_CYCLE_POINTS",
    "MAX_RATE_HZ",
    "QC_TABLE",
    "ROW_UNIT",
    "CohortInputs",
    "Field",
    "Interchange",
    "ProtocolFile",
    "ProtocolInfo",
    "ReportInputs",
    "StudyKind",
    "TableSpec",
    "Task",
    "TaskResult",
    "TrialId",
    "TrialInput",
    "build",
    "code_fingerprint",
    "error_row",
    "fail",
    "load_file",
    "make_table",
    "qc_row",
    "resolve_path",
    "run_trial",
    "settings_sha256",
    "table_spec",
    "task_key",
]
