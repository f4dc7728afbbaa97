"""Benchmark: FK + Jacobian + manipulability of the NESM-γ active module, vectorised vs loop.

10^6 configurations of (theta1..theta4, p7) uniform in their ranges, processed in chunks of
50 000 (memory bounded); the same pipeline called one configuration at a time on a subset gives
the per-configuration rate. Prints medians over repeated runs and the speed-up.

    .venv/bin/python bench/kinematics_models.py [--n 1000000] [--loop 2000] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

import numpy as np

from pipeline.robot.fk import fk_and_jacobian
from pipeline.robot.manipulability import select, yoshikawa
from pipeline.robot.model import load_device_model
from pipeline.robot.workspace import sample_configurations

MODEL = (
    Path(__file__).resolve().parents[1]
    / "pipeline/kinds/shoulder/protocols/devices/nesm-gamma.toml"
)
ACTIVE = ["theta1", "theta2", "theta3", "theta4", "p7"]


def vectorised(model, q, cols, chunk):
    w = np.empty(len(q))
    for s in range(0, len(q), chunk):
        pose, jac = fk_and_jacobian(model, q[s : s + chunk], upto="W")
        w[s : s + chunk] = yoshikawa(select(jac, "translational", cols))
    return w


def loop(model, q, cols):
    w = np.empty(len(q))
    for i, qi in enumerate(q):
        pose, jac = fk_and_jacobian(model, qi, upto="W")
        w[i] = yoshikawa(select(jac, "translational", cols))[0]
    return w


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--loop", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--chunk", type=int, default=50_000)
    args = ap.parse_args()
    model = load_device_model(MODEL)
    cols = [model.joint_index(j) for j in ACTIVE]
    q = sample_configurations(model, args.n, seed=0, joints=ACTIVE)
    t_vec, t_loop = [], []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        w = vectorised(model, q, cols, args.chunk)
        t_vec.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        w_loop = loop(model, q[: args.loop], cols)
        t_loop.append(time.perf_counter() - t0)
    assert np.allclose(w[: args.loop], w_loop, rtol=0, atol=1e-14)
    per_vec = statistics.median(t_vec) / args.n
    per_loop = statistics.median(t_loop) / args.loop
    print("NESM-γ active module, FK + Jacobian + Yoshikawa manipulability (translational)")
    print(
        f"vectorised: {args.n} configs, chunk {args.chunk}: median {statistics.median(t_vec):.2f} s"
        f" over {args.repeats} runs ({1e6 * per_vec:.2f} µs/config)"
    )
    print(
        f"loop:       {args.loop} configs: median {statistics.median(t_loop):.2f} s"
        f" ({1e6 * per_loop:.1f} µs/config)"
    )
    print(f"speed-up:   {per_loop / per_vec:.0f}x (target >= 50x)")
    print(f"w: min {w.min():.4g}, median {np.median(w):.4g}, max {w.max():.4g}")


if __name__ == "__main__":
    main()
