"""The report's provenance: the run's facts, and one compact table of its input files.

Each input file is one cell triple (file, short hash, size), three files to a table row, so the
128 recordings of an 8-subject study take under a page instead of five. The full sha256 of every
input is in OUT/manifest.json, which the report links to.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from pipeline.reporting.builder import Empty, KeyValues, Note, Section, Table
from pipeline.reporting.views import MISSING, TableView, flatten_provenance, make_view

INPUTS_KEY = "inputs_sha256"
SHORT_HASH = 12  # hex digits shown (48 bits: no collision among a study's files)
FILES_PER_ROW = 3
MANIFEST = "manifest.json"


def facts(provenance: Mapping) -> list[tuple[str, str]]:
    """(item, value) rows of everything but the per-file hashes."""
    return flatten_provenance({k: v for k, v in provenance.items() if k != INPUTS_KEY})


def _size(folder: str | None, name: str) -> str:
    """Size of ``folder/name`` in MB (kB below 0.1 MB); an en dash when it cannot be read."""
    path = Path(name) if folder is None else Path(folder) / name
    try:
        n = path.stat().st_size
    except OSError:
        return MISSING
    return f"{n / 1e6:.2f} MB" if n >= 1e5 else f"{n / 1e3:.1f} kB"


def inputs_view(provenance: Mapping, manifest: str | None = MANIFEST) -> TableView:
    """The input files as (file, sha256 prefix, size) triples, ``FILES_PER_ROW`` to a row;
    the caption names ``manifest``, the file with the full hashes (None: there is none)."""
    inputs = provenance.get(INPUTS_KEY) or {}
    study = provenance.get("study")
    folder = study.get("folder") if isinstance(study, Mapping) else None
    cells = [
        (name, str(digest)[:SHORT_HASH], _size(folder, name)) for name, digest in inputs.items()
    ]
    rows = []
    for start in range(0, len(cells), FILES_PER_ROW):
        chunk = cells[start : start + FILES_PER_ROW]
        chunk += [("", "", "")] * (FILES_PER_ROW - len(chunk))
        rows.append([c for triple in chunk for c in triple])
    return make_view(
        f"Input files ({len(cells)}): sha256 prefix and size"
        + (f"; full hashes in {manifest}" if manifest else ""),
        ("file", "sha256", "size") * FILES_PER_ROW,
        rows,
        table_id="table-inputs",
        keys=0,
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
