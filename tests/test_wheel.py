"""The wheel installs anywhere: built, installed non-editable into a fresh virtual environment,
and run from an empty folder outside the repository on its packaged data (issue #29).

The packaged paper cohort is generated (2 subjects) and run, exported to BIDS, and a CSV file is
listed by ``import --list``: every step reads protocols, device models, cohort specs or import
maps that only the wheel's package data can supply there.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

pytestmark = pytest.mark.slow


def _run(argv: list[str], cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    out = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=1200)
    assert out.returncode == 0, f"{' '.join(map(str, argv))} failed:\n{out.stdout}\n{out.stderr}"
    return out


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> Path:
    """The ``exocompat`` script of a fresh venv holding only the wheel and its dependencies."""
    base = tmp_path_factory.mktemp("wheel")
    wheels = base / "dist"
    _run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(ROOT)],
        base,
    )
    (wheel,) = wheels.glob("exocompat-*.whl")
    venv = base / "venv"
    _run([sys.executable, "-m", "venv", str(venv)], base)
    pip = [
        str(venv / "bin" / "python"),
        "-m",
        "pip",
        "install",
        "-q",
        "--disable-pip-version-check",
        "--no-compile",  # no .pyc for every dependency: a third of the install time
    ]
    _run([*pip, "-c", str(ROOT / "constraints.txt"), str(wheel)], base)
    return venv / "bin" / "exocompat"


def test_the_installed_wheel_runs_a_study_from_an_empty_folder(installed, tmp_path):
    work = tmp_path / "empty"
    work.mkdir()
    # PYTHONDONTWRITEBYTECODE off: the venv has no .pyc (installed with --no-compile), and the
    # first command compiles what it imports once for the commands after it.
    dropped = ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONDONTWRITEBYTECODE")
    env = {k: v for k, v in os.environ.items() if k not in dropped}
    exo = str(installed)
    _run([exo, "synth", "--cohort", "paper-cohort", "--subjects", "2", "--seed", "1",
          "--out", "study", "--jobs", "2"], work, env)  # fmt: skip
    run = _run([exo, "run", "study", "--out", "out", "--jobs", "2"], work, env)
    assert "report:" in run.stdout + run.stderr
    assert (work / "out" / "tables" / "stats_kinematics.csv").is_file()
    assert (work / "out" / "tables" / "replication.csv").is_file()  # the packaged reference
    _run([exo, "export", "--to", "bids", "--results", "out", "study", "bids"], work, env)
    assert (work / "bids" / "dataset_description.json").is_file()
    (work / "robot.csv").write_text("time_s,angle_deg\n0.00,1.0\n0.01,2.0\n", encoding="utf-8")
    listed = _run([exo, "import", "--list", "--format", "csv", "robot.csv"], work, env)
    assert "robot.csv: csv, 1 stream(s)" in listed.stdout
    # nothing was read from the repository: the installed package is the one outside it
    where = _run([str(installed.parent / "python"), "-c", "import pipeline; print(pipeline.__file__)"],
                 work, env)  # fmt: skip
    assert not Path(where.stdout.strip()).is_relative_to(ROOT)
