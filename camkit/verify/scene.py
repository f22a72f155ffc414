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

Swept segments: convex hulls of the cutter part at two consecutive poses, ``fcl.Convex``
objects. For sampling steps at which the rational motion is straight to well within the
tolerances (camkit samples densely), every point of the cutter part moves along (nearly)
the straight segment between its positions at the two poses, and a test that covers those
segments misses nothing between samples. The bottom disc is tested in two stages (see
:meth:`CollisionScene.swept_bottom_gouges`): the hull of a circumscribed
``HULL_CIRCLE_POINTS``-gon at both poses first, then, only where that hits, the hulls of
``BOTTOM_PIECES`` fan-shaped pieces of a finer circumscribed polygon, one piece at a time.

The fine gouge BVH is built on first use of :meth:`CollisionScene.swept_bottom_gouges` on
that scene object, and only of the faces the swept discs it is asked about can reach
(within ``GOUGE_BVH_REACH`` radii of their centres' paths; rebuilt with more of them when
a later call's discs leave that, :meth:`CollisionScene._gouge_target`): a scene whose only
role is to hand out per-pass bands (:meth:`CollisionScene.near`) never builds the BVH of
the whole (fine) tessellation, and a pass's band builds that of its discs' footprint.

fcl objects hold the GIL and cannot be pickled: they stay inside this module.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import fcl
import numpy as np
from scipy.spatial import cKDTree

from camkit.cutter import FlatEndCutter
from camkit.geometry.nearest import point_tree

__all__ = ["CollisionScene", "SurfaceSamples", "HULL_CIRCLE_POINTS"]

#: FCL finds support points of a ``Convex`` with up to this many vertices by a scan.
FCL_BRUTE_FORCE_VERTICES = 32
#: Points on each circle of a swept-segment hull (the polygon is circumscribed, so the
#: hull contains the circle): two circles for the bottom disc's first test, four for the
#: shank, so that every hull stays within FCL_BRUTE_FORCE_VERTICES.
HULL_CIRCLE_POINTS = 16
SHANK_CIRCLE_POINTS = 8
#: Fan-shaped pieces of the bottom disc's second test (each spans 360 / 8 = 45 deg < 180
#: deg, so a piece is convex).
BOTTOM_PIECES = 8
#: Polygon vertices of one piece: with the centre, a piece has
#: ``FCL_BRUTE_FORCE_VERTICES // 2`` points, so its hull at two poses has at most
#: FCL_BRUTE_FORCE_VERTICES vertices and FCL's vertex scan applies (see ``_hull_hits``).
PIECE_ARC_POINTS = FCL_BRUTE_FORCE_VERTICES // 2 - 1
#: Sides of the finer circumscribed polygon: consecutive pieces share an end vertex.
BOTTOM_POLYGON_SIDES = BOTTOM_PIECES * (PIECE_ARC_POINTS - 1)
# The finer polygon refines the coarse one (same phase, every coarse tangent point is a
# fine one), so it lies inside it: the second test never flags what the first did not.
assert BOTTOM_POLYGON_SIDES % HULL_CIRCLE_POINTS == 0 and BOTTOM_PIECES >= 3
_ONE_FACE = np.array([3, 0, 1, 2], dtype=np.int32)
#: Read-only query settings and pose, shared by all queries. A ``CollisionResult`` is not
#: reused: fcl.collide appends every contact to it (and keeps the objects alive).
_REQUEST = fcl.CollisionRequest()
_IDENTITY = fcl.Transform()  # CollisionObject copies it


_NO_VERTICES = np.zeros((0, 3))
_NO_FACES = np.zeros((0, 3), dtype=np.int32)


def _offset(surface, side, tess, amount):
    """Vertices of ``tess`` moved by ``amount`` along the tool-side normal ``(n, 3)``."""
    n = side * surface.normal(tess.uv[:, 0], tess.uv[:, 1])
    return tess.vertices + amount * n


def faces_near(vertices, faces, tree, reach):
    """Mask ``(m,)`` of the faces that may come within ``reach`` of the k-d tree's
    points: those whose centroid is within ``reach`` plus the face's size (largest
    centroid-to-vertex distance) of a point, so every face with a point within ``reach``
    is among them."""
    v, f = vertices, faces
    centre = (v[f[:, 0]] + v[f[:, 1]] + v[f[:, 2]]) / 3.0
    size = np.max([np.linalg.norm(v[f[:, i]] - centre, axis=1) for i in range(3)], axis=0)
    # a search bounded by the largest distance that can count stops early on far faces
    # (their distance comes back inf): the same mask, several times faster on a band
    bound = float(reach + size.max(initial=0.0))
    d, _ = tree.query(centre, distance_upper_bound=np.nextafter(bound, np.inf))
    return d <= reach + size


def _faces_within(vertices, faces, points, reach):
    """The faces ``(k, 3)`` that may come within ``reach`` of ``points`` (:func:`faces_near`)."""
    tree = point_tree(np.asarray(points, dtype=float).reshape(-1, 3))
    return faces[faces_near(vertices, faces, tree, reach)]


def _submesh(vertices, faces):
    """The vertices ``faces (k, 3)`` use and the faces renumbered into them:
    ``((m, 3) float, (k, 3) int32)``."""
    used, inverse = np.unique(faces, return_inverse=True)
    return vertices[used], inverse.reshape(-1, 3).astype(np.int32)


def _segment_points(a, b, spacing):
    """Points on the segments ``a[k] -> b[k]`` ``(k, 3)``, both ends included, no farther
    apart than ``spacing``: ``(m, 3)``."""
    n = np.maximum(1, np.ceil(np.linalg.norm(b - a, axis=1) / spacing).astype(int))
    k = np.repeat(np.arange(len(a)), n + 1)
    first = np.cumsum(n + 1) - (n + 1)
    t = (np.arange(len(k)) - first[k]) / n[k]
    return a[k] + t[:, None] * (b[k] - a[k])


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


def _holder_polygons(holder, base, n, grow=0.0):
    """Circumscribed ``n``-gons of a holder's end circles (``z = base`` and
    ``base + H``), grown by ``grow`` on every side: ``(2 n, 3)``; their hull contains the
    holder (a cylinder or frustum is the hull of its end circles)."""
    return np.concatenate([_circle(holder.radius + grow, base - grow, n),
                           _circle(holder.top_radius + grow, base + holder.length + grow, n)])


def _bottom_pieces(radius):
    """The fan pieces of the circumscribed ``BOTTOM_POLYGON_SIDES``-gon of the bottom disc:
    ``(BOTTOM_PIECES, 1 + PIECE_ARC_POINTS, 3)``, the centre then consecutive vertices.

    Piece ``j`` spans the polygon's vertices ``s j - s // 2 .. s j - s // 2 + s`` with
    ``s = PIECE_ARC_POINTS - 1`` edges (indices modulo the sides), so consecutive pieces
    share their end vertex and the pieces cover the polygon; piece 0 is the one around the
    CC point (angle 0).
    """
    poly = _circle(radius, 0.0, BOTTOM_POLYGON_SIDES)
    step = PIECE_ARC_POINTS - 1
    idx = (np.arange(BOTTOM_PIECES)[:, None] * step + np.arange(PIECE_ARC_POINTS)[None, :]
           - step // 2) % BOTTOM_POLYGON_SIDES
    centre = np.zeros((BOTTOM_PIECES, 1, 3))
    return np.concatenate([centre, poly[idx]], axis=1)


def _piece_order(n):
    """Pieces near the CC point first: 0, 1, n-1, 2, n-2, ..."""
    k = np.arange(1, n)
    return np.concatenate([[0], np.where(k % 2 == 1, (k + 1) // 2, n - k // 2)])


#: The pieces tested one by one first (the CC point's and its neighbours); the others
#: (the back of the disc, which a lead lifts off the surface) are tested together first.
FRONT_PIECES = (0, 1, BOTTOM_PIECES - 1)
#: Segments of a swept-bottom call whose 16-gon test decides whether it runs on the rest:
#: skipped when it flagged at least COARSE_SKIP_FRACTION of them (it then saves too few
#: pieces' queries to pay its own; skipping it can only add flags, at FCL's tolerance).
COARSE_PROBE = 16
COARSE_SKIP_FRACTION = 0.75
BACK_PIECES = tuple(j for j in _piece_order(BOTTOM_PIECES) if j not in FRONT_PIECES)
#: Sides of the polygon that holds the front pieces for their first, common test: the
#: finest that the fine polygon refines and whose 135 deg of it fit FCL's vertex scan.
FRONT_GROUP_SIDES = 28
assert BOTTOM_POLYGON_SIDES % FRONT_GROUP_SIDES == 0


def _fan_group(radius, pieces, sides, cut):
    """A convex polygon holding the fan pieces ``pieces`` (consecutive around the disc,
    the angle ``cut`` not among them): ``(m, 3)``.

    Those pieces fill the finer polygon between the rays at angles ``a0 < a1`` (measured
    from ``cut``) through their outermost vertices; the finer polygon lies inside the
    circumscribed ``sides``-gon (``BOTTOM_POLYGON_SIDES`` is a multiple of ``sides``, same
    phase: it refines it), so the pieces lie in the part of the ``sides``-gon between the
    rays, which is the hull of the centre, the rays' points on it and its vertices
    between them: this polygon.
    """
    fan = _bottom_pieces(radius)[list(pieces)][:, 1:]
    ang = np.mod(np.arctan2(fan[..., 1], fan[..., 0]) - cut, 2 * np.pi)
    a0, a1 = ang.min(), ang.max()
    step = 2 * np.pi / sides
    th = np.mod((np.arange(sides) + 0.5) * step - cut, 2 * np.pi)  # the sides-gon's vertices
    rays = np.array([a0, a1]) + cut
    tangent = np.round(rays / step) * step                       # the edges the rays cross
    ends = radius / np.cos(rays - tangent)
    ends = np.stack([ends * np.cos(rays), ends * np.sin(rays), np.zeros(2)], axis=1)
    return np.concatenate([np.zeros((1, 3)), ends, _circle(radius, 0.0, sides)[(th > a0) & (th < a1)]])


def _back_group(radius):
    """The polygon holding the back pieces (``BACK_PIECES``, from the 16-gon)."""
    return _fan_group(radius, BACK_PIECES, HULL_CIRCLE_POINTS, 0.0)


def _front_group(radius):
    """The polygon holding the front pieces (``FRONT_PIECES``, from the
    ``FRONT_GROUP_SIDES``-gon, whose corners stay closer to the circle than the 16-gon's:
    a coarse corner near the CC point would reach below the disc where it is in contact)."""
    return _fan_group(radius, FRONT_PIECES, FRONT_GROUP_SIDES, np.pi)


assert 2 * max(len(_back_group(1.0)), len(_front_group(1.0))) <= FCL_BRUTE_FORCE_VERTICES


#: Chordal error of the fine (gouge) tessellation, as a fraction of the gouge limit.
GOUGE_MESH_FRACTION = 0.5
#: Every point of the swept bottom's hulls lies within this many radii of the segment
#: between the disc centres (the corners of the circumscribed 16-gon, which holds the
#: pieces' polygons).
DISC_REACH = 1.0 / np.cos(np.pi / HULL_CIRCLE_POINTS)
#: The gouge BVH holds the faces within this many radii of its seeds (points of the disc
#: centres' paths it has been asked about); the margin beyond DISC_REACH lets later
#: calls whose discs stay near (the GOTO samples, the GOTO path: within a small fraction
#: of the gouge limit) use it as built. 1.5 held 25 % more faces in case C (147k against
#: 118k: 15 MB and 0.15 s more) for no rebuild fewer.
GOUGE_BVH_REACH = 1.2
#: Chordal error of the coarse (clearance) tessellation, as a fraction of the cutter
#: radius: the shank test only needs a mesh that encloses the surface.
CLEARANCE_MESH_FRACTION = 0.05
#: Largest fine mesh built (triangles, predicted from the coarse one: the count grows as
#: 1 / chordal error). Beyond it the between-samples bottom test is left to the exact
#: checks at the samples and their refinement, and the scene says so (``has_gouge_mesh``).
MAX_GOUGE_MESH_TRIANGLES = 2_000_000


@dataclass(frozen=True, eq=False)
class SurfaceSamples:
    """Points on the surface itself and their parameters, with a k-d tree over them (built
    on first use): what :meth:`intrusion` tests against the cutter solid. Holds no FCL
    object, so it pickles (without its tree) to a helper process that tests part of a
    batch (:mod:`camkit.verify.helper`).

    Attributes
    ----------
    points : (p, 3) ndarray
    uv : (p, 2) ndarray
    """

    points: np.ndarray
    uv: np.ndarray
    _tree: cKDTree | None = field(init=False, repr=False, default=None)

    def __reduce__(self):
        return SurfaceSamples, (self.points, self.uv)

    def tree(self) -> cKDTree:
        if self._tree is None:
            object.__setattr__(self, "_tree", point_tree(self.points))
        return self._tree

    def intrusion(self, matrices, radius, length, shank, holder=None):
        """How deep the surface's points lie inside the cutter solid, per pose.

        The narrow phase of last resort where FCL keeps flagging a swept segment whose
        sampled exact checks pass: a feature narrower than the spacing of the cutter's
        sample circles (a rib, a bulge) still has tessellation vertices inside the
        cutter. A vertex inside is ``min(z, r - rho, L - z)`` deep; it counts toward the
        gouge when its nearest cutter face is the bottom, else toward the collision (as
        does a vertex inside the holder, :meth:`FlatEndCutter.depth_inside`).

        Parameters
        ----------
        matrices : (n, 4, 4) ndarray
        radius, length : float
        shank : (n,) bool ndarray
            Test the whole cylinder and the holder (else only the slab ``z <= radius`` at
            the bottom).
        holder : Holder, optional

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
        tool = FlatEndCutter(radius, length, holder)
        for k in range(len(m)):  # per pose: a kd-tree ball, then the points near it
            top, wide = (tool.top, tool.max_radius) if shank[k] else (min(radius, length), radius)
            centre = m[k, :3, 3] + 0.5 * top * m[k, :3, 2]
            idx = self.tree().query_ball_point(centre, float(np.hypot(wide, 0.5 * top)))
            if not idx:
                continue
            local = (self.points[idx] - m[k, :3, 3]) @ m[k, :3, :3]
            depth = tool.depth_inside(local)
            inside = (depth > 0) & (local[:, 2] < top)
            if not inside.any():
                continue
            local, depth = local[inside], depth[inside]
            uv = self.uv[np.asarray(idx)[inside]]
            rho, z = np.hypot(local[:, 0], local[:, 1]), local[:, 2]
            bottom = (z <= radius - rho) & (z < length)
            for mask, out, out_uv in ((bottom, gouge, guv), (~bottom, collision, cuv)):
                if mask.any():
                    j = np.argmax(np.where(mask, depth, -np.inf))
                    out[k], out_uv[k] = depth[j], uv[j]
        return gouge, guv, collision, cuv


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
        Vertices of the tessellation on the surface itself, the points :meth:`intrusion`
        tests against the cutter solid: the fine mesh's where it is built, and the whole
        surface's coarse ones besides (the shank reaches beyond a band).
    surface_uv : (p, 2) ndarray
        Their surface parameters.
    clear_uv : (n', 2) ndarray
        Surface parameters of the clearance mesh's vertices (where a band's region is
        found, :meth:`band`).
    clear_tolerance : float
        The chordal tolerance the clearance mesh was built for.
    """

    gouge_vertices: np.ndarray
    gouge_faces: np.ndarray
    clear_vertices: np.ndarray
    clear_faces: np.ndarray
    gouge_limit: float
    surface_points: np.ndarray
    surface_uv: np.ndarray
    clear_uv: np.ndarray
    clear_tolerance: float
    # built on first use (``_lazy``); a band from ``band`` or ``near`` shares its parent's ``_clear``
    # and ``_samples`` (same meshes), but has its own ``_gouge``
    _gouge: fcl.CollisionObject | None = field(init=False, repr=False, default=None)
    _clear: fcl.CollisionObject | None = field(init=False, repr=False, default=None)
    _samples: SurfaceSamples | None = field(init=False, repr=False, default=None)
    # the k-d tree of the seeds of ``_gouge`` (points of disc-centre paths) and the radius
    _cover: tuple | None = field(init=False, repr=False, default=None)

    def __reduce__(self):
        """Pickled as its meshes and points only: the FCL objects cannot be pickled, and a
        process that receives the scene (the helper, checking a pass's approach and
        retract) builds its own on first use. The answers do not depend on which faces
        beyond the discs' reach a gouge BVH holds, so they are the same there."""
        return CollisionScene, (self.gouge_vertices, self.gouge_faces, self.clear_vertices,
                                self.clear_faces, self.gouge_limit, self.surface_points,
                                self.surface_uv, self.clear_uv, self.clear_tolerance)

    def _lazy(self, name, make):
        obj = getattr(self, name)
        if obj is None:
            obj = make()
            object.__setattr__(self, name, obj)
        return obj

    def _gouge_target(self, start, end, radius) -> fcl.CollisionObject | None:
        """The BVH of the gouge faces that the swept discs of the segments
        ``(start[k], end[k])`` can reach (None: there are none); built on first use,
        rebuilt (its seeds and these) when some of these discs leave what it holds
        (memory: some 500 bytes a face).

        Why it holds every face a hull can touch (the matrices rigid, as every pose of
        camkit is): a hull point lies within
        ``DISC_REACH r`` of a point ``q`` of the segment between the two disc centres
        (the tips); ``q`` is within ``c / 4`` of one of the points sampled on that
        segment ``c / 2`` apart, ``c = (GOUGE_BVH_REACH - DISC_REACH) r``, and those are
        within ``c / 2`` of a seed (else the BVH is rebuilt with them as seeds); so the
        hull point is within ``GOUGE_BVH_REACH r`` of a seed, and :func:`faces_near`
        keeps every face with a point that close.
        """
        slack = (GOUGE_BVH_REACH - DISC_REACH) * radius
        pts = _segment_points(start[:, :3, 3], end[:, :3, 3], 0.5 * slack)
        if self._cover is not None and self._cover[1] == radius:
            seeds = self._cover[0]
            far = seeds.query(pts)[0] > 0.5 * slack
            if not far.any():
                return self._gouge
            pts = np.concatenate([seeds.data, pts[far]])
        tree = point_tree(pts)
        faces = self.gouge_faces[faces_near(self.gouge_vertices, self.gouge_faces, tree,
                                            GOUGE_BVH_REACH * radius)]
        object.__setattr__(self, "_gouge", None)  # the old tree freed before the new one
        if len(faces):  # none: no disc comes near the mesh (FCL cannot take an empty BVH)
            object.__setattr__(self, "_gouge", _bvh(*_submesh(self.gouge_vertices, faces)))
        object.__setattr__(self, "_cover", (tree, radius))
        return self._gouge

    def _clear_bvh(self) -> fcl.CollisionObject:
        return self._lazy("_clear", lambda: _bvh(self.clear_vertices, self.clear_faces))

    @property
    def samples(self) -> SurfaceSamples:
        """:attr:`surface_points` and :attr:`surface_uv` with their k-d tree."""
        return self._lazy("_samples", lambda: SurfaceSamples(self.surface_points, self.surface_uv))

    @property
    def has_gouge_mesh(self) -> bool:
        """Whether swept bottom segments are tested by FCL (see MAX_GOUGE_MESH_TRIANGLES):
        the scene has gouge faces (their BVH is built on the first such test)."""
        return len(self.gouge_faces) > 0

    @classmethod
    def build(cls, surface, side, gouge_limit, radius, fine=True):
        """Tessellate ``surface`` and offset the meshes (module docstring).

        Parameters
        ----------
        surface : Surface
        side : float
            Tool side as a multiple of ``Su x Sv``.
        gouge_limit : float
        radius : float
            Cutter radius (sets the coarse mesh's chordal error).
        fine : bool
            Also build the fine gouge mesh of the whole surface. ``False``: the scene
            holds the clearance mesh only, and :meth:`band` tessellates the fine mesh
            just where a pass (or a move) can reach.
        """
        coarse = CLEARANCE_MESH_FRACTION * radius
        tess = surface.tessellate(coarse)
        cv = _offset(surface, side, tess, +tess.chordal_error)
        scene = cls(_NO_VERTICES, _NO_FACES, cv, tess.faces, float(gouge_limit),
                    tess.vertices, tess.uv, tess.uv, coarse)
        if not fine:
            return scene
        return scene._with_fine(surface, side, None) or scene

    def _with_fine(self, surface, side, region):
        """This scene with the fine gouge mesh of ``region`` (None: the whole domain), or
        None when that mesh would exceed ``MAX_GOUGE_MESH_TRIANGLES``."""
        fine_tol = GOUGE_MESH_FRACTION * self.gouge_limit
        faces = self.clear_faces
        if region is not None:
            (u0, u1), (v0, v1) = region
            uv = self.clear_uv[faces].mean(axis=1)
            faces = faces[(uv[:, 0] >= u0) & (uv[:, 0] <= u1) & (uv[:, 1] >= v0) & (uv[:, 1] <= v1)]
        if len(faces) * self.clear_tolerance / fine_tol > MAX_GOUGE_MESH_TRIANGLES:
            return None
        tess = surface.tessellate(fine_tol, region=region)
        gv = _offset(surface, side, tess, -(self.gouge_limit - tess.chordal_error))
        points, uv = tess.vertices, tess.uv
        if region is not None:  # the shank reaches beyond the band: keep the whole
            points = np.concatenate([points, self.surface_points])  # surface's points
            uv = np.concatenate([uv, self.surface_uv])               # for intrusion()
        scene = CollisionScene(gv, tess.faces, self.clear_vertices, self.clear_faces,
                               self.gouge_limit, points, uv, self.clear_uv,
                               self.clear_tolerance)
        object.__setattr__(scene, "_clear", self._clear)  # shared if built (small: coarse)
        return scene

    def band(self, surface, side, points, reach):
        """A scene for cutting near ``points``: the fine gouge mesh tessellated only on
        the parameter rectangle of the clearance-mesh faces that come within ``reach``
        of ``points``.

        Every surface point within ``reach`` of a point lies on a clearance face whose
        centroid is within ``reach`` plus the face's size (plus the mesh's chordal error)
        of it, so the rectangle of those faces' vertices holds the whole band. The
        rectangle's mesh is not cut further to the faces within reach: the gouge BVH
        holds only the faces the swept discs can reach anyway (:meth:`_gouge_target`),
        and on a pass's band the cut removed some 17 % of the faces for a tenth of a
        second or more. Returns this scene cut by :meth:`near` where it already has a
        fine mesh, and itself (no gouge mesh) when the band's mesh would be too large.
        """
        if self.has_gouge_mesh:
            return self.near(points, reach)
        near = _faces_within(self.clear_vertices, self.clear_faces, points,
                             reach + 2.0 * self.clear_tolerance)
        if len(near) == 0:
            return self
        uv = self.clear_uv[np.unique(near)]
        region = tuple((float(lo), float(hi)) for lo, hi in zip(uv.min(axis=0), uv.max(axis=0),
                                                                 strict=True))
        if region[0][0] >= region[0][1] or region[1][0] >= region[1][1]:
            return self
        self._clear_bvh()  # built once here, so that every band shares it
        fine = self._with_fine(surface, side, region)
        return self if fine is None else fine

    def near(self, points, reach):
        """The same scene with the gouge mesh cut down to the faces that come within
        ``reach`` of ``points`` (every such face, and a few more).

        The bottom disc never leaves the neighbourhood of its pass, so per pass the
        gouge BVH can be this band: smaller, faster to query. A face is kept when its
        centroid lies within ``reach`` plus the face's size (largest centroid-to-vertex
        distance) of a point, so large faces (a plane's two triangles) whose vertices are
        all out of reach are kept too.

        This scene's own gouge BVH is not built (nor used); the band's is built when the
        band first tests a swept bottom. The clearance BVH and the surface points' kd-tree
        are shared with the band.
        """
        if not self.has_gouge_mesh:
            return self
        faces = _faces_within(self.gouge_vertices, self.gouge_faces, points, reach)
        band = CollisionScene(*_submesh(self.gouge_vertices, faces),
                              self.clear_vertices, self.clear_faces, self.gouge_limit,
                              self.surface_points, self.surface_uv, self.clear_uv,
                              self.clear_tolerance)
        object.__setattr__(band, "_clear", self._clear_bvh())
        object.__setattr__(band, "_samples", self.samples)
        return band

    @staticmethod
    def _hull_hits(vertices_world, target):
        """Whether the convex hull of ``vertices_world (m <= 32, 3)`` intersects ``target``.

        FCL's GJK needs only the support mapping of a ``Convex``, which for at most
        ``FCL_BRUTE_FORCE_VERTICES`` vertices is a scan over the vertices (the face list
        feeds hill climbing on larger ones), so no Qhull run is needed here: it would cost
        ten times the query. tests/test_scene.py checks this against true hull faces.
        """
        geom = fcl.Convex(vertices_world, 1, _ONE_FACE)
        obj = fcl.CollisionObject(geom, _IDENTITY)
        return fcl.collide(obj, target, _REQUEST, fcl.CollisionResult()) > 0

    @staticmethod
    def _world(matrices, local_points):
        """``local_points (..., 3)`` placed by ``matrices (k, 4, 4)``: ``(k, ..., 3)``."""
        m = np.asarray(matrices, dtype=float)
        local = np.asarray(local_points, dtype=float)
        flat = local.reshape(-1, 3) @ m[:, :3, :3].transpose(0, 2, 1) + m[:, None, :3, 3]
        return flat.reshape((len(m),) + local.shape)

    def _swept(self, start, end, local_points, target):
        """Per pose pair ``(start[k], end[k])``: does the hull of ``local_points`` at both hit?"""
        a, b = self._world(start, local_points), self._world(end, local_points)
        out = np.zeros(len(a), dtype=bool)
        for k in range(len(out)):  # one FCL query per segment: fcl has no batched API
            out[k] = self._hull_hits(np.concatenate([a[k], b[k]]), target)
        return out

    def swept_bottom_gouges(self, start, end, radius):
        """Swept bottom-disc segments reaching below ``gouge_limit``: ``(k,)`` bool.

        ``start``, ``end`` are the cutter-to-workpiece 4x4 matrices ``(k, 4, 4)`` of the
        poses at both ends of each segment. A segment is flagged when, for some piece
        ``P_j`` of the disc, the convex hull of ``P_j`` at both poses meets the gouge mesh.

        What is covered. The pieces: the circumscribed ``BOTTOM_POLYGON_SIDES``-gon
        (tangent to the circle at the CC point, like every polygon here) cut into
        ``BOTTOM_PIECES`` fans, each the convex hull of the centre and
        ``PIECE_ARC_POINTS`` consecutive vertices (45 deg). Write ``A p``, ``B p`` for a
        point ``p`` of the cutter frame placed at the segment's two poses. The union of
        the sets ``H_j = hull(A P_j u B P_j)`` contains

        * the (circumscribed) disc at each end pose, and
        * for every disc point ``p``, the straight segment from ``A p`` to ``B p``.

        Proof: the fans cover the polygon, which contains the disc, so ``p`` lies in some
        ``P_j``; then ``A p`` lies in ``A P_j`` and ``B p`` in ``B P_j``, both in ``H_j``,
        and ``H_j`` is convex, so it contains the segment between them. The old test (one
        hull of the whole ``HULL_CIRCLE_POINTS``-gon ``D`` at both poses) contains the same
        segments, and the same assumption covers both: between samples the disc moves
        (nearly) by straight point paths. So for straight-line sweeps the test is no
        weaker than the old one. What it leaves out is what made the old one over-flag:
        the rest of ``hull(A D u B D)``, mixtures of *different* disc points at the two
        poses (for a tilted disc that turns, chords well below the disc), and the
        16-gon's corners: ``r (1 / cos(pi / 16) - 1) = 0.020 r`` out of the circle,
        ``0.020 r sin(lead)`` below the disc's lowest point where a corner faces down,
        against ``3.9e-4 r`` out for the 112-gon.

        Cost: the 16-gon hull is tested first, and the pieces only where it hits: the
        hull of a polygon holding the front ones (``FRONT_PIECES``, the CC point's and
        its neighbours; :func:`_front_group`) at both poses, those pieces one by one only
        where that hits, then the same for the back ones (:func:`_back_group`). Neither
        stage changes an answer: the fine polygon refines the coarse one
        (``BOTTOM_POLYGON_SIDES`` is a multiple of ``HULL_CIRCLE_POINTS``, same phase), so
        it lies inside it and every ``H_j`` lies inside the 16-gon's hull; a piece lies in
        its group's polygon, so its ``H_j`` in the group's hull. The front group clears
        most segments that clear at all with one query instead of three (of all the FCL
        queries of the speed cases: 6 % fewer in A, 8 % in C). Where the disc is in
        contact the 16-gon flags nearly every segment (its corners dip below the disc),
        so after the first ``COARSE_PROBE`` segments of a call it is skipped when it
        flagged at least ``COARSE_SKIP_FRACTION`` of them: the pieces then decide alone.
        That gives the same answers up to FCL's own tolerance, and can only add flags: where a piece's
        hull comes within about 1e-7 of the mesh, GJK may find it touching while the
        16-gon's hull around it is reported clear (seen with near-flat discs on a plane;
        none in the speed cases' 8000 segments). The same tolerance holds for the two
        groups, which may clear a piece that alone would touch. The gouge BVH is
        built here on first use (:meth:`_gouge_target`).
        """
        n = len(start)
        if not self.has_gouge_mesh or n == 0:
            return np.zeros(n, dtype=bool)
        start, end = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
        target = self._gouge_target(start, end, radius)
        if target is None:  # no gouge face within reach of these discs
            return np.zeros(n, dtype=bool)
        probe = min(n, COARSE_PROBE)
        coarse = self._swept(start[:probe], end[:probe], _circle(radius, 0.0), target)
        if probe < n:  # the rest: the coarse test only where it clears often enough to pay
            rest = (np.ones(n - probe, bool) if coarse.mean() >= COARSE_SKIP_FRACTION
                    else self._swept(start[probe:], end[probe:], _circle(radius, 0.0), target))
            coarse = np.concatenate([coarse, rest])
        todo = np.flatnonzero(coarse)
        if todo.size == 0:
            return coarse
        pieces = _bottom_pieces(radius)
        a, b = self._world(start[todo], pieces), self._world(end[todo], pieces)
        front, back = _front_group(radius), _back_group(radius)
        fa, fb = self._world(start[todo], front), self._world(end[todo], front)
        ga, gb = self._world(start[todo], back), self._world(end[todo], back)

        def hits(i, j):
            return self._hull_hits(np.concatenate([a[i, j], b[i, j]]), target)

        out = np.zeros(n, dtype=bool)
        for i, k in enumerate(todo):
            out[k] = ((self._hull_hits(np.concatenate([fa[i], fb[i]]), target)
                       and any(hits(i, j) for j in FRONT_PIECES))
                      or (self._hull_hits(np.concatenate([ga[i], gb[i]]), target)
                          and any(hits(i, j) for j in BACK_PIECES)))
        return out

    def swept_shank_hits(self, start, end, radius, z_min, length, holder=None):
        """Swept shank segments (``z_min <= z <= length``), and the holder's above it,
        meeting the clearance mesh: ``(k,)``. The shank and the holder are hulled apart
        (their union is not convex)."""
        local = np.concatenate([_circle(radius, z_min, SHANK_CIRCLE_POINTS),
                                _circle(radius, length, SHANK_CIRCLE_POINTS)])
        hits = self._swept(start, end, local, self._clear_bvh())
        if holder is not None:
            todo = np.flatnonzero(~hits)
            hits[todo] = self._swept(start[todo], end[todo],
                                     _holder_polygons(holder, length, SHANK_CIRCLE_POINTS),
                                     self._clear_bvh())
        return hits

    def intrusion(self, matrices, radius, length, shank, holder=None):
        """How deep the surface's points lie inside the cutter solid, per pose
        (:meth:`SurfaceSamples.intrusion` of :attr:`samples`)."""
        return self.samples.intrusion(matrices, radius, length, shank, holder)

    def shank_hits(self, matrices, radius, z_min, length, holder=None, grow=0.0):
        """Per pose: does the shank cylinder ``z_min <= z <= length`` (or the holder above
        it) meet the clearance mesh? ``grow`` widens the holder on every side.

        ``fcl.Cylinder`` is centred on its origin along local ``z``, so it is placed at
        ``tip + (z_min + length) / 2 * axis``; the holder is the hull of circumscribed
        polygons of its end circles (``fcl.Convex``, a little larger than it).
        """
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        cyl = fcl.Cylinder(radius, length - z_min)
        centre = m[:, :3, 3] + 0.5 * (z_min + length) * m[:, :3, 2]
        out = np.zeros(len(m), dtype=bool)
        clear = self._clear_bvh()
        for k in range(len(m)):  # one FCL query per pose: fcl has no batched API
            obj = fcl.CollisionObject(cyl, fcl.Transform(m[k, :3, :3], centre[k]))
            out[k] = fcl.collide(obj, clear, _REQUEST, fcl.CollisionResult()) > 0
        if holder is not None:
            poly = _holder_polygons(holder, length, HULL_CIRCLE_POINTS, grow)
            todo = np.flatnonzero(~out)
            world = self._world(m[todo], poly)
            for i, k in enumerate(todo):
                out[k] = self._hull_hits(world[i], clear)
        return out
