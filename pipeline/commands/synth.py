"""Generate a synthetic study folder (recordings and ground truth) from a cohort spec.

The generator is a forward model of subjects, the NESM-γ exoskeleton and the sensors; each
cohort writes its ground truth beside the recordings (README, data/synthetic/). Same spec and seed give byte-identical files.
"""

from __future__ import annotations

import os
import sys
import time

from pipeline import kinds
from pipeline.core.errors import UsageError

HELP = "generate a synthetic study (recordings + ground truth) from a cohort spec"


def add_arguments(parser) -> None:
    parser.add_argument(
        "--cohort",
        required=True,
        help="cohort spec: a TOML path, or the name of one shipped with a kind (paper-cohort, "
        "test-cohort, spm-cohort, spm-null, armswing-bench)",
    )
    parser.add_argument(
        "--subjects", type=int, default=None, help="number of subjects (default: the spec's)"
    )
    parser.add_argument("--seed", type=int, default=1, help="master seed (default 1)")
    parser.add_argument("--out", required=True, help="study folder to write")
    parser.add_argument("--force", action="store_true", help="replace a previously generated study")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="worker processes")


def run(args) -> int:
    from pipeline.synth.spec import load_cohort_spec

    for name in ("seed", "jobs"):
        if getattr(args, name) < (0 if name == "seed" else 1):
            raise UsageError(f"--{name} must be at least {0 if name == 'seed' else 1}")
    if args.subjects is not None and args.subjects < 1:
        raise UsageError(f"--subjects must be at least 1, got {args.subjects}")
    spec = load_cohort_spec(kinds.resolve_cohort_path(args.cohort))
    n = args.subjects if args.subjects is not None else int(spec.num("cohort", "subjects"))
    t0 = time.perf_counter()

    def progress(line: str) -> None:
        print(f"synth: {line}", file=sys.stderr, flush=True)

    kind = study_kind(spec)
    kind.generate(spec, n, args.seed, args.out, force=args.force, jobs=args.jobs, progress=progress)
    print(
        f"synth: wrote {n} subjects to {args.out} in {time.perf_counter() - t0:.1f} s",
        file=sys.stderr,
    )
    return 0


def study_kind(spec):
    """The study kind a cohort spec's ``[cohort] kind`` names (default: the reference study's),
    when that kind has a generator; UsageError otherwise."""
    name = spec.get("cohort", "kind", default=kinds.DEFAULT)
    try:
        kind = kinds.get(name)
    except KeyError as exc:
        raise UsageError(f"{spec.path}:cohort.kind: {exc.args[0]}") from None
    if kind.generate is None:
        raise UsageError(f"{spec.path}:cohort.kind: study kind {name!r} has no generator")
    return kind
