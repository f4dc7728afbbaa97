"""Cohort specification of the synthetic generator: a TOML file of model parameters.

A spec may start with ``extends = "other.toml"`` (relative to its own folder): the other file is
read first and this one's tables are merged over it key by key, so a test cohort states only what
differs from the paper cohort. Values are read through ``CohortSpec.get``, which names
``file:key`` when a key is missing or has the wrong shape (a ``ProtocolError``).
"""

from __future__ import annotations

import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.core.errors import ProtocolError


def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _read(path: Path, depth: int = 0) -> tuple[dict, bytes]:
    if depth > 4:
        raise ProtocolError(f"{path}:extends: chain of more than 4 files")
    try:
        raw = path.read_bytes()
        table = tomllib.loads(raw.decode("utf-8"))
    except OSError as exc:
        raise ProtocolError(f"{path}: cannot read cohort spec ({exc.strerror or exc})") from None
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ProtocolError(f"{path}: not valid TOML ({exc})") from None
    parent = table.pop("extends", None)
    if parent is None:
        return table, raw
    base, base_raw = _read((path.parent / str(parent)).resolve(), depth + 1)
    return _merge(base, table), base_raw + raw


@dataclass(frozen=True)
class CohortSpec:
    """A loaded cohort spec. ``data`` is the merged TOML; ``sha256`` hashes every file read."""

    path: Path
    data: dict = field(repr=False)
    sha256: str

    @property
    def name(self) -> str:
        return str(self.get("cohort", "name"))

    def get(self, *keys: str, default: Any = ...) -> Any:
        """The value at ``keys`` (e.g. ``get("tracker", "position_noise_m")``)."""
        node: Any = self.data
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                if default is not ...:
                    return default
                raise ProtocolError(f"{self.path}:{'.'.join(keys[: i + 1])}: missing key")
            node = node[k]
        return node

    def num(self, *keys: str, default: Any = ...) -> float:
        v = self.get(*keys, default=default)
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ProtocolError(f"{self.path}:{'.'.join(keys)}: must be a number, got {v!r}")
        return float(v)

    def vec(self, *keys: str, n: int | None = None, default: Any = ...) -> np.ndarray:
        v = self.get(*keys, default=default)
        try:
            arr = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ProtocolError(
                f"{self.path}:{'.'.join(keys)}: must be numbers, got {v!r}"
            ) from None
        if n is not None and arr.shape != (n,):
            raise ProtocolError(f"{self.path}:{'.'.join(keys)}: must be a list of {n} numbers")
        return arr

    def faults(self) -> tuple[dict, ...]:
        """The ``[[faults]]`` entries (empty in the paper cohort)."""
        items = self.get("faults", default=[])
        if not isinstance(items, list) or not all(isinstance(f, dict) for f in items):
            raise ProtocolError(f"{self.path}:faults: must be an array of tables [[faults]]")
        return tuple(items)


def load_cohort_spec(path: str | Path) -> CohortSpec:
    """Read a cohort spec (following ``extends``); raise ``ProtocolError`` naming file:key."""
    path = Path(path).resolve()
    if not path.is_file():
        raise ProtocolError(f"{path}: no such cohort spec")
    data, raw = _read(path)
    spec = CohortSpec(path=path, data=data, sha256=hashlib.sha256(raw).hexdigest())
    spec.get("cohort", "name")
    return spec


def _key_paths(node: dict, prefix: str = "") -> set[str]:
    out = set()
    for k, v in node.items():
        path = f"{prefix}{k}"
        out.add(path)
        if isinstance(v, dict):
            out |= _key_paths(v, f"{path}.")
    return out


def check_known_keys(spec: CohortSpec, reference: Path, free_form: tuple[str, ...] = ()) -> None:
    """Raise ``ProtocolError`` naming ``file:key`` for a key the ``reference`` spec lacks.

    Every model parameter of a generator has a value in its reference spec (the shoulder's:
    ``pipeline/kinds/shoulder/cohorts/paper-cohort.toml``), so a key it does not know is a typo
    that would otherwise be ignored silently. ``free_form``: top-level keys whose entries the
    generator checks itself (arrays of tables such as a fault list), skipped here.
    """
    known = _key_paths(load_cohort_spec(reference).data)
    data = {k: v for k, v in spec.data.items() if k not in free_form}
    unknown = sorted(_key_paths(data) - known)
    if unknown:
        raise ProtocolError(
            f"{spec.path}:{unknown[0]}: unknown key (not a parameter of {reference.name})"
            + (f"; also {', '.join(unknown[1:4])}" if len(unknown) > 1 else "")
        )
