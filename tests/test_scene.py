"""The FCL scene: conservative offsets, swept-segment hulls, the face-free Convex, the
fan pieces of the bottom disc against a dense independent check, the lazy gouge BVH."""
import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull, cKDTree
from scipy.spatial.transform import Rotation
from surfaces import concave_cylinder

import camkit
import camkit.verify.scene as scene_module
from camkit.motion.linear import pose_matrices
from camkit.verify.distance import SurfaceDistance
from camkit.verify.scene import (
    BACK_PIECES,
    BOTTOM_PIECES,
    BOTTOM_POLYGON_SIDES,
    FCL_BRUTE_FORCE_VERTICES,
    FRONT_PIECES,
    HULL_CIRCLE_POINTS,
    CollisionScene,
    _back_group,
    _bottom_pieces,
    _bvh,
    _circle,
    _front_group,
)

fcl = pytest.importorskip("fcl")


def test_convex_without_faces_answers_like_the_true_hull():
    """FCL's support mapping of a Convex of <= 32 vertices does not use the faces."""
    rng = np.random.default_rng(5)
    n = 40
    x, y = np.meshgrid(np.linspace(-2, 2, n), np.linspace(-2, 2, n))
    z = 0.3 * np.sin(2 * x) * np.cos(3 * y)
    v = np.stack([x.ravel(), y.ravel(), z.ravel()], 1)
    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    target = _bvh(v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]))
    th = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    circle = np.stack([0.3 * np.cos(th), 0.3 * np.sin(th), 0 * th], 1)
    hits = 0
    for k in range(400):
        r1 = Rotation.random(random_state=k).as_matrix()
        r2 = Rotation.from_rotvec(rng.normal(scale=0.05, size=3)).as_matrix() @ r1
        t1 = rng.uniform(-1.5, 1.5, 3) * [1, 1, 0.2]
        pts = np.concatenate([circle @ r1.T + t1, circle @ r2.T + t1 + rng.normal(scale=0.03, size=3)])
        assert len(pts) <= FCL_BRUTE_FORCE_VERTICES
        hull = ConvexHull(pts)
        faces = np.hstack([np.full((len(hull.simplices), 1), 3), hull.simplices]).ravel()
        true = fcl.collide(fcl.CollisionObject(fcl.Convex(pts, len(hull.simplices), faces), fcl.Transform()),
                           target, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        hits += true
        assert CollisionScene._hull_hits(pts, target) == true
    assert 50 < hits < 350  # both answers occur
    # the bottom disc's fan pieces at two poses: 32 vertices, the centre among them
    pieces = _bottom_pieces(0.3)
    hits = 0
    for k in range(300):
        r1 = Rotation.random(random_state=1000 + k).as_matrix()
        r2 = Rotation.from_rotvec(rng.normal(scale=0.1, size=3)).as_matrix() @ r1
        t1 = rng.uniform(-1.5, 1.5, 3) * [1, 1, 0.2]
        piece = pieces[k % BOTTOM_PIECES]
        pts = np.concatenate([piece @ r1.T + t1, piece @ r2.T + t1 + rng.normal(scale=0.03, size=3)])
        assert len(pts) == FCL_BRUTE_FORCE_VERTICES
        hull = ConvexHull(pts)
        faces = np.hstack([np.full((len(hull.simplices), 1), 3), hull.simplices]).ravel()
        true = fcl.collide(fcl.CollisionObject(fcl.Convex(pts, len(hull.simplices), faces), fcl.Transform()),
                           target, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        hits += true
        assert CollisionScene._hull_hits(pts, target) == true
    assert 30 < hits < 270


def test_offset_meshes_are_conservative_on_a_plane():
    """A leaning disc whose lowest point is d below a plane is flagged iff d exceeds the
    gouge limit; the clearance mesh encloses the surface."""
    s = camkit.load_surface({"type": "bezier", "degree": [1, 1], "control_points": [
        [[-1, -1, 0.0], [-1, 1, 0.0]], [[1, -1, 0.0], [1, 1, 0.0]]]})
    limit = 0.001
    scene = CollisionScene.build(s, 1.0, limit, 0.3)
    lean = Rotation.from_euler("y", 10, degrees=True).as_matrix()
    m = np.tile(np.eye(4), (2, 1, 1))
    m[:, :3, :3] = lean
    lowest = -0.3 * np.sin(np.radians(10))                  # the rim's lowest point above the tip
    for depth, expect in ((0.0, False), (0.5 * limit, False), (1.2 * limit, True)):
        m[:, 2, 3] = -lowest - depth
        m[1, 0, 3] = 0.01
        assert scene.swept_bottom_gouges(m[:1], m[1:], 0.3)[0] == expect
    m[:, :3, :3] = np.eye(3)
    m[:, 2, 3] = 0.05
    assert not scene.swept_shank_hits(m[:1], m[1:], 0.3, 0.0, 1.0)[0]
    m[:, 2, 3] = -0.5
    assert scene.swept_shank_hits(m[:1], m[1:], 0.3, 0.0, 1.0)[0]


def test_band_keeps_only_faces_near_the_pass():
    s = camkit.load_surface("data/paper_example.json")
    scene = CollisionScene.build(s, -1.0, 0.00075, 0.3)
    pts = s.evaluate(np.full(50, 0.3), np.linspace(0, 1, 50))
    band = scene.near(pts, 0.75)
    assert 0 < len(band.gouge_faces) < 0.5 * len(scene.gouge_faces)
    assert band.gouge_faces.max() < len(band.gouge_vertices)


def _plane(half=1.5):
    return camkit.load_surface({"type": "bezier", "degree": [1, 1], "control_points": [
        [[-half, -half, 0.0], [-half, half, 0.0]], [[half, -half, 0.0], [half, half, 0.0]]]})


def test_bottom_pieces_cover_the_disc_inside_the_16_gon():
    """The fans are convex, cover the disc (so every disc point is in one), lie inside the
    16-gon (so the second test never flags what the first did not), and a piece at two
    poses fits FCL's vertex scan."""
    r = 0.3
    pieces = _bottom_pieces(r)
    assert pieces.shape == (BOTTOM_PIECES, FCL_BRUTE_FORCE_VERTICES // 2, 3)
    assert BOTTOM_POLYGON_SIDES % HULL_CIRCLE_POINTS == 0
    assert np.all(pieces[:, 0] == 0.0) and np.all(pieces[..., 2] == 0.0)
    rng = np.random.default_rng(2)
    rho, th = r * np.sqrt(rng.uniform(0, 1, 20000)), rng.uniform(0, 2 * np.pi, 20000)
    th[:720] = np.linspace(0, 2 * np.pi, 720, endpoint=False)
    rho[:720] = r                                          # the rim itself
    q = np.stack([rho * np.cos(th), rho * np.sin(th)], 1)
    inside = np.zeros(len(q), bool)
    for piece in pieces:
        hull = ConvexHull(piece[:, :2])
        assert len(hull.vertices) == len(piece)            # convex, no vertex wasted
        eq = hull.equations                                 # a x + b y + c <= 0 inside
        inside |= np.all(q @ eq[:, :2].T + eq[:, 2] <= 1e-12, axis=1)
    assert inside.all()
    coarse = ConvexHull(_circle(r, 0.0)[:, :2]).equations
    assert np.all(pieces[..., :2].reshape(-1, 2) @ coarse[:, :2].T + coarse[:, 2] <= 1e-12)
    assert np.linalg.norm(pieces[:, 1:, :2], axis=2).max() <= r / np.cos(np.pi / BOTTOM_POLYGON_SIDES) + 1e-15


def test_the_groups_hold_their_pieces_and_change_no_flag():
    """Front and back pieces are all the pieces; every vertex of a front (back) piece
    lies in the front (back) group's hull (so the group at two poses holds each piece's
    hull), and both groups fit FCL's vertex scan at two poses; and on random segments of
    the paper surface the staged test flags exactly where some piece's hull at the two
    poses meets the gouge mesh."""
    r = R_CUT
    assert sorted(FRONT_PIECES + BACK_PIECES) == list(range(BOTTOM_PIECES))
    for group, members in ((_front_group, FRONT_PIECES), (_back_group, BACK_PIECES)):
        poly = group(r)
        assert np.all(poly[:, 2] == 0) and 2 * len(poly) <= FCL_BRUTE_FORCE_VERTICES
        eq = ConvexHull(poly[:, :2]).equations
        held = _bottom_pieces(r)[list(members)][..., :2].reshape(-1, 2)
        assert np.all(held @ eq[:, :2].T + eq[:, 2] <= 1e-12)
        others = [j for j in range(BOTTOM_PIECES) if j not in members]
        centres = _bottom_pieces(r)[others][:, 1:, :2].mean(axis=1)  # not the others
        assert np.all(np.max(centres @ eq[:, :2].T + eq[:, 2], axis=1) > 0)
    s, side, limit, _, _ = CASES["paper surface"]()
    scene = CollisionScene.build(s, side, limit, r)
    a, b = _random_segments(s, side, limit, np.random.default_rng(5), 80)
    band = scene.near(np.concatenate([a[:, :3, 3], b[:, :3, 3]]), 2 * r)
    pieces, target = _bottom_pieces(r), _bvh(band.gouge_vertices, band.gouge_faces)
    wa, wb = band._world(a, pieces), band._world(b, pieces)
    every = np.array([any(band._hull_hits(np.concatenate([wa[i, j], wb[i, j]]), target)
                          for j in range(BOTTOM_PIECES)) for i in range(len(a))])
    np.testing.assert_array_equal(band.swept_bottom_gouges(a, b, r), every)
    assert 0 < every.sum() < len(a)


# ---------------------------------------------------------------- the dense independent check
R_CUT = 0.3


def _trough(side, R=2.0):
    """The trough of tests/surfaces.py: tool inside the cylinder (side -1, concave) or
    outside it (side +1, convex); depth into the material and tool-side normal, exactly."""
    def radial(p):
        d = np.stack([0 * p[:, 0], p[:, 1], p[:, 2] - R], 1)
        rho = np.linalg.norm(d, axis=1)
        return rho, d / rho[:, None]
    s = camkit.load_surface(concave_cylinder(R=R))
    if side < 0:
        return s, side, 1e-3, lambda p: radial(p)[0] - R, lambda p: -radial(p)[1]
    return s, side, 1e-3, lambda p: R - radial(p)[0], lambda p: radial(p)[1]


def _paper():
    s = camkit.load_surface("data/paper_example.json")
    sd = SurfaceDistance(s, -1.0)

    def normal(p):
        _, uv = sd(p)
        return -s.normal(uv[:, 0], uv[:, 1])
    return s, -1.0, 0.00075, lambda p: -sd(p)[0], normal


CASES = {
    "plane": lambda: (_plane(), 1.0, 1e-3, lambda p: -p[:, 2], lambda p: np.tile([0, 0, 1.0], (len(p), 1))),
    "concave cylinder": lambda: _trough(-1.0),
    "convex cylinder": lambda: _trough(1.0),
    "paper surface": _paper,
}


def _disc_points(r):
    """The centre, the rim (720 points) and rings inside, in the cutter frame."""
    pts = [np.zeros((1, 2))]
    for f, n in ((1.0, 720), (0.97, 240), (0.9, 180), (0.75, 120), (0.55, 90), (0.35, 60), (0.15, 24)):
        th = 2 * np.pi * np.arange(n) / n
        pts.append(f * r * np.stack([np.cos(th), np.sin(th)], 1))
    p = np.concatenate(pts)
    return np.concatenate([p, np.zeros((len(p), 1))], 1)


def _pose(origin, n, f, lead, tilt, spin, r, depth, contact=1.0):
    """A flat-end pose whose disc touches the tangent plane at ``origin``, at ``contact``
    radii from the tip (1: the CC point on the rim, the lowest point), leaning by ``lead``
    and turned by ``tilt`` about the normal, the cutter frame spun by ``spin`` about its
    axis, then moved ``depth`` into the material."""
    rc = np.stack([f, np.cross(n, f), n], 1) @ Rotation.from_euler("ZY", [tilt, lead]).as_matrix()
    m = np.eye(4)
    m[:3, :3] = rc @ Rotation.from_euler("Z", spin).as_matrix()
    m[:3, 3] = origin - contact * r * rc[:, 0] - depth * n
    return m


def _random_segments(s, side, limit, rng, count, r=R_CUT):
    """Pose pairs near the middle of ``s``: leads 5-60 deg, turning a little or a lot,
    some frames spun off the CC point, from clear of the surface to 2.5 limits deep; one
    in six nearly flat (lead under 0.1 deg) on a point inside the disc, where a convex
    surface is deepest under the disc's inside."""
    (u0, u1), (v0, v1) = s.domain
    out = []
    for _ in range(count):
        uv = rng.uniform(0.3, 0.7, 2)
        duv = rng.normal(size=2)
        duv *= rng.uniform(0.002, 0.03) / np.linalg.norm(duv)
        lead, tilt = np.radians(rng.uniform(5, 60)), np.radians(rng.uniform(-20, 20))
        spin = rng.uniform(0, 2 * np.pi) if rng.random() < 0.5 else 0.0
        depth = rng.uniform(-0.5, 2.0) * limit
        turn = np.radians(rng.uniform(0, 8) if rng.random() < 0.7 else rng.uniform(0, 30))
        contact = 1.0
        if rng.random() < 1 / 6:
            lead, contact = np.radians(rng.uniform(0, 0.1)), rng.uniform(0, 0.7)
            turn = np.radians(0.01)
        g = rng.normal(size=3)
        pair = []
        for k in range(2):
            u, v = u0 + (uv[0] + k * duv[0]) * (u1 - u0), v0 + (uv[1] + k * duv[1]) * (v1 - v0)
            o = s.evaluate(np.array([u]), np.array([v]))[0]
            n = side * s.normal(np.array([u]), np.array([v]))[0]
            n /= np.linalg.norm(n)
            g = g - (g @ n) * n
            g /= np.linalg.norm(g)
            pair.append(_pose(o, n, g, lead, tilt, spin, r, depth, contact))
            lead = np.clip(lead + turn * rng.normal(), 0.0, np.radians(70))
            tilt += turn * rng.normal()
            spin += turn * rng.normal()
            depth += rng.uniform(-0.5, 0.5) * limit
        out.append(pair)
    out = np.array(out)
    return out[:, 0], out[:, 1]


def _swept_points(a, b, local, ts):
    """Disc points on the straight segments between the two poses (linear interpolation
    of the pose matrices, applied to each point)."""
    pa, pb = local @ a[:3, :3].T + a[:3, 3], local @ b[:3, :3].T + b[:3, 3]
    return ((1 - ts)[:, None, None] * pa + ts[:, None, None] * pb).reshape(-1, 3)


def _height_over_mesh(points, vertices, faces, tool_normal, k=12):
    """Signed distance of ``points`` to the triangle mesh, positive on the tool side:
    trimesh closest points on the faces around the ``k`` nearest vertices (all faces of a
    small mesh), the sign from the closest face's normal turned to the tool side."""
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if len(faces) <= 400:
        cand = np.broadcast_to(np.arange(len(faces)), (len(points), len(faces)))
    else:
        _, vi = cKDTree(vertices).query(points, k=k)
        cand = mesh.vertex_faces[vi].reshape(len(points), -1)
    c = cand.ravel()
    p = np.repeat(points, cand.shape[1], axis=0)
    ok = c >= 0
    closest = np.zeros((len(c), 3))
    closest[ok] = trimesh.triangles.closest_point(mesh.triangles[c[ok]], p[ok])
    d2 = np.where(ok, np.sum((p - closest) ** 2, axis=1), np.inf).reshape(len(points), -1)
    j = np.argmin(d2, axis=1)
    rows = np.arange(len(points))
    best, cp = cand[rows, j], closest.reshape(len(points), -1, 3)[rows, j]
    fn = mesh.face_normals[best]
    fn = fn * np.sign(np.sum(fn * tool_normal(cp), axis=1))[:, None]
    return np.sum((points - cp) * fn, axis=1)


@pytest.mark.parametrize("case", list(CASES))
def test_pieces_flag_every_segment_whose_swept_disc_goes_below_the_gouge_mesh(case):
    """Random pose pairs: wherever some disc point (centre, rim, rings), at some point of
    its straight segment between the poses, lies below the gouge mesh (signed distance by
    trimesh closest points, after an exact depth below the design surface narrowed the
    candidates) while another lies above it, the segment is flagged. Segments deeper than
    the gouge limit occur, and the 16-gon flags more.

    (A disc wholly below the mesh meets no face: FCL tests the mesh surface, not the
    material under it; such a segment is deeper than ``gouge_limit - 2 eps`` at both
    ends, where the exact checks measure it. Both tests share that.)"""
    s, side, limit, depth_of, tool_normal = CASES[case]()
    count = 60 if case == "paper surface" else 120
    scene = CollisionScene.build(s, side, limit, R_CUT)
    a, b = _random_segments(s, side, limit, np.random.default_rng(11), count)
    band = scene.near(np.concatenate([a[:, :3, 3], b[:, :3, 3]]), 2 * R_CUT)
    new = band.swept_bottom_gouges(a, b, R_CUT)
    old = band._swept(a, b, _circle(R_CUT, 0.0), _bvh(band.gouge_vertices, band.gouge_faces))
    # the mesh lies between limit - 2 eps and limit below the surface
    eps = limit - depth_of(band.gouge_vertices).min()
    assert 0 <= eps <= 0.5 * limit + 1e-12
    local, ts = _disc_points(R_CUT), np.linspace(0, 1, 11)
    deep, grazing = 0, 0
    for i in range(count):
        if new[i]:  # only needs to show the generator makes real gouges: coarsely
            deep += depth_of(_swept_points(a[i], b[i], local[::8], ts[::5])).max() > limit
            continue
        p = _swept_points(a[i], b[i], local, ts)
        d = depth_of(p)
        grazing += d.max() > 0                                # below the design surface
        cand = d > limit - 2 * eps - 1e-9                     # the others are above the mesh
        if cand.any():
            h = _height_over_mesh(p[cand], band.gouge_vertices, band.gouge_faces, tool_normal)
            above = not cand.all() or h.max() > 0
            assert not above or h.min() > 0, (case, i, h.min())
    assert deep >= 0.25 * count
    assert grazing >= 0.1 * count                             # near misses are decided too
    assert not (new & ~old).any() and new.sum() < old.sum()


def test_pieces_do_not_flag_a_clean_pass_the_16_gon_flags():
    """A disc leaning 5-15 deg that touches a plane along a curved pass, in the machine's
    axis-only frames (so the 16-gon's corners point anywhere): the 16-gon's hull dips
    ``0.020 r sin(lead)`` below the disc and flags; the pieces (``3.9e-4 r``) do not.
    Likewise on the paper example's pass at leads (20 and 30 deg) where the disc clears
    the surface."""
    r, limit = R_CUT, 1e-3
    scene = CollisionScene.build(_plane(), 1.0, limit, r)
    s = np.linspace(0, 1, 400)
    cc = np.stack([-1.2 + 2.4 * s, 0.5 * np.sin(3 * s), 0 * s], 1)
    f = np.gradient(cc, axis=0)
    f /= np.linalg.norm(f, axis=1)[:, None]
    lead = np.radians(10 + 5 * np.sin(7 * s))
    axes = np.sin(lead)[:, None] * f + np.cos(lead)[:, None] * [0, 0, 1.0]
    down = axes[:, 2:3] * axes - [0, 0, 1.0]                  # steepest descent in the disc
    tips = cc - r * down / np.linalg.norm(down, axis=1)[:, None]
    m = pose_matrices(tips, axes)
    rim = _disc_points(r)[1:721]
    low = (np.einsum("nij,pj->npi", m[:, :3, :3], rim) + m[:, None, :3, 3])[..., 2].min(axis=1)
    assert low.min() > -1e-12 and low.max() < 1e-5           # touching (720 rim samples)
    old = scene._swept(m[:-1], m[1:], _circle(r, 0.0), _bvh(scene.gouge_vertices, scene.gouge_faces))
    new = scene.swept_bottom_gouges(m[:-1], m[1:], r)
    assert old.mean() > 0.25 and not new.any()

    from camkit.geometry import dualquat as dqm
    from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames
    paper = camkit.load_surface("data/paper_example.json")
    scene = CollisionScene.build(paper, -1.0, 0.00075, r)
    curve = PassCurve(paper, "v", 0.3, -1.0)
    w = np.linspace(*curve.domain, 401)
    band = scene.near(curve.points(w), 2.5 * r)
    origin, frames = local_frames(curve, w)
    for lead_deg in (20, 30):
        cl = dqm.dq_to_matrix(cutter_poses(origin, frames, lead_deg, 0.0, r))
        m = pose_matrices(cl[:, :3, 3], cl[:, :3, 2])
        old = band._swept(m[:-1], m[1:], _circle(r, 0.0), _bvh(band.gouge_vertices, band.gouge_faces))
        assert old.mean() > 0.25 and not band.swept_bottom_gouges(m[:-1], m[1:], r).any()


def test_bands_never_build_the_whole_gouge_bvh(monkeypatch):
    """``build`` then ``near``: only the band's gouge BVH is built, on its first swept
    bottom test; the parent's stays unbuilt (``_gouge is None``) while it has gouge
    faces, and shares its clearance BVH and kd-tree with the band."""
    built = []

    def counting_bvh(vertices, faces):
        built.append(len(faces))
        return _bvh(vertices, faces)

    monkeypatch.setattr(scene_module, "_bvh", counting_bvh)
    s = camkit.load_surface("data/paper_example.json")
    scene = CollisionScene.build(s, -1.0, 0.00075, 0.3)
    assert scene._gouge is None and scene.has_gouge_mesh and not built
    pts = s.evaluate(np.full(50, 0.3), np.linspace(0, 1, 50))
    band = scene.near(pts, 0.75)
    assert band._gouge is None and band.has_gouge_mesh
    assert band._clear is scene._clear and band._samples is scene._samples
    m = pose_matrices(pts[20:22] + 0.01 * np.array([0, 0, 1.0]), np.tile([0, 0, 1.0], (2, 1)))
    band.swept_bottom_gouges(m[:1], m[1:], 0.3)
    band.swept_shank_hits(m[:1], m[1:], 0.3, 0.0, 3.0)
    band.intrusion(m, 0.3, 3.0, np.ones(2, bool))
    assert band._gouge is not None and scene._gouge is None
    built.remove(len(scene.clear_faces))                     # the shank's clearance BVH
    assert len(built) == 1 and 0 < built[0] <= len(band.gouge_faces)
    band.near(pts[:10], 0.5)                                   # a band of a band: same
    assert scene._gouge is None
    # the whole scene builds its own on its own first swept bottom test, of the faces
    # those discs can reach
    scene.swept_bottom_gouges(m[:1], m[1:], 0.3)
    assert scene._gouge is not None and len(built) == 2 and built[1] < len(scene.gouge_faces)


def test_the_gouge_bvh_holds_what_the_discs_reach_and_grows_when_they_leave_it(monkeypatch):
    """The gouge BVH holds only the faces near the disc centres' paths it was asked
    about, and a later call whose discs go elsewhere rebuilds it with those too: the flags
    of every call are those of the whole mesh's BVH (same pieces, same answers), and a
    call whose discs stay where the first went builds nothing."""
    built = []

    def counting_bvh(vertices, faces):
        built.append(len(faces))
        return _bvh(vertices, faces)

    r = R_CUT
    s, side, limit, _, _ = CASES["paper surface"]()
    scene = CollisionScene.build(s, side, limit, r)
    a, b = _random_segments(s, side, limit, np.random.default_rng(21), 60)
    whole = _bvh(scene.gouge_vertices, scene.gouge_faces)
    pieces = _bottom_pieces(r)

    def every(a, b):
        wa, wb = scene._world(a, pieces), scene._world(b, pieces)
        return np.array([any(scene._hull_hits(np.concatenate([wa[i, j], wb[i, j]]), whole)
                             for j in range(BOTTOM_PIECES)) for i in range(len(a))])

    monkeypatch.setattr(scene_module, "_bvh", counting_bvh)
    away = a.copy()
    away[:, :3, 3] += 100.0 * r                               # no face within reach: no BVH
    assert not scene.swept_bottom_gouges(away, away, r).any() and not built
    first = np.argsort(a[:, 0, 3])[: len(a) // 2]            # one side of the surface first
    rest = np.setdiff1d(np.arange(len(a)), first)
    for part, builds in ((first, 1), (rest, 2), (first, 2)):
        flags = scene.swept_bottom_gouges(a[part], b[part], r)
        np.testing.assert_array_equal(flags, every(a[part], b[part]))
        assert len(built) == builds
    assert 0 < every(a, b).sum() < len(a)
    assert built[0] < built[1] < len(scene.gouge_faces)


def test_band_keeps_large_faces_whose_vertices_are_out_of_reach():
    """A plane tessellates into two large triangles: the band near the middle keeps them
    (it used to keep only faces with a vertex within reach: none)."""
    scene = CollisionScene.build(_plane(), 1.0, 1e-3, 0.3)
    band = scene.near(np.zeros((1, 3)), 0.3)
    assert band.has_gouge_mesh and len(band.gouge_faces) == len(scene.gouge_faces)
    far = scene.near(np.array([[10.0, 0.0, 0.0]]), 0.3)
    assert not far.has_gouge_mesh


def test_a_band_tessellates_every_surface_point_within_reach():
    """``band``: the fine mesh is tessellated only on a parameter rectangle, which must
    hold every surface point within ``reach`` of the points (checked on a dense grid of
    the surface, an independent route), at the fine mesh's density."""
    s = camkit.load_surface("data/paper_example.json")
    limit, reach = 0.00075, 0.75
    scene = CollisionScene.build(s, 1.0, limit, 0.3, fine=False)
    assert not scene.has_gouge_mesh
    whole_faces = len(CollisionScene.build(s, 1.0, limit, 0.3).gouge_faces)
    for at in (0.0, 0.3, 0.97):
        pts = s.evaluate(np.full(80, at), np.linspace(0, 1, 80))
        band = scene.band(s, 1.0, pts, reach)
        assert band.has_gouge_mesh
        g = np.linspace(0, 1, 301)
        uu, vv = np.meshgrid(g, g, indexing="ij")
        grid = s.evaluate(uu.ravel(), vv.ravel())
        inside = cKDTree(pts).query(grid)[0] <= reach
        lo, hi = band.surface_uv.min(axis=0), band.surface_uv.max(axis=0)
        uv = np.stack([uu.ravel(), vv.ravel()], 1)[inside]
        assert np.all(uv >= lo - 1e-12) and np.all(uv <= hi + 1e-12)
        # and every such point is within a face's size of a kept gouge face's corner
        tri = band.gouge_vertices[band.gouge_faces]
        size = np.linalg.norm(tri - tri.mean(axis=1, keepdims=True), axis=2).max()
        assert cKDTree(tri.reshape(-1, 3)).query(grid[inside])[0].max() <= 2 * size + limit
        # the band is far smaller than the whole fine mesh
        assert len(band.gouge_faces) < 0.6 * whole_faces
