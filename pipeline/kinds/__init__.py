"""Study kinds as plug-ins: the registry ``kind name -> StudyKind`` (``pipeline.kinds.base``).

A protocol's ``[protocol] kind`` names its kind; ``get(name)`` returns the kind, importing its
module (which defines ``KIND``) on first use. ``register`` adds a kind at run time, so a new
kind of study is one module and one call. ``load_protocol`` reads a protocol file with its
kind's schema (``StudyKind.load_protocol``).
"""

from __future__ import annotations

import importlib
from pathlib import Path
from typing import TYPE_CHECKING

from pipeline.config.schema import ProtocolFile, fail, load_file, resolve_path
from pipeline.core.errors import StudyError
from pipeline.core.resources import package_folder

if TYPE_CHECKING:
    from pipeline.kinds.base import Interchange, StudyKind

#: The protocol files shipped with each kind: kind name -> folder.
PROTOCOL_FOLDERS: dict[str, Path] = {
    "shoulder-compatibility": package_folder("pipeline.kinds.shoulder", "protocols"),
    "armswing-induction": package_folder("pipeline.kinds.armswing", "protocols"),
}
#: The cohort specs shipped with each kind's generator: kind name -> folder.
COHORT_FOLDERS: dict[str, Path] = {
    "shoulder-compatibility": package_folder("pipeline.kinds.shoulder", "cohorts"),
    "armswing-induction": package_folder("pipeline.kinds.armswing", "cohorts"),
}

DEFAULT = "shoulder-compatibility"
#: The protocol a new study gets when none is named (``exocompat import``): the reference study's.
DEFAULT_PROTOCOL = "nesm-gamma"

# The kinds shipped: name -> module defining ``KIND`` (imported when first asked for).
_REGISTRY: dict[str, str | StudyKind] = {
    "shoulder-compatibility": "pipeline.kinds.shoulder.kind",
    "armswing-induction": "pipeline.kinds.armswing.kind",
}


def register(kind: StudyKind) -> None:
    """Add (or replace) a kind under ``kind.name``."""
    _REGISTRY[kind.name] = kind


def unregister(name: str) -> None:
    """Remove a kind added by ``register`` (tests clean up with it)."""
    _REGISTRY.pop(name, None)


def names() -> tuple[str, ...]:
    """The registered kind names, in registration order."""
    return tuple(_REGISTRY)


def get(name: str) -> StudyKind:
    """The kind called ``name``; ``KeyError`` naming the known kinds when there is none."""
    entry = _REGISTRY.get(name)
    if entry is None:
        raise KeyError(f"unknown study kind {name!r} (known: {', '.join(names())})")
    if isinstance(entry, str):
        entry = _REGISTRY[name] = importlib.import_module(entry).KIND
    return entry


def of(protocol) -> StudyKind:
    """The kind of a loaded protocol."""
    return get(protocol.protocol.kind)


def interchange(protocol, action: str) -> Interchange:
    """The channels that imported files map onto and exports write (``StudyKind.interchange``)
    for ``protocol``; ``StudyError`` naming ``action`` ("take imported files", "be exported")
    when its kind has none."""
    kind = of(protocol)
    if kind.interchange is None:
        raise StudyError(
            f"{protocol.path}: protocol {protocol.name!r} is of kind {kind.name!r}, "
            f"whose studies cannot {action}"
        )
    return kind.interchange(protocol)


def protocol_folders() -> tuple[Path, ...]:
    """The folders of the protocols shipped with the package, one per shipped kind."""
    return tuple(PROTOCOL_FOLDERS.values())


def resolve_cohort_path(name_or_path: str | Path) -> Path:
    """A cohort spec given by name (``paper-cohort``: a spec shipped with a kind) or by path."""
    return resolve_path(name_or_path, None, tuple(COHORT_FOLDERS.values()))


def resolve_protocol_path(name_or_path: str | Path, base: Path | None = None) -> Path:
    """A protocol given by name (``nesm-gamma``: a protocol shipped with a kind) or by path.

    A relative path is taken relative to ``base`` (the study folder) when given.
    """
    return resolve_path(name_or_path, base, protocol_folders())


def load_protocol(name_or_path: str | Path, base: Path | None = None) -> ProtocolFile:
    """Load and validate a protocol with its kind's schema (``[protocol] kind``); raise
    ``ProtocolError`` naming ``file:key`` and the rule."""
    path = resolve_protocol_path(name_or_path, base)
    return load_file(path, _build, protocol_folders())


def _build(path: Path, table: dict) -> ProtocolFile:
    return _study_kind(path, table).load_protocol(path, table)


def _study_kind(path: Path, table: dict) -> StudyKind:
    """The study kind named by ``[protocol] kind``; without a usable name the reference kind,
    whose schema then reports the missing or mistyped key."""
    info = table.get("protocol")
    kind = info.get("kind") if isinstance(info, dict) else None
    if not isinstance(kind, str):
        return get(DEFAULT)
    if kind not in names():
        known = ", ".join(repr(k) for k in names())
        fail(path, "protocol.kind", f"must be one of {known}, got {kind!r}")
    return get(kind)
