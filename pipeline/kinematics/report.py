"""Figures and a small self-contained HTML / PDF report of a ``DeviceAnalysis``.

Figures (matplotlib, Agg): workspace coloured by normalised manipulability (Pan et al. 2023 Fig. 3),
flexion-abduction region with the theoretical rectangles (Bodo et al. Fig. 7), I/E-rotation range
over the yaw-pitch grid (Bodo et al. Fig. 6). Returned as PNG bytes; the HTML embeds them base64.
"""

from __future__ import annotations

import base64
import html
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle, Wedge  # noqa: E402

from pipeline.kinematics.analysis import DeviceAnalysis  # noqa: E402
from pipeline.kinematics.workspace import THEORETICAL_REGIONS  # noqa: E402


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def workspace_figure(a: DeviceAnalysis) -> bytes:
    """3-D scatter of the end-frame points (mm) coloured by normalised manipulability."""
    p = a.workspace.points * 1000.0
    fig = plt.figure(figsize=(6, 5))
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
    ax.set_title(f"{a.model.title}: workspace")
    fig.colorbar(sc, ax=ax, shrink=0.7, label="manipulability w (normalised)")
    return _png(fig)


def region_figure(a: DeviceAnalysis) -> bytes:
    """Samples in the (θ, Φ) domain of Bodo et al. eq. 2 with the theoretical regions."""
    theta, phi = a.sphere
    fig, ax = plt.subplots(figsize=(6, 4.5))
    ax.scatter(np.degrees(theta), np.degrees(phi), s=1, alpha=0.4, label="device samples")
    for (name, (flex, abd)), colour in zip(THEORETICAL_REGIONS.items(), ("C1", "C3"), strict=True):
        ax.add_patch(Rectangle((0, 0), flex, abd, fill=False, ec=colour, lw=1.5, label=name))
    ax.set_xlabel("θ: azimuth from frontal plane towards anterior (deg)")
    ax.set_ylabel("Φ: angle from arm-at-rest (deg)")
    ax.set_xlim(-180, 180)
    ax.set_ylim(0, 180)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"{a.model.title}: flexion-abduction region")
    return _png(fig)


def ie_figure(a: DeviceAnalysis) -> bytes:
    """Roll range per yaw-pitch cell as a wedge: 0° roll points up, external to the right."""
    m = a.ie
    fig, ax = plt.subplots(figsize=(6.5, 5))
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
    ax.set_title(f"{a.model.title}: internal/external rotation range")
    return _png(fig)


def figures(a: DeviceAnalysis) -> dict[str, bytes]:
    """File name -> PNG bytes of every figure that applies to the device."""
    out = {"workspace_manipulability.png": workspace_figure(a)}
    if a.sphere is not None:
        out["flexion_abduction_region.png"] = region_figure(a)
    if a.ie is not None:
        out["ie_rotation_map.png"] = ie_figure(a)
    return out


def html_report(a: DeviceAnalysis, figs: dict[str, bytes], *, samples: int, seed: int) -> str:
    """Self-contained HTML: settings, tables, singularities, figures (base64)."""
    m = a.model
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>{html.escape(m.title)} kinematics</title>",
        "<style>body{font-family:sans-serif;max-width:60em;margin:auto}"
        "table{border-collapse:collapse;font-size:90%}td,th{border:1px solid #999;padding:2px 6px}"
        "img{max-width:100%}</style></head><body>",
        f"<h1>{html.escape(m.title)}: kinematic analysis</h1>",
        f"<p>Model <code>{html.escape(m.path)}</code> ({html.escape(m.source)}); "
        f"{samples} Monte Carlo samples, seed {seed}.</p>",
        "<h2>Range-of-motion coverage</h2>",
        a.rom.to_html(index=False, float_format=lambda v: f"{v:.2f}"),
        "<h2>Workspace area</h2>",
        a.areas.to_html(index=False, float_format=lambda v: f"{v:.4f}"),
        "<h2>Manipulability</h2>",
        a.manipulability.to_html(index=False, float_format=lambda v: f"{v:.4g}"),
        f"<p>Rank-deficient samples (σmin &lt; 1e-3 σmax): {100 * a.singular_fraction:.2f} %.",
    ]
    if a.singular_examples.size:
        ex = np.round(a.singular_examples[:3], 4).tolist()
        parts.append(f" Examples (q, {', '.join(m.joint_names)}): {html.escape(str(ex))}")
    parts.append("</p>")
    if a.gimbal_lock_fraction is not None:
        parts.append(
            f"<p>Wrist within 1° of gimbal lock: {100 * a.gimbal_lock_fraction:.2f} %"
            " of samples.</p>"
        )
    for name, png in figs.items():
        b64 = base64.b64encode(png).decode("ascii")
        parts.append(
            f"<h2>{html.escape(name)}</h2><img alt='{html.escape(name)}' "
            f"src='data:image/png;base64,{b64}'>"
        )
    parts.append("</body></html>")
    return "\n".join(parts)


def pdf_report(html_text: str) -> bytes:
    """The same report as PDF bytes (WeasyPrint)."""
    from weasyprint import HTML

    return HTML(string=html_text).write_pdf()
