"""Time the rotation helpers on the pipeline's array shapes.

    .venv/bin/python bench/rotations.py [STUDY]

The shapes are those the stages pass: one tracker trial of ``N`` samples (60 s at 40 Hz) against
one reference orientation (angles, calibrate), neighbour pairs (sync), a gap of a few samples
(gaps: one slerp call per gap), and single matrices and poses (calibrate, synth). Prints the
best of several repeats, in microseconds per call.

With a STUDY folder (a generated paper cohort), also the kinematic pass of ``bench/kinematics.py``
over it: its wall time and the part spent inside ``pipeline.core.rotations`` (outermost calls only),
with the number of calls per function: what the per-call figures cost a real run.
"""

from __future__ import annotations

import functools
import sys
import time
import timeit
from collections import Counter
from pathlib import Path

import numpy as np

from pipeline.core import rotations as rot

N = 2400  # samples of a 60 s tracker trial at 40 Hz
GAP = 4  # samples of a typical filled tracker gap


def _quats(n: int, seed: int) -> np.ndarray:
    q = np.random.default_rng(seed).normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def cases() -> dict[str, tuple]:
    """name -> (function, args) of each call timed."""
    q, p = _quats(N, 1), _quats(N, 2)
    q0, q1 = q[0], q[1]
    v = np.random.default_rng(3).normal(size=(N, 3))
    R = rot.quat_to_matrix(q)
    T = rot.pose_to_matrix(v[0], q0)
    frac = np.linspace(0.2, 0.8, GAP)
    return {
        "quat_normalize (N,4)": (rot.quat_normalize, (q,)),
        "quat_multiply (4,)x(N,4)": (rot.quat_multiply, (q0, q)),
        "quat_multiply (4,)x(4,)": (rot.quat_multiply, (q0, q1)),
        "quat_to_matrix (N,4)": (rot.quat_to_matrix, (q,)),
        "matrix_to_quat (N,3,3)": (rot.matrix_to_quat, (R,)),
        "matrix_to_quat (3,3)": (rot.matrix_to_quat, (R[0],)),
        "quat_rotate (N,4),(3,)": (rot.quat_rotate, (q, v[0])),
        "quat_rotate (4,),(N,3)": (rot.quat_rotate, (q0, v)),
        "relative_angle (4,),(N,4)": (rot.relative_angle, (q0, q)),
        "relative_angle (N,4),(N,4)": (rot.relative_angle, (p, q)),
        "quat_slerp (4,),(4,),(GAP,)": (rot.quat_slerp, (q0, q1, frac)),
        "quat_average (N,4)": (rot.quat_average, (q,)),
        "quat_medoid (N,4)": (rot.quat_medoid, (q,)),
        "pose_to_matrix (3,),(4,)": (rot.pose_to_matrix, (v[0], q0)),
        "invert_transform (4,4)": (rot.invert_transform, (T,)),
        "transform_points (4,4),(N,3)": (rot.transform_points, (T, v)),
    }


def per_call() -> None:
    print(f"{'call':34s} {'us/call':>10s}   (N = {N}, GAP = {GAP})")
    for name, (fn, args) in cases().items():
        timer = timeit.Timer(lambda fn=fn, args=args: fn(*args))
        number, _ = timer.autorange()
        best = min(timer.repeat(5, number)) / number
        print(f"{name:34s} {best * 1e6:10.1f}")


def in_pipeline(study: Path) -> None:
    """The kinematic pass over ``study`` with every public rotation helper timed."""
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from kinematics import kinematic_pass

    spent, calls, depth = [0.0], Counter(), [0]

    def timed(name, fn):
        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            calls[name] += 1
            depth[0] += 1
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                depth[0] -= 1
                if depth[0] == 0:  # nested helper calls are inside their caller's time
                    spent[0] += time.perf_counter() - t0

        return wrapper

    kinematic_pass(study)  # warm up (imports, caches)
    t0 = time.perf_counter()
    kinematic_pass(study)
    plain = time.perf_counter() - t0
    for name in [n for n in dir(rot) if not n.startswith("_") and callable(getattr(rot, n))]:
        if getattr(getattr(rot, name), "__module__", "") == rot.__name__:
            setattr(rot, name, timed(name, getattr(rot, name)))
    kinematic_pass(study)
    print(f"kinematic pass over {study}: {plain:.2f} s, of which in rotations {spent[0]:.3f} s")
    print("calls: " + ", ".join(f"{n} {c}" for n, c in calls.most_common()))


def main() -> None:
    per_call()
    if len(sys.argv) > 1:
        in_pipeline(Path(sys.argv[1]))


if __name__ == "__main__":
    main()
