"""The FCL collision scene: the tessellated design surface as BVHs, the cutter as FCL shapes.

python-fcl does the broad phase and the continuous (between-samples) part of every
check; the exact numbers come from the NURBS narrow phase (:mod:`camkit.verify.distance`).
Two offset copies of the tessellation make the FCL answers conservative despite the
chordal error ``eps`` of the mesh:

* ``gouge mesh`` (fine): vertices moved into the material by ``gouge_limit - eps``. Every mesh
  point then lies between ``gouge_limit - 2 eps`` and ``gouge_limit`` below the surface,
  so a cutter part that reaches deeper than ``gouge_limit`` below the design surface must
  intersect it (no false negatives), while a cutter that only touches the surface does not.
* ``clearance mesh`` (coarse): vertices moved out of the material by its ``eps``, so that
  the mesh encloses the surface; a shank that misses it misses the surface. Fixture and
  holder meshes belong in this BVH too.

Swept segments: the convex hull of the cutter part at two consecutive poses, an
``fcl.Convex``. For sampling steps at which the rational motion is straight to well
within the tolerances (camkit samples densely), the hull contains the volume swept
between the samples, so nothing between samples is missed.

fcl objects hold the GIL and cannot be pickled: they stay inside this module.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np
from scipy.spatial import cKDTree

__all__ = ["CollisionScene", "HULL_CIRCLE_POINTS"]

#: FCL finds support points of a ``Convex`` with up to this many vertices by a scan.
FCL_BRUTE_FORCE_VERTICES = 32
#: Points on each circle of a swept-segment hull (the polygon is circumscribed, so the
#: hull contains the circle): two circles for the bottom disc, four for the shank, so
#: that every hull stays within FCL_BRUTE_FORCE_VERTICES.
HULL_CIRCLE_POINTS = 16
SHANK_CIRCLE_POINTS = 8
_ONE_FACE = np.array([3, 0, 1, 2], dtype=np.int32)


def _bvh(vertices, faces):
    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.ascontiguousarray(vertices, dtype=float),
                      np.ascontiguousarray(faces, dtype=np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def _circle(radius, z, n=HULL_CIRCLE_POINTS):
    """Circumscribed polygon of a circle at height ``z`` in the cutter frame, ``(n, 3)``.

    The vertices sit half a step off angle 0, so that the polygon touches the circle at
    the CC point ``(r, 0, 0)``, where the disc meets the surface.
    """
    th = 2 * np.pi * (np.arange(n) + 0.5) / n
    rr = radius / np.cos(np.pi / n)
    return np.stack([rr * np.cos(th), rr * np.sin(th), np.full(n, z)], axis=1)


#: Chordal error of the fine (gouge) tessellation, as a fraction of the gouge limit.
GOUGE_MESH_FRACTION = 0.5
#: Chordal error of the coarse (clearance) tessellation, as a fraction of the cutter
#: radius: the shank test only needs a mesh that encloses the surface.
CLEARANCE_MESH_FRACTION = 0.05
#: Largest fine mesh built (triangles, predicted from the coarse one: the count grows as
#: 1 / chordal error). Beyond it the between-samples bottom test is left to the exact
#: checks at the samples and their refinement, and the scene says so (``has_gouge_mesh``).
MAX_GOUGE_MESH_TRIANGLES = 2_000_000


@dataclass(frozen=True, eq=False)
class CollisionScene:
    """FCL BVHs of the design surface, offset for conservative gouge and clearance tests.

    Attributes
    ----------
    gouge_vertices, gouge_faces : (n, 3) float, (m, 3) int ndarray
        The fine mesh moved into the material by ``gouge_limit - eps``.
    clear_vertices, clear_faces : (n', 3) float, (m', 3) int ndarray
        The coarse mesh moved out of the material by its chordal error.
    gouge_limit : float
    surface_points : (p, 3) ndarray
        Vertices of the tessellation on the surface itself (the fine one where built):
        the points :meth:`intrusion` tests against the cutter solid.
    surface_uv : (p, 2) ndarray
        Their surface parameters.
    """

    gouge_vertices: np.ndarray
    gouge_faces: np.ndarray
    clear_vertices: np.ndarray
    clear_faces: np.ndarray
    gouge_limit: float
    surface_points: np.ndarray
    surface_uv: np.ndarray
    _gouge: fcl.CollisionObject | None = field(init=False, repr=False)
    _clear: fcl.CollisionObject = field(init=False, repr=False)
    _points: cKDTree = field(init=False, repr=False)

    def __post_init__(self):
        object.__setattr__(self, "_points", cKDTree(self.surface_points))
        gouge = _bvh(self.gouge_vertices, self.gouge_faces) if len(self.gouge_faces) else None
        object.__setattr__(self, "_gouge", gouge)
        object.__setattr__(self, "_clear", _bvh(self.clear_vertices, self.clear_faces))

    @property
    def has_gouge_mesh(self) -> bool:
        """Whether swept bottom segments are tested by FCL (see MAX_GOUGE_MESH_TRIANGLES)."""
        return self._gouge is not None

    @classmethod
    def build(cls, surface, side, gouge_limit, radius):
        """Tessellate ``surface`` twice and offset the meshes (module docstring).

        Parameters
        ----------
        surface : Surface
        side : float
            Tool side as a multiple of ``Su x Sv``.
        gouge_limit : float
        radius : float
            Cutter radius (sets the coarse mesh's chordal error).
        """
        def offset_mesh(tol, sign, amount):
            tess = surface.tessellate(tol)
            eps = tess.chordal_error
            n = side * surface.normal(tess.uv[:, 0], tess.uv[:, 1])
            raw = np.asarray(tess.mesh.vertices)
            return raw + sign * amount(eps) * n, np.asarray(tess.mesh.faces), (raw, tess.uv)

        coarse = CLEARANCE_MESH_FRACTION * radius
        fine = GOUGE_MESH_FRACTION * gouge_limit
        cv, cf, points = offset_mesh(coarse, +1.0, lambda e: e)
        if len(cf) * coarse / fine <= MAX_GOUGE_MESH_TRIANGLES:
            gv, gf, points = offset_mesh(fine, -1.0, lambda e: gouge_limit - e)
        else:
            gv, gf = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int32)
        return cls(gv, gf, cv, cf, float(gouge_limit), points[0], np.asarray(points[1]))

    def near(self, points, reach):
        """The same scene with the gouge mesh cut down to faces within ``reach`` of ``points``.

        The bottom disc never leaves the neighbourhood of its pass, so per pass the
        gouge BVH can be this band: smaller, faster to query.
        """
        if not self.has_gouge_mesh:
            return self
        d, _ = cKDTree(np.asarray(points, dtype=float)).query(self.gouge_vertices)
        keep_v = d <= reach
        faces = self.gouge_faces[keep_v[self.gouge_faces].any(axis=1)]
        used, inverse = np.unique(faces, return_inverse=True)
        return CollisionScene(self.gouge_vertices[used], inverse.reshape(-1, 3).astype(np.int32),
                              self.clear_vertices, self.clear_faces, self.gouge_limit,
                              self.surface_points, self.surface_uv)

    @staticmethod
    def _hull_hits(vertices_world, target):
        """Whether the convex hull of ``vertices_world (m <= 32, 3)`` intersects ``target``.

        FCL's GJK needs only the support mapping of a ``Convex``, which for at most
        ``FCL_BRUTE_FORCE_VERTICES`` vertices is a scan over the vertices (the face list
        feeds hill climbing on larger ones), so no Qhull run is needed here: it would cost
        ten times the query. tests/test_scene.py checks this against true hull faces.
        """
        geom = fcl.Convex(vertices_world, 1, _ONE_FACE)
        obj = fcl.CollisionObject(geom, fcl.Transform())
        return fcl.collide(obj, target, fcl.CollisionRequest(), fcl.CollisionResult()) > 0

    def _swept(self, start, end, local_points, target):
        """Per pose pair ``(start[k], end[k])``: does the hull of ``local_points`` at both hit?"""
        def world(m):
            return np.einsum("nij,pj->npi", m[:, :3, :3], local_points) + m[:, None, :3, 3]

        a, b = world(np.asarray(start)), world(np.asarray(end))
        out = np.zeros(len(a), dtype=bool)
        for k in range(len(out)):  # one FCL query per segment: fcl has no batched API
            out[k] = self._hull_hits(np.concatenate([a[k], b[k]]), target)
        return out

    def swept_bottom_gouges(self, start, end, radius):
        """Swept bottom-disc segments reaching below ``gouge_limit``: ``(k,)`` bool.

        ``start``, ``end`` are the cutter-to-workpiece 4x4 matrices ``(k, 4, 4)`` of the
        poses at both ends of each segment.
        """
        if self._gouge is None:
            return np.zeros(len(start), dtype=bool)
        return self._swept(start, end, _circle(radius, 0.0), self._gouge)

    def swept_shank_hits(self, start, end, radius, z_min, length):
        """Swept shank segments (``z_min <= z <= length``) meeting the clearance mesh: ``(k,)``."""
        local = np.concatenate([_circle(radius, z_min, SHANK_CIRCLE_POINTS),
                                _circle(radius, length, SHANK_CIRCLE_POINTS)])
        return self._swept(start, end, local, self._clear)

    def intrusion(self, matrices, radius, length, shank):
        """How deep the surface's points lie inside the cutter solid, per pose.

        The narrow phase of last resort where FCL keeps flagging a swept segment whose
        sampled exact checks pass: a feature narrower than the spacing of the cutter's
        sample circles (a rib, a bulge) still has tessellation vertices inside the
        cutter. A vertex inside is ``min(z, r - rho, L - z)`` deep; it counts toward the
        gouge when its nearest cutter face is the bottom, else toward the collision.

        Parameters
        ----------
        matrices : (n, 4, 4) ndarray
        radius, length : float
        shank : (n,) bool ndarray
            Test the whole cylinder (else only the slab ``z <= radius`` at the bottom).

        Returns
        -------
        gouge, gouge_uv, collision, collision_uv : (n,), (n, 2), (n,), (n, 2) ndarray
            Depths, and surface parameters of the deepest vertex (NaN where none is
            inside), in the field order of ``PoseChecks``.
        """
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        gouge = np.zeros(len(m))
        collision = np.zeros(len(m))
        guv = np.full((len(m), 2), np.nan)
        cuv = np.full((len(m), 2), np.nan)
        for k in range(len(m)):  # per pose: a kd-tree ball, then the points near it
            top = length if shank[k] else min(radius, length)
            centre = m[k, :3, 3] + 0.5 * top * m[k, :3, 2]
            idx = self._points.query_ball_point(centre, float(np.hypot(radius, 0.5 * top)))
            if not idx:
                continue
            local = (self.surface_points[idx] - m[k, :3, 3]) @ m[k, :3, :3]
            rho = np.hypot(local[:, 0], local[:, 1])
            z = local[:, 2]
            inside = (rho < radius) & (z > 0) & (z < top)
            if not inside.any():
                continue
            z, rho, uv = z[inside], rho[inside], self.surface_uv[np.asarray(idx)[inside]]
            depth = np.minimum.reduce([z, radius - rho, length - z])
            bottom = z <= radius - rho
            for mask, out, out_uv in ((bottom, gouge, guv), (~bottom, collision, cuv)):
                if mask.any():
                    j = np.argmax(np.where(mask, depth, -np.inf))
                    out[k], out_uv[k] = depth[j], uv[j]
        return gouge, guv, collision, cuv

    def shank_hits(self, matrices, radius, z_min, length):
        """Per pose: does the shank cylinder ``z_min <= z <= length`` meet the clearance mesh?

        ``fcl.Cylinder`` is centred on its origin along local ``z``, so it is placed at
        ``tip + (z_min + length) / 2 * axis``.
        """
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        cyl = fcl.Cylinder(radius, length - z_min)
        centre = m[:, :3, 3] + 0.5 * (z_min + length) * m[:, :3, 2]
        out = np.zeros(len(m), dtype=bool)
        for k in range(len(m)):  # one FCL query per pose: fcl has no batched API
            obj = fcl.CollisionObject(cyl, fcl.Transform(m[k, :3, :3], centre[k]))
            out[k] = fcl.collide(obj, self._clear, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        return out
