"""Cost of ``import pipeline`` and of the first use of each lazy public name (prints figures).

Each figure is the median of 5 fresh interpreters: ``-X importtime``'s cumulative time of the
``pipeline`` package, then the wall time of the first attribute access that imports a module.
"""

from __future__ import annotations

import statistics
import subprocess
import sys

RUNS = 5
NAMES = ("load_recording", "load_protocol", "Cycles", "analyse_trial", "run_study")


def _import_us() -> float:
    out = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import pipeline"],
        capture_output=True,
        text=True,
        check=True,
    ).stderr
    line = next(x for x in out.splitlines() if x.rstrip().endswith("| pipeline"))
    return float(line.split("|")[1])


def _first_use_ms(name: str) -> float:
    code = (
        "import time, pipeline; t = time.perf_counter(); "
        f"pipeline.{name}; print((time.perf_counter() - t) * 1e3)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return float(out.stdout)


def main() -> None:
    us = statistics.median(_import_us() for _ in range(RUNS))
    print(f"import pipeline: {us / 1e3:.1f} ms cumulative (median of {RUNS})")
    for name in NAMES:
        ms = statistics.median(_first_use_ms(name) for _ in range(RUNS))
        print(f"first pipeline.{name}: {ms:.0f} ms (median of {RUNS})")


if __name__ == "__main__":
    main()
