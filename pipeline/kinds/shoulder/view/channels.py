"""The view's topics, their schemas and the Foxglove messages built from a trial's series.

Transforms, scene entities and logs use Foxglove's standard schemas (protobuf, through
``foxglove-sdk``); the Plot panel's numbers are JSON messages with a JSON schema, one field per
curve, each carrying ``t_s`` (the reference-clock time, s) beside the message's log time.

Frames (``FrameTransform`` parent -> child):
- ``O`` -> every link of the robot's URDF (``pipeline.robot.urdf.link_transforms``) at
  each robot sample, and ``O`` -> ``CoR`` (the passive chain's centre of rotation, O_GH);
- ``O`` -> ``S`` (the tracker's field generator, placed by the trial's calibration T_S^O),
  ``S`` -> each sensor, ``AM`` -> ``GH`` (the GH centre, fixed in the acromion sensor's frame)
  at each tracker sample.
"""

from __future__ import annotations

import numpy as np

from pipeline.core import rotations as rot

#: Frame ids beyond the robot's link names.
TRACKER_FRAME = "S"
GH_FRAME = "GH"
COR_FRAME = "CoR"

TOPIC_TF_ROBOT = "/tf/robot"
TOPIC_TF_TRACKER = "/tf/tracker"
TOPIC_SCENE_ROBOT = "/scene/robot"
TOPIC_SCENE_MARKERS = "/scene/markers"
TOPIC_SCENE_ARM = "/scene/upper_arm"
TOPIC_LOG = "/log"
TOPIC_INFO = "/view/info"
TOPIC_THETA = "/plot/theta_lb"
TOPIC_DELTA_GH = "/plot/delta_gh"
TOPIC_DELTA_TRK = "/plot/delta_trk"
TOPIC_COR_ERROR = "/plot/cor_error"
TOPIC_EMG = "/plot/emg"
TOPIC_TRIGGER = "/plot/trigger"


def json_schema(title: str, fields: dict[str, str]) -> dict:
    """A JSON schema of an object with ``t_s`` and numeric ``fields`` (name -> description)."""
    props = {"t_s": {"type": "number", "description": "reference-clock time, s"}}
    props.update({k: {"type": ["number", "null"], "description": v} for k, v in fields.items()})
    return {"title": title, "type": "object", "properties": props}


AXES_MM = {f"{a}_mm": f"{a} axis of frame O, mm" for a in "xyz"}
PLOT_SCHEMAS = {
    TOPIC_THETA: json_schema(
        "exocompat.LimbAngle",
        {
            "deg": "limb angle θ_lb, deg",
            "cycle": "analysed cycle number (0 outside the cycles)",
            "excluded": "1 in a cycle excluded from the analysis, else 0",
        },
    ),
    TOPIC_DELTA_GH: json_schema("exocompat.DeltaGH", AXES_MM),
    TOPIC_DELTA_TRK: json_schema("exocompat.DeltaTrunk", AXES_MM),
    TOPIC_COR_ERROR: json_schema(
        "exocompat.CorError", {**AXES_MM, "norm_mm": "length of CoR - P_GH, mm"}
    ),
    TOPIC_TRIGGER: json_schema("exocompat.Trigger", {"level": "sync trigger level"}),
}


def emg_schema(muscles) -> dict:
    return json_schema("exocompat.EmgEnvelope", {m: f"{m} envelope, % MVC" for m in muscles})


def ns(t_s: float, shift_s: float) -> int:
    """MCAP log time (ns) of reference-clock time ``t_s`` moved by ``shift_s`` (s)."""
    return int(round((float(t_s) + shift_s) * 1e9))


def finite_or_none(v: float):
    """JSON has no NaN: a missing value is null."""
    v = float(v)
    return v if np.isfinite(v) else None


def quaternion_xyzw(r: np.ndarray) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a (3, 3) rotation (Foxglove's order; the pipeline's is w, x, y, z)."""
    w, x, y, z = rot.matrix_to_quat(r)
    return float(x), float(y), float(z), float(w)
