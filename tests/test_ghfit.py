"""GH centre fit: synthetic sweeps with a known centre, and real laser scans of spheres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.core import rotations as rot
from pipeline.core.errors import StageError
from pipeline.kinds import load_protocol
from pipeline.stages import ghfit

REFINE = load_protocol("nesm-gamma").gh_fit.refine

SHARED = Path(__file__).resolve().parents[2] / "shared"
SPHERES = SHARED / "real-data" / "sphere-scans"

GH_AM = np.array([0.012, -0.035, -0.048])  # true GH centre in the AM frame (m)
ARM_R = 0.22  # UA sensor distance from the GH centre (m)


def _directions(az_deg, el_deg):
    az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
    return np.column_stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), -np.sin(el)])


def _octant_sweep(n=400):
    """Vertical and horizontal back-and-forth arcs spanning an eighth of a sphere."""
    s = np.linspace(0, 1, n // 4)
    arcs = [
        (90 * s, 0 * s),
        (90 * s, 45 + 0 * s),
        (0 * s, 90 * s),
        (60 + 0 * s, 80 * s),
    ]
    az = np.concatenate([a for a, _ in arcs])
    el = np.concatenate([e for _, e in arcs])
    return _directions(az, el)


def _in_tracker(u_am, seed=0, noise_m=0.0005):
    """AM poses wandering in S and the UA positions they imply (both in S)."""
    rng = np.random.default_rng(seed)
    n = len(u_am)
    am_p = np.array([0.1, 0.2, -0.3]) + np.cumsum(rng.normal(0, 0.0005, (n, 3)), axis=0)
    am_r = Rotation.from_rotvec([0.2, -0.4, 1.1]) * Rotation.from_rotvec(
        np.cumsum(rng.normal(0, 0.003, (n, 3)), axis=0)
    )
    ua_am = GH_AM + ARM_R * u_am + rng.normal(0, noise_m, (n, 3))
    ua_s = am_p + am_r.apply(ua_am)
    return am_p, am_r.as_quat()[:, [3, 0, 1, 2]], ua_s, ua_am


def test_ua_in_am_inverts_the_am_pose():
    am_p, am_q, ua_s, ua_am = _in_tracker(_octant_sweep(40), noise_m=0.0)
    am_q[5] = np.nan
    got = ghfit.ua_in_am(am_p, am_q, ua_s)
    ok = np.arange(40) != 5
    np.testing.assert_allclose(got[ok], ua_am[ok], atol=1e-12)
    assert np.all(np.isnan(got[5]))


def test_noise_free_fit_is_exact():
    p = GH_AM + ARM_R * _octant_sweep()
    c, r = ghfit.fit_sphere_algebraic(p)
    np.testing.assert_allclose(c, GH_AM, atol=1e-10)
    assert r == pytest.approx(ARM_R, abs=1e-10)


def test_noisy_octant_sweep_recovers_centre():
    am_p, am_q, ua_s, _ = _in_tracker(_octant_sweep(), seed=1, noise_m=0.001)
    pts = ghfit.ua_in_am(am_p, am_q, ua_s)
    pts[::37] = np.nan  # dropouts are ignored
    fit = ghfit.fit_sphere(pts, min_span_deg=60, min_minor_span_deg=40, refine=REFINE)
    assert np.linalg.norm(fit.center_m - GH_AM) < 0.002
    assert abs(fit.radius_m - ARM_R) < 0.0015
    assert 0.0007 < fit.residual_rms_m < 0.0013  # ~1 mm noise
    assert fit.span_deg[0] > 85 and fit.span_deg[1] > 60
    assert fit.refined and fit.n_points == 400 - len(range(0, 400, 37))


def test_gh_trajectory_puts_the_centre_in_frame_o():
    am_p, am_q, _, _ = _in_tracker(_octant_sweep(20), noise_m=0.0)
    T_S_O = rot.pose_to_matrix([0.3, 0.0, 0.1], [np.cos(0.3), 0, 0, np.sin(0.3)])
    got = ghfit.gh_trajectory(T_S_O, am_p, am_q, GH_AM)
    want = rot.transform_points(T_S_O, rot.transform_points(rot.pose_to_matrix(am_p, am_q), GH_AM))
    np.testing.assert_allclose(got, want, atol=1e-12)


@pytest.mark.parametrize(
    "az, el, why",
    [
        (np.linspace(0, 90, 200), np.zeros(200), "single horizontal arc"),
        (np.full(200, 30.0), np.linspace(0, 80, 200), "single vertical arc"),
        (*np.meshgrid(np.linspace(0, 6, 15), np.linspace(0, 6, 15)), "tiny patch"),
    ],
)
def test_small_or_flat_sweep_is_refused(az, el, why):
    rng = np.random.default_rng(2)
    u = _directions(np.ravel(az), np.ravel(el))
    pts = GH_AM + ARM_R * u + rng.normal(0, 0.0005, u.shape)
    with pytest.raises(StageError) as err:
        ghfit.fit_sphere(pts, min_span_deg=60, min_minor_span_deg=40, refine=REFINE)
    assert err.value.code == "cor-span-too-small", why
    assert "need 60 x 40 deg" in str(err.value)


def test_real_sphere_scans_radius():
    files = sorted(SPHERES.glob("SPH*-segmented.xyz")) if SPHERES.is_dir() else []
    if not files:
        pytest.skip(f"real sphere scans absent: {SPHERES}")
    for f in files:
        pts = np.loadtxt(f)
        fit = ghfit.fit_sphere(pts, min_span_deg=30, min_minor_span_deg=30, refine=REFINE)
        # The scanned reference spheres measure 100 mm across (50 mm radius): the fit gives
        # 50.00-50.07 mm with ~0.1 mm residual RMS on all three scans.
        assert fit.radius_m * 1e3 == pytest.approx(50.0, abs=0.15), f.name
        assert fit.residual_rms_m < 0.0002, f.name
        c_alg, r_alg = ghfit.fit_sphere_algebraic(pts)
        assert abs(r_alg - fit.radius_m) < 0.0002
