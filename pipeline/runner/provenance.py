"""Provenance of a run: versions, protocol and input hashes, command line, generator seed.

Every report carries it, so a result can be traced to the exact code, protocol and recordings.
"""

from __future__ import annotations

import platform
import shlex
import sys
from importlib.metadata import PackageNotFoundError, version

from pipeline._version import __version__

DEPENDENCIES = (
    "numpy", "scipy", "pandas", "pingouin", "mcap", "protobuf", "zstandard", "matplotlib",
    "jinja2", "weasyprint",
)  # fmt: skip


def package_versions() -> dict[str, str]:
    """Installed version of each base dependency ("not installed" where absent)."""
    out = {}
    for name in DEPENDENCIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "not installed"
    return out


def run_provenance(result, command: list[str] | None = None) -> dict:
    """The provenance dict of a ``RunResult`` (rendered as a table in the report)."""
    study, protocol = result.study, result.protocol
    root = study.root
    inputs = {}
    for path, digest in sorted(result.input_sha256.items()):
        try:
            inputs[str(type(root)(path).relative_to(root))] = digest
        except ValueError:
            inputs[path] = digest
    return {
        "exocompat": __version__,
        "python": f"{platform.python_version()} ({platform.system()} {platform.machine()})",
        "dependencies": package_versions(),
        "protocol": {
            "name": protocol.name,
            "version": protocol.version,
            "file": str(protocol.path),
            "sha256": protocol.sha256,
        },
        "study": {"name": study.name, "folder": str(root)},
        "synthetic": dict(study.synthetic) or "no (recorded data)",
        "command": shlex.join(command if command is not None else sys.argv),
        "inputs_sha256": inputs,
    }
