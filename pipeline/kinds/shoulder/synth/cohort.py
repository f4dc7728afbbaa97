"""Generate a synthetic study folder (recordings + ground truth), or only its truth tables.

``generate_study`` writes ``OUT/sub-XX/*.mcap``, ``OUT/study.toml`` and ``OUT/ground_truth/``;
``truth_tables`` computes the same truth tables in memory without simulating the sensors (the
fast path used by tests and for tuning a cohort spec). Subjects are independent and run in a
process pool; results are gathered in subject order, so the output does not depend on ``jobs``.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

from pipeline.config.layout import check_inside
from pipeline.core.atomic import write_csv, write_text
from pipeline.core.errors import UsageError
from pipeline.core.rotations import matrix_to_quat
from pipeline.kinds.shoulder.protocol import load as load_protocol
from pipeline.kinds.shoulder.synth import io as synth_io
from pipeline.kinds.shoulder.synth import trials, windows
from pipeline.kinds.shoulder.synth.subject import draw_subject
from pipeline.kinds.shoulder.tables import make_table
from pipeline.synth.spec import CohortSpec, load_cohort_spec
from pipeline.synth.study import prepare_out, write_study_toml

GENERATOR = "exocompat-synth/1"
FAULT_KINDS = (
    "tracker-dropout",
    "emg-detached",
    "emg-saturation",
    "emg-dropped-blocks",
    "missing-trial",
    "truncated-file",
    "missing-sync-event",
)


@dataclass
class SubjectResult:
    label: str
    rows: dict = field(default_factory=dict)  # table name -> list of row dicts
    log: str = ""


def _check_faults(spec: CohortSpec) -> None:
    for i, f in enumerate(spec.faults()):
        kind = f.get("kind")
        if kind not in FAULT_KINDS:
            raise UsageError(f"{spec.path}:faults[{i}].kind: {kind!r} is not one of {FAULT_KINDS}")
        for key in ("subject", "trial"):
            if not isinstance(f.get(key), str):
                raise UsageError(f"{spec.path}:faults[{i}].{key}: missing (a string)")


def run_subject(spec_path: str, seed: int, index: int, out: str | None) -> SubjectResult:
    """Generate one subject: all trials (written under ``out`` unless None) and its truth rows."""
    spec = load_cohort_spec(spec_path)
    protocol = load_protocol(spec.get("cohort", "protocol"))
    subj = draw_subject(spec, protocol, seed, index)
    faults = tuple(f for f in spec.faults() if f.get("subject") == subj.label)
    ctx = trials.Context(spec, protocol, seed, subj, faults)
    sensors = out is not None
    res = SubjectResult(subj.label)
    rows = {
        k: []
        for k in (
            "sync",
            "calibration",
            "kinematics",
            "emg_peaks",
            "emg_mvc",
            "cycles",
            "faults",
            "field_generator",
            "subjects",
            "cor_tracking",
        )
    }
    done: list[trials.TrialData] = []
    mvc = {}
    for m in protocol.devices.emg.muscles:
        td = trials.mvc_trial(ctx, m, sensors=sensors)
        mvc.update(td.mvc)
        done.append(td)
    if sensors:
        done += [trials.calib_trial(ctx), trials.cor_trial(ctx)]
    for task in protocol.tasks:
        means = {}
        for cond in protocol.conditions:
            td = trials.task_trial(ctx, task, cond, sensors=sensors)
            means[cond] = td.mean_cycle
            for m, v in td.emg_peaks.items():
                rows["emg_peaks"].append(
                    {
                        "subject": subj.label,
                        "task": task,
                        "condition": cond,
                        "muscle": m,
                        "peak_pct_mvc": v / mvc[m],
                    }
                )
            done.append(td)
        from pipeline.kinds.shoulder.synth.truth import kinematic_rows

        rows["kinematics"] += kinematic_rows(subj.label, task, means)
    rows["emg_mvc"] = [{"subject": subj.label, "muscle": m, "mvc_v": v} for m, v in mvc.items()]
    rows["calibration"] = trials.calibration_rows(ctx)
    q = matrix_to_quat(subj.T_S_O[:3, :3])
    rows["field_generator"] = [
        {
            "subject": subj.label,
            **{f"T_S_O_{i}{j}": subj.T_S_O[i, j] for i in range(4) for j in range(4)},
            "x_m": subj.T_S_O[0, 3],
            "y_m": subj.T_S_O[1, 3],
            "z_m": subj.T_S_O[2, 3],
            "qw": q[0],
            "qx": q[1],
            "qy": q[2],
            "qz": q[3],
        }
    ]
    rows["subjects"] = [
        {
            "subject": subj.label,
            "height_m": subj.height_m,
            "upper_arm_m": subj.upper_arm_m,
            "gh_radius_mm": subj.gh_radius_m * 1000,
            "p7_m": subj.p7_m,
            **{
                f"emg_gain_{m}_v": g
                for m, g in zip(protocol.devices.emg.muscles, subj.emg_gain_v, strict=True)
            },
        }
    ]
    for td in done:
        rows["sync"] += td.sync_rows
        rows["cycles"] += td.cycle_rows
        rows["cor_tracking"] += td.cor_tracking_rows
        if sensors:
            _write(ctx, Path(out), td, rows["faults"])
        rows["faults"] += td.fault_rows
    res.rows = rows
    res.log = f"{subj.label}: {len(done)} trials" + (
        f", {len(rows['faults'])} faults" if rows["faults"] else ""
    )
    return res


def _write(ctx: trials.Context, out: Path, td: trials.TrialData, fault_rows: list) -> None:
    trial = td.trial
    if td.trajectory is not None:
        synth_io.save_npz(
            out / "ground_truth" / "trajectories" / trial.filename.replace(".mcap", ".npz"),
            td.trajectory,
        )
    if ctx.faults_for(trial, "missing-trial"):
        fault_rows.append(trials._fault_row(trial, "missing-trial", detail="file not written"))
        return
    path = trial.path(out)
    check_inside(out, path)  # a symlinked subject folder left in OUT is not written through
    path.parent.mkdir(parents=True, exist_ok=True)
    synth_io.write_trial(
        path, ctx.protocol, trial, td.streams, {"synthetic": "true", "generator": GENERATOR}
    )
    for f in ctx.faults_for(trial, "truncated-file"):
        n = int(f.get("bytes", 4096))
        synth_io.truncate(path, n)
        fault_rows.append(trials._fault_row(trial, "truncated-file", detail=f"last {n} bytes cut"))


def _map(spec: CohortSpec, seed: int, n: int, out: str | None, jobs: int, progress):
    args = [(str(spec.path), seed, i, out) for i in range(n)]
    results = []
    if jobs <= 1 or n == 1:
        for a in args:
            results.append(run_subject(*a))
            progress(results[-1].log)
        return results
    # fork: workers inherit the imported modules (no re-import cost, no __main__ guard needed).
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
    with ProcessPoolExecutor(max_workers=min(jobs, n), mp_context=ctx) as pool:
        for r in pool.map(run_subject, *zip(*args, strict=True)):
            results.append(r)
            progress(r.log)
    return results


def _frames(results: list[SubjectResult]) -> dict[str, pd.DataFrame]:
    rows: dict[str, list] = {}
    for r in results:
        for k, v in r.rows.items():
            rows.setdefault(k, []).extend(v)
    out = {}
    for k in ("sync", "calibration", "kinematics", "emg_peaks", "emg_mvc", "cor_tracking"):
        out[k] = make_table(f"{k}.csv", rows.get(k, []))
    out["cycles"] = (
        pd.DataFrame(rows.get("cycles", []))
        .sort_values(["subject", "task", "condition", "cycle"], kind="mergesort")
        .reset_index(drop=True)
    )
    fault_cols = ["subject", "trial", "kind", "target", "start_s", "end_s", "detail"]
    out["faults"] = pd.DataFrame(rows.get("faults", []), columns=fault_cols)
    for k in ("field_generator", "subjects"):
        out[k] = pd.DataFrame(rows.get(k, []))
    return out


def truth_tables(
    spec_path: str | Path,
    n_subjects: int,
    seed: int,
    jobs: int = 1,
    progress: Callable[[str], None] = lambda s: None,
) -> dict[str, pd.DataFrame]:
    """The ground-truth tables of a cohort without simulating or writing any recording."""
    spec = load_cohort_spec(spec_path)
    return _frames(_map(spec, seed, n_subjects, None, jobs, progress))


def generate_study(
    spec_path: str | Path,
    n_subjects: int,
    seed: int,
    out: str | Path,
    *,
    force: bool = False,
    jobs: int = 1,
    progress: Callable[[str], None] = lambda s: None,
) -> dict[str, pd.DataFrame]:
    """Write a complete synthetic study folder; return its truth tables."""
    spec = load_cohort_spec(spec_path)
    _check_faults(spec)
    if n_subjects < 1:
        raise UsageError(f"--subjects must be >= 1, got {n_subjects}")
    out = Path(out)
    prepare_out(out, force)
    (out / "ground_truth").mkdir(parents=True, exist_ok=True)
    frames = _frames(_map(spec, seed, n_subjects, str(out), jobs, progress))
    gt = out / "ground_truth"
    for k, df in frames.items():
        write_csv(gt / f"{k}.csv", df)
    from pipeline.kinds.shoulder.synth.readme import README

    write_text(gt / "README.md", README)
    _write_windows(spec, gt)
    subjects = [f"sub-{i + 1:02d}" for i in range(n_subjects)]
    write_study_toml(out, spec, subjects, seed, GENERATOR)
    return frames


def _write_windows(spec: CohortSpec, gt: Path) -> None:
    """ground_truth/spm_windows.csv when the spec has ``[[spm_windows]]`` (else nothing)."""
    p = load_protocol(spec.get("cohort", "protocol"))
    wins = windows.load_windows(spec, p.tasks, p.conditions, p.devices.emg.muscles)
    if wins:
        write_csv(
            gt / "spm_windows.csv", pd.DataFrame(windows.truth_rows(wins), columns=windows.COLUMNS)
        )


def group_medians(frames: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Median over subjects of every kinematic truth row (task, condition, metric, axis)."""
    k = frames["kinematics"]
    return (
        k.groupby(["task", "metric", "axis", "condition"], sort=True)["value"]
        .median()
        .reset_index()
    )


def emg_median_changes(frames: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """Percent change of the median peak between conditions, per task and muscle."""
    e = frames["emg_peaks"]
    med = e.groupby(["task", "muscle", "condition"])["peak_pct_mvc"].median().unstack("condition")
    out = pd.DataFrame(index=med.index)
    out["unlocked_vs_baseline"] = 100 * (med["unlocked"] / med["baseline"] - 1)
    out["locked_vs_baseline"] = 100 * (med["locked"] / med["baseline"] - 1)
    out["locked_vs_unlocked"] = 100 * (med["locked"] / med["unlocked"] - 1)
    return out.reset_index()


__all__ = ["generate_study", "truth_tables", "group_medians", "emg_median_changes"]
