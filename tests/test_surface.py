"""camkit.geometry.surface: each check against an independent route (Bernstein sums,
scipy BSpline, analytic geometry, finite differences, independent projection)."""
from __future__ import annotations

from math import comb
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import BSpline

from camkit.geometry.differential import is_degenerate
from camkit.geometry.surface import Surface
from camkit.io.surface_file import load_model, load_surface

DATA = Path(__file__).resolve().parents[1] / "data"
R2 = np.sqrt(2.0) / 2.0


def bezier_knots(p):
    return np.r_[np.zeros(p + 1), np.ones(p + 1)]


def make_bezier(cp, w=None, name="b"):
    cp = np.asarray(cp, float)
    p, q = cp.shape[0] - 1, cp.shape[1] - 1
    w = np.ones(cp.shape[:2]) if w is None else np.asarray(w, float)
    return Surface(name, (p, q), cp, w, bezier_knots(p), bezier_knots(q), "bezier")


def sphere(R=2.0, c=(1.0, -0.5, 0.25)):
    """Full sphere of revolution from rational quadratic arcs (u: south->north
    semicircle, v: full circle). Su x Sv points inward."""
    prof = np.array([[0, -R], [R, -R], [R, 0], [R, R], [0, R]], float)
    wp = np.array([1, R2, 1, R2, 1])
    circ = np.array([[1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0], [-1, -1], [0, -1], [1, -1],
                     [1, 0]], float)
    wc = np.array([1, R2, 1, R2, 1, R2, 1, R2, 1])
    cp = np.empty((5, 9, 3))
    cp[..., 0] = prof[:, None, 0] * circ[None, :, 0]
    cp[..., 1] = prof[:, None, 0] * circ[None, :, 1]
    cp[..., 2] = prof[:, None, 1]
    cp += np.asarray(c)
    ku = np.array([0, 0, 0, .5, .5, 1, 1, 1], float)
    kv = np.array([0, 0, 0, .25, .25, .5, .5, .75, .75, 1, 1, 1], float)
    return Surface("sphere", (2, 2), cp, wp[:, None] * wc[None, :], ku, kv, "nurbs"), R, c


def cylinder(R=1.5, H=3.0):
    """Quarter cylinder x^2 + y^2 = R^2, degree (2, 1): u around, v along z."""
    arc = np.array([[R, 0], [R, R], [0, R]], float)
    cp = np.empty((3, 2, 3))
    cp[:, :, :2] = arc[:, None, :]
    cp[:, 0, 2], cp[:, 1, 2] = 0.0, H
    w = np.array([[1, 1], [R2, R2], [1, 1]])
    return Surface("cyl", (2, 1), cp, w, bezier_knots(2), bezier_knots(1), "nurbs"), R


def saddle():
    """z = x^2 - y^2 on [-1, 1]^2 as a biquadratic Bezier patch (x = 2u-1, y = 2v-1)."""
    c = np.array([1.0, -1.0, 1.0])          # Bernstein coefficients of (2t-1)^2
    xs = np.array([-1.0, 0.0, 1.0])
    cp = np.empty((3, 3, 3))
    cp[..., 0] = xs[:, None]
    cp[..., 1] = xs[None, :]
    cp[..., 2] = c[:, None] - c[None, :]
    return make_bezier(cp, name="saddle")


def random_nurbs(rng, p=3, q=2, nu=7, nv=6):
    def knots(deg, n):
        inner = np.sort(rng.random(n - deg - 1))
        return np.r_[np.zeros(deg + 1), inner, np.ones(deg + 1)] * 2.0 - 0.5
    cp = rng.normal(size=(nu, nv, 3))
    w = rng.uniform(0.5, 2.0, size=(nu, nv))
    return Surface("r", (p, q), cp, w, knots(p, nu), knots(q, nv), "nurbs")


@pytest.fixture(scope="module")
def paper():
    return load_surface(DATA / "paper_example.json")


@pytest.fixture(scope="module")
def teapot():
    return load_model(DATA / "utah_teapot.json")


# --- evaluation -------------------------------------------------------------------------
def test_bezier_matches_bernstein_sum(paper):
    rng = np.random.default_rng(0)
    u, v = rng.random(200), rng.random(200)
    p, q = paper.degree
    cp = paper.control_points
    ref = np.zeros((200, 3))
    for i in range(p + 1):
        for j in range(q + 1):
            b = comb(p, i) * u**i * (1 - u)**(p - i) * comb(q, j) * v**j * (1 - v)**(q - j)
            ref += b[:, None] * cp[i, j]
    np.testing.assert_allclose(paper.evaluate(u, v), ref, atol=1e-12)
    assert paper.evaluate(0.3, 0.6).shape == (3,)
    assert paper.evaluate(u.reshape(10, 20), v.reshape(10, 20)).shape == (10, 20, 3)
    np.testing.assert_allclose(paper.evaluate(1.0, 1.0), cp[-1, -1], atol=1e-12)


def test_rational_bezier_matches_homogeneous_bernstein():
    rng = np.random.default_rng(1)
    cp, w = rng.normal(size=(4, 3, 3)), rng.uniform(0.3, 3, size=(4, 3))
    s = make_bezier(cp, w)
    u, v = rng.random(50), rng.random(50)
    num, den = np.zeros((50, 3)), np.zeros(50)
    for i in range(4):
        for j in range(3):
            b = comb(3, i) * u**i * (1 - u)**(3 - i) * comb(2, j) * v**j * (1 - v)**(2 - j)
            num += (b * w[i, j])[:, None] * cp[i, j]
            den += b * w[i, j]
    np.testing.assert_allclose(s.evaluate(u, v), num / den[:, None], atol=1e-12)
    assert s.is_rational


def test_bspline_matches_scipy_tensor():
    rng = np.random.default_rng(2)
    s = random_nurbs(rng, 3, 2, 8, 6)
    s = Surface("b", s.degree, s.control_points, np.ones_like(s.weights), s.knots_u,
                s.knots_v, "bspline")
    (u0, u1), (v0, v1) = s.domain
    u = np.r_[rng.uniform(u0, u1, 100), u1, u0]
    v = np.r_[rng.uniform(v0, v1, 100), v1, v0]
    ref = np.empty((u.size, 3))
    for c in range(3):
        # independent route: scipy curves along v for each u-row, then along u
        rows = BSpline(s.knots_v, s.control_points[:, :, c].T, 2)(v)   # (n, nu)
        for k in range(u.size):
            ref[k, c] = BSpline(s.knots_u, rows[k], 3)(u[k])
    np.testing.assert_allclose(s.evaluate(u, v), ref, atol=1e-12)


def test_grid_matches_scattered_and_clamps():
    s = random_nurbs(np.random.default_rng(3))
    (u0, u1), (v0, v1) = s.domain
    u = np.linspace(u0, u1, 37)
    v = np.linspace(v0, v1, 23)
    g = s.evaluate_grid(u, v, order=2)
    d = s.derivatives(u[:, None], v[None, :], order=2)
    for k in ("point", "su", "sv", "suu", "suv", "svv"):
        np.testing.assert_allclose(getattr(g, k), getattr(d, k), atol=1e-10, rtol=1e-11)
    assert g.point.shape == (37, 23, 3)
    # outside the domain -> clamped to the boundary
    np.testing.assert_allclose(s.evaluate(u1 + 5, v0 - 1), s.evaluate(u1, v0), atol=0)
    assert s.derivatives(0.1, 0.2).suu is None


def test_nurbs_cylinder_points_on_radius():
    s, R = cylinder()
    rng = np.random.default_rng(4)
    P = s.evaluate(rng.random(1000), rng.random(1000))
    np.testing.assert_allclose(np.hypot(P[:, 0], P[:, 1]), R, atol=1e-12)


def test_nurbs_sphere_points_on_radius():
    s, R, c = sphere()
    rng = np.random.default_rng(5)
    P = s.evaluate(rng.random(2000), rng.random(2000))
    np.testing.assert_allclose(np.linalg.norm(P - c, axis=1), R, atol=1e-12)
    G = s.evaluate_grid(np.linspace(0, 1, 41), np.linspace(0, 1, 33), order=0).point
    np.testing.assert_allclose(np.linalg.norm(G - c, axis=-1), R, atol=1e-12)


def test_derivatives_match_finite_differences():
    s = random_nurbs(np.random.default_rng(6))
    rng = np.random.default_rng(7)
    (u0, u1), (v0, v1) = s.domain
    u = rng.uniform(u0 + 0.05, u1 - 0.05, 30)
    v = rng.uniform(v0 + 0.05, v1 - 0.05, 30)
    h = 1e-5
    d = s.derivatives(u, v, order=2)
    E = s.evaluate
    scale = np.abs(s.control_points).max()
    np.testing.assert_allclose(d.su, (E(u + h, v) - E(u - h, v)) / (2 * h), atol=1e-6 * scale * 10)
    np.testing.assert_allclose(d.sv, (E(u, v + h) - E(u, v - h)) / (2 * h), atol=1e-6 * scale * 10)
    h2 = 1e-4
    D = lambda uu, vv: s.derivatives(uu, vv, 1)  # noqa: E731
    # second derivatives from differences of first derivatives (knot-span interior
    # points may sit near a knot: use a tolerance that allows the C^(p-1) kink)
    suu = (D(u + h2, v).su - D(u - h2, v).su) / (2 * h2)
    svv = (D(u, v + h2).sv - D(u, v - h2).sv) / (2 * h2)
    suv = (D(u, v + h2).su - D(u, v - h2).su) / (2 * h2)
    for a, b in ((d.suu, suu), (d.svv, svv), (d.suv, suv)):
        err = np.linalg.norm(a - b, axis=1)
        assert np.median(err) < 1e-5 * max(1.0, np.abs(a).max())


# --- curvature --------------------------------------------------------------------------
def test_sphere_curvatures_and_normals():
    s, R, c = sphere()
    rng = np.random.default_rng(8)
    u, v = rng.uniform(0.05, 0.95, 100), rng.random(100)
    n = s.normal(u, v)
    P = s.evaluate(u, v)
    # Su x Sv points inward for this parametrisation
    np.testing.assert_allclose(n, -(P - c) / R, atol=1e-10)
    pc = s.principal_curvatures(u, v)
    # surface bends toward the (inward) normal: +1/R
    np.testing.assert_allclose(pc.k1, 1 / R, atol=1e-9)
    np.testing.assert_allclose(pc.k2, 1 / R, atol=1e-9)
    np.testing.assert_allclose(s.normal_curvature(u, v, 0.3, -0.7), 1 / R, atol=1e-9)
    # poles (collapsed edges u = 0, 1): finite unit limit normals pointing inward
    up = np.array([0.0, 0.0, 1.0, 1.0])
    vp = np.array([0.0, 0.37, 0.5, 1.0])
    npole = s.normal(up, vp)
    assert np.all(np.isfinite(npole))
    np.testing.assert_allclose(np.linalg.norm(npole, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(npole[:, 2], [1, 1, -1, -1], atol=1e-5)


def test_cylinder_curvatures_and_directions():
    s, R = cylinder()
    rng = np.random.default_rng(9)
    u, v = rng.random(50), rng.random(50)
    P = s.evaluate(u, v)
    n = s.normal(u, v)
    radial = np.c_[P[:, :2], np.zeros(50)] / R
    # Su (around) x Sv (+z) points outward; the cylinder bends away: k = -1/R and 0
    np.testing.assert_allclose(n, radial, atol=1e-12)
    pc = s.principal_curvatures(u, v)
    np.testing.assert_allclose(pc.k1, 0.0, atol=1e-10)
    np.testing.assert_allclose(pc.k2, -1 / R, atol=1e-10)
    np.testing.assert_allclose(np.abs(pc.d1[:, 2]), 1.0, atol=1e-9)      # generator
    circle_dir = np.c_[-P[:, 1], P[:, 0], np.zeros(50)] / R
    np.testing.assert_allclose(np.abs(np.einsum("ij,ij->i", pc.d2, circle_dir)), 1.0,
                               atol=1e-9)


def test_saddle_curvatures_euler():
    s = saddle()
    pc = s.principal_curvatures(0.5, 0.5)
    assert abs(pc.k1 - 2.0) < 1e-12 and abs(pc.k2 + 2.0) < 1e-12
    np.testing.assert_allclose(np.abs(pc.d1), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(np.abs(pc.d2), [0, 1, 0], atol=1e-12)
    # analytic at general points: z = x^2 - y^2, Monge patch formulas
    rng = np.random.default_rng(10)
    u, v = rng.random(40), rng.random(40)
    x, y = 2 * u - 1, 2 * v - 1
    fx, fy = 2 * x, -2 * y
    W = 1 + fx**2 + fy**2
    K = (2 * -2) / W**2
    H = ((1 + fy**2) * 2 + (1 + fx**2) * -2) / (2 * W**1.5)
    pc = s.principal_curvatures(u, v)
    np.testing.assert_allclose(pc.k1 * pc.k2, K, atol=1e-10)
    np.testing.assert_allclose((pc.k1 + pc.k2) / 2, H, atol=1e-10)
    # normal curvature in principal directions and Euler's formula
    ff = s.fundamental_forms(u, v)
    d = s.derivatives(u, v)
    for dd, k in ((pc.d1, pc.k1), (pc.d2, pc.k2)):
        # express the 3-D direction in (du, dv) by least squares on [Su Sv]
        J = np.stack([d.su, d.sv], axis=2)
        duv = np.linalg.solve(np.einsum("nki,nkj->nij", J, J),
                              np.einsum("nki,nk->ni", J, dd)[..., None])[..., 0]
        np.testing.assert_allclose(s.normal_curvature(u, v, duv[:, 0], duv[:, 1]), k,
                                   atol=1e-10)
    theta = 0.7
    t3 = np.cos(theta) * pc.d1 + np.sin(theta) * pc.d2
    J = np.stack([d.su, d.sv], axis=2)
    duv = np.linalg.solve(np.einsum("nki,nkj->nij", J, J),
                          np.einsum("nki,nk->ni", J, t3)[..., None])[..., 0]
    euler = pc.k1 * np.cos(theta)**2 + pc.k2 * np.sin(theta)**2
    np.testing.assert_allclose(s.normal_curvature(u, v, duv[:, 0], duv[:, 1]), euler,
                               atol=1e-10)
    assert ff.E.shape == (40,)


# --- projection -------------------------------------------------------------------------
def test_projection_recovers_parameters_and_offsets(paper):
    rng = np.random.default_rng(11)
    uv = rng.uniform(0.02, 0.98, size=(300, 2))
    P = paper.evaluate(uv[:, 0], uv[:, 1])
    pr = paper.project(P)
    np.testing.assert_allclose(pr.uv, uv, atol=1e-9)
    assert np.all(pr.distance < 1e-9)
    off = 0.01
    n = paper.normal(uv[:, 0], uv[:, 1])
    pr = paper.project(P + off * n)
    np.testing.assert_allclose(pr.distance, off, atol=1e-10)
    np.testing.assert_allclose(pr.uv, uv, atol=1e-7)
    # with given seeds
    pr2 = paper.project(P + off * n, uv_seed=np.clip(uv + 0.02, 0, 1))
    np.testing.assert_allclose(pr2.uv, uv, atol=1e-7)


def test_projection_beyond_boundary():
    s, R = cylinder()
    # beyond the top edge v = 1 (z = H): closest point is on the edge, same angle
    ang = np.linspace(0.1, 1.4, 20)
    P = np.c_[2 * R * np.cos(ang), 2 * R * np.sin(ang), np.full(20, 5.0)]
    pr = s.project(P)
    np.testing.assert_allclose(pr.uv[:, 1], 1.0, atol=1e-12)
    np.testing.assert_allclose(pr.point, np.c_[R * np.cos(ang), R * np.sin(ang),
                                               np.full(20, 3.0)], atol=1e-9)
    np.testing.assert_allclose(pr.distance, np.hypot(R, 2.0), atol=1e-9)
    # beyond a corner
    pr = s.project(np.array([[3.0, -1.0, -2.0]]))
    np.testing.assert_allclose(pr.point[0], [R, 0, 0], atol=1e-9)


# --- tessellation -----------------------------------------------------------------------
def _true_mesh_error(surf, tess, rng, n=400):
    mesh = tess.mesh
    f = rng.integers(0, len(mesh.faces), n)
    b = rng.dirichlet(np.ones(3), n)
    X = np.einsum("ni,nij->nj", b, mesh.vertices[mesh.faces[f]])
    seed = np.einsum("ni,nij->nj", b, tess.uv[mesh.faces[f]])
    return surf.project(X, uv_seed=seed).distance.max()


def test_tessellation_bound_and_orientation(paper):
    tol = 1e-3
    t = paper.tessellate(tol)
    assert 0 < t.chordal_error <= tol
    assert t.uv.shape == (len(t.mesh.vertices), 2)
    err = _true_mesh_error(paper, t, np.random.default_rng(12))
    assert err <= t.chordal_error
    c = t.uv[t.mesh.faces].mean(axis=1)
    assert np.all(np.einsum("ij,ij->i", t.mesh.face_normals, paper.normal(c[:, 0], c[:, 1]))
                  > 0.9)


def test_tessellation_sphere_rational():
    s, R, c = sphere()
    t = s.tessellate(1e-3)
    assert t.chordal_error <= 1e-3
    # independent: the distance of a point to the sphere is | |X - c| - R |
    rng = np.random.default_rng(13)
    f = rng.integers(0, len(t.mesh.faces), 2000)
    b = rng.dirichlet(np.ones(3), 2000)
    X = np.einsum("ni,nij->nj", b, t.mesh.vertices[t.mesh.faces[f]])
    assert np.abs(np.linalg.norm(X - c, axis=1) - R).max() <= t.chordal_error
    assert np.all(t.mesh.area_faces > 0)


def test_tessellation_every_teapot_patch(teapot):
    rng = np.random.default_rng(14)
    for s in teapot:
        t = s.tessellate(0.01)
        assert t.chordal_error <= 0.01, s.name
        assert np.all(np.isfinite(t.mesh.vertices)), s.name
        assert np.all(t.mesh.area_faces > 0), s.name
        fn = t.mesh.face_normals
        assert np.all(np.isfinite(fn))
        c = t.uv[t.mesh.faces].mean(axis=1)
        assert np.all(np.einsum("ij,ij->i", fn, s.normal(c[:, 0], c[:, 1])) > 0), s.name
        assert _true_mesh_error(s, t, rng, 100) <= t.chordal_error, s.name


def test_teapot_pole_normals_finite_unit(teapot):
    e = np.linspace(0, 1, 11)
    u = np.r_[np.zeros(11), np.ones(11), e, e]
    v = np.r_[e, e, np.zeros(11), np.ones(11)]
    n_degenerate = 0
    for s in teapot:
        d = s.derivatives(u, v)
        cr = np.linalg.norm(np.cross(d.su, d.sv), axis=1)
        n_degenerate += int(np.sum(cr < 1e-12))
        n = s.normal(u, v)
        assert np.all(np.isfinite(n)), s.name
        np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
        # the limit normal agrees with the normal just inside the domain
        ui = np.clip(u, 1e-4, 1 - 1e-4)
        vi = np.clip(v, 1e-4, 1 - 1e-4)
        assert np.all(np.einsum("ij,ij->i", n, s.normal(ui, vi)) > 0.99), s.name
        pc = s.principal_curvatures(u, v)
        assert np.all(np.isfinite(pc.k1)) and np.all(np.isfinite(pc.d1))
    assert n_degenerate > 0      # the data really has poles


# --- fast evaluation paths and projection against independent references ---------------
def _bernstein_ders(n, i, t, k):
    """k-th derivative of comb(n, i) t^i (1-t)^(n-i), by the product rule (direct sum)."""
    out = np.zeros_like(t)
    for a in range(k + 1):          # a derivatives on t^i, k-a on (1-t)^(n-i)
        if a > i or k - a > n - i:
            continue
        fa = np.prod(range(i - a + 1, i + 1))
        fb = np.prod(range(n - i - (k - a) + 1, n - i + 1)) * (-1) ** (k - a)
        out += comb(k, a) * fa * fb * t ** (i - a) * (1 - t) ** (n - i - (k - a))
    return comb(n, i) * out


def _quotient(Ah):
    """Rational derivatives from homogeneous ones (dict (a, b) -> (m, 4))."""
    w = {k: x[:, 3:] for k, x in Ah.items()}
    S = Ah[(0, 0)][:, :3] / w[(0, 0)]
    Su = (Ah[(1, 0)][:, :3] - w[(1, 0)] * S) / w[(0, 0)]
    Sv = (Ah[(0, 1)][:, :3] - w[(0, 1)] * S) / w[(0, 0)]
    Suu = (Ah[(2, 0)][:, :3] - 2 * w[(1, 0)] * Su - w[(2, 0)] * S) / w[(0, 0)]
    Suv = (Ah[(1, 1)][:, :3] - w[(1, 0)] * Sv - w[(0, 1)] * Su - w[(1, 1)] * S) / w[(0, 0)]
    Svv = (Ah[(0, 2)][:, :3] - 2 * w[(0, 1)] * Sv - w[(0, 2)] * S) / w[(0, 0)]
    return dict(point=S, su=Su, sv=Sv, suu=Suu, suv=Suv, svv=Svv)


COMBOS = {"point": (0, 0), "su": (1, 0), "sv": (0, 1), "suu": (2, 0), "suv": (1, 1),
          "svv": (0, 2)}


@pytest.mark.parametrize("rational", [False, True])
def test_bezier_fast_path_order2_matches_bernstein_sums(paper, rational):
    rng = np.random.default_rng(20)
    s = paper if not rational else make_bezier(paper.control_points,
                                               rng.uniform(0.4, 2.5, paper.weights.shape))
    assert s._bezier_nets is not None            # the fast path is taken
    p, q = s.degree
    u, v = np.r_[rng.random(300), 0.0, 1.0], np.r_[rng.random(300), 1.0, 0.0]
    Hh = s._homogeneous
    Ah = {c: np.zeros((u.size, 4)) for c in COMBOS.values()}
    for (a, b) in Ah:
        for i in range(p + 1):
            for j in range(q + 1):
                bij = _bernstein_ders(p, i, u, a) * _bernstein_ders(q, j, v, b)
                Ah[(a, b)] += bij[:, None] * Hh[i, j]
    ref = _quotient(Ah)
    d = s.derivatives(u, v, order=2)
    for k in COMBOS:
        np.testing.assert_allclose(getattr(d, k), ref[k], atol=1e-11, rtol=1e-12)
    # more points than one block (SCATTER_CHUNK) and order 0 / 1 agree with order 2
    uu, vv = rng.random(5000), rng.random(5000)
    d2 = s.derivatives(uu, vv, order=2)
    np.testing.assert_allclose(s.evaluate(uu, vv), d2.point, atol=1e-13)
    np.testing.assert_allclose(s.derivatives(uu, vv, order=1).su, d2.su, atol=1e-12)


def test_multispan_nurbs_order2_matches_scipy_bspline():
    rng = np.random.default_rng(21)
    s = random_nurbs(rng, 3, 2, 8, 6)
    assert s._bezier_nets is None                # the generic (gather) path
    (u0, u1), (v0, v1) = s.domain
    u = np.r_[rng.uniform(u0, u1, 60), u0, u1]
    v = np.r_[rng.uniform(v0, v1, 60), v1, v0]
    Hh = s._homogeneous
    Ah = {c: np.empty((u.size, 4)) for c in COMBOS.values()}
    for (a, b) in Ah:
        for c in range(4):
            # along v for every u-row (b-th derivative), then along u (a-th derivative)
            rows = BSpline(s.knots_v, Hh[:, :, c].T, 2)(v, nu=b)        # (m, nu)
            for k in range(u.size):
                Ah[(a, b)][k, c] = BSpline(s.knots_u, rows[k], 3)(u[k], nu=a)
    ref = _quotient(Ah)
    d = s.derivatives(u, v, order=2)
    for k in COMBOS:
        np.testing.assert_allclose(getattr(d, k), ref[k], atol=1e-9, rtol=1e-10)


@pytest.mark.parametrize("which", ["paper", "nurbs"])
def test_project_matches_dense_grid_and_minimize(paper, which):
    from scipy.optimize import minimize

    rng = np.random.default_rng(22)
    s = paper if which == "paper" else random_nurbs(np.random.default_rng(23))
    (u0, u1), (v0, v1) = s.domain
    uv = np.c_[rng.uniform(u0, u1, 6), rng.uniform(v0, v1, 6)]
    P = s.evaluate(uv[:, 0], uv[:, 1]) + rng.uniform(-0.3, 0.3, (6, 1)) * \
        s.normal(uv[:, 0], uv[:, 1])
    P = np.r_[P, (s.evaluate(u1, v0) + [1.0, -1.0, 0.5])[None]]        # near a corner, outside
    gu, gv = np.linspace(u0, u1, 301), np.linspace(v0, v1, 301)
    G = s.evaluate_grid(gu, gv, order=0).point
    near = [np.unravel_index(np.argmin(np.linalg.norm(G - X, axis=-1)), G.shape[:2])
            for X in P]
    seed = np.array([[gu[a], gv[b]] for a, b in near])
    pr = s.project(P, uv_seed=seed)
    for k, X in enumerate(P):
        a, b = near[k]

        def f(x, X=X):
            r = s.evaluate(x[0], x[1]) - X
            return 0.5 * r @ r

        def jac(x, X=X):
            d = s.derivatives(x[0], x[1])
            r = d.point - X
            return np.array([r @ d.su, r @ d.sv])

        res = minimize(f, [gu[a], gv[b]], jac=jac, method="L-BFGS-B",
                       bounds=[(u0, u1), (v0, v1)],
                       options=dict(ftol=1e-16, gtol=1e-13, maxiter=500))
        ref = np.linalg.norm(s.evaluate(*res.x) - X)
        assert pr.distance[k] <= ref + 1e-12
        assert abs(pr.distance[k] - ref) < 1e-9
        np.testing.assert_allclose(pr.uv[k], res.x, atol=1e-5)


# --- tessellation of a region, in blocks -----------------------------------------------
@pytest.mark.parametrize("which", ["paper", "sphere"])
def test_tessellation_region(paper, which):
    s = paper if which == "paper" else sphere()[0]
    # the sphere's region straddles its knots u = 0.5 and v = 0.25, 0.5
    region = ((0.2, 0.45), (0.1, 0.9)) if which == "paper" else ((0.3, 0.7), (0.2, 0.6))
    tol = 1e-3
    t = s.tessellate(tol, region=region)
    (a0, a1), (b0, b1) = region
    assert 0 < t.chordal_error <= tol
    # uv inside the region, its edges are grid lines
    assert t.uv[:, 0].min() == a0 and t.uv[:, 0].max() == a1
    assert t.uv[:, 1].min() == b0 and t.uv[:, 1].max() == b1
    # vertices on the surface
    np.testing.assert_allclose(t.vertices, s.evaluate(t.uv[:, 0], t.uv[:, 1]), atol=1e-12)
    # measured chordal error (independent projection of points on the faces)
    assert _true_mesh_error(s, t, np.random.default_rng(40)) <= t.chordal_error
    # finer than the whole-domain mesh's share of the region would be: the same bound
    whole = s.tessellate(tol)
    assert len(t.vertices) < len(whole.vertices)


@pytest.mark.parametrize("which", ["paper", "sphere", "teapot"])
def test_tessellation_region_whole_domain_and_blocks_identical(paper, teapot, which,
                                                               monkeypatch):
    from camkit.geometry import tessellate as tess_mod

    s = {"paper": paper, "sphere": sphere()[0], "teapot": teapot[5]}[which]
    ref = s.tessellate(1e-3)
    same = [s.tessellate(1e-3, region=s.domain)]
    # blocks of a few cell rows / faces give the result of the whole grid at once
    monkeypatch.setattr(tess_mod, "TESS_BLOCK_POINTS", 300)
    monkeypatch.setattr(tess_mod, "TESS_BLOCK_FACES", 97)
    same.append(s.tessellate(1e-3))
    # equal up to rounding: numpy's SIMD reductions sum blocks of other sizes in another
    # order on some CPUs (seen: one ulp of the chordal error)
    for t in same:
        assert t.chordal_error == pytest.approx(ref.chordal_error, rel=1e-12)
        np.testing.assert_array_equal(t.faces, ref.faces)
        for k in ("vertices", "uv"):
            np.testing.assert_allclose(getattr(t, k), getattr(ref, k), rtol=0, atol=1e-12)


def test_tessellation_region_rejects_bad_regions(paper):
    for region in (((0.5, 0.4), (0, 1)), ((-0.1, 0.5), (0, 1)), ((0, 1), (0.2, 1.2)),
                   ((0, 1), (0.3, 0.3)), ((0, np.nan), (0, 1)), (0.1, 0.2)):
        with pytest.raises(ValueError):
            paper.tessellate(1e-3, region=region)


# --- projection: batch independence, reused evaluations, normals ------------------------
def test_projection_batch_order_independent_when_a_point_stops_early(paper):
    """Regression: a point that stops on a tiny step (A, on the surface at its seed) used
    to leave its gradient, frozen and Hessian-fallback flags in the arrays of the
    remaining points, so the noise acceptance of the point after it (B, seeded 1e-10 off
    its minimum: its full step is judged within the rounding noise of f) read A's."""
    rng = np.random.default_rng(30)
    uv = rng.uniform(0.1, 0.9, (40, 2))
    P = paper.evaluate(uv[:, 0], uv[:, 1]) + 0.2 * paper.normal(uv[:, 0], uv[:, 1])
    seed_b = paper.project(P, uv_seed=uv).uv + 1e-10
    ua = np.array([[0.5, 0.5]])
    pa = paper.evaluate(0.5, 0.5)[None]
    for k in range(len(P)):
        ab = paper.project(np.r_[pa, P[k:k + 1]], uv_seed=np.r_[ua, seed_b[k:k + 1]])
        ba = paper.project(np.r_[P[k:k + 1], pa], uv_seed=np.r_[seed_b[k:k + 1], ua])
        np.testing.assert_array_equal(ab.uv[1], ba.uv[0])
        np.testing.assert_array_equal(ab.uv[0], ua[0])
        # B converged: the gradient (r.Su, r.Sv) vanishes to rounding
        d = paper.derivatives(ab.uv[1, 0], ab.uv[1, 1])
        r = d.point - P[k]
        scale = np.linalg.norm(r) * np.hypot(np.linalg.norm(d.su), np.linalg.norm(d.sv))
        assert np.hypot(r @ d.su, r @ d.sv) <= 1e-12 * scale


def test_projection_points_and_normals_match_evaluation(paper, teapot):
    rng = np.random.default_rng(41)
    for s in (paper, teapot[0], teapot[28]):           # teapot[28]: a patch with a pole
        uv = rng.random((3000, 2))
        P = s.evaluate(uv[:, 0], uv[:, 1]) + rng.uniform(-0.3, 0.3, (3000, 1)) * \
            s.normal(uv[:, 0], uv[:, 1]) + rng.normal(0, 0.05, (3000, 3))
        # corners, and on and above the pole u = 0 of teapot[28] (its limit normal)
        ue, ve = np.array([0.0, 0.0, 0.3, 1.0]), np.array([0.0, 0.6, 0.0, 1.0])
        P = np.r_[P, s.evaluate(ue, ve), s.evaluate(ue, ve) + 0.1 * s.normal(ue, ve)]
        pr = s.project(P)
        pn = s.project(P, normals=True)
        assert pr.normal is None
        np.testing.assert_array_equal(pn.uv, pr.uv)
        np.testing.assert_array_equal(pn.point, pr.point)
        # the point of the last Newton evaluation where it is at the final parameters
        np.testing.assert_allclose(pr.point, s.evaluate(pr.uv[:, 0], pr.uv[:, 1]),
                                   rtol=0, atol=1e-14 * s._coord_scale)
        np.testing.assert_allclose(pr.distance, np.linalg.norm(pr.point - P, axis=1),
                                   rtol=0, atol=0)
        # Su x Sv of the last evaluation, limit normals at degenerate points
        np.testing.assert_allclose(pn.normal, s.normal(pn.uv[:, 0], pn.uv[:, 1]),
                                   rtol=0, atol=1e-15)
        if s is teapot[28]:
            d = s.derivatives(pn.uv[:, 0], pn.uv[:, 1])
            assert is_degenerate(d.su, d.sv, np.cross(d.su, d.sv), s._scale).sum() >= 2
