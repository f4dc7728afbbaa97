"""The Foxglove layout shipped with the view (``layout.json``): a 3D panel following frame O
with the robot's URDF, and Plot panels for θ_lb, ΔP_GH and the EMG envelopes."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

#: Instance id of the URDF layer in the 3D panel's config.
URDF_LAYER = "urdf-robot"


def layout(urdf_path: Path | None = None) -> dict:
    """The packaged layout; with ``urdf_path``, its URDF layer reads that file."""
    data = json.loads(
        resources.files("pipeline.kinds.shoulder.view").joinpath("layout.json").read_text("utf-8")
    )
    if urdf_path is not None:
        layer = data["configById"]["3D!view"]["layers"][URDF_LAYER]
        layer["sourceType"] = "filePath"
        layer["filePath"] = str(Path(urdf_path).resolve())
    return data
