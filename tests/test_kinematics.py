"""Device kinematics: models, FK/Jacobians vs roboticstoolbox, analyses vs the papers' numbers."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.core.errors import ProtocolError
from pipeline.kinds.shoulder.passive import gh_point, passive_inverse, sa_axis_azimuth
from pipeline.robot.fk import forward_kinematics, jacobian
from pipeline.robot.manipulability import (
    find_singularities,
    gimbal_lock,
    normalise_to_max,
    select,
    singular_value_product,
    yoshikawa,
)
from pipeline.robot.model import load_device_model, parse_device_model
from pipeline.robot.rom import coverage_pct
from pipeline.robot.workspace import (
    area_from_cells,
    area_from_rectangles,
    rectangle_area,
    sample_configurations,
    sphere_angles,
    theoretical_area,
    yaw_pitch_roll,
)

ROOT = Path(__file__).resolve().parents[1]
#: Every device model shipped: the robot package's and those beside each kind's protocols.
DEVICES = {
    p.name: p
    for p in [
        *(ROOT / "pipeline" / "robot" / "devices").glob("*.toml"),
        *(ROOT / "pipeline" / "kinds").glob("*/protocols/devices/*.toml"),
    ]
}
REF = ROOT / "tests" / "data" / "kinematics"
MODELS = ["nesm-gamma", "armswing-mdpl", "float-eulerian", "spherical-float"]


def model_path(name: str) -> Path:
    return DEVICES.get(f"{name}.toml", REF / f"{name}.toml")


@pytest.fixture(scope="module")
def nesm():
    return load_device_model(DEVICES["nesm-gamma.toml"])


# --- FK and Jacobians against roboticstoolbox-python reference vectors -------------------------


@pytest.mark.parametrize("name", MODELS + ["standard-dh-test"])
def test_fk_and_jacobian_match_roboticstoolbox(name):
    model = load_device_model(model_path(name))
    ref = np.load(REF / f"{name}.npz")
    np.testing.assert_allclose(forward_kinematics(model, ref["q"]), ref["T"], rtol=0, atol=1e-12)
    np.testing.assert_allclose(jacobian(model, ref["q"]), ref["J"], rtol=0, atol=1e-12)


def test_nesm_gh_frame_matches_roboticstoolbox(nesm):
    ref = np.load(REF / "nesm-gamma.npz")
    np.testing.assert_allclose(
        forward_kinematics(nesm, ref["q"], upto="O_GH"), ref["T_O_GH"], rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        jacobian(nesm, ref["q"], upto="O_GH"), ref["J_O_GH"], rtol=0, atol=1e-12
    )


@pytest.mark.parametrize("name", MODELS)
def test_jacobian_matches_finite_differences(name):
    model = load_device_model(model_path(name))
    q = np.random.default_rng(3).uniform(-1, 1, size=(4, model.n_joints)) * 0.2
    t0 = forward_kinematics(model, q)
    jac = jacobian(model, q)
    h = 1e-6
    for j in range(model.n_joints):
        dq = np.zeros(model.n_joints)
        dq[j] = h
        t1 = forward_kinematics(model, q + dq)
        v = (t1[:, :3, 3] - t0[:, :3, 3]) / h
        dr = t1[:, :3, :3] @ np.swapaxes(t0[:, :3, :3], 1, 2)  # R1 R0^T ~ I + [w] h
        w = np.stack(
            [dr[:, 2, 1] - dr[:, 1, 2], dr[:, 0, 2] - dr[:, 2, 0], dr[:, 1, 0] - dr[:, 0, 1]],
            axis=1,
        ) / (2 * h)
        np.testing.assert_allclose(jac[:, :3, j], v, atol=1e-5)
        np.testing.assert_allclose(jac[:, 3:, j], w, atol=1e-5)


# --- NESM-γ: hand-derived geometry of Table I --------------------------------------------------


def test_nesm_zero_configuration_by_hand(nesm):
    q = np.zeros(9)
    gh = forward_kinematics(nesm, q, upto="O_GH")[0]
    # passive chain along +y: 0.089 + 0.2 + 0.2 + r2; height 0.8283 + 0.261
    np.testing.assert_allclose(gh[:3, 3], [0.0, 0.489 + 0.150, 1.0893], atol=1e-15)
    np.testing.assert_allclose(gh[:3, :3], np.eye(3), atol=1e-15)
    w = forward_kinematics(nesm, q)[0]
    np.testing.assert_allclose(w[:3, 3], [0.0, 0.639 + 0.3088 + 0.1505, 1.0893], atol=1e-15)
    # theta2 = 90 deg swings the arm lateral, then theta1 = 90 deg lowers it
    q[1] = math.pi / 2
    elbow = forward_kinematics(nesm, q, upto="J4")[0, :3, 3]
    np.testing.assert_allclose(elbow, [0.3088, 0.639, 1.0893], atol=1e-15)
    q[0] = math.pi / 2
    elbow = forward_kinematics(nesm, q, upto="J4")[0, :3, 3]
    np.testing.assert_allclose(elbow, [0.0, 0.639, 1.0893 - 0.3088], atol=1e-15)


def test_nesm_model_contents(nesm):
    assert nesm.joint_names == (
        "theta1",
        "theta2",
        "theta3",
        "theta4",
        "p1",
        "theta_p2",
        "theta_p3",
        "theta_p4",
        "p7",
    )
    assert nesm.couplings == (("Jv", "theta3", 0.5), ("J3", "theta3", 0.5))
    assert nesm.joint("p7").type == "prismatic"
    assert nesm.joint("p7").upper == pytest.approx(0.085)
    assert nesm.joint("theta3").lower == pytest.approx(math.radians(-88))
    r = nesm.with_parameters(r2_m=0.1, r3_m=0.25)
    assert forward_kinematics(r, np.zeros(9), upto="J4")[0, 1, 3] == pytest.approx(0.589 + 0.25)


def test_gh_point_is_equation_5(nesm):
    rng = np.random.default_rng(1)
    passive = np.column_stack([rng.uniform(-0.1, 0.1, 50), rng.uniform(-2, 2, (50, 3))])
    l1, l2, l3, l4 = 0.089, 0.2, 0.2, 0.150
    a2 = passive[:, 1] + math.pi / 2  # eq. 5 measures theta_p2 from +x
    a3, a4 = a2 + passive[:, 2], a2 + passive[:, 2] + passive[:, 3]
    x = l2 * np.cos(a2) + l3 * np.cos(a3) + l4 * np.cos(a4)
    y = l1 + l2 * np.sin(a2) + l3 * np.sin(a3) + l4 * np.sin(a4)
    gh = gh_point(nesm, passive)
    np.testing.assert_allclose(gh[:, 0], x, atol=1e-14)
    np.testing.assert_allclose(gh[:, 1], y, atol=1e-14)
    np.testing.assert_allclose(gh[:, 2], 1.0893 + passive[:, 0], atol=1e-14)


def test_passive_inverse_round_trip_and_unreachable(nesm):
    rng = np.random.default_rng(2)
    passive = np.column_stack([rng.uniform(-0.1, 0.1, 200), rng.uniform(-2.5, 2.5, (200, 3))])
    gh, psi = gh_point(nesm, passive), sa_axis_azimuth(nesm, passive)
    for elbow in (1, -1):
        sol = passive_inverse(nesm, gh, psi, elbow=elbow)
        np.testing.assert_allclose(gh_point(nesm, sol), gh, atol=1e-12)
        np.testing.assert_allclose(np.cos(sa_axis_azimuth(nesm, sol) - psi), 1.0, atol=1e-12)
        assert np.all(np.sign(sol[:, 2]) == elbow)
    # trunk not rotated: sum of passive angles is zero
    sol = passive_inverse(nesm, [[0.05, 0.55, 1.10]])
    assert sol[0, 1:].sum() == pytest.approx(0.0, abs=1e-12)
    assert sol[0, 0] == pytest.approx(1.10 - 1.0893)
    far = passive_inverse(nesm, [[0.0, 2.0, 1.0]])
    assert np.all(np.isnan(far))


# --- loader validation ---------------------------------------------------------------------------


def _doc(**over):
    doc = {
        "device": {"name": "t", "convention": "modified"},
        "joints": [{"name": "q1", "type": "revolute", "range_deg": [-10.0, 10.0]}],
        "rows": [
            {
                "frame": "1",
                "a_m": 0.0,
                "alpha_deg": 0.0,
                "d_m": 0.0,
                "theta_deg": 0.0,
                "joint": "q1",
            }
        ],
    }
    doc.update(over)
    return doc


PRINTED_T6EE = [[1, 0, 0, 0], [0, 1, 0, -0.150], [0, 0, 1, 0.080], [0, 0, 1, 0]]


@pytest.mark.parametrize(
    ("over", "key", "rule"),
    [
        (
            {"rows": [{"frame": "1", "a_m": 0.0, "d_m": 0.0, "theta_deg": 0.0, "joint": "q1"}]},
            "f.toml:rows[0]",
            "missing columns ['alpha_deg']",
        ),
        (
            {"joints": [{"name": "q1", "type": "revolute", "range_deg": [10.0, -10.0]}]},
            "f.toml:joints[0].range_deg",
            "min > max",
        ),
        (
            {"joints": [{"name": "q1", "type": "revolute"}]},
            "f.toml:joints[0].range_deg",
            "missing column",
        ),
        (
            {
                "rows": [
                    {
                        "frame": "1",
                        "a_m": 0.0,
                        "alpha_deg": 0.0,
                        "d_m": 0.0,
                        "theta_deg": 0.0,
                        "joint": "q1",
                    },
                    {"frame": "EE", "transform": PRINTED_T6EE},
                ]
            },
            "f.toml:rows[1].transform",
            "bottom row is [0.0, 0.0, 1.0, 0.0]",
        ),
        (
            {
                "rows": [
                    {
                        "frame": "1",
                        "a_m": "r9_m",
                        "alpha_deg": 0.0,
                        "d_m": 0.0,
                        "theta_deg": 0.0,
                        "joint": "q1",
                    }
                ]
            },
            "f.toml:rows[0].a_m",
            "unknown parameter",
        ),
        (
            {
                "rows": [
                    {
                        "frame": "1",
                        "a_m": 0.0,
                        "alpha_deg": 0.0,
                        "d_m": 0.0,
                        "theta_deg": 0.0,
                        "joint": "q9",
                    }
                ]
            },
            "f.toml:rows[0].joint",
            "unknown joint",
        ),
    ],
)
def test_loader_rejects_bad_models(over, key, rule):
    with pytest.raises(ProtocolError) as exc:
        parse_device_model(_doc(**over), "f.toml")
    assert str(exc.value).startswith(key + ":")
    assert rule in str(exc.value)


def test_loader_rejects_reflection_and_missing_file(tmp_path):
    bad = [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]
    with pytest.raises(ProtocolError, match="determinant -1"):
        parse_device_model(_doc(rows=_doc()["rows"] + [{"frame": "x", "transform": bad}]), "f")
    with pytest.raises(ProtocolError, match="not found"):
        load_device_model(tmp_path / "none.toml")


def test_spherical_float_uses_corrected_t6ee():
    sf = load_device_model(DEVICES["spherical-float.toml"])
    ee = np.array(sf.rows[-1].matrix)
    np.testing.assert_array_equal(ee[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(ee[:3, 3], [0, -0.150, 0.080])


def test_armswing_dependent_lower_limit():
    arm = load_device_model(DEVICES["armswing-mdpl.toml"])
    q = sample_configurations(arm, 2000, seed=4, joints=["theta1", "theta2", "theta3", "theta5"])
    assert np.all(arm.within_limits(q))
    # assumed table: -165 deg at theta2 = 0 rising to -120 deg at |theta2| = 58 deg
    expected = np.radians(-165 + 45 * np.abs(np.degrees(q[:, 1])) / 58)
    np.testing.assert_allclose(arm.lower_limits(q)[:, 2], expected, atol=1e-12)
    assert np.all(q[:, 2] >= expected - 1e-12)
    assert q[:, 3].min() == q[:, 3].max() == 0.0  # theta4 not sampled


# --- manipulability and singularities ------------------------------------------------------------


def _planar_2r(l1=0.3, l2=0.2):
    return parse_device_model(
        _doc(
            joints=[
                {"name": "a", "type": "revolute", "range_deg": [-180.0, 180.0]},
                {"name": "b", "type": "revolute", "range_deg": [-180.0, 180.0]},
            ],
            rows=[
                {
                    "frame": "1",
                    "a_m": 0.0,
                    "alpha_deg": 0.0,
                    "d_m": 0.0,
                    "theta_deg": 0.0,
                    "joint": "a",
                },
                {
                    "frame": "2",
                    "a_m": l1,
                    "alpha_deg": 0.0,
                    "d_m": 0.0,
                    "theta_deg": 0.0,
                    "joint": "b",
                },
                {"frame": "E", "a_m": l2, "alpha_deg": 0.0, "d_m": 0.0, "theta_deg": 0.0},
            ],
        )
    )


def test_manipulability_of_planar_2r_by_hand():
    model = _planar_2r()
    q = np.column_stack([np.linspace(-1, 1, 7), np.linspace(-3, 3, 7)])
    jxy = jacobian(model, q)[:, :2, :]
    expected = 0.3 * 0.2 * np.abs(np.sin(q[:, 1]))  # Yoshikawa: l1 l2 |sin q2|
    np.testing.assert_allclose(yoshikawa(jxy), expected, atol=1e-15)
    np.testing.assert_allclose(singular_value_product(jxy), expected, atol=1e-15)
    np.testing.assert_allclose(normalise_to_max(expected).max(), 1.0)
    qs = np.array([[0.2, 0.0], [0.2, 1.0], [0.0, math.pi]])
    sing = find_singularities(jacobian(model, qs)[:, :2, :], qs)
    np.testing.assert_array_equal(sing.mask, [True, False, True])
    np.testing.assert_array_equal(sing.rank, [1, 2, 1])


def test_gimbal_lock_of_float_at_rest():
    fl = load_device_model(DEVICES["float-eulerian.toml"])
    q = np.radians([[0, 0, 30, 0, 10], [0, 0, 30, 0.5, 10], [0, 0, 30, 60, 10]])
    np.testing.assert_array_equal(
        gimbal_lock(fl, q, ("theta3", "theta4", "theta5")), [True, True, False]
    )
    rot = select(jacobian(fl, q), "rotational", [2, 3, 4])
    np.testing.assert_allclose(yoshikawa(rot), np.abs(np.sin(q[:, 3])), atol=1e-7)  # sqrt of det


# --- areas, rotation map, coverage ---------------------------------------------------------------


def test_theoretical_areas_of_seed_003_table_iv():
    assert theoretical_area(90, 90, 0.295) == pytest.approx(0.137, rel=0.005)
    assert theoretical_area(161.5, 151.5, 0.295) == pytest.approx(0.463, rel=0.005)
    # whole sphere
    assert rectangle_area(-math.pi, math.pi, 0, math.pi, 1.0) == pytest.approx(4 * math.pi)


def test_sample_areas_on_known_region():
    rng = np.random.default_rng(5)
    u = rng.normal(size=(200_000, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    theta, phi = sphere_angles(u)
    keep = (theta >= 0) & (theta <= math.pi / 2) & (phi <= math.pi / 2)
    exact = 0.295**2 * math.pi / 2
    assert area_from_cells(theta[keep], phi[keep], 0.295) == pytest.approx(exact, rel=0.01)
    assert area_from_rectangles(theta[keep], phi[keep], 0.295) == pytest.approx(exact, rel=0.01)


def test_seed_002_coverage_column():
    human = [170, -60, 120, -20, 90, -60]
    device = [144.89, -50.39, 171.5, -64.81, 30.15, -85.91]
    paper = [85.23, 83.99, 100.00, 100.00, 33.50, 100.00]
    np.testing.assert_allclose(coverage_pct(human, device), paper, atol=0.01)
    assert coverage_pct(-20, 5) == 0.0


def test_float_roll_pitch_yaw_by_construction():
    fl = load_device_model(DEVICES["float-eulerian.toml"])
    # J3 = J4 = 90 deg puts the arm straight forward; J5 then is pure axial rotation
    q = np.radians([[0, 0, 90, 90, r] for r in (-40, 0, 25)])
    ypr = np.degrees(yaw_pitch_roll(fl, q))
    np.testing.assert_allclose(ypr[:, :2], 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(ypr[:, 2]), [40, 0, 25], atol=1e-9)


# --- command ------------------------------------------------------------------------------------


def test_cli_pose_prints_transform(capsys):
    from pipeline.cli import main

    assert (
        main(
            [
                "kinematics",
                str(DEVICES["nesm-gamma.toml"]),
                "--pose",
                "0",
                "90",
                "0",
                "0",
                "0",
                "0",
                "0",
                "0",
                "0",
                "--degrees",
            ]
        )
        == 0
    )
    t = np.array(json.loads(capsys.readouterr().out)["transform"])
    np.testing.assert_allclose(t[:3, 3], [0.3088 + 0.1505, 0.639, 1.0893], atol=1e-12)
    assert main(["kinematics", str(DEVICES["nesm-gamma.toml"]), "--pose", "0"]) == 2


@pytest.mark.slow
def test_cli_analysis_writes_tables(tmp_path):
    import pandas as pd

    from pipeline.cli import main

    out = tmp_path / "out"
    assert (
        main(
            [
                "kinematics",
                str(DEVICES["armswing-mdpl.toml"]),
                "--out",
                str(out),
                "--samples",
                "200",
                "--seed",
                "1",
            ]
        )
        == 0
    )
    rom = pd.read_csv(out / "tables" / "rom_coverage.csv")
    assert list(rom.columns) == ["device", "movement", "human_deg", "device_deg", "coverage_pct"]
    np.testing.assert_allclose(rom["coverage_pct"], [85.23, 83.99, 100, 100, 33.5, 100], atol=0.01)
    area = pd.read_csv(out / "tables" / "workspace_area.csv")
    assert set(area["region"]) >= {"GH", "GH+SC"}
    man = pd.read_csv(out / "tables" / "manipulability.csv")
    assert list(man.columns) == ["device", "measure", "min", "median", "max"]
    assert (out / "report.html").read_text().count("data:image/svg+xml;base64") >= 1
    for fig_id in ("workspace-manipulability",):
        for suffix in (".svg", ".pdf", ".png", ".txt"):
            assert (out / "figures" / f"{fig_id}{suffix}").is_file(), (fig_id, suffix)
    assert (out / "report.pdf").read_bytes().startswith(b"%PDF")
