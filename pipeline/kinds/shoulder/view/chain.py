"""Read a view file's transforms back and compose them: a frame's pose in O at a log time.

What a viewer does with the ``FrameTransforms`` of ``exocompat view``; the tests and the
picture of docs/view.md use it to check and draw the file, not the arrays it came from.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import numpy as np

from pipeline.core.rotations import quat_to_matrix

#: child frame -> (parent frame, (3,) translation m, (4,) quaternion x, y, z, w)
Frames = dict[str, tuple[str, np.ndarray, np.ndarray]]


def read_transforms(path: Path, topic: str) -> dict[int, Frames]:
    """log time (ns) -> the frames of the ``FrameTransforms`` message logged then on ``topic``."""
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from mcap.reader import make_reader

    out: dict[int, Frames] = {}
    with open(path, "rb") as f:
        for _, _, msg in make_reader(f).iter_messages(topics=[topic]):
            m = FrameTransforms()
            m.ParseFromString(msg.data)
            out[msg.log_time] = {
                t.child_frame_id: (
                    t.parent_frame_id,
                    np.array([t.translation.x, t.translation.y, t.translation.z]),
                    np.array([t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w]),
                )
                for t in m.transforms
            }
    return out


def _matrix(xyzw: np.ndarray) -> np.ndarray:
    return quat_to_matrix(np.asarray(xyzw)[[3, 0, 1, 2]])


def pose_in(
    frames: Frames, child: str, root: str, rotation: Callable[[np.ndarray], np.ndarray] = _matrix
) -> np.ndarray:
    """(4, 4) pose of ``child`` in ``root`` composed up the parents; ``rotation`` turns an
    (x, y, z, w) quaternion into a (3, 3) matrix. KeyError when the chain breaks."""
    t = np.eye(4)
    frame = child
    while frame != root:
        parent, xyz, q = frames[frame]
        step = np.eye(4)
        step[:3, :3], step[:3, 3] = rotation(q), xyz
        t = step @ t
        frame = parent
    return t
