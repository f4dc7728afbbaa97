"""The run manifest ``OUT/manifest.json``: what a run read and wrote, by sha256.

It records the hash of every input (recordings, protocol, study.toml, the paper's reference
results, the synthetic ground truth), the code fingerprint, the run options and the hash of every
output file. The runner removes it before it writes anything and writes it last (atomically),
so a run that was killed or failed leaves no manifest. A later run reuses the outputs only when
the manifest's inputs and options equal its own and every output file still has its recorded
hash (``reusable_outputs``); a hand-edited, truncated or missing output forces a full run.
"""

from __future__ import annotations

import json
from pathlib import Path

from pipeline.core.atomic import write_text
from pipeline.runner.cache import file_sha256

NAME = "manifest.json"
FORMAT = 1


def input_hashes(files: dict[str, Path]) -> dict[str, str]:
    """``{label: sha256}`` of each input file; a missing file is recorded as ``"absent"``."""
    return {
        label: file_sha256(path) if Path(path).is_file() else "absent"
        for label, path in sorted(files.items())
    }


def folder_files(root: Path, label: str) -> dict[str, Path]:
    """Every regular file below ``root`` as ``{label/relative path: path}`` (empty if absent)."""
    root = Path(root)
    if not root.is_dir():
        return {}
    return {
        f"{label}/{p.relative_to(root).as_posix()}": p
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def remove(out_dir: Path) -> None:
    """Delete the manifest: the outputs about to be rewritten are no longer vouched for."""
    (Path(out_dir) / NAME).unlink(missing_ok=True)


def write(out_dir: Path, inputs: dict[str, str], options: dict, outputs: list[str]) -> None:
    """Write the manifest of a finished run; ``outputs`` are paths relative to ``out_dir``."""
    out_dir = Path(out_dir)
    doc = {
        "format": FORMAT,
        "inputs": inputs,
        "options": options,
        "outputs": {name: file_sha256(out_dir / name) for name in sorted(outputs)},
    }
    write_text(out_dir / NAME, json.dumps(doc, indent=1, sort_keys=True) + "\n")


def reusable_outputs(out_dir: Path, inputs: dict[str, str], options: dict) -> list[str] | None:
    """The recorded outputs when the last run had these inputs and options and every output
    verifies; otherwise None (no manifest, another run, or an output changed since)."""
    out_dir = Path(out_dir)
    try:
        doc = json.loads((out_dir / NAME).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != FORMAT:
        return None
    if doc.get("inputs") != inputs or doc.get("options") != options:
        return None
    outputs = doc.get("outputs")
    if not isinstance(outputs, dict) or not outputs:
        return None
    for name, digest in outputs.items():
        path = out_dir / name
        if not path.is_file() or file_sha256(path) != digest:
            return None
    return sorted(outputs)
