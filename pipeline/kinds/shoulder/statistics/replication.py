"""Paper replication: the reference study's reported comparisons beside the pipeline's.

The reported results live in a reference TOML (``pipeline/kinds/shoulder/protocols/reference/nesm-gamma-2023.toml``, its
header documents the keys), one ``[[comparison]]`` per claim of Pan et al. 2023. :func:`load_reference`
reads and checks it; :func:`build_replication` returns the rows of ``replication.csv``:

Columns:

- ``comparison_id``: the claim's ``id`` in the reference file.
- ``source``: where the paper states it (section, paragraph, sentence).
- ``table``: ``kinematics`` or ``emg`` (which stats table the claim concerns).
- ``task``: task of the comparison.
- ``target``: ``metric`` or ``metric axis`` (kinematics), muscle (emg).
- ``pair``: ``<first>-<second>`` (values are second relative to first) or ``omnibus``.
- ``quantity``: ``change_pct`` (% of the first median), ``change`` (in ``unit``),
  ``median_locked`` (in ``unit``), or ``p`` when the paper gives only the test's outcome.
- ``unit``: ``%`` for change_pct; the metric's unit (kinematics) or ``% MVC`` (EMG) for
  change and median_locked; empty for p rows.
- ``paper_value``: the paper's number for ``quantity`` (NaN for ``p`` rows).
- ``paper_p``: the paper's p-value, or its bound.
- ``paper_p_relation``: ``=`` (exact), ``<`` (upper bound), ``>=`` (reported not significant).
- ``paper_direction``: ``increase`` / ``decrease`` of the second median, empty if not given.
- ``paper_significant``: the paper's p against ``alpha`` (``=``: p < alpha; ``<``: bound <=
  alpha; ``>=``: False).
- ``pipeline_n``: subjects in the pipeline's test (0: the comparison is missing).
- ``pipeline_value``: the same quantity from the pipeline's tables (medians of the tested
  subjects).
- ``pipeline_p``: ``p`` for kinematic and omnibus rows, ``p_adj`` for EMG post hoc pairs (the
  paper applied Bonferroni post hoc).
- ``pipeline_direction``: sign of the pipeline's change of medians (``increase``,
  ``decrease``, ``none``); empty for omnibus rows.
- ``pipeline_significant``: ``pipeline_p < alpha`` (False when p is NaN).
- ``truth_value``: the same quantity from the ground-truth tables when given, else NaN.
- ``agree``: the direction agrees (or the paper gives none) and the significance agrees; when
  ``value_rtol`` is given and the paper has a value, also
  ``abs(pipeline - paper) <= value_rtol * abs(paper)``. False when the comparison is missing.

Rows follow the order of the reference file, then the quantities in the order listed above.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.core.errors import ProtocolError
from pipeline.kinds.shoulder.statistics import emg as emg_stats
from pipeline.kinds.shoulder.statistics import kinematic
from pipeline.kinds.shoulder.tables import REPLICATION_COLUMNS

COLUMNS = REPLICATION_COLUMNS
QUANTITIES = ("change_pct", "change", "median_locked")
_KIN_PAIRS = ("unlocked-locked",)
_EMG_PAIRS = emg_stats.COMPARISON_ORDER


@dataclass(frozen=True)
class Claim:
    """One reported comparison of the paper (keys as in the reference TOML's header)."""

    id: str
    source: str
    table: str
    task: str
    pair: str
    direction: str
    p: float
    p_relation: str
    metric: str = ""
    axis: str = ""
    muscle: str = ""
    unit: str = ""
    change_pct: float = math.nan
    change: float = math.nan
    median_locked: float = math.nan
    note: str = ""

    @property
    def target(self) -> str:
        if self.table == "emg":
            return self.muscle
        return f"{self.metric} {self.axis}" if self.axis else self.metric

    def significant(self, alpha: float) -> bool:
        """The paper's claim read against ``alpha`` (see the module's column table)."""
        if self.p_relation == "=":
            return self.p < alpha
        if self.p_relation == "<":
            return self.p <= alpha
        return False


def _fail(origin: str, key: str, rule: str) -> ProtocolError:
    return ProtocolError(f"{origin}:{key}: {rule}")


def parse_reference(data: dict, origin: str = "<reference>") -> tuple[tuple[Claim, ...], float]:
    """Claims and alpha from a parsed reference TOML; ``ProtocolError`` names ``file:key``."""
    ref = data.get("reference", {})
    alpha = ref.get("alpha")
    if not isinstance(alpha, int | float) or not 0 < alpha < 1:
        raise _fail(origin, "reference.alpha", "must be a number in (0, 1)")
    entries = data.get("comparison")
    if not isinstance(entries, list) or not entries:
        raise _fail(origin, "comparison", "at least one [[comparison]] table is required")
    claims, seen = [], set()
    for i, e in enumerate(entries):
        where = f"comparison[{i}]"
        for key in ("id", "source", "table", "task", "pair", "direction", "p", "p_relation"):
            if key not in e:
                raise _fail(origin, f"{where}.{key}", "is required")
        cid = str(e["id"])
        if cid in seen:
            raise _fail(origin, f"{where}.id", f"duplicate id {cid!r}")
        seen.add(cid)
        table = e["table"]
        if table not in ("kinematics", "emg"):
            raise _fail(origin, f"{where}.table", "must be 'kinematics' or 'emg'")
        pairs = _KIN_PAIRS if table == "kinematics" else _EMG_PAIRS
        if e["pair"] not in pairs:
            raise _fail(origin, f"{where}.pair", f"must be one of {', '.join(pairs)}")
        need = ("metric",) if table == "kinematics" else ("muscle",)
        for key in need:
            if not e.get(key):
                raise _fail(origin, f"{where}.{key}", f"is required for table {table!r}")
        if e["direction"] not in ("increase", "decrease", ""):
            raise _fail(origin, f"{where}.direction", "must be 'increase', 'decrease' or ''")
        if e["p_relation"] not in ("=", "<", ">="):
            raise _fail(origin, f"{where}.p_relation", "must be '=', '<' or '>='")
        if e["p_relation"] == ">=" and e["p"] < alpha:
            raise _fail(origin, f"{where}.p", "a '>=' bound below alpha says nothing")
        if e["p_relation"] == "<" and e["p"] > alpha:
            raise _fail(origin, f"{where}.p", "a '<' bound above alpha says nothing")
        if "median_locked" in e and not str(e["pair"]).endswith("-locked"):
            raise _fail(origin, f"{where}.median_locked", "only for pairs ending in 'locked'")
        claims.append(
            Claim(
                id=cid,
                source=str(e["source"]),
                table=table,
                task=str(e["task"]),
                pair=str(e["pair"]),
                direction=str(e["direction"]),
                p=float(e["p"]),
                p_relation=str(e["p_relation"]),
                metric=str(e.get("metric", "")),
                axis=str(e.get("axis", "")),
                muscle=str(e.get("muscle", "")),
                unit=str(e.get("unit", "")),
                change_pct=float(e.get("change_pct", math.nan)),
                change=float(e.get("change", math.nan)),
                median_locked=float(e.get("median_locked", math.nan)),
                note=str(e.get("note", "")),
            )
        )
    return tuple(claims), float(alpha)


def load_reference(path: str | Path) -> tuple[tuple[Claim, ...], float]:
    """Read a reference TOML (see :func:`parse_reference`)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        raise ProtocolError(f"{path}: cannot read the reference results: {exc}") from exc
    return parse_reference(data, str(path))


def _direction(change: float) -> str:
    if not np.isfinite(change):
        return ""
    return "increase" if change > 0 else "decrease" if change < 0 else "none"


def _kin_changes(table: pd.DataFrame | None) -> dict:
    if table is None:
        return {}
    ch = kinematic.kinematic_changes(table)
    return {(r.task, r.metric, r.axis): r for r in ch.itertuples(index=False)}


def _emg_changes(table: pd.DataFrame | None) -> dict:
    if table is None:
        return {}
    ch = emg_stats.emg_changes(table)
    return {(r.task, r.muscle, r.comparison): r for r in ch.itertuples(index=False)}


def _values(claim: Claim, kin: dict, emg: dict) -> dict[str, float]:
    """Pipeline (or truth) values of the claim's quantities, NaN where unavailable."""
    nan = math.nan
    if claim.table == "kinematics":
        r = kin.get((claim.task, claim.metric, claim.axis))
        if r is None:
            return {"change_pct": nan, "change": nan, "median_locked": nan}
        return {"change_pct": r.change_pct, "change": r.change, "median_locked": r.median_locked}
    r = emg.get((claim.task, claim.muscle, claim.pair))
    if r is None:
        return {"change_pct": nan, "change": nan, "median_locked": nan}
    return {"change_pct": r.change_pct, "change": r.change, "median_locked": r.median_second}


def _stats_row(claim: Claim, stats_kin: pd.DataFrame, stats_emg: pd.DataFrame):
    """(n, p) of the pipeline's test for the claim; (0, NaN) if the comparison is missing."""
    if claim.table == "kinematics":
        axis = stats_kin["axis"].fillna("").astype(str)
        hit = stats_kin[
            (stats_kin["task"] == claim.task)
            & (stats_kin["metric"] == claim.metric)
            & (axis == claim.axis)
        ]
        col = "p"
    else:
        hit = stats_emg[
            (stats_emg["task"] == claim.task)
            & (stats_emg["muscle"] == claim.muscle)
            & (stats_emg["comparison"] == claim.pair)
        ]
        col = "p" if claim.pair == "omnibus" else "p_adj"
    if hit.empty:
        return 0, math.nan
    return int(hit["n"].iloc[0]), float(hit[col].iloc[0])


def _unit(claim: Claim, quantity: str) -> str:
    if quantity == "change_pct":
        return "%"
    if quantity == "p":
        return ""
    return claim.unit if claim.table == "kinematics" else "% MVC"


def build_replication(
    claims: tuple[Claim, ...],
    *,
    alpha: float,
    kinematics: pd.DataFrame,
    emg_peaks: pd.DataFrame,
    stats_kinematics: pd.DataFrame,
    stats_emg: pd.DataFrame,
    truth_kinematics: pd.DataFrame | None = None,
    truth_emg_peaks: pd.DataFrame | None = None,
    value_rtol: float | None = None,
) -> pd.DataFrame:
    """Rows of replication.csv (columns :data:`COLUMNS`, documented in the module docstring).

    Args:
        claims: from :func:`load_reference`.
        alpha: significance level for both the paper's and the pipeline's p.
        kinematics, emg_peaks: the pipeline's tidy kinematics.csv and emg_peaks.csv tables.
        stats_kinematics, stats_emg: the pipeline's results of
            :func:`~pipeline.kinds.shoulder.statistics.kinematic.compare_kinematics` and
            :func:`~pipeline.kinds.shoulder.statistics.emg.compare_emg`.
        truth_kinematics, truth_emg_peaks: ground-truth tables of a synthetic cohort (same
            columns), or None.
        value_rtol: if given, ``agree`` also requires the value within this relative tolerance.
    """
    pipe_kin, pipe_emg = _kin_changes(kinematics), _emg_changes(emg_peaks)
    true_kin, true_emg = _kin_changes(truth_kinematics), _emg_changes(truth_emg_peaks)
    have_truth = truth_kinematics is not None or truth_emg_peaks is not None
    rows = []
    for claim in claims:
        pipe = _values(claim, pipe_kin, pipe_emg)
        truth = _values(claim, true_kin, true_emg) if have_truth else {}
        n, p = _stats_row(claim, stats_kinematics, stats_emg)
        direction = "" if claim.pair == "omnibus" else _direction(pipe["change"])
        paper_sig = claim.significant(alpha)
        pipe_sig = bool(np.isfinite(p) and p < alpha)
        quantities = [q for q in QUANTITIES if np.isfinite(getattr(claim, q))] or ["p"]
        for q in quantities:
            paper_value = getattr(claim, q) if q != "p" else math.nan
            value = pipe.get(q, math.nan) if q != "p" else math.nan
            agree = (
                n > 0
                and (claim.direction == "" or claim.direction == direction)
                and paper_sig == pipe_sig
            )
            if agree and value_rtol is not None and np.isfinite(paper_value):
                agree = bool(
                    np.isfinite(value) and abs(value - paper_value) <= value_rtol * abs(paper_value)
                )
            rows.append(
                {
                    "comparison_id": claim.id,
                    "source": claim.source,
                    "table": claim.table,
                    "task": claim.task,
                    "target": claim.target,
                    "pair": claim.pair,
                    "quantity": q,
                    "unit": _unit(claim, q),
                    "paper_value": paper_value,
                    "paper_p": claim.p,
                    "paper_p_relation": claim.p_relation,
                    "paper_direction": claim.direction,
                    "paper_significant": paper_sig,
                    "pipeline_n": n,
                    "pipeline_value": value,
                    "pipeline_p": p,
                    "pipeline_direction": direction,
                    "pipeline_significant": pipe_sig,
                    "truth_value": truth.get(q, math.nan) if q != "p" else math.nan,
                    "agree": bool(agree),
                }
            )
    return pd.DataFrame(rows, columns=list(COLUMNS))
