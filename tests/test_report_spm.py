"""The report's SPM pieces (pipeline.kinds.shoulder.report.spm): figure, summary table, Methods paragraph."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("spm1d")

import numpy as np  # noqa: E402

from pipeline.kinds import load_protocol  # noqa: E402
from pipeline.kinds.shoulder.report.spm import spm_figure, spm_paragraph, spm_view  # noqa: E402
from pipeline.kinds.shoulder.statistics.vocabulary import PAPER
from pipeline.kinds.shoulder.synth.curves import truth_curves  # noqa: E402
from pipeline.stats.group_curves import group_curves  # noqa: E402
from pipeline.stats.spm import SpmSettings, spm_tables  # noqa: E402

SPM = Path(__file__).resolve().parents[1] / "pipeline/kinds/shoulder/cohorts/spm-cohort.toml"
PROTOCOL = load_protocol("nesm-gamma")
MUSCLES, CONDS = PROTOCOL.devices.emg.muscles, PROTOCOL.conditions


@pytest.fixture(scope="module")
def tables():
    traj, emg = truth_curves(SPM, 8, 1, tasks=["abd-frontal"])
    traj = traj[traj.quantity.isin(["limb_angle", "delta_gh"])]
    emg = emg[emg.muscle.isin(["MD", "AD"])]
    clusters, curves, _ = spm_tables(
        traj, emg, SpmSettings(0.05, "sidak", 200, 0), vocabulary=PAPER
    )
    return traj, emg, clusters, curves


def test_group_curves_equal_numpy_mean_and_sd(tables):
    traj, emg, *_ = tables
    bands = group_curves(traj, emg, PAPER)
    for rows, source, value in (
        (bands[bands["quantity"] == "delta_gh"], traj[traj["quantity"] == "delta_gh"], "mean"),
        (bands[bands["muscle"] == "MD"], emg[emg["muscle"] == "MD"], "mean_pct_mvc"),
    ):
        for (axis, cond), got in rows.groupby(["axis", "condition"]):
            src = source[source["condition"] == cond]
            if axis:
                src = src[src["axis"] == axis]
            wide = np.stack([g.sort_values("point")[value] for _, g in src.groupby("subject")])
            assert list(got["point"]) == sorted(src["point"].unique())
            np.testing.assert_allclose(got["mean"], wide.mean(axis=0), rtol=1e-12)
            np.testing.assert_allclose(got["sd"], wide.std(axis=0, ddof=1), rtol=1e-12)
            assert (got["n"] == wide.shape[0]).all()


def test_figure_has_means_spm_threshold_and_labelled_clusters(tables):
    traj, emg, clusters, curves = tables
    fig = spm_figure(
        "abd-frontal", group_curves(traj, emg, PAPER), clusters, curves, MUSCLES, CONDS
    )
    axes = fig.get_axes()
    assert len(axes) == 4 * 7
    gh_z = axes[7 + 3]  # SPM{t} of delta_gh z
    assert gh_z.get_ylabel() == "SPM{t}"
    assert any(t.get_text().startswith("p") for t in gh_z.texts)  # the window's cluster
    assert len(gh_z.lines) >= 3  # statistic, +- threshold
    assert axes[21 + 1].get_ylabel() == "SPM{F}"  # MD omnibus
    bands = group_curves(traj, emg, PAPER)
    assert spm_figure("flex-sagittal", bands, clusters, curves, MUSCLES, CONDS) is None


def test_summary_table_lists_only_comparisons_with_clusters(tables):
    *_, clusters, _ = tables
    view = spm_view(clusters)
    found = clusters.dropna(subset=["start_pct"])
    keys = ["task", "quantity", "axis", "muscle", "comparison"]
    assert len(view.rows) == len(found.drop_duplicates(subset=keys))
    gh = [r for r in view.rows if r[1] == "delta_gh z" and r[2] == "unlocked-locked"]
    assert gh and gh[0][-1].count("% (p") == 1  # one cluster: the window
    assert view.note.startswith(f"{len(view.rows)} of ")
    assert spm_view(clusters.iloc[0:0]).empty


def test_methods_paragraph_follows_the_settings():
    text = spm_paragraph(PROTOCOL)
    assert "Šidák-corrected α = 0.01695" in text and "1000 random permutations, seed 0" in text
    st = PROTOCOL.statistics
    other = replace(
        PROTOCOL,
        statistics=replace(
            st, spm=replace(st.spm, correction="bonferroni", permutations=500, seed=7)
        ),
    )
    text = spm_paragraph(other)
    assert "Bonferroni-corrected α = 0.01667" in text and "500 random permutations, seed 7" in text
    off = replace(PROTOCOL, statistics=replace(st, spm=replace(st.spm, enabled=False)))
    assert spm_paragraph(off) is None
    assert spm_paragraph(replace(PROTOCOL, statistics=replace(st, spm=None))) is None
