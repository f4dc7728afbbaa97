"""bench/run.py --before REV: which of REV's requirements this virtual environment meets."""

from __future__ import annotations

import importlib.util
import json
import subprocess
from importlib import metadata
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def run():
    spec = importlib.util.spec_from_file_location("bench_run", REPO / "bench" / "run.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def write_pyproject(tmp_path: Path, deps: list[str], python: str = ">=3.11", extras=None) -> Path:
    lines = ["[project]", 'name = "rev"', f"requires-python = {json.dumps(python)}"]
    lines.append(f"dependencies = {json.dumps(deps)}")  # a JSON list of strings is TOML
    if extras:
        lines.append("[project.optional-dependencies]")
        lines += [f"{k} = {json.dumps(v)}" for k, v in extras.items()]
    path = tmp_path / "pyproject.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_met_requirements_pass_and_unmet_ones_are_named(run, tmp_path):
    numpy = metadata.version("numpy")
    path = write_pyproject(
        tmp_path,
        [
            "numpy>=1.0",
            "numpy>=999",
            "no-such-package-exocompat>=1",
            'scipy>=999; python_version < "3.0"',  # marker false here: not required
        ],
        extras={"big": ["scipy>=999"], "small": ["scipy>=1.0"]},
    )
    base = [f"numpy>=999 (installed: {numpy})", "no-such-package-exocompat>=1 (not installed)"]
    assert run.unmet_requirements(path) == base
    scipy = metadata.version("scipy")
    assert run.unmet_requirements(path, ("small",)) == base  # a met extra adds nothing
    assert run.unmet_requirements(path, ("big", "none")) == [
        "extra 'none' (not defined by REV's pyproject.toml)",
        f"numpy>=999 (installed: {numpy})",
        "no-such-package-exocompat>=1 (not installed)",
        f"scipy>=999 (installed: {scipy})",
    ]


def test_python_version_and_this_trees_own_requirements(run, tmp_path):
    assert run.unmet_requirements(write_pyproject(tmp_path, [], python=">=99"))[0].startswith(
        "requires-python >=99 (this interpreter: 3."
    )
    # This tree's pyproject.toml is met by its own venv (make install): a REV with the same
    # requirements, or looser ones, runs.
    assert run.unmet_requirements(REPO / "pyproject.toml") == []


def test_pins_that_differ_from_the_installed_versions(run, tmp_path):
    numpy = metadata.version("numpy")
    pins = tmp_path / "constraints.txt"
    pins.write_text(
        f"# comment\nnumpy=={numpy}\nscipy==0.1  # old\nno-such-package-exocompat==1\npandas>=1\n\n"
    )
    assert run.other_pins(pins) == [f"scipy==0.1 (installed: {metadata.version('scipy')})"]


def test_extract_writes_revs_tracked_files(run, tmp_path):
    git = ["git", "-C", str(REPO)]
    sha = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, check=True)
    shown = subprocess.run([*git, "show", "HEAD:pyproject.toml"], capture_output=True, check=True)
    assert run.extract("HEAD", tmp_path) == sha.stdout.strip()
    assert (tmp_path / "tree" / "pyproject.toml").read_bytes() == shown.stdout
    assert [p.name for p in tmp_path.iterdir()] == ["tree"]  # nothing left beside it
