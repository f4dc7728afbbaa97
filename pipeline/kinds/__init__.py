"""Study kinds as plug-ins: the registry ``kind name -> StudyKind`` (``pipeline.kinds.base``).

A protocol's ``[protocol] kind`` names its kind; ``get(name)`` returns the kind, importing its
module (which defines ``KIND``) on first use. ``register`` adds a kind at run time, so a new
kind of study is one module and one call.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pipeline.kinds.base import StudyKind

DEFAULT = "shoulder-compatibility"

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
