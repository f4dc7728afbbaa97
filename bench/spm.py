"""Benchmark of the waveform statistics (pipeline.stats.spm): window recovery, false positives,
cost.

1. Window recovery: over 20 seeds of pipeline/kinds/shoulder/cohorts/spm-cohort.toml (8 subjects), the SPM step on
   the generator's noise-free per-subject mean cycles (pipeline.kinds.shoulder.synth.curves) of the curves that
   carry a window; intersection over union of the recovered clusters with the true windows
   (ground_truth/spm_windows.csv's definition) and the errors of their edges (% of the cycle).
2. Measurement path: seed 1 of the SPM cohort generated and run through `exocompat run`; the
   same figures on the pipeline's own spm_clusters.csv, and the cost of the SPM step against the
   rest of the run.
3. Family-wise false-positive rate on pipeline/kinds/shoulder/cohorts/spm-null.toml (no condition effect), with
   exact binomial 95 % intervals. A family is the three paired comparisons of a curve (each at
   the corrected alpha) or, for a muscle, the omnibus SPM{F} at alpha and its three post hoc
   tests; it is a false positive when any of its tests has a cluster. Printed per test, per
   family (with the range its per-test rates imply: the largest one, their independent
   combination, their sum) and pooled.
   - Through `exocompat run` (measurement chain included), every family, over
     --null-pipeline-seeds seeds (about a minute and a half each here).
   - Over --null-seeds seeds, the noise-free curves (pipeline.kinds.shoulder.synth.curves) of NULL_FAMILIES.
     Calibration of each test alone at uncorrected alpha on the same curves: the parametric
     (RFT) test, its permutation counterpart, and how often |t| exceeds the one-point (0-D)
     critical t anywhere; the RFT smoothness (FWHM) and the share of the paired differences'
     variance in their first principal component; and, as the reference where RFT's
     assumptions hold, the RFT test on smooth Gaussian null fields of that FWHM.

4. Cost of the RFT critical threshold (spm1d's Nelder-Mead search, rft1d.prob.isf) against
   pipeline.stats.rft's, which runs the same search on an objective without scipy.stats'
   per-call overhead: every parametric SPM{t} and SPM{F} of the SPM cohort's noise-free curves
   (--threshold-seeds seeds), thresholds asserted equal (==), time per search and per
   objective evaluation. Here (2 shared cores, load ~2): 23.8 -> 1.7 ms a search, 315 -> 12 us
   an evaluation; on the 8-subject paper cohort the SPM step's 97 searches went from 4.1 s to
   0.3 s (cProfile) and its statistics step (kind.cohort, serial) from 6.4 s to 3.2 s.
   Section 2 on the same machine: the SPM step (cohort_spm, with group_curves) 4.2 -> 1.1 s
   (median of 3), the run 8.8 -> 7.3 s (48 % -> 16 % of it).

Run: .venv/bin/python bench/spm.py [--seeds 20] [--null-seeds 100] [--null-pipeline-seeds 1]
     [--null-pipeline-log FILE]   (resumable: seeds already in FILE are not run again)
     [--threshold-seeds 1]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.stats import binomtest
from scipy.stats import t as t_dist
from spm1d import rft1d, stats

from pipeline.kinds import load_protocol
from pipeline.kinds.shoulder import trial as analysis
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.synth.cohort import generate_study
from pipeline.kinds.shoulder.synth.curves import truth_curves
from pipeline.kinds.shoulder.synth.windows import load_windows, truth_rows
from pipeline.runner.study import run_study
from pipeline.stats import rft
from pipeline.stats.spm import (
    OMNIBUS,
    SpmSettings,
    _curves,
    _one_response_per_cell,
    _stack,
    anova1rm,
    corrected_alpha,
    paired_t,
    spm_families,
    spm_tables,
)
from pipeline.synth.spec import load_cohort_spec

PAIRS = PAPER.pairs  # the shoulder kind's condition pairs

REPO = Path(__file__).resolve().parents[1]
SPM_COHORT = REPO / "pipeline/kinds/shoulder/cohorts/spm-cohort.toml"
NULL_COHORT = REPO / "pipeline/kinds/shoulder/cohorts/spm-null.toml"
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
#: Per-seed diagnostics of a comparison in the calibration run (prefixes of its columns).
DIAGNOSTICS = ("perm", "0d", "fwhm", "pc1")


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
        clusters, _, _ = spm_tables(*_subset(traj, emg, families), s, vocabulary=PAPER)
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


def rate(hits: int, n: int) -> str:
    """``hits / n`` with its exact (Clopper-Pearson) binomial 95 % interval."""
    ci = binomtest(hits, n).proportion_ci(0.95)
    return f"{hits / n:.3f} [{ci.low:.3f}, {ci.high:.3f}]"


def _hits(clusters: pd.DataFrame) -> pd.Series:
    """Per (task, quantity, axis, muscle, comparison): whether it has a cluster."""
    c = clusters.fillna({"axis": "", "muscle": ""})
    return c.groupby([*KEYS, "comparison"], sort=False)["start_pct"].apply(
        lambda v: v.notna().any()
    )


def report_rates(
    tests: pd.DataFrame, n: int, s: SpmSettings, label: str, per_test: bool = True
) -> None:
    """Per test (``per_test``), per family and pooled false-positive rates of ``tests`` (one
    column per test, one row per seed: had a cluster), against what the per-test rates imply
    for a family; without ``per_test``, the per-test rates pooled over paired tests and omnibus."""
    a = corrected_alpha(s.alpha, len(PAIRS), s.correction)
    print(f"{label}: {n} seeds, alpha {s.alpha}, {s.correction} alpha {a:.4f} per comparison")
    family_hits = 0
    for fam, cols in tests.T.groupby(level=[0, 1, 2, 3], sort=False):
        name = " ".join(v for v in fam if v)
        per = cols.T
        for (*_, comparison), col in per.items() if per_test else ():
            at = s.alpha if comparison == OMNIBUS else a
            print(f"  {name} {comparison}: rate {rate(int(col.sum()), n)} (tested at {at:.4f})")
        fw = int(per.any(axis=1).sum())
        family_hits += fw
        indep = 1.0 - np.prod(1.0 - per.mean().to_numpy())
        print(
            f"  {name} family (any cluster): FWER {rate(fw, n)}; from its per-test rates: "
            f"at least {per.mean().max():.3f} (one test), {indep:.3f} if independent, at most "
            f"{per.mean().sum():.3f} (sum); with every test at its nominal alpha: "
            f"{_nominal(per.columns, s.alpha, a):.3f} if independent"
        )
    fams = tests.T.groupby(level=[0, 1, 2, 3]).ngroups
    print(f"  pooled FWER over {fams * n} family tests: {rate(family_hits, fams * n)}")
    omni = [c for c in tests.columns if c[-1] == OMNIBUS]
    for kind, cols in (("paired SPM{t}", tests.columns.difference(omni)), ("SPM{F}", omni)):
        if len(cols):
            hits = int(tests[cols].to_numpy().sum())
            print(f"  per test, pooled over {len(cols) * n} {kind}: {rate(hits, len(cols) * n)}")


def _nominal(columns, alpha: float, a: float) -> float:
    """A family's FWER if each of its tests held its nominal alpha and they were independent."""
    return 1.0 - np.prod([1.0 - (alpha if c[-1] == OMNIBUS else a) for c in columns])


def _seed_hits(seed: int) -> pd.Series | None:
    """One null seed generated and run through `exocompat run`: which tests had a cluster;
    None when the generator cannot simulate the seed (its robot model raises ValueError)."""
    with tempfile.TemporaryDirectory() as tmp:
        study, out = Path(tmp) / "study", Path(tmp) / "out"
        try:
            generate_study(NULL_COHORT, SUBJECTS, seed, study, jobs=2)
        except ValueError as e:
            print(f"null, through the pipeline: seed {seed} not generated: {e}", flush=True)
            return None
        result = run_study(study, out, jobs=2, use_cache=False, report=False)
    return _hits(result.tables["spm_clusters.csv"])


def _read_log(log: Path) -> dict[int, dict | None]:
    """Seeds already run (JSON lines of {seed, hits}: test key joined by '|' -> bool)."""
    if not log.is_file():
        return {}
    done = {}
    for line in log.read_text().splitlines():
        if line.strip():
            row = json.loads(line)
            done[row["seed"]] = row["hits"]
    return done


def bench_null_pipeline(n_seeds: int, s: SpmSettings, log: Path | None = None) -> None:
    """Null cohort seeds 1..``n_seeds`` through `exocompat run` (measurement chain included):
    every family. With ``log``, each seed's result is appended to that JSON-lines file as it
    finishes and seeds already in it are not run again, so a long run can be resumed.

    A seed the generator cannot simulate (e.g. a GH centre out of the locked chain's reach) is
    reported and left out of the rates.
    """
    done = _read_log(log) if log is not None else {}
    for seed in range(1, n_seeds + 1):
        if seed in done:
            continue
        hits = _seed_hits(seed)
        done[seed] = None if hits is None else {"|".join(k): bool(v) for k, v in hits.items()}
        if log is not None:
            with log.open("a") as f:
                f.write(json.dumps({"seed": seed, "hits": done[seed]}) + "\n")
        print(f"null, through the pipeline: seed {seed} done", flush=True)
    rows = [
        pd.Series({tuple(k.split("|")): v for k, v in h.items()})
        for seed, h in sorted(done.items())
        if seed <= n_seeds and h is not None
    ]
    skipped = [seed for seed, h in sorted(done.items()) if seed <= n_seeds and h is None]
    if skipped:
        print(f"null, through the pipeline: seeds not generated: {skipped}")
    if rows:
        label = "null, through the pipeline"
        report_rates(pd.DataFrame(rows), len(rows), s, label, per_test=False)


def calibration(y: np.ndarray, kinematic: bool, alpha: float, s: SpmSettings) -> dict:
    """Each test of one family's curves ``y`` (n, 3, points) alone, at uncorrected ``alpha``.

    Per comparison: a cluster of the parametric (RFT) and of the permutation SPM{t}; whether
    |t| exceeds the one-point (0-D) critical t anywhere; the RFT smoothness (FWHM, nodes); the
    share of the paired differences' variance in their first principal component. For EMG also
    the parametric omnibus SPM{F}.
    """
    skip = 1 if kinematic else 0
    out = {}
    if not kinematic:
        out[OMNIBUS] = bool(anova1rm(y, alpha, parametric=True, s=s).clusters)
    for first, second in PAIRS:
        i, j = PAPER.condition.index(first), PAPER.condition.index(second)
        res = paired_t(y[:, i], y[:, j], alpha, parametric=True, s=s, skip=skip)
        perm = paired_t(y[:, i], y[:, j], alpha, parametric=False, s=s, skip=skip)
        d = (y[:, j] - y[:, i])[:, skip:]
        sv = np.linalg.svd(d - d.mean(axis=0), compute_uv=False) ** 2
        one_point = t_dist.isf(alpha / 2, d.shape[0] - 1)
        c = f"{first}-{second}"
        out[c] = bool(res.clusters)
        out[f"perm {c}"] = bool(perm.clusters)
        out[f"0d {c}"] = bool(np.nanmax(np.abs(res.statistic)) > one_point)
        out[f"fwhm {c}"] = float(stats.ttest_paired(y[:, j, skip:], y[:, i, skip:]).fwhm)
        out[f"pc1 {c}"] = float(sv[0] / sv.sum())
    return out


def ideal_rate(n_fields: int, fwhm: float, alpha: float) -> int:
    """Rejections of spm1d's two-tailed one-sample SPM{t} on ``n_fields`` samples of null smooth
    Gaussian fields (SUBJECTS x 100 nodes, ``fwhm`` nodes): where RFT's assumptions hold."""
    np.random.seed(0)  # noqa: NPY002 (rft1d.randn1d draws from numpy's global generator)
    return sum(
        bool(
            stats.ttest(rft1d.randn1d(SUBJECTS, 100, fwhm))
            .inference(alpha, two_tailed=True, interp=True)
            .h0reject
        )
        for _ in range(n_fields)
    )


def bench_null(n_seeds: int, s: SpmSettings, n_ideal: int) -> None:
    """The NULL_FAMILIES over ``n_seeds`` seeds of the null cohort's noise-free curves: the
    pipeline's tests (per test, family, pooled) and each test's calibration at uncorrected α."""
    tasks = sorted({f[0] for f in NULL_FAMILIES})
    pipe, calib, t0 = [], [], time.perf_counter()
    for seed in range(1, n_seeds + 1):
        traj, emg = truth_curves(NULL_COHORT, SUBJECTS, seed, tasks=tasks)
        traj, emg = _subset(traj, emg, NULL_FAMILIES)
        pipe.append(_hits(spm_tables(traj, emg, s, vocabulary=PAPER)[0]))
        row = {}
        for task, quantity, axis, muscle in NULL_FAMILIES:
            kin = quantity != "emg"
            g = (
                traj[(traj.task == task) & (traj.quantity == quantity) & (traj.axis == axis)]
                if kin
                else emg[(emg.task == task) & (emg.muscle == muscle)]
            )
            y = _curves(g, "mean" if kin else "mean_pct_mvc", PAPER.condition)[0]
            for k, v in calibration(y, kin, s.alpha, s).items():
                row[(task, quantity, axis, muscle, k)] = v
        calib.append(row)
    cost = (time.perf_counter() - t0) / n_seeds
    report_rates(pd.DataFrame(pipe), n_seeds, s, "null, noise-free curves, pipeline tests")
    cal = pd.DataFrame(calib)
    is_test = [not str(c[-1]).startswith(DIAGNOSTICS) for c in cal.columns]
    print(
        f"calibration, each test alone at uncorrected alpha {s.alpha}: parametric (RFT); "
        "permutation (same curves); |t| above the one-point (0-D) critical t anywhere:"
    )
    for c in cal.columns[is_test]:
        task, quantity, axis, muscle, comparison = c
        name = " ".join(v for v in (task, quantity, axis, muscle) if v)
        extra = ""
        if comparison != OMNIBUS:
            col = {k: cal[(*c[:4], f"{k} {comparison}")] for k in DIAGNOSTICS}
            extra = (
                f"; permutation {rate(int(col['perm'].sum()), n_seeds)}"
                f"; 0-D {rate(int(col['0d'].sum()), n_seeds)}"
                f"; FWHM median {col['fwhm'].median():.1f} nodes"
                f"; first component {100 * col['pc1'].median():.0f} % of variance"
            )
        print(f"  {name} {comparison}: RFT {rate(int(cal[c].sum()), n_seeds)}{extra}")
    for label, prefix in (("RFT", ""), ("permutation", "perm "), ("0-D", "0d ")):
        cols = [c for c in cal.columns if c[-1] in {f"{prefix}{f}-{t}" for f, t in PAIRS}]
        hits = int(cal[cols].to_numpy().sum())
        print(f"  all paired SPM{{t}}, {label}: {rate(hits, len(cols) * n_seeds)}")
    fw = [cal[c].median() for c in cal.columns if c[1] != "emg" and c[-1].startswith("fwhm ")]
    if n_ideal:
        fwhm = float(np.median(fw))
        hits = ideal_rate(n_ideal, fwhm, s.alpha)
        print(
            f"  reference: smooth Gaussian null fields ({SUBJECTS} x 100 nodes, the kinematic "
            f"median FWHM {fwhm:.1f}): "
            f"{rate(hits, n_ideal)} over {n_ideal} fields"
        )
    print(f"  {cost:.2f} s per seed")


def _threshold_cases(n_seeds: int, s: SpmSettings) -> list:
    """The parametric SPM objects and one-tailed alphas whose threshold the SPM step searches:
    each curve's three paired SPM{t} (corrected alpha, halved: two-tailed) and each muscle's
    SPM{F} (alpha), on the SPM cohort's noise-free curves."""
    a = corrected_alpha(s.alpha, len(PAIRS), s.correction)
    cases = []
    for seed in range(1, n_seeds + 1):
        traj, emg = truth_curves(SPM_COHORT, SUBJECTS, seed)
        families = spm_families(traj, emg, PAPER)[0]
        for f in families:
            for first, second in PAIRS:
                i, j = f.conditions.index(first), f.conditions.index(second)
                ti = stats.ttest_paired(f.y[:, j, f.skip :], f.y[:, i, f.skip :])
                cases.append((ti, 0.5 * a))
            if f.emg:
                anova = partial(stats.anova1rm, *_stack(f.y))
                cases.append((_one_response_per_cell(anova), s.alpha))
    return cases


def bench_threshold(n_seeds: int, s: SpmSettings) -> None:
    """spm1d's threshold search against pipeline.stats.rft's on the SPM step's cases."""
    cases = _threshold_cases(n_seeds, s)
    t0 = time.perf_counter()
    ref = [type(spm)._isf(spm, a, True) for spm, a in cases]
    t1 = time.perf_counter()
    got = [rft.spm_isf(spm, a, True) for spm, a in cases]
    t2 = time.perf_counter()
    same = sum(g == r for g, r in zip(got, ref, strict=True))
    u = np.linspace(2.0, 8.0, 500)
    spm, _ = cases[0]
    df, res = (1, spm.df[1]), tuple(spm.resels)
    t3 = time.perf_counter()
    slow = [rft1d.prob.rft(1, 0, "T", x, df, res, 1, float(spm.Q))[0] for x in u]
    t4 = time.perf_counter()
    p_max = rft.field_max_p("T", df, res, float(spm.Q))
    fast = [p_max(x) for x in u]
    t5 = time.perf_counter()
    print(
        f"RFT threshold, {len(cases)} searches of the SPM cohort ({n_seeds} seed(s)): equal "
        f"(==) {same}/{len(cases)}; spm1d {1e3 * (t1 - t0) / len(cases):.1f} ms a search, "
        f"pipeline.stats.rft {1e3 * (t2 - t1) / len(cases):.2f} ms; one objective evaluation "
        f"{1e6 * (t4 - t3) / u.size:.0f} -> {1e6 * (t5 - t4) / u.size:.1f} us "
        f"(equal: {slow == fast})"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--null-seeds", type=int, default=100)
    ap.add_argument("--null-pipeline-seeds", type=int, default=1, help="null seeds, full run")
    ap.add_argument(
        "--null-pipeline-log",
        type=Path,
        help="JSON-lines file of per-seed results: appended as seeds finish, resumed from",
    )
    ap.add_argument("--ideal-fields", type=int, default=300, help="Gaussian reference fields")
    ap.add_argument("--no-pipeline", action="store_true", help="skip the full-pipeline run")
    ap.add_argument("--threshold-seeds", type=int, default=1, help="RFT threshold cost (0: skip)")
    args = ap.parse_args()
    s = settings()
    if args.seeds:
        bench_recovery(args.seeds, s)
    if not args.no_pipeline:
        bench_pipeline(s)
    if args.null_pipeline_seeds:
        bench_null_pipeline(args.null_pipeline_seeds, s, args.null_pipeline_log)
    if args.null_seeds:
        bench_null(args.null_seeds, s, args.ideal_fields)
    if args.threshold_seeds:
        bench_threshold(args.threshold_seeds, s)


if __name__ == "__main__":
    main()
