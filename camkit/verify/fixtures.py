"""Fixtures: closed meshes (clamps, vices, the machine table) the tool must never touch.

A fixture is checked against the whole tool, cutter and holder (:class:`~camkit.cutter.FlatEndCutter`),
with python-fcl (BVH of all fixture triangles, ``fcl.collide`` with contacts): at every
pose a verification samples, and between samples on the convex hulls of the cutter's and
the holder's end circles at consecutive poses (circumscribed ``FIXTURE_CIRCLE_POINTS``-gons,
so the hulls contain every straight point path between the two poses). Unlike the part,
a fixture has no tolerance: any contact fails. The depth reported is FCL's deepest
contact (python-fcl's mesh-vs-primitive penetration depths are right; its signed
distance is -1 for any mesh).

What is covered. At the samples each part of the tool (cutter, holder) is the hull of
its circumscribed end polygons, a prism or frustum ``r (1 / cos(pi / n) - 1)`` (8 % of
the radius) larger than the part: the tool keeps that much clear of a fixture, and the
swept hulls between samples are made of the same polygons, so a pose judged clear is
not judged touching by the hulls beside it. Between samples, a swept hull that meets a
fixture while the samples at both its ends are clear is bisected ``REFINE_DEPTH`` times
(:mod:`camkit.verify.motion_check`); one still flagged then counts as a contact, at the
hull's contact depth, so a fixture is never passed through between samples unseen.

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

__all__ = ["Fixtures", "load_fixtures", "read_fixture_mesh", "FIXTURE_CIRCLE_POINTS"]

#: Vertices of the circumscribed polygons of the tool's circles in the fixture tests
#: (two circles a part at two poses: at most 32 vertices, FCL's support scan).
FIXTURE_CIRCLE_POINTS = 8
#: Contacts kept per query (the deepest one is reported).
MAX_CONTACTS = 64
_ONE_FACE = np.array([3, 0, 1, 2], dtype=np.int32)
_IDENTITY = fcl.Transform()


def _polygon(radius, z, n=FIXTURE_CIRCLE_POINTS):
    th = 2 * np.pi * (np.arange(n) + 0.5) / n
    rr = radius / np.cos(np.pi / n)
    return np.stack([rr * np.cos(th), rr * np.sin(th), np.full(n, z)], axis=1)


def tool_polygons(cutter: FlatEndCutter, n=FIXTURE_CIRCLE_POINTS):
    """The convex parts of the tool as circumscribed end polygons in the cutter frame:
    a list of ``(2 n, 3)`` arrays (the cutter; the holder), each hull containing its part."""
    parts = [np.concatenate([_polygon(cutter.radius, 0.0, n),
                             _polygon(cutter.radius, cutter.length, n)])]
    h = cutter.holder
    if h is not None:
        parts.append(np.concatenate([_polygon(h.radius, cutter.length, n),
                                     _polygon(h.top_radius, cutter.top, n)]))
    return parts


@dataclass(frozen=True, eq=False)
class Fixtures:
    """The fixture meshes of a run, in part coordinates.

    Attributes
    ----------
    names : tuple of str
        File names, one per mesh.
    vertices : (n, 3) ndarray
    faces : (m, 3) int ndarray
        All meshes' triangles together.
    owner : (m,) int ndarray
        The mesh (index into ``names``) of each face.
    """

    names: tuple[str, ...]
    vertices: np.ndarray
    faces: np.ndarray
    owner: np.ndarray
    _bvh: fcl.CollisionObject | None = field(init=False, repr=False, default=None)

    def _target(self) -> fcl.CollisionObject:
        if self._bvh is None:
            m = fcl.BVHModel()
            m.beginModel(len(self.vertices), len(self.faces))
            m.addSubModel(self.vertices, self.faces)
            m.endModel()
            object.__setattr__(self, "_bvh", fcl.CollisionObject(m, _IDENTITY))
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

    def depth(self, matrices, cutter: FlatEndCutter):
        """How deep the tool reaches into a fixture at poses ``(n, 4, 4)``: ``(depth (n,),
        point (n, 3))`` (0 and NaN where clear)."""
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        depth = np.zeros(len(m))
        point = np.full((len(m), 3), np.nan)
        polys = tool_polygons(cutter)
        for k in range(len(m)):  # one FCL query per pose and part: fcl has no batched API
            for poly in polys:
                world = poly @ m[k, :3, :3].T + m[k, :3, 3]
                d, p = self._deepest(fcl.Convex(world, 1, _ONE_FACE))
                if p is not None and d > depth[k]:
                    depth[k], point[k] = d, p
        return depth, point

    def swept_hits(self, start, end, cutter: FlatEndCutter):
        """Per pose pair: does the hull of a tool part at both poses meet a fixture? ``(k,)``."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        out = np.zeros(len(start), dtype=bool)
        for poly in tool_polygons(cutter):
            a = poly @ start[:, :3, :3].transpose(0, 2, 1) + start[:, None, :3, 3]
            b = poly @ end[:, :3, :3].transpose(0, 2, 1) + end[:, None, :3, 3]
            for k in np.flatnonzero(~out):
                geom = fcl.Convex(np.concatenate([a[k], b[k]]), 1, _ONE_FACE)
                out[k] = fcl.collide(fcl.CollisionObject(geom, _IDENTITY), self._target(),
                                     fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        return out

    def swept_depth(self, start, end, cutter: FlatEndCutter):
        """The deepest contact of the tool parts' swept hulls with the fixtures, per pose
        pair: ``(depth (k,), point (k, 3))``; what a segment still flagged after the
        refinement counts as."""
        start, end = np.asarray(start, float), np.asarray(end, float)
        depth = np.zeros(len(start))
        point = np.full((len(start), 3), np.nan)
        for poly in tool_polygons(cutter):
            a = poly @ start[:, :3, :3].transpose(0, 2, 1) + start[:, None, :3, 3]
            b = poly @ end[:, :3, :3].transpose(0, 2, 1) + end[:, None, :3, 3]
            for k in range(len(start)):
                d, p = self._deepest(fcl.Convex(np.concatenate([a[k], b[k]]), 1, _ONE_FACE))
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


def load_fixtures(paths, source: str = "", key: str = "fixtures") -> Fixtures | None:
    """Read fixture meshes (:func:`read_fixture_mesh`) into one :class:`Fixtures`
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
    return Fixtures(tuple(names), np.concatenate(verts),
                    np.concatenate(faces).astype(np.int32), np.concatenate(owner))
