"""The FCL scene: conservative offsets, swept-segment hulls, the face-free Convex."""
import numpy as np
import pytest
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

import camkit
from camkit.verify.scene import FCL_BRUTE_FORCE_VERTICES, CollisionScene, _bvh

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
