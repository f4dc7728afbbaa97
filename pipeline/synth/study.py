"""The study folder of a generated cohort: clearing a previous one, writing its ``study.toml``.

Shared by every kind's generator: ``--force`` replaces only a study that ``exocompat synth``
wrote (its ``study.toml`` has a ``[synthetic]`` table), and that table records the cohort spec,
the seed and the versions that made it.
"""

from __future__ import annotations

import shutil
import tomllib
from pathlib import Path

from pipeline._version import __version__
from pipeline.config.layout import check_inside
from pipeline.core import toml_write
from pipeline.core.atomic import write_text
from pipeline.core.errors import UsageError
from pipeline.core.labels import subject_problem
from pipeline.synth.spec import CohortSpec


def prepare_out(out: Path, force: bool) -> None:
    if not out.exists() or (out.is_dir() and not any(out.iterdir())):
        return
    study = out / "study.toml"
    if not force:
        raise UsageError(
            f"{out}: exists and is not empty (use --force to replace a generated study)"
        )
    try:
        table = tomllib.loads(study.read_text("utf-8"))
    except (OSError, tomllib.TOMLDecodeError):
        table = {}
    if "synthetic" not in table:
        raise UsageError(
            f"{out}: not a generated study (no study.toml with a [synthetic] table); "
            "--force only replaces studies written by exocompat synth"
        )
    for s in table.get("study", {}).get("subjects", []):
        # Only a subject label (pipeline.core.labels) names a folder to remove, and only a real
        # folder inside ``out``: never a symlink, never a path that resolves elsewhere.
        folder = out / s if subject_problem(s) is None else None
        if folder is not None and folder.is_dir() and not folder.is_symlink():
            check_inside(out, folder)
            shutil.rmtree(folder)
    if (out / "ground_truth").is_dir():
        shutil.rmtree(out / "ground_truth")
    study.unlink()


def write_study_toml(out: Path, spec: CohortSpec, subjects: list[str], seed: int, generator: str):
    """``study.toml`` of a generated study: the protocol, the subjects and a [synthetic] table
    (cohort spec path and sha256, seed, generator and package versions) that marks it generated.
    """
    try:
        rel = spec.path.relative_to(Path.cwd())
    except ValueError:
        rel = spec.path
    document = {
        "study": {
            "name": spec.name,
            "protocol": str(spec.get("cohort", "protocol")),
            "subjects": list(subjects),
        },
        "synthetic": {
            "cohort": rel.as_posix(),
            "cohort_sha256": spec.sha256,
            "seed": int(seed),
            "generator": generator,
            "exocompat_version": __version__,
        },
    }
    # toml_write escapes what an f-string would not (a name with '"', '\\' or a newline)
    write_text(out / "study.toml", toml_write.dumps(document))
