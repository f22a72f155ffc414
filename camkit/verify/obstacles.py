"""Obstacles: meshes the tool must never touch.

Two kinds, checked the same way:

* **fixtures**: closed meshes (clamps, vices, the machine table) in part coordinates
  (:func:`load_fixtures`);
* **the other patches of a part** (:func:`patch_obstacles`): near the machined patch
  (where the bottom disc can be) tessellated at the chordal error ``eps =
  PATCH_MESH_FRACTION * gouge_limit`` and moved into the material by ``gouge_limit``
  minus that error, like the scene's gouge mesh (:mod:`camkit.verify.scene`), so the
  mesh lies between ``gouge_limit - 2 eps`` and ``gouge_limit`` below the patch: a tool
  that reaches deeper into another patch than the gouge limit meets it, one that only
  touches it (a cutter cutting up to a shared edge, its bottom over the next patch)
  does not; farther away (only the shank or holder reaches there) coarsely, moved out
  of the material by its chordal error, so that any touch is a contact.

A motion's checks grow the tool by ``Limits.obstacle_margin`` (the share of the gouge
tolerance its machine's poly-line may deviate from it), the poly-line's by nothing: a
motion clear by the margin has a clear poly-line.

Each obstacle is checked against the whole tool, cutter and holder
(:class:`~camkit.cutter.FlatEndCutter`), with python-fcl (one BVH of all obstacle
triangles, ``fcl.collide`` with contacts): at every pose a verification samples, and
between samples on the convex hulls of the cutter's and the holder's end polygons at
consecutive poses (circumscribed ``FIXTURE_CIRCLE_POINTS``-gons, so the hulls contain
every straight point path between the two poses). Any contact fails. The depth reported
is FCL's deepest contact (python-fcl's mesh-vs-primitive penetration depths are right;
its signed distance is -1 for any mesh).

What is covered. At the samples the cutter (and a cylindrical holder) is FCL's exact
cylinder, a cone holder its wedges (:func:`tool_pieces`: a circumscribed 48-gon frustum,
0.2 % of its radius larger). Between samples, the swept hulls of the parts' wedges
(:meth:`Obstacles.swept_hits`); a segment flagged while the samples at both its ends are
clear is bisected ``REFINE_DEPTH`` times (:mod:`camkit.verify.motion_check`), and one
still flagged then counts as a contact at its wedges' contact depth, so an obstacle is
never passed through between samples unseen (the price: a tool passing within about
0.2 % of its radius of an obstacle between samples may be refused).

fcl objects hold the GIL and cannot be pickled: they stay inside this module, built
lazily in each process from the mesh arrays.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import fcl
import numpy as np

from camkit.cutter import FlatEndCutter
from camkit.errors import InputError
from camkit.verify.scene import CollisionScene, _bvh, _circle, faces_near

__all__ = ["Obstacles", "load_fixtures", "merge_obstacles", "patch_obstacles", "read_fixture_mesh",
           "tool_pieces", "tool_polygons", "FIXTURE_CIRCLE_POINTS", "PATCH_MESH_FRACTION"]

#: Vertices of the circumscribed polygons of the tool's end circles in the first swept
#: test (two circles a part at two poses: at most 32 vertices, FCL's support scan).
FIXTURE_CIRCLE_POINTS = 8
#: The second swept test, where the first hits: each part cut into this many wedges of a
#: circumscribed ``OBSTACLE_PIECES * (PIECE_ARC_POINTS - 1)``-gon (48: 0.2 % of the radius
#: beyond it), each wedge with its two axis points 16 vertices, 32 at two poses.
OBSTACLE_PIECES = 8
PIECE_ARC_POINTS = 7
#: Chordal error of another patch's mesh, as a fraction of the gouge limit: the mesh
#: lies between half the limit and the limit below the patch (module docstring).
PATCH_MESH_FRACTION = 0.25
#: Contacts kept per query (the deepest one is reported).
MAX_CONTACTS = 64
_ONE_FACE = np.array([3, 0, 1, 2], dtype=np.int32)
_IDENTITY = fcl.Transform()


def _parts(cutter: FlatEndCutter, grow: float):
    """The convex parts of the tool grown by ``grow``: ``(r0, z0, r1, z1)`` each (the
    cutter's cylinder; the holder's cylinder or frustum)."""
    g = float(grow)
    out = [(cutter.radius + g, -g, cutter.radius + g, cutter.length + g)]
    h = cutter.holder
    if h is not None:
        out.append((h.radius + g, cutter.length - g, h.top_radius + g, cutter.top + g))
    return out


def tool_polygons(cutter: FlatEndCutter, grow=0.0, n=FIXTURE_CIRCLE_POINTS):
    """The convex parts of the tool, grown by ``grow`` on every side, as circumscribed end
    polygons in the cutter frame: a list of ``(2 n, 3)`` arrays (the cutter; the
    holder), each hull containing its part."""
    return [np.concatenate([_circle(r0, z0, n), _circle(r1, z1, n)])
            for r0, z0, r1, z1 in _parts(cutter, grow)]


def tool_pieces(cutter: FlatEndCutter, grow=0.0):
    """The parts of the tool as wedges: ``(parts, OBSTACLE_PIECES, 2 PIECE_ARC_POINTS + 2,
    3)``; each wedge is convex (45 deg), and together a part's wedges are its
    circumscribed polygon prism (or frustum), which contains it."""
    sides = OBSTACLE_PIECES * (PIECE_ARC_POINTS - 1)
    out = []
    for r0, z0, r1, z1 in _parts(cutter, grow):
        lo, hi = _circle(r0, z0, sides), _circle(r1, z1, sides)
        wedges = []
        for j in range(OBSTACLE_PIECES):
            k = (j * (PIECE_ARC_POINTS - 1) + np.arange(PIECE_ARC_POINTS)) % sides
            wedges.append(np.concatenate([lo[k], hi[k], [[0.0, 0.0, z0], [0.0, 0.0, z1]]]))
        out.append(np.stack(wedges))
    return out


@dataclass(frozen=True, eq=False)
class Obstacles:
    """The fixture meshes of a run, in part coordinates.

    Attributes
    ----------
    names : tuple of str
        What each mesh is: a fixture's file name, or ``patch <name>``.
    vertices : (n, 3) ndarray
    faces : (m, 3) int ndarray
        All meshes' triangles together.
    owner : (m,) int ndarray
        The mesh (index into ``names``) of each face.
    closed : tuple of bool
        Per mesh: a closed solid (a fixture; default none). A tool part wholly inside
        one crosses none of its triangles, so FCL sees no contact: :meth:`depth` also
        tests a point of each part for being inside.
    """

    names: tuple[str, ...]
    vertices: np.ndarray
    faces: np.ndarray
    owner: np.ndarray
    #: per mesh: is it a closed solid (a fixture), whose inside is tested too
    closed: tuple[bool, ...] = ()
    _bvh: fcl.CollisionObject | None = field(init=False, repr=False, default=None)
    _solids: list | None = field(init=False, repr=False, default=None)

    def __reduce__(self):
        """Pickled as its meshes only; the receiving process builds its own FCL objects
        (as :meth:`CollisionScene.__reduce__`)."""
        return Obstacles, (self.names, self.vertices, self.faces, self.owner, self.closed)

    def _target(self) -> fcl.CollisionObject:
        if self._bvh is None:
            object.__setattr__(self, "_bvh", _bvh(self.vertices, self.faces))
        return self._bvh

    def _deepest(self, geom, transform=_IDENTITY):
        """Deepest contact of one FCL geometry with the fixtures: ``(depth, point)``, ``(0,
        None)`` when apart."""
        req = fcl.CollisionRequest(num_max_contacts=MAX_CONTACTS, enable_contact=True)
        res = fcl.CollisionResult()
        if fcl.collide(fcl.CollisionObject(geom, transform), self._target(), req, res) == 0:
            return 0.0, None
        c = max(res.contacts, key=lambda c: c.penetration_depth)
        # a touching contact can report depth 0; it still is a contact
        return max(float(c.penetration_depth), np.finfo(float).tiny), np.asarray(c.pos, float)

    def _convex_hits(self, vertices) -> bool:
        """Whether the hull of ``vertices (<= 32, 3)`` meets an obstacle
        (:meth:`CollisionScene._hull_hits`)."""
        return CollisionScene._hull_hits(vertices, self._target())

    def depth(self, matrices, cutter: FlatEndCutter, grow=0.0):
        """How deep the tool, grown by ``grow``, reaches into an obstacle at poses ``(n, 4,
        4)``: ``(depth (n,), point (n, 3))`` (0 and NaN where clear).

        The cutter, and a cylindrical holder, are FCL's exact ``Cylinder`` (the same
        whatever the pose's turn about the axis); a cone holder is its wedges
        (:func:`tool_pieces`).
        """
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        depth = np.zeros(len(m))
        point = np.full((len(m), 3), np.nan)
        parts = _parts(cutter, grow)
        pieces = tool_pieces(cutter, grow)
        for (r0, z0, r1, z1), wedges in zip(parts, pieces, strict=True):
            if r0 == r1:
                cyl = fcl.Cylinder(r0, z1 - z0)
                centre = m[:, :3, 3] + 0.5 * (z0 + z1) * m[:, :3, 2]
            world = CollisionScene._world(m, wedges) if r0 != r1 else None
            for k in range(len(m)):  # one FCL query per pose: fcl has no batched API
                if r0 == r1:
                    found = [self._deepest(cyl, fcl.Transform(m[k, :3, :3], centre[k]))]
                else:
                    found = [self._deepest(fcl.Convex(w, 1, _ONE_FACE)) for w in world[k]]
                for d, p in found:
                    if p is not None and d > depth[k]:
                        depth[k], point[k] = d, p
        if any(self.closed):  # a part wholly inside a fixture touches no triangle of it
            for r0, z0, r1, z1 in parts:
                clear = np.flatnonzero(depth == 0.0)
                if clear.size == 0:
                    break
                mid = m[clear, :3, 3] + 0.5 * (z0 + z1) * m[clear, :3, 2]
                inside = self._inside(mid)
                # depth at least the part's radius: no face is nearer than that to its axis
                depth[clear[inside]] = min(r0, r1)
                point[clear[inside]] = mid[inside]
        return depth, point

    def _inside(self, points) -> np.ndarray:
        """Which of ``points (k, 3)`` lie inside a closed obstacle (trimesh's ray-parity
        test, per closed mesh): ``(k,)`` bool."""
        if self._solids is None:
            import trimesh

            solids = []
            for i, is_closed in enumerate(self.closed):
                if is_closed:
                    f = self.faces[self.owner == i]
                    used, inv = np.unique(f, return_inverse=True)
                    solids.append(trimesh.Trimesh(self.vertices[used], inv.reshape(-1, 3),
                                                  process=False))
            object.__setattr__(self, "_solids", solids)
        out = np.zeros(len(points), dtype=bool)
        for mesh in self._solids:
            todo = np.flatnonzero(~out)
            if todo.size:
                out[todo] = mesh.contains(points[todo])
        return out

    def _swept_pieces(self, start, end, cutter, grow, todo):
        """Per pose pair ``todo``: the wedges' hulls at both poses that meet an obstacle,
        as a list (pair, part, wedge) of vertex arrays."""
        out = []
        for part, wedges in enumerate(tool_pieces(cutter, grow)):
            a, b = (CollisionScene._world(x[todo], wedges) for x in (start, end))
            for i, k in enumerate(todo):
                for j in range(len(wedges)):
                    v = np.concatenate([a[i, j], b[i, j]])
                    if self._convex_hits(v):
                        out.append((k, part, v))
        return out

    def swept_hits(self, start, end, cutter: FlatEndCutter, grow=0.0):
        """Per pose pair: does the tool (grown by ``grow``) meet an obstacle on its way
        between the two poses? ``(k,)``.

        Covered, for straight point paths between the poses (as the scene's swept tests):
        every point of a part lies in one of its wedges, and the hull of a wedge at both
        poses holds the segment between the point's two positions. First the hull of each
        part's end octagons at both poses (it contains the wedges' hulls), then the wedges
        only where that hits.
        """
        start, end = np.asarray(start, float), np.asarray(end, float)
        coarse = np.zeros(len(start), dtype=bool)
        for poly in tool_polygons(cutter, grow):
            a, b = CollisionScene._world(start, poly), CollisionScene._world(end, poly)
            for k in np.flatnonzero(~coarse):
                coarse[k] = self._convex_hits(np.concatenate([a[k], b[k]]))
        out = np.zeros(len(start), dtype=bool)
        for k, _, _ in self._swept_pieces(start, end, cutter, grow, np.flatnonzero(coarse)):
            out[k] = True
        return out

    def swept_depth(self, start, end, cutter: FlatEndCutter, grow=0.0):
        """The deepest contact of the wedges' swept hulls with the obstacles, per pose
        pair: ``(depth (k,), point (k, 3))``; what a segment still flagged after the
        refinement counts as."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        depth = np.zeros(len(start))
        point = np.full((len(start), 3), np.nan)
        for k, _, v in self._swept_pieces(start, end, cutter, grow, np.arange(len(start))):
            d, p = self._deepest(fcl.Convex(v, 1, _ONE_FACE))
            if p is not None and d > depth[k]:
                depth[k], point[k] = d, p
        return depth, point

    def name_at(self, point) -> str:
        """The fixture whose triangles lie nearest ``point (3,)``."""
        centres = self.vertices[self.faces].mean(axis=1)
        k = int(np.argmin(np.linalg.norm(centres - np.asarray(point, float), axis=1)))
        return self.names[int(self.owner[k])]


def read_fixture_mesh(path):
    """Vertices ``(n, 3)`` and faces ``(m, 3)`` of a closed mesh file (any format trimesh
    reads).

    Raises
    ------
    ValueError
        The file cannot be read, has no triangles, or is not closed (watertight); the
        message names the file.
    """
    import trimesh

    try:
        mesh = trimesh.load_mesh(str(path), process=True)
    except Exception as e:  # trimesh raises many types for unreadable files
        raise ValueError(f"fixture mesh {path} cannot be read: {e}") from e
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"fixture mesh {path} has no triangles")
    if not mesh.is_watertight:
        raise ValueError(f"fixture mesh {path} is not a closed mesh (it has open edges); a "
                         f"fixture must be a closed solid")
    return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)


def load_fixtures(paths, source: str = "", key: str = "fixtures") -> Obstacles | None:
    """Read fixture meshes (:func:`read_fixture_mesh`) into one :class:`Obstacles`
    (None without any).

    Raises
    ------
    InputError
        A mesh that cannot be read, is empty, or is not closed, naming the file and
        ``fixtures[i]``.
    """
    if not paths:
        return None
    verts, faces, owner, names = [], [], [], []
    offset = 0
    for i, p in enumerate(paths):
        try:
            v, f = read_fixture_mesh(p)
        except ValueError as e:
            raise InputError(str(e), source=source, key=f"{key}[{i}]") from e
        verts.append(v)
        faces.append(f + offset)
        owner.append(np.full(len(f), i))
        names.append(Path(p).name)
        offset += len(v)
    return Obstacles(tuple(names), np.concatenate(verts),
                     np.concatenate(faces).astype(np.int32), np.concatenate(owner),
                     (True,) * len(names))


def merge_obstacles(*parts) -> Obstacles | None:
    """One :class:`Obstacles` of several (None entries skipped; None if all are)."""
    parts = [p for p in parts if p is not None and len(p.faces)]
    if not parts:
        return None
    offsets = np.cumsum([0] + [len(p.vertices) for p in parts[:-1]])
    owners = np.cumsum([0] + [len(p.names) for p in parts[:-1]])
    return Obstacles(sum((p.names for p in parts), ()),
                     np.concatenate([p.vertices for p in parts]),
                     np.concatenate([p.faces + o for p, o in zip(parts, offsets, strict=True)]
                                    ).astype(np.int32),
                     np.concatenate([p.owner + o for p, o in zip(parts, owners, strict=True)]),
                     sum((tuple(p.closed) or (False,) * len(p.names) for p in parts), ()))


def patch_obstacles(surfaces, sides, gouge_limit: float, machined_points, band_reach: float,
                    tool_reach: float, coarse_tolerance: float) -> Obstacles | None:
    """The other patches of a part as obstacles (module docstring), where the tool can
    reach them from the machined patch.

    Each patch is tessellated coarsely (chordal ``coarse_tolerance``); its faces beyond
    ``tool_reach`` of every point of the machined patch are dropped. Where it comes
    within ``band_reach`` (where the bottom disc can be: a cutter cutting up to a shared
    edge), the parameter rectangle of those faces is tessellated finely
    (``PATCH_MESH_FRACTION * gouge_limit``) and moved into the material by the gouge
    limit less its chordal error, and those coarse faces give way to the fine faces that
    cover them; the other coarse faces are moved out of the material by their chordal
    error, so that they enclose the patch: the tool has no business there at all, and a
    contact is one.

    Parameters
    ----------
    surfaces : sequence of Surface
    sides : sequence of float
        Each patch's tool side (``+-1``, a multiple of ``Su x Sv``).
    gouge_limit : float
    machined_points : (p, 3) array_like
        Points of the machined patch no farther apart than ``coarse_tolerance``-ish (its
        coarse tessellation's vertices).
    band_reach, tool_reach : float
        How far the bottom disc, and the whole tool, reach from the machined patch.
    coarse_tolerance : float
    """
    from camkit.geometry.nearest import point_tree

    tree = point_tree(np.asarray(machined_points, float).reshape(-1, 3))
    fine_tol = PATCH_MESH_FRACTION * gouge_limit
    verts, faces, owner, names = [], [], [], []
    offset = 0

    def add(vertices, tri, name):
        nonlocal offset
        if name not in names:
            names.append(name)
        verts.append(vertices)
        faces.append(np.asarray(tri, np.int64) + offset)
        owner.append(np.full(len(tri), names.index(name)))
        offset += len(vertices)

    for s_, side in zip(surfaces, sides, strict=True):
        coarse = s_.tessellate(coarse_tolerance)
        keep = faces_near(coarse.vertices, coarse.faces, tree, tool_reach)
        if not keep.any():
            continue
        name = f"patch {s_.name}"
        near = faces_near(coarse.vertices, coarse.faces, tree, band_reach + 2 * coarse_tolerance)
        far = keep
        if near.any():
            uv = coarse.uv[np.unique(coarse.faces[near])]
            region = tuple((float(lo), float(hi)) for lo, hi in
                           zip(uv.min(axis=0), uv.max(axis=0), strict=True))
            if region[0][0] < region[0][1] and region[1][0] < region[1][1]:
                fine = s_.tessellate(fine_tol, region=region)
                n = np.nan_to_num(side * s_.normal(fine.uv[:, 0], fine.uv[:, 1]))  # 0 at a pole
                fv = fine.vertices - (gouge_limit - fine.chordal_error) * n
                # the fine faces cover every near coarse face (each point of one is within
                # band_reach + 2 coarse_tolerance + 2 size of the machined points) ...
                cf = coarse.vertices[coarse.faces[near]]
                size = float(np.linalg.norm(cf - cf.mean(axis=1, keepdims=True), axis=2).max())
                add(fv, fine.faces[faces_near(fv, fine.faces, tree,
                                               band_reach + 2 * coarse_tolerance + 3 * size)],
                    name)
                far = keep & ~near  # ... so only those coarse faces give way to them
        if far.any():
            n = np.nan_to_num(side * s_.normal(coarse.uv[:, 0], coarse.uv[:, 1]))
            add(coarse.vertices + coarse.chordal_error * n, coarse.faces[far], name)
    if not names:
        return None
    return Obstacles(tuple(names), np.concatenate(verts),
                     np.concatenate(faces).astype(np.int32), np.concatenate(owner))
