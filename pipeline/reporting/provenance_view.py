"""The report's provenance: the run's facts, and one compact table of its input files.

The input files are summarised per folder (a subject's folder: its number of files and
their size), so the table grows with the subjects, not their recordings: the 128 recordings of
an 8-subject study take 8 rows. Every file with its full sha256 is in OUT/manifest.json, which
the report links to.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from pipeline.reporting.builder import Empty, KeyValues, Note, Section, Table
from pipeline.reporting.views import MISSING, TableView, flatten_provenance, make_view

INPUTS_KEY = "inputs_sha256"
#: The folder shown for files at the top of the study folder.
TOP_LEVEL = "(top)"
MANIFEST = "manifest.json"


def facts(provenance: Mapping) -> list[tuple[str, str]]:
    """(item, value) rows of everything but the per-file hashes."""
    return flatten_provenance({k: v for k, v in provenance.items() if k != INPUTS_KEY})


def _bytes(folder: str | None, name: str) -> int | None:
    """Size of ``folder/name`` in bytes; None when it cannot be read."""
    path = Path(name) if folder is None else Path(folder) / name
    try:
        return path.stat().st_size
    except OSError:
        return None


def _size(n: int | None) -> str:
    """``n`` bytes in MB (kB below 0.1 MB); an en dash for None."""
    if n is None:
        return MISSING
    return f"{n / 1e6:.2f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def _folder(name: str) -> str:
    """The folder of a study-relative path as written (``TOP_LEVEL`` for a file at the top)."""
    parent = Path(name).parent.as_posix()
    return TOP_LEVEL if parent == "." else parent


def inputs_view(provenance: Mapping, manifest: str | None = MANIFEST) -> TableView:
    """The input files summarised per folder (a subject's folder): how many files and their
    total size, in the order the files are listed; the caption names
    ``manifest``, the file with every file's full hash (None: there is none)."""
    inputs = provenance.get(INPUTS_KEY) or {}
    study = provenance.get("study")
    folder = study.get("folder") if isinstance(study, Mapping) else None
    groups: dict[str, list[int | None]] = {}
    for name in inputs:
        groups.setdefault(_folder(name), []).append(_bytes(folder, name))
    rows = [
        [top, str(len(sizes)), _size(None if None in sizes else sum(sizes))]
        for top, sizes in groups.items()
    ]
    return make_view(
        f"Input files ({len(inputs)}) per folder"
        + (f"; every file with its sha256 in {manifest}" if manifest else ""),
        ("folder", "files", "size"),
        rows,
        table_id="table-inputs",
    )


def provenance_section(provenance: Mapping, manifest: str | None = MANIFEST) -> Section:
    """The run's facts and one compact table of its input files, linking ``manifest`` (the
    file beside the report with every full hash; None: there is none)."""
    inputs = inputs_view(provenance, manifest)
    rows = facts(provenance)
    if not rows and inputs.empty:
        blocks = (Empty("No provenance was given.", "table-provenance"),)
    else:
        blocks = (
            KeyValues("table-provenance", "How this report was produced", tuple(rows)),
            Table(inputs),
        )
        if manifest:
            note = Note(
                "Every input's full sha256 and the run's outputs:", manifest, " beside this report."
            )
            blocks += (note,)
    return Section("provenance", "Provenance", blocks)
