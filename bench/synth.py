"""Benchmark: generate the 8-subject paper cohort (targets: < 60 s on 2 cores, < 300 MB)."""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

from pipeline.kinds.shoulder.synth.cohort import generate_study

ROOT = Path(__file__).resolve().parent.parent


def main() -> int:
    jobs = int(os.environ.get("JOBS", os.cpu_count() or 1))
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paper-cohort"
        t0 = time.perf_counter()
        generate_study(
            ROOT / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml", 8, 1, out, jobs=jobs
        )
        elapsed = time.perf_counter() - t0
        size = sum(p.stat().st_size for p in out.rglob("*") if p.is_file())
        mcap = sum(p.stat().st_size for p in out.rglob("*.mcap"))
    print(f"synth paper-cohort: 8 subjects, jobs={jobs}: {elapsed:.1f} s (target < 60 s)")
    print(f"  size {size / 1e6:.1f} MB total, {mcap / 1e6:.1f} MB recordings (target < 300 MB)")
    return 0 if elapsed < 60 and size < 300e6 else 1


if __name__ == "__main__":
    sys.exit(main())
