"""The device kinematics report of a ``DeviceAnalysis``, built with the one report builder.

Figures (matplotlib object API): workspace coloured by normalised manipulability (Pan et al.,
IEEE TNSRE 2023, Fig. 3), flexion-abduction region with the theoretical rectangles (Bodo et al.
Fig. 7), I/E-rotation range over the yaw-pitch grid (Bodo et al. Fig. 6). Through
``pipeline.reporting.builder`` they are SVG in report.html, vectors in report.pdf and SVG + PDF +
300-dpi PNG + caption in OUT/figures/.
"""

from __future__ import annotations

import os
from functools import partial

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle, Wedge

from pipeline.reporting import builder as rb
from pipeline.reporting.figure_registry import ReportFigure
from pipeline.reporting.views import frame_view
from pipeline.robot.analysis import DeviceAnalysis
from pipeline.robot.workspace import THEORETICAL_REGIONS


def workspace_figure(a: DeviceAnalysis) -> Figure:
    """3-D scatter of the end-frame points (mm) coloured by normalised manipulability."""
    p = a.workspace.points * 1000.0
    fig = Figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    sc = ax.scatter(
        p[:, 0],
        p[:, 1],
        p[:, 2],
        c=a.workspace.manipulability_normalised,
        cmap="viridis",
        s=2,
        vmin=0,
        vmax=1,
    )
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("y (mm)")
    ax.set_zlabel("z (mm)")
    fig.colorbar(sc, ax=ax, shrink=0.7, label="manipulability w (normalised)")
    return fig


def region_figure(a: DeviceAnalysis) -> Figure:
    """Samples in the (θ, Φ) domain of Bodo et al. eq. 2 with the theoretical regions."""
    theta, phi = a.sphere
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.scatter(np.degrees(theta), np.degrees(phi), s=1, alpha=0.4, label="device samples")
    for (name, (flex, abd)), colour in zip(THEORETICAL_REGIONS.items(), ("C1", "C3"), strict=True):
        ax.add_patch(Rectangle((0, 0), flex, abd, fill=False, ec=colour, lw=1.5, label=name))
    ax.set_xlabel("θ: azimuth from frontal plane towards anterior (deg)")
    ax.set_ylabel("Φ: angle from arm-at-rest (deg)")
    ax.set_xlim(-180, 180)
    ax.set_ylim(0, 180)
    ax.legend(loc="upper right", fontsize=8)
    return fig


def ie_figure(a: DeviceAnalysis) -> Figure:
    """Roll range per yaw-pitch cell as a wedge: 0° roll points up, external to the right."""
    m = a.ie
    fig = Figure(figsize=(6.5, 5), layout="constrained")
    ax = fig.subplots()
    step = min(np.diff(m.yaw_deg).min(), np.diff(m.pitch_deg).min()) if m.yaw_deg.size > 1 else 15
    r = 0.45 * step
    for i, y in enumerate(m.yaw_deg):
        for j, p in enumerate(m.pitch_deg):
            if m.count[i, j] == 0:
                continue
            lo, hi = m.roll_min_deg[i, j], m.roll_max_deg[i, j]
            # matplotlib angles run counter-clockwise from +x; roll 0 drawn at 90 deg
            ax.add_patch(Wedge((y, p), r, 90 - hi, 90 - lo, fc="C0", alpha=0.6, ec="C0"))
    ax.set_xlim(m.yaw_deg.min() - step, m.yaw_deg.max() + step)
    ax.set_ylim(m.pitch_deg.min() - step, m.pitch_deg.max() + step)
    ax.set_aspect("equal")
    ax.set_xlabel("yaw: GH horizontal rotation (deg)")
    ax.set_ylabel("pitch: GH elevation (deg)")
    return fig


def figures(a: DeviceAnalysis) -> list[ReportFigure]:
    """Every figure that applies to the device, in report order, numbered from 1."""
    candidates = (
        (
            True,
            "workspace-manipulability",
            "workspace",
            "End-frame positions of the Monte Carlo samples (mm), coloured by the normalised "
            "manipulability w (after Pan et al., IEEE TNSRE 2023, Fig. 3).",
            workspace_figure,
        ),
        (
            a.sphere is not None,
            "flexion-abduction-region",
            "flexion-abduction region",
            "The samples in the (θ, Φ) domain with the theoretical regions (after Bodo et al. "
            "Fig. 7).",
            region_figure,
        ),
        (
            a.ie is not None,
            "ie-rotation-map",
            "internal/external rotation range",
            "Roll range per yaw-pitch cell as a wedge; 0° roll points up, external rotation to "
            "the right (after Bodo et al. Fig. 6).",
            ie_figure,
        ),
    )
    shown = [c[1:] for c in candidates if c[0]]
    return [
        ReportFigure(fig_id, str(n), f"{a.model.title}: {what}", caption, partial(draw, a))
        for n, (fig_id, what, caption, draw) in enumerate(shown, start=1)
    ]


def _singularities(a: DeviceAnalysis) -> tuple[str, ...]:
    text = f"Rank-deficient samples (σmin < 1e-3 σmax): {100 * a.singular_fraction:.2f} %."
    if a.singular_examples.size:
        ex = np.round(a.singular_examples[:3], 4).tolist()
        text += f" Examples (q, {', '.join(a.model.joint_names)}): {ex}"
    out = (text,)
    if a.gimbal_lock_fraction is not None:
        out += (
            f"Wrist within 1° of gimbal lock: {100 * a.gimbal_lock_fraction:.2f} % of samples.",
        )
    return out


def device_report(a: DeviceAnalysis, *, samples: int, seed: int) -> rb.Report:
    """The device kinematics report as a ``builder.Report``."""
    m = a.model
    figs = figures(a)
    sections = (
        rb.Section(
            "summary",
            "Summary",
            (
                rb.Facts(
                    (
                        ("Model", m.path, "code"),
                        ("Source", m.source, ""),
                        ("Monte Carlo samples", f"{samples} (seed {seed})", ""),
                    )
                ),
            ),
        ),
        rb.Section(
            "tables",
            "Tables",
            (
                rb.Table(frame_view("Range-of-motion coverage", a.rom, table_id="table-rom")),
                rb.Table(frame_view("Workspace area", a.areas, table_id="table-area")),
                rb.Table(
                    frame_view("Manipulability", a.manipulability, table_id="table-manipulability")
                ),
                rb.Paragraphs(_singularities(a)),
            ),
        ),
        rb.Section("figures", "Figures", tuple(rb.FigureRef(f.fig_id) for f in figs), "figures"),
    )
    return rb.Report(
        title=f"{m.title}: kinematic analysis",
        meta=f"Device model {m.name} · {samples} Monte Carlo samples, seed {seed}",
        sections=sections,
        figures=tuple(figs),
        footer="exocompat kinematics report",
    )


def build_device_report(
    a: DeviceAnalysis, out_dir: str | os.PathLike, *, samples: int, seed: int
) -> rb.ReportPaths:
    """Write OUT/report.html, OUT/report.pdf and OUT/figures/ of the device analysis."""
    return rb.write_report(device_report(a, samples=samples, seed=seed), out_dir)
