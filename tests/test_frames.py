"""Eq. (10) cutter frames and pass curves against analytic facts."""
from pathlib import Path

import numpy as np
import pytest
from surfaces import concave_cylinder

import camkit
from camkit.geometry import dualquat as dq
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames, tool_side_sign


def plane():
    cp = [[[x, y, 0.0] for y in (0.0, 2.0)] for x in (0.0, 2.0)]
    return camkit.load_surface({"type": "bezier", "degree": [1, 1], "control_points": cp})


RNG = np.random.default_rng(3)


def test_cc_point_is_rim_point_and_axis_follows_lead():
    curve = PassCurve(plane(), "v", 0.5, 1.0)
    o, R = local_frames(curve, np.array([0.3, 0.7]))
    lam = np.array([7.0, 33.0])
    M = dq.dq_to_matrix(cutter_poses(o, R, lam, 0.0, 0.4))
    cc = np.einsum("nij,j->ni", M, [0.4, 0, 0, 1])[:, :3]
    np.testing.assert_allclose(cc, o, atol=1e-14)
    x_l, z_l = R[:, :, 0], R[:, :, 2]
    expect = np.sin(np.deg2rad(lam))[:, None] * x_l + np.cos(np.deg2rad(lam))[:, None] * z_l
    np.testing.assert_allclose(M[:, :3, 2], expect, atol=1e-14)


def test_cc_point_is_the_lowest_point_of_the_bottom_for_any_tilt():
    """On a plane the bottom disc never dips below the CC point, whatever lead and tilt."""
    curve = PassCurve(plane(), "v", 0.5, 1.0)
    o, R = local_frames(curve, np.full(200, 0.5))
    lam = RNG.uniform(1, 60, 200)
    om = RNG.uniform(-60, 60, 200)
    M = dq.dq_to_matrix(cutter_poses(o, R, lam, om, 0.3))
    th = np.linspace(0, 2 * np.pi, 721)
    rim = np.stack([0.3 * np.cos(th), 0.3 * np.sin(th), 0 * th, 1 + 0 * th], 1)
    z = np.einsum("nij,kj->nki", M, rim)[..., 2]
    assert z.min() > -1e-12
    np.testing.assert_allclose(z[:, 0], 0.0, atol=1e-14)


def test_effective_cutting_radius():
    """Rim near the CC point: z = y^2 sin(lambda) / (2 r cos^2(omega)) (MOTION_MATH.md 5)."""
    r, lam, om = 0.3, 12.0, 25.0
    curve = PassCurve(plane(), "v", 0.5, 1.0)
    o, R = local_frames(curve, np.array([0.5]))
    M = dq.dq_to_matrix(cutter_poses(o, R, lam, om, r))[0]
    th = np.linspace(-0.02, 0.02, 41)
    rim = np.stack([r * np.cos(th), r * np.sin(th), 0 * th, 1 + 0 * th], 1) @ M.T
    local = (rim[:, :3] - o[0]) @ R[0]
    y, z = local[:, 1], local[:, 2]
    r_eff = r * np.cos(np.deg2rad(om)) ** 2 / np.sin(np.deg2rad(lam))
    np.testing.assert_allclose(z[np.abs(y) > 1e-4], y[np.abs(y) > 1e-4] ** 2 / (2 * r_eff), rtol=2e-2)


def test_local_frame_is_orthonormal_and_tool_side():
    s = camkit.load_surface(concave_cylinder())
    side = tool_side_sign(s)
    curve = PassCurve(s, "v", 0.3, side)
    _, R = local_frames(curve, np.linspace(0, 1, 9))
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3), (9, 1, 1)), atol=1e-12)
    assert np.all(R[:, 2, 2] > 0)  # the trough is machined from +Z
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)


def test_closest_parameter_recovers_curve_points():
    s = camkit.load_surface(concave_cylinder())
    curve = PassCurve(s, "u", 0.4, 1.0)
    w = RNG.uniform(0.05, 0.95, 20)
    got = curve.closest_parameter(curve.points(w), np.clip(w + RNG.normal(0, 0.05, 20), 0, 1))
    np.testing.assert_allclose(got, w, atol=1e-10)


def _curved(direction, reverse):
    from camkit.toolpath.frames import AcrossCurve
    s = camkit.load_surface(Path(__file__).resolve().parents[1] / "data" / "paper_example.json")
    g = AcrossCurve.constant(0.0, (0.0, 1.0), 4)
    g = g.with_coefficients(0.3 + 0.2 * np.sin(np.arange(len(g.coefficients))))
    return PassCurve(s, direction, float(np.mean(g.coefficients)), 1.0, reverse, g), g


@pytest.mark.parametrize("direction", ["u", "v"])
@pytest.mark.parametrize("reverse", [False, True])
def test_curved_pass_derivatives_are_those_of_its_points(direction, reverse):
    """An iso-scallop pass S(g(s), s): its first and second derivatives along the running
    parameter (the chain rule) against central differences of its points, and its
    surface parameters on the B-spline g."""
    curve, g = _curved(direction, reverse)
    w = np.linspace(0.05, 0.95, 9)
    pt, d1, d2, n = curve.derivatives(w)
    e = 1e-4
    fd1 = (curve.points(w + e) - curve.points(w - e)) / (2 * e)
    fd2 = (curve.points(w + e) - 2 * curve.points(w) + curve.points(w - e)) / e ** 2
    np.testing.assert_allclose(d1, fd1, atol=1e-6 * np.abs(fd1).max())
    np.testing.assert_allclose(d2, fd2, atol=1e-4 * np.abs(fd2).max())
    s = 1.0 - w if reverse else w
    uv = curve.uv(w)
    np.testing.assert_allclose(uv[:, 0 if direction == "v" else 1], g(s), atol=1e-15)
    np.testing.assert_allclose(uv[:, 1 if direction == "v" else 0], s, atol=1e-15)
    np.testing.assert_allclose(np.abs(np.sum(n * d1, axis=1)), 0.0, atol=1e-12)
