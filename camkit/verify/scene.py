"""The FCL collision scene: the tessellated design surface as BVHs, the cutter as FCL shapes.

python-fcl does the broad phase and the continuous (between-samples) part of every
check; the exact numbers come from the NURBS narrow phase (:mod:`camkit.verify.distance`).
Two offset copies of the tessellation make the FCL answers conservative despite the
chordal error ``eps`` of the mesh:

* ``gouge mesh``: vertices moved into the material by ``gouge_limit - eps``. Every mesh
  point then lies between ``gouge_limit - 2 eps`` and ``gouge_limit`` below the surface,
  so a cutter part that reaches deeper than ``gouge_limit`` below the design surface must
  intersect it (no false negatives), while a cutter that only touches the surface does not.
* ``clearance mesh``: vertices moved out of the material by ``eps``, so that the mesh
  encloses the surface; a shank that misses it misses the surface.

Swept segments: the convex hull of the cutter part at two consecutive poses, an
``fcl.Convex``. For sampling steps at which the rational motion is straight to well
within the tolerances (camkit samples densely), the hull contains the volume swept
between the samples, so nothing between samples is missed.

fcl objects hold the GIL and cannot be pickled: they stay inside this module.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["CollisionScene", "HULL_CIRCLE_POINTS"]

#: Points on each circle of a swept-segment hull (the polygon is circumscribed, so the
#: hull contains the circle).
HULL_CIRCLE_POINTS = 16


def _bvh(vertices, faces):
    import fcl

    model = fcl.BVHModel()
    model.beginModel(len(vertices), len(faces))
    model.addSubModel(np.ascontiguousarray(vertices, dtype=float), np.ascontiguousarray(faces, dtype=np.int32))
    model.endModel()
    return fcl.CollisionObject(model, fcl.Transform())


def _circle(radius, z, n=HULL_CIRCLE_POINTS):
    """Circumscribed polygon of a circle at height ``z`` in the cutter frame, ``(n, 3)``."""
    th = 2 * np.pi * np.arange(n) / n
    rr = radius / np.cos(np.pi / n)
    return np.stack([rr * np.cos(th), rr * np.sin(th), np.full(n, z)], axis=1)


@dataclass(frozen=True, eq=False)
class CollisionScene:
    """FCL BVHs of a tessellated surface, offset for conservative gouge and clearance tests.

    Parameters
    ----------
    tessellation : Tessellation
        Mesh of the designed surface with vertex parameters and chordal error.
    vertex_normals : (n_vertices, 3) ndarray
        Unit tool-side normals of the surface at the vertices.
    gouge_limit : float
        Depth below the design surface that counts as a gouge.
    """

    tessellation: object
    vertex_normals: np.ndarray
    gouge_limit: float
    _gouge: object = field(init=False, repr=False)
    _clear: object = field(init=False, repr=False)

    def __post_init__(self):
        eps = self.tessellation.chordal_error
        if eps >= self.gouge_limit:
            raise ValueError("the tessellation's chordal error must be below the gouge limit")
        v = np.asarray(self.tessellation.mesh.vertices)
        f = np.asarray(self.tessellation.mesh.faces)
        n = self.vertex_normals
        object.__setattr__(self, "_gouge", _bvh(v - (self.gouge_limit - eps) * n, f))
        object.__setattr__(self, "_clear", _bvh(v + eps * n, f))

    @staticmethod
    def _hull_hits(vertices_world, target):
        """Whether the convex hull of ``vertices_world (m, 3)`` intersects ``target``."""
        import fcl
        from scipy.spatial import ConvexHull

        hull = ConvexHull(vertices_world)
        faces = np.hstack([np.full((len(hull.simplices), 1), 3), hull.simplices]).ravel()
        geom = fcl.Convex(vertices_world, len(hull.simplices), faces)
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
        return self._swept(start, end, _circle(radius, 0.0), self._gouge)

    def swept_shank_hits(self, start, end, radius, z_min, length):
        """Swept shank segments (``z_min <= z <= length``) meeting the clearance mesh: ``(k,)``."""
        local = np.concatenate([_circle(radius, z_min), _circle(radius, length)])
        return self._swept(start, end, local, self._clear)

    def shank_hits(self, matrices, radius, z_min, length):
        """Per pose: does the shank cylinder ``z_min <= z <= length`` meet the clearance mesh?

        ``fcl.Cylinder`` is centred on its origin along local ``z``, so it is placed at
        ``tip + (z_min + length) / 2 * axis``.
        """
        import fcl

        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        cyl = fcl.Cylinder(radius, length - z_min)
        centre = m[:, :3, 3] + 0.5 * (z_min + length) * m[:, :3, 2]
        out = np.zeros(len(m), dtype=bool)
        for k in range(len(m)):  # one FCL query per pose: fcl has no batched API
            obj = fcl.CollisionObject(cyl, fcl.Transform(m[k, :3, :3], centre[k]))
            out[k] = fcl.collide(obj, self._clear, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        return out
