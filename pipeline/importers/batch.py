"""A batch file (IMPORT.toml, docs/import.md): every trial of a study and its sources.

``load_batch`` checks the whole file before anything is imported, like a protocol: each key's
type and value (``schema.Table``), each trial's labels against the study's protocol
(``pipeline.kinds.trials.trial_problems``), every map file it names, and no trial listed twice. Every broken
rule is reported at once as ``file:key: rule`` in one ``MapError``; nothing is written then.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

from pipeline.config.layout import TrialId
from pipeline.importers.common import DEFAULT_MAPS, MapError, load_map
from pipeline.importers.schema import Bool, Int, ListOf, Report, Str, Table
from pipeline.kinds.trials import trial_problems

_PATHS = ListOf(Str())
TRIAL = Table(
    {
        "subject": Str(),
        "task": Str(),
        "condition": Str(),
        "run": Int(1),
        "sources": ListOf(Str(), min_len=1),
        "format": Str(choices=tuple(DEFAULT_MAPS)),
        "maps": _PATHS,
        "allow_missing": Bool(),
    },
    frozenset({"subject", "task", "sources"}),
)
#: The file's keys; each [[trial]] is checked on its own (TRIAL), so one bad trial does not hide
#: the labels of the others.
HEAD = Table(
    {
        "import": Table({"study": Str(), "protocol": Str(), "maps": _PATHS}),
        "trial": lambda report, key, value: True,
    }
)


@dataclass(frozen=True)
class BatchTrial:
    """One ``[[trial]]``: its labels, sources (file, format or None to detect) and own maps."""

    where: str
    trial: TrialId
    run: int
    sources: tuple[tuple[Path, str | None], ...]
    maps: dict[str, dict]
    allow_missing: bool | None


@dataclass(frozen=True)
class Batch:
    study: Path
    protocol: str
    maps: dict[str, dict]  # format -> map of [import] maps, for every trial
    trials: tuple[BatchTrial, ...]


def _maps(report: Report, base: Path, paths: list[str], key: str) -> dict[str, dict]:
    """format -> map of the files ``paths`` (relative to ``base``); their errors into report."""
    out = {}
    for i, p in enumerate(paths):
        try:
            m = load_map(base / p)
        except MapError as exc:
            report.errors.append(f"{report.file}:{key}[{i}]: {p!r}: a map file with errors:")
            report.errors += str(exc).splitlines()
            continue
        out[m["format"]] = m
    return out


def load_batch(path: Path, study: Path | None, default_protocol: str, protocol_of) -> Batch:
    """The checked batch file at ``path``; MapError listing every broken rule.

    study: ``--out`` (wins over ``import.study``); protocol_of(study_dir, default) -> the
    study's protocol (that of an existing study.toml, else ``import.protocol`` or
    ``default_protocol``), against which the labels are checked.
    """
    try:
        table = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise MapError(f"{path}: cannot read the batch file ({exc})") from None
    report = Report(path)
    trials = table.get("trial")
    if not (isinstance(trials, list) and trials and all(isinstance(t, dict) for t in trials)):
        report.fail("trial", f"must be one or more [[trial]] tables, got {trials!r}")
        trials = []
    head_ok = HEAD(report, "", table)
    base = path.parent
    head = table.get("import", {}) if head_ok else {}
    if study is None and "study" not in head:
        if head_ok:
            report.fail("import.study", "missing key (a string, the study folder; or --out)")
        raise MapError("\n".join(report.errors))
    study = study if study is not None else base / head["study"]
    protocol_ref = head.get("protocol", default_protocol)
    protocol = protocol_of(study, protocol_ref)
    maps = _maps(report, base, head.get("maps", []), "import.maps")
    checked, seen = [], {}
    for i, t in enumerate(trials):
        if not TRIAL(report, f"trial[{i}]", t):
            continue  # its labels are checked once their types are right
        trial = TrialId(t["subject"], t["task"], t.get("condition", ""))
        run = t.get("run", 1)
        for key, rule in trial_problems(protocol, trial, run).items():
            report.fail(f"trial[{i}].{key}", rule)
        if (trial, run) in seen:
            report.fail(
                f"trial[{i}]", f"the same trial as trial[{seen[trial, run]}] ({trial.label})"
            )
        seen.setdefault((trial, run), i)
        own = _maps(report, base, t.get("maps", []), f"trial[{i}].maps")
        sources = tuple((base / s, t.get("format")) for s in t["sources"])
        where = f"{path}:trial[{i}]"
        checked.append(BatchTrial(where, trial, run, sources, own, t.get("allow_missing")))
    if report.errors:
        raise MapError("\n".join(report.errors))
    return Batch(Path(study), protocol_ref, maps, tuple(checked))
