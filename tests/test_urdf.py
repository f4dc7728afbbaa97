"""The URDF of every device model against the model's own forward kinematics (yourdfpy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.cli import main
from pipeline.robot.fk import frame_poses
from pipeline.robot.model import load_device_model, parse_device_model
from pipeline.robot.urdf import (
    input_joints,
    link_transforms,
    matrix_from_rpy,
    rpy_from_matrix,
    urdf_xml,
)

yourdfpy = pytest.importorskip("yourdfpy")

REPO = Path(__file__).resolve().parents[1]
MODELS = sorted(
    [
        *(REPO / "pipeline" / "robot" / "devices").glob("*.toml"),
        *(REPO / "pipeline" / "kinds").glob("*/protocols/devices/*.toml"),
    ]
)


def _random_q(model, rng, n):
    return rng.uniform(model.lower, model.upper, size=(n, model.n_joints))


def _check(model, tmp_path, n=20, seed=0):
    path = tmp_path / f"{model.name}.urdf"
    path.write_text(urdf_xml(model), encoding="utf-8")
    robot = yourdfpy.URDF.load(str(path), load_meshes=False, build_collision_scene_graph=False)
    assert sorted(robot.actuated_joint_names) == sorted(model.joint_names)
    assert set(model.frames) <= set(robot.link_map)
    rng = np.random.default_rng(seed)
    q = _random_q(model, rng, n)
    poses = frame_poses(model, q)
    links = link_transforms(model, q)  # what the view publishes as FrameTransforms
    for k in range(n):
        robot.update_cfg(dict(zip(model.joint_names, q[k], strict=True)))
        for i, frame in enumerate(model.frames):
            got = robot.get_transform(frame, model.base_frame)
            np.testing.assert_allclose(got, poses[i][k], rtol=0, atol=1e-9, err_msg=frame)
        for parent, child, m in links:  # each link against yourdfpy's own parent -> child
            want = robot.get_transform(child, parent)
            np.testing.assert_allclose(m[k], want, rtol=0, atol=1e-9, err_msg=child)


@pytest.mark.parametrize("path", MODELS, ids=lambda p: p.stem)
def test_urdf_forward_kinematics_equals_the_dh_model(path, tmp_path):
    _check(load_device_model(path), tmp_path)


def test_nesm_coupled_joint_mimics_its_input():
    model = load_device_model(REPO / "pipeline/kinds/shoulder/protocols/devices/nesm-gamma.toml")
    assert input_joints(model) == ("theta3",)
    xml = urdf_xml(model)
    assert xml.count('<mimic joint="theta3" multiplier="0.5"') == 2


STANDARD = {
    "device": {"name": "std-test", "convention": "standard", "base_frame": "base"},
    "joints": [
        {"name": "q1", "type": "revolute", "range_deg": [-170.0, 170.0]},
        {"name": "d2", "type": "prismatic", "range_m": [0.0, 0.3]},
        {"name": "q3", "type": "revolute", "range_deg": [-90.0, 90.0]},
    ],
    "rows": [
        {"frame": "l1", "a_m": 0.1, "alpha_deg": 90.0, "d_m": 0.3, "theta_deg": 20.0, "joint": "q1"},
        {"frame": "l2", "a_m": 0.0, "alpha_deg": -90.0, "d_m": 0.1, "theta_deg": 0.0, "joint": "d2"},
        {"frame": "l3", "a_m": 0.2, "alpha_deg": 30.0, "d_m": 0.0, "theta_deg": -90.0, "joint": "q3",
         "scale": 2.0},
        {"frame": "tip", "transform": [[0, -1, 0, 0.05], [1, 0, 0, 0], [0, 0, 1, 0.02], [0, 0, 0, 1]]},
    ],
}  # fmt: skip


def test_standard_dh_and_a_scaled_joint(tmp_path):
    """Standard-DH rows (motion before the constant part) and a scaled joint, which no shipped
    model has: the URDF still reproduces the model."""
    model = parse_device_model(STANDARD, "std-test")
    assert input_joints(model) == ("q3",)
    _check(model, tmp_path)


def test_rpy_round_trip_at_and_near_gimbal_lock():
    rng = np.random.default_rng(2)
    for pitch in (np.pi / 2, -np.pi / 2, np.pi / 2 - 1e-7, 0.3):
        for _ in range(20):
            r = matrix_from_rpy(rng.uniform(-np.pi, np.pi), pitch, rng.uniform(-np.pi, np.pi))
            np.testing.assert_allclose(matrix_from_rpy(*rpy_from_matrix(r)), r, atol=1e-12)


def test_kinematics_urdf_command(tmp_path):
    out = tmp_path / "nesm.urdf"
    assert (
        main(
            [
                "kinematics",
                str(REPO / "pipeline/kinds/shoulder/protocols/devices/nesm-gamma.toml"),
                "--urdf",
                str(out),
            ]
        )
        == 0
    )
    assert out.read_text().startswith('<?xml version="1.0"?>\n<robot name="nesm-gamma">')
