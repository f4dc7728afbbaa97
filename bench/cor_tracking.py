"""CoR tracking against the generator's truth (prints its figures; docs/method.md "CoR tracking").

Usage: python bench/cor_tracking.py [STUDY OUT]   (STUDY from `exocompat synth`, OUT from
`exocompat run STUDY --out OUT`). Without arguments it generates the 8-subject paper cohort for
seeds 1, 2 and 3 under /tmp (in a folder named by the code fingerprint, so another version's
study is never reused), runs the tables only and reports all three: the largest |error| per
quantity and axis (mm, lag in ms), the group medians of result and truth per task and
condition, and the unlocked-vs-locked test of the 3-D dynamic RMS.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import pandas as pd

KEYS = ["subject", "task", "condition", "quantity", "axis"]


def _read(path: Path) -> pd.DataFrame:
    return pd.read_csv(path, keep_default_na=False, na_values=[""], dtype={"axis": str})


def compare(study: Path, out: Path) -> pd.DataFrame:
    """Result and truth rows of cor_tracking.csv side by side, ``error`` in mm or ms."""
    t = _read(study / "ground_truth" / "cor_tracking.csv")
    r = _read(out / "tables" / "cor_tracking.csv")
    m = t.merge(r, on=[*KEYS, "unit"], how="outer", suffixes=("_truth", "_result"))
    scale = m["unit"].map({"mm": 1.0, "s": 1e3})
    m["error"] = (m["value_result"] - m["value_truth"]) * scale
    return m


def report(study: Path, out: Path) -> pd.DataFrame:
    m = compare(study, out)
    missing = int(m["value_result"].isna().sum()), int(m["value_truth"].isna().sum())
    print(f"rows: {len(m)}; missing in result {missing[0]}, in truth {missing[1]}")
    worst = m.groupby(["condition", "quantity", "axis"])["error"].agg(lambda e: e.abs().max())
    print("max |error| (mm; lag_s in ms):")
    print(worst.unstack("axis").round(3).to_string())
    med = m.groupby(["task", "condition", "quantity", "axis"])[["value_truth", "value_result"]]
    print("group medians, 3-D (mm; lag s):")
    print(med.median().xs("3d", level="axis").round(4).to_string())
    s = _read(out / "tables" / "stats_cor_tracking.csv")
    d = s[(s["quantity"] == "dynamic_rms") & (s["axis"] == "3d")]
    print("dynamic_rms 3d unlocked vs locked:")
    print(d[["task", "n", "test", "p", "median_unlocked", "median_locked"]].to_string(index=False))
    return m


def seeds_1_to_3() -> None:
    from pipeline.kinds.shoulder.synth.cohort import generate_study
    from pipeline.runner.cache import code_fingerprint
    from pipeline.runner.study import run_study

    work = Path("/tmp/exocompat-bench") / f"cor-tracking-{code_fingerprint()[:12]}"
    cohort = (
        Path(__file__).resolve().parents[1] / "pipeline/kinds/shoulder/cohorts/paper-cohort.toml"
    )
    every = []
    for seed in (1, 2, 3):
        study, out = work / f"seed{seed}", work / f"seed{seed}-out"
        if not (study / "study.toml").is_file():
            generate_study(cohort, 8, seed, study, force=True, jobs=2)
        t0 = time.perf_counter()
        run_study(study, out, jobs=2, report=False)
        print(f"== paper cohort, 8 subjects, seed {seed} (run {time.perf_counter() - t0:.1f} s)")
        every.append(report(study, out))
    m = pd.concat(every)
    worst = m.groupby(["quantity", "axis"])["error"].agg(lambda e: e.abs().max())
    print("== seeds 1-3: max |error| (mm; lag_s in ms)")
    print(worst.unstack("axis").round(3).to_string())


if __name__ == "__main__":
    if len(sys.argv) == 3:
        report(Path(sys.argv[1]), Path(sys.argv[2]))
    else:
        seeds_1_to_3()
