"""Kinematic analysis of a device model (protocols/devices/*.toml).

With --urdf OUT.urdf: the model as a URDF (one link per frame, named as the frame; coupled
joints as mimic joints of an input joint), for Foxglove's URDF layer and other robot tools.
With --out: Monte Carlo workspace, flexion-abduction area, I/E-rotation map, manipulability and
ROM coverage tables, figures and an HTML + PDF report under OUT. With --pose: print the pose
of the model's last frame for one configuration as JSON, metres.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.core.errors import UsageError

HELP = "analyse a device kinematic model: workspace, ROM coverage, manipulability, or one pose"


def add_arguments(parser) -> None:
    parser.add_argument("model", type=Path, help="device model TOML (protocols/devices/*.toml)")
    parser.add_argument("--out", type=Path, help="output folder (tables/, figures/, report)")
    parser.add_argument("--urdf", type=Path, help="write the model as a URDF file")
    parser.add_argument(
        "--samples",
        type=int,
        default=None,
        help="Monte Carlo samples (default: the model's [analysis] samples)",
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--pose",
        type=float,
        nargs="+",
        metavar="Q",
        help="one configuration, one value per joint in model order",
    )
    parser.add_argument(
        "--degrees",
        action="store_true",
        help="--pose revolute values are degrees (prismatic stay metres)",
    )


def _pose(model, values, degrees: bool) -> dict:
    from pipeline.robot.fk import forward_kinematics

    if len(values) != model.n_joints:
        raise UsageError(
            f"--pose needs {model.n_joints} values ({', '.join(model.joint_names)}),"
            f" got {len(values)}"
        )
    q = np.array(values, dtype=float)
    if not np.all(np.isfinite(q)):
        raise UsageError(f"--pose values must be finite numbers, got {' '.join(map(str, values))}")
    if degrees:
        rev = np.array([j.is_revolute for j in model.joints])
        q[rev] = np.radians(q[rev])
    return {"transform": forward_kinematics(model, q)[0].tolist()}


def run(args) -> int:
    from pipeline.robot.model import load_device_model

    model = load_device_model(args.model)
    if args.urdf is not None:
        from pipeline.core.atomic import write_text
        from pipeline.robot.urdf import urdf_xml

        write_text(args.urdf, urdf_xml(model))
        print(f"exocompat kinematics: {model.name}: URDF -> {args.urdf}")
        if args.out is None and args.pose is None:
            return 0
    if args.pose is not None:
        print(json.dumps(_pose(model, args.pose, args.degrees)))
        return 0
    if args.out is None:
        raise UsageError(
            "give --out OUT for the analysis, --pose Q1 Q2 ... for one pose or --urdf OUT.urdf"
        )
    samples = args.samples if args.samples is not None else int(model.setting("samples", 5000))
    if samples < 10:
        raise UsageError(f"--samples must be at least 10, got {samples}")

    from pipeline.core.atomic import write_csv
    from pipeline.robot.analysis import analyse
    from pipeline.robot.report import build_device_report

    result = analyse(model, samples=samples, seed=args.seed)
    out = Path(args.out)
    write_csv(out / "tables" / "rom_coverage.csv", result.rom)
    write_csv(out / "tables" / "workspace_area.csv", result.areas)
    write_csv(out / "tables" / "manipulability.csv", result.manipulability)
    build_device_report(result, out, samples=samples, seed=args.seed)
    print(f"exocompat kinematics: {model.name}: {samples} samples -> {out}")
    return 0
