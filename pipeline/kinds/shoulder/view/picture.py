"""A still of a view file's 3D scene drawn by matplotlib from the file's own transforms.

``python -m pipeline.kinds.shoulder.view.picture VIEW.mcap OUT.png [--time S]`` composes the
``FrameTransforms`` of the view file (``pipeline.kinds.shoulder.view.chain``, the chain the tests check) at
the robot and tracker samples nearest the time and draws: the robot chain through its link
frames, the CoR, the sensors, the GH centre with the fit's sphere, the upper arm, and axes of
frame O and of the trunk sensor. It shows what Foxglove's 3D panel draws from the same file.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from pipeline.kinds.shoulder.view import channels as ch
from pipeline.kinds.shoulder.view.chain import pose_in, read_transforms


def _nearest(frames: dict, t_ns: int) -> dict:
    times = np.array(sorted(frames))
    return frames[int(times[np.argmin(np.abs(times - t_ns))])]


def _axes(ax, pose: np.ndarray, length: float, label: str) -> None:
    for k, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
        tip = pose[:3, 3] + length * pose[:3, k]
        ax.plot(*np.column_stack([pose[:3, 3], tip]), color=colour, lw=1.5)
    ax.text(*pose[:3, 3], f" {label}", fontsize=8)


def draw(view: Path, out: Path, time_s: float | None = None) -> Path:
    """Draw the scene at reference time ``time_s`` (default: the middle of the trial) as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from mcap.reader import make_reader

    with open(view, "rb") as f:
        (meta,) = [m for m in make_reader(f).iter_metadata() if m.name == "exocompat.view"]
    info = dict(meta.metadata)
    shift = float(info["time_shift_s"])
    robot_tf = read_transforms(view, ch.TOPIC_TF_ROBOT)
    tracker_tf = read_transforms(view, ch.TOPIC_TF_TRACKER)
    times = sorted(tracker_tf)
    t_ns = times[len(times) // 2] if time_s is None else int(round((time_s + shift) * 1e9))
    fig = plt.figure(figsize=(6.4, 6.0), dpi=150)
    ax = fig.add_subplot(projection="3d")
    _axes(ax, np.eye(4), 0.15, "O")
    if robot_tf:
        frames = _nearest(robot_tf, t_ns)
        links = json.loads(info["robot_frames"])
        pts = np.array([pose_in(frames, f, links[0])[:3, 3] for f in links])
        ax.plot(*pts.T, "-o", color="slategray", ms=3, lw=3, label="robot (link frames)")
        cor = pose_in(frames, ch.COR_FRAME, "O")[:3, 3]
        ax.scatter(*cor, color="tab:orange", s=50, label="CoR (passive chain)", zorder=5)
    frames = _nearest(tracker_tf, t_ns)
    gh = pose_in(frames, ch.GH_FRAME, "O")[:3, 3]
    ax.scatter(*gh, facecolors="none", edgecolors="tab:blue", s=140, lw=2, label="GH centre",
               zorder=6)  # fmt: skip
    r = float(info["gh_radius_m"])
    u, v = np.mgrid[0 : 2 * np.pi : 24j, 0 : np.pi : 12j]
    sphere = [gh[0] + r * np.cos(u) * np.sin(v), gh[1] + r * np.sin(u) * np.sin(v),
              gh[2] + r * np.cos(v)]  # fmt: skip
    ax.plot_wireframe(*sphere, color="tab:blue", alpha=0.12, lw=0.5)
    sensors = [c for c, (p, _, _) in frames.items() if p == ch.TRACKER_FRAME]
    for name in sensors:
        pose = pose_in(frames, name, "O")
        ax.scatter(*pose[:3, 3], color="k", s=12)
        ax.text(*pose[:3, 3], f" {name}", fontsize=8)
    if "UA" in sensors:
        ua = pose_in(frames, "UA", "O")[:3, 3]
        ax.plot(*np.column_stack([gh, ua]), color="goldenrod", lw=4, label="upper arm (GH-UA)")
    if "SC" in sensors:
        _axes(ax, pose_in(frames, "SC", "O"), 0.08, "")
    s_pose = pose_in(frames, ch.TRACKER_FRAME, "O")
    _axes(ax, s_pose, 0.1, "S (tracker)")
    ax.set_xlabel("x lateral (m)")
    ax.set_ylabel("y anterior (m)")
    ax.set_zlabel("z up (m)")
    ax.set_box_aspect((1, 1, 1))
    lim = np.array([ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d()])
    centre, half = lim.mean(axis=1), (lim[:, 1] - lim[:, 0]).max() / 2
    ax.set_xlim3d(centre[0] - half, centre[0] + half)
    ax.set_ylim3d(centre[1] - half, centre[1] + half)
    ax.set_zlim3d(centre[2] - half, centre[2] + half)
    ax.view_init(elev=18, azim=-60)
    t_ref = t_ns / 1e9 - shift
    title = f"{info['subject']} {info['condition']} {info['task']}, t = {t_ref:.2f} s"
    ax.set_title(title, fontsize=10)
    ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    from pipeline.core.atomic import atomic_path

    with atomic_path(out) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("view", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--time", type=float, default=None, help="reference-clock time, s")
    args = parser.parse_args(argv)
    draw(args.view, args.out, args.time)
    print(json.dumps({"picture": str(args.out)}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
