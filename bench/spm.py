"""Benchmark of the waveform statistics (pipeline.stats.spm): window recovery, false positives,
cost.

1. Window recovery: over 20 seeds of data/synthetic/spm-cohort.toml (8 subjects), the SPM step on
   the generator's noise-free per-subject mean cycles (pipeline.synth.curves) of the curves that
   carry a window; intersection over union of the recovered clusters with the true windows
   (ground_truth/spm_windows.csv's definition) and the errors of their edges (% of the cycle).
2. Measurement path: seed 1 of the SPM cohort generated and run through `exocompat run`; the
   same figures on the pipeline's own spm_clusters.csv, and the cost of the SPM step against the
   rest of the run.
3. Family-wise false-positive rate: seed 1 of the null cohort through `exocompat run` (every
   family), and over 100 seeds of data/synthetic/spm-null.toml (no condition
   effect), the SPM step on the noise-free curves of a subset of families (NULL_FAMILIES); a
   family is a false positive when any of its comparisons has a cluster.

Run: .venv/bin/python bench/spm.py [--seeds 20] [--null-seeds 100]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline import analysis
from pipeline.protocol import load_protocol
from pipeline.stats.spm import SpmSettings, spm_tables
from pipeline.study import run_study
from pipeline.synth.cohort import generate_study
from pipeline.synth.curves import truth_curves
from pipeline.synth.spec import load_cohort_spec
from pipeline.synth.windows import load_windows, truth_rows

REPO = Path(__file__).resolve().parents[1]
SPM_COHORT = REPO / "data/synthetic/spm-cohort.toml"
NULL_COHORT = REPO / "data/synthetic/spm-null.toml"
SUBJECTS = 8
#: Families of the false-positive run (task, quantity, axis, muscle): two kinematic curves
#: (three comparisons each) and one EMG muscle (omnibus + three post hoc), of one task; each
#: costs about 1 s per seed, so 100 seeds of these three fit in about 5 minutes here.
NULL_FAMILIES = (
    ("abd-frontal", "delta_gh", "y", ""),
    ("abd-frontal", "delta_gh", "z", ""),
    ("abd-frontal", "emg", "", "MD"),
)
KEYS = ["task", "quantity", "axis", "muscle"]


def settings() -> SpmSettings:
    st = load_protocol("nesm-gamma").statistics
    return SpmSettings(st.alpha, st.spm.correction, st.spm.permutations, st.spm.seed)


def true_windows(spec_path: Path) -> pd.DataFrame:
    spec = load_cohort_spec(spec_path)
    p = load_protocol(spec.get("cohort", "protocol"))
    return pd.DataFrame(
        truth_rows(load_windows(spec, p.tasks, p.conditions, p.devices.emg.muscles))
    )


def _subset(traj: pd.DataFrame, emg: pd.DataFrame, families) -> tuple[pd.DataFrame, pd.DataFrame]:
    """The curves of ``families`` only (task, quantity, axis, muscle)."""
    kin = {(t, q, a) for t, q, a, _ in families if q != "emg"}
    mus = {(t, m) for t, q, _, m in families if q == "emg"}
    tk = traj[
        [(t, q, a) in kin for t, q, a in zip(traj.task, traj.quantity, traj.axis, strict=True)]
    ]
    te = emg[[(t, m) in mus for t, m in zip(emg.task, emg.muscle, strict=True)]]
    return tk, te


def interval_iou(found: list[tuple[float, float]], lo: float, hi: float) -> float:
    """IoU of the union of ``found`` intervals with [lo, hi] (% of the cycle)."""
    grid = np.linspace(0.0, 100.0, 100001)
    a = np.zeros(grid.size, dtype=bool)
    for s, e in found:
        a |= (grid >= s) & (grid <= e)
    b = (grid >= lo) & (grid <= hi)
    union = (a | b).sum()
    return float((a & b).sum() / union) if union else float("nan")


def recovery(clusters: pd.DataFrame, windows: pd.DataFrame) -> list[dict]:
    """Per true window: IoU and the start / end errors (% of the cycle, NaN: nothing found)."""
    c = clusters.fillna({"axis": "", "muscle": ""})
    out = []
    for w in windows.itertuples():
        sel = c[
            (c.task == w.task) & (c.quantity == w.quantity) & (c.axis == w.axis)
            & (c.muscle == w.muscle) & (c.comparison == w.comparison)
        ].dropna(subset=["start_pct"])  # fmt: skip
        found = list(zip(sel.start_pct, sel.end_pct, strict=True))
        out.append(
            {
                "window": f"{w.task} {w.quantity} {w.axis}{w.muscle} {w.comparison}",
                "iou": interval_iou(found, w.start_pct, w.end_pct),
                "start_err": abs(min(s for s, _ in found) - w.start_pct) if found else np.nan,
                "end_err": abs(max(e for _, e in found) - w.end_pct) if found else np.nan,
            }
        )
    return out


def summarise(rows: list[dict], label: str) -> None:
    r = pd.DataFrame(rows)
    for window, g in r.groupby("window", sort=False):
        edges = pd.concat([g.start_err, g.end_err])
        print(
            f"{label} {window}: IoU median {g.iou.median():.3f} (min {g.iou.min():.3f}), "
            f"edge error median {edges.median():.2f} %, max {edges.max():.2f} %, "
            f"within 5 %: {(edges <= 5).sum()}/{edges.size}"
        )


def bench_recovery(n_seeds: int, s: SpmSettings) -> None:
    windows = true_windows(SPM_COHORT)
    families = {tuple(r) for r in windows[KEYS].itertuples(index=False)}
    tasks = sorted({f[0] for f in families})
    rows, t_curves, t_spm = [], 0.0, 0.0
    for seed in range(1, n_seeds + 1):
        t0 = time.perf_counter()
        traj, emg = truth_curves(SPM_COHORT, SUBJECTS, seed, tasks=tasks)
        t1 = time.perf_counter()
        clusters, _, _ = spm_tables(*_subset(traj, emg, families), s)
        t_spm += time.perf_counter() - t1
        t_curves += t1 - t0
        rows += recovery(clusters, windows)
    summarise(rows, f"truth curves, {n_seeds} seeds:")
    print(f"  cost per seed: curves {t_curves / n_seeds:.2f} s, SPM {t_spm / n_seeds:.2f} s")


def bench_pipeline(s: SpmSettings) -> None:
    windows = true_windows(SPM_COHORT)
    with tempfile.TemporaryDirectory() as tmp:
        study, out = Path(tmp) / "study", Path(tmp) / "out"
        t0 = time.perf_counter()
        generate_study(SPM_COHORT, SUBJECTS, 1, study, jobs=2)
        t1 = time.perf_counter()
        result = run_study(study, out, jobs=2, use_cache=False, report=False)
        t2 = time.perf_counter()
        spm_runs = []
        for _ in range(3):
            t3 = time.perf_counter()
            tables, _ = analysis.cohort_spm(result.tables, result.protocol)
            spm_runs.append(time.perf_counter() - t3)
    summarise(recovery(tables["spm_clusters.csv"], windows), "pipeline, seed 1:")
    t_spm = float(np.median(spm_runs))
    run = t2 - t1
    print(
        f"  synth {t1 - t0:.1f} s; run (tables, no report) {run:.1f} s of which the SPM step "
        f"{t_spm:.1f} s (median of 3) = {100 * t_spm / run:.0f} % of the run, "
        f"{t_spm / (run - t_spm):.2f} x the rest"
    )


def bench_null_pipeline() -> None:
    """Seed 1 of the null cohort through `exocompat run`: families with any cluster."""
    with tempfile.TemporaryDirectory() as tmp:
        study, out = Path(tmp) / "study", Path(tmp) / "out"
        generate_study(NULL_COHORT, SUBJECTS, 1, study, jobs=2)
        result = run_study(study, out, jobs=2, use_cache=False, report=False)
    c = result.tables["spm_clusters.csv"].fillna({"axis": "", "muscle": ""})
    fams = c.groupby(KEYS)["start_pct"].apply(lambda v: v.notna().any())
    hit = fams[fams]
    print(
        f"null, pipeline seed 1: {int(fams.sum())} of {fams.size} families with a cluster "
        f"(expected about {result.protocol.statistics.alpha * fams.size:.1f} at alpha): "
        + ", ".join(" ".join(v for v in k if v) for k in hit.index)
    )


def bench_null(n_seeds: int, s: SpmSettings) -> None:
    tasks = sorted({f[0] for f in NULL_FAMILIES})
    hits = {f: 0 for f in NULL_FAMILIES}
    omnibus_hits, t_total = 0, time.perf_counter()
    for seed in range(1, n_seeds + 1):
        traj, emg = truth_curves(NULL_COHORT, SUBJECTS, seed, tasks=tasks)
        clusters, _, _ = spm_tables(*_subset(traj, emg, NULL_FAMILIES), s)
        found = clusters.dropna(subset=["start_pct"]).fillna({"axis": "", "muscle": ""})
        for f in NULL_FAMILIES:
            fam = found[(found[KEYS].astype(str) == list(f)).all(axis=1)]
            hits[f] += int(not fam.empty)
            omnibus_hits += int((fam.comparison == "omnibus").any())
    t_total = time.perf_counter() - t_total
    rates = {f: h / n_seeds for f, h in hits.items()}
    for f, r in rates.items():
        print(f"null, {n_seeds} seeds: family {' '.join(v for v in f if v)}: FWER {r:.3f}")
    n_emg = sum(f[1] == "emg" for f in NULL_FAMILIES)
    pooled = sum(hits.values()) / (n_seeds * len(NULL_FAMILIES))
    print(
        f"null: pooled FWER {pooled:.3f} over {n_seeds * len(NULL_FAMILIES)} family tests "
        f"(alpha {s.alpha}); EMG omnibus alone {omnibus_hits / (n_seeds * n_emg):.3f}; "
        f"{t_total / n_seeds:.2f} s per seed"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--null-seeds", type=int, default=100)
    ap.add_argument("--no-pipeline", action="store_true", help="skip the full-pipeline run")
    args = ap.parse_args()
    s = settings()
    if args.seeds:
        bench_recovery(args.seeds, s)
    if not args.no_pipeline:
        bench_pipeline(s)
        bench_null_pipeline()
    if args.null_seeds:
        bench_null(args.null_seeds, s)


if __name__ == "__main__":
    main()
