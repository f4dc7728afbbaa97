"""Per-subject parts of the tables in the result store, so partial runs compose.

``exocompat run --subjects sub-01,sub-07`` processes two subjects; each subject's rows (every
table, in plan order) and tracebacks are stored as one entry of ``OUT/cache/store/`` keyed by
the subject's label, the names and sha256 of its trial files, the protocol and the code. A later
run into the same OUT finds the parts of the subjects it did not process under the same keys,
so the parts of runs on different subsets, or on different machines sharing OUT, add up to the
tables of one run on the whole study. A part whose inputs changed has another key and is not
found: that subject counts as not yet processed.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field

from pipeline.config.layout import Discovery
from pipeline.core.errors import StudyError, UsageError
from pipeline.runner.cache import Cache, CorruptEntry, Store, UnwritableEntry
from pipeline.runner.plan import TaskResult


@dataclass(frozen=True)
class SubjectPart:
    """One subject's table rows (table name -> rows, in plan order) and unexpected errors
    (task payloads are not kept: reports read the tables)."""

    subject: str
    rows: dict[str, list[dict]] = field(default_factory=dict)
    tracebacks: list[str] = field(default_factory=list)


def part_of(subject: str, results: Mapping[str, TaskResult]) -> SubjectPart:
    """The part made of one subject's task results (task key -> result, in plan order)."""
    rows: dict[str, list[dict]] = {}
    tracebacks: list[str] = []
    for r in results.values():
        for table, table_rows in r.rows.items():
            rows.setdefault(table, []).extend(table_rows)
        tracebacks += r.tracebacks
    return SubjectPart(subject, rows, tracebacks)


def part_key(cache: Cache, subject: str, trial_sha256: Mapping[str, str]) -> str:
    """The store key of a subject's part: its label and every trial file's name and sha256
    (``trial_sha256``: file name -> sha256), with the protocol and code of ``cache``."""
    names = sorted(trial_sha256)
    return cache.key("subject-part", [subject, *names, *(trial_sha256[n] for n in names)])


def save_part(cache: Cache, part: SubjectPart, trial_sha256: Mapping[str, str]) -> None:
    """Store ``part`` (nothing without a store: a run with --force keeps no parts); a part
    that cannot be written is listed in ``cache.corrupt`` (a later partial run reruns it)."""
    if cache.store is not None:
        try:
            cache.store.put(part_key(cache, part.subject, trial_sha256), part)
        except UnwritableEntry as exc:
            cache.corrupt.append(f"{exc}; that subject's part is missing until it is rerun")


class StoredParts(Mapping[str, SubjectPart]):
    """Subjects' parts in the store (subject -> part), each read from it when looked up and not
    kept: a run that composes many stored subjects holds one part at a time."""

    def __init__(self, store: Store, keys: Mapping[str, str]) -> None:
        self._store, self._keys = store, dict(keys)

    def __getitem__(self, subject: str) -> SubjectPart:
        key = self._keys[subject]
        try:
            return self._store.get(key)
        except (KeyError, CorruptEntry) as exc:  # checked when the run began
            raise StudyError(
                f"{subject}: its stored part changed while this run read it ({exc}); run again"
            ) from None

    def __contains__(self, subject: object) -> bool:  # Mapping's would read the part
        return subject in self._keys

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)


def find_parts(
    cache: Cache, trial_sha256: Mapping[str, Mapping[str, str]], subjects: Sequence[str]
) -> Mapping[str, SubjectPart]:
    """The stored parts of ``subjects`` whose inputs are unchanged (``trial_sha256``: subject ->
    file name -> sha256), checked against their sha256 now and read when looked up
    (``StoredParts``); a subject without one is left out. A damaged entry counts as absent and
    is listed in ``cache.corrupt``."""
    if cache.store is None:
        return {}
    found: dict[str, str] = {}
    for s in subjects:
        key = part_key(cache, s, trial_sha256.get(s, {}))
        try:
            cache.store.verify(key)
        except KeyError:
            continue
        except CorruptEntry as exc:
            cache.corrupt.append(f"{exc}; that subject's part is missing until it is rerun")
            continue
        found[s] = key
    return StoredParts(cache.store, found)


def select_subjects(study_subjects: Sequence[str], wanted: Sequence[str] | None) -> list[str]:
    """The subjects a run processes, in study order: all, or those ``wanted`` (--subjects);
    UsageError naming any that is not a subject of the study."""
    if wanted is None:
        return list(study_subjects)
    unknown = [s for s in wanted if s not in study_subjects]
    if unknown or not wanted:
        raise UsageError(
            f"--subjects {','.join(wanted)}: {', '.join(unknown) or 'none given'} not a subject "
            f"of the study ({', '.join(study_subjects)})"
        )
    return [s for s in study_subjects if s in wanted]


def trial_sha256_by_subject(disc: Discovery, file_hashes: Mapping[str, str]) -> dict:
    """subject -> trial file name -> sha256 of every trial found (``file_hashes``: str path ->
    sha256)."""
    found: dict[str, dict[str, str]] = {}
    for trial, path in disc.found.items():
        found.setdefault(trial.subject, {})[path.name] = file_hashes[str(path)]
    return found


@dataclass(frozen=True)
class Selection:
    """Which subjects a run processes and which earlier runs' parts it reuses (study order).

    ``selected``: processed by this run; ``stored``: the parts of the others found in the store
    (``find_parts``: read when looked up); ``present``: both; ``absent``: the study's subjects
    with neither.
    """

    selected: list[str]
    stored: Mapping[str, SubjectPart]
    present: list[str]
    absent: list[str]


def select(
    cache: Cache,
    study_subjects: Sequence[str],
    wanted: Sequence[str] | None,
    trial_sha256: Mapping[str, Mapping[str, str]],
) -> Selection:
    """The selection of a run with ``--subjects wanted`` (None: the whole study)."""
    selected = select_subjects(study_subjects, wanted)
    stored = find_parts(cache, trial_sha256, [s for s in study_subjects if s not in selected])
    present = [s for s in study_subjects if s in selected or s in stored]
    return Selection(selected, stored, present, [s for s in study_subjects if s not in present])


def in_subject_order(
    done: Iterable[SubjectPart], stored: Mapping[str, SubjectPart], present: Sequence[str]
) -> Iterator[SubjectPart]:
    """Every ``present`` subject's part in sorted label order (the tables' row order): the
    ``stored`` ones, looked up at their turn (``StoredParts`` reads each then), and those
    ``done`` by this run, each held only until its turn."""
    order = iter(sorted(present))
    waiting: dict[str, SubjectPart] = {}

    def take(subject: str) -> SubjectPart:
        return waiting.pop(subject) if subject in waiting else stored[subject]

    turn = next(order, None)
    for part in done:
        waiting[part.subject] = part
        while turn is not None and (turn in waiting or turn in stored):
            yield take(turn)
            turn = next(order, None)
    while turn is not None:
        yield take(turn)
        turn = next(order, None)
