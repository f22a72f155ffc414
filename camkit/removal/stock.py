"""Stock solids for the material-removal simulation (manifold3d ``Manifold``).

- :func:`box_stock`: the axis-aligned bounds of a dense sample of the surface plus a
  margin;
- :func:`offset_stock`: the part offset by ``thickness`` on the tool side, closed down to
  a floor (what a roughing pass leaves: a uniform finishing allowance);
- :func:`stl_stock`: a closed triangle mesh from an STL file, validated.

manifold3d reports failures through ``Manifold.status()`` and turns an unmerged STL
"soup" into an **empty** Manifold without raising; every constructor here checks the
status and emptiness and raises :class:`camkit.errors.InputError` (naming the file) or
``ValueError``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from camkit.errors import InputError
from camkit.removal.mesh import check_manifold, to_manifold

__all__ = ["box_stock", "offset_stock", "stl_stock", "surface_samples", "STOCK_GRID"]

#: Samples per parameter direction for the bounds and the offset sheet.
STOCK_GRID = 101


def surface_samples(surface, n=STOCK_GRID):
    """``(points (n, n, 3), normals (n, n, 3))`` on a uniform parameter grid."""
    (u0, u1), (v0, v1) = surface.domain
    u = np.linspace(u0, u1, n)
    v = np.linspace(v0, v1, n)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    pts = surface.evaluate(uu.ravel(), vv.ravel()).reshape(n, n, 3)
    nrm = surface.normal(uu.ravel(), vv.ravel()).reshape(n, n, 3)
    return pts, nrm


def box_stock(surface, margin):
    """Axis-aligned box: the bounds of a dense surface sample grown by ``margin``.

    Parameters
    ----------
    surface : camkit.geometry.surface.Surface
    margin : float
        Non-negative; added on every side.

    Returns
    -------
    manifold3d.Manifold
    """
    import manifold3d as m3d

    margin = float(margin)
    if not (margin >= 0 and np.isfinite(margin)):
        raise InputError(f"stock margin must be a non-negative number, got {margin}",
                         key="stock.margin")
    pts, _ = surface_samples(surface)
    flat = pts.reshape(-1, 3)
    lo = flat.min(axis=0) - margin
    hi = flat.max(axis=0) + margin
    size = np.maximum(hi - lo, 1e-6)
    man = m3d.Manifold.cube(tuple(float(x) for x in size)).translate(tuple(float(x) for x in lo))
    check_manifold(man, "box stock")
    return man


def _boundary_edges(faces):
    """Directed edges of ``faces`` whose reverse is not an edge (the boundary)."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = e[:, 0].astype(np.int64) * (faces.max() + 1) + e[:, 1]
    rkey = e[:, 1].astype(np.int64) * (faces.max() + 1) + e[:, 0]
    return e[~np.isin(key, rkey)]


def _extend_grid(g, dist):
    """Pad a ``(n, m, 3)`` grid by one row/column on each side, extrapolated linearly by
    ``dist`` (so the stock overhangs the surface's edges)."""
    def pad0(a):
        d0 = a[0] - a[1]
        d1 = a[-1] - a[-2]
        d0 = d0 / np.maximum(np.linalg.norm(d0, axis=-1, keepdims=True), 1e-15)
        d1 = d1 / np.maximum(np.linalg.norm(d1, axis=-1, keepdims=True), 1e-15)
        return np.concatenate([(a[0] + dist * d0)[None], a, (a[-1] + dist * d1)[None]])
    g = pad0(g)
    return np.swapaxes(pad0(np.swapaxes(g, 0, 1)), 0, 1)


def offset_stock(surface, side, thickness, floor_margin=None, n=STOCK_GRID,
                 edge_margin=None):
    """The part offset by ``thickness`` along the tool-side normal, closed to a floor.

    The offset sheet ``S + side * thickness * N`` is sampled on an ``n`` x ``n``
    parameter grid; the "up" direction is the mean tool-side normal; the solid is the
    prism between the sheet and the plane ``floor_margin`` below the lowest point of the
    surface (along up), with vertical side walls.

    Supported: surfaces that are height fields seen from the tool side (every sheet
    triangle faces up when projected along the mean normal) and offsets smaller than the
    smallest concave radius of curvature (else the offset sheet folds). Both are checked;
    anything else raises ``InputError`` (use a box or an STL stock).

    Parameters
    ----------
    surface : Surface
    side : float
        +1 or -1: the tool side as a multiple of ``Su x Sv``
        (:func:`camkit.toolpath.frames.tool_side_sign`).
    thickness : float
        The allowance (> 0).
    floor_margin : float, optional
        Depth of the floor below the surface's lowest point (default ``10 * thickness``,
        at least 0.1 of the surface's size).
    n : int, optional
        Samples per parameter direction of the sheet.
    edge_margin : float, optional
        The sheet is extended past the surface's edges by this much (default
        ``10 * thickness``, at most 0.05 of the surface's size) so that the edges are
        covered.

    Returns
    -------
    manifold3d.Manifold
    """
    thickness = float(thickness)
    if not (thickness > 0 and np.isfinite(thickness)):
        raise InputError(f"stock thickness must be positive, got {thickness}",
                         key="stock.thickness")
    side = 1.0 if side >= 0 else -1.0
    pts, nrm = surface_samples(surface, n)
    tool_n = side * nrm
    up = tool_n.reshape(-1, 3).mean(axis=0)
    up /= np.linalg.norm(up)
    size = float(np.linalg.norm(pts.reshape(-1, 3).max(0) - pts.reshape(-1, 3).min(0)))
    if edge_margin is None:
        edge_margin = min(10.0 * thickness, 0.05 * size)
    top = _extend_grid(pts + thickness * tool_n, float(edge_margin))
    n = top.shape[0]
    top = top.reshape(-1, 3)
    if floor_margin is None:
        floor_margin = max(10.0 * thickness, 0.1 * size)
    floor = float(min((pts.reshape(-1, 3) @ up).min(), (top @ up).min())) - float(floor_margin)
    bottom = top - ((top @ up) - floor)[:, None] * up[None, :]

    idx = np.arange(n * n).reshape(n, n)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    tri = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                          np.stack([a, c, d], -1).reshape(-1, 3)])
    if side < 0:
        tri = tri[:, ::-1]
    # height-field check: projected along up, every sheet triangle turns the same way
    e1 = np.cross(up, [1.0, 0, 0] if abs(up[0]) < 0.9 else [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    q = np.stack([top @ e1, top @ e2], axis=1)
    p0, p1, p2 = q[tri[:, 0]], q[tri[:, 1]], q[tri[:, 2]]
    area = (p1[:, 0] - p0[:, 0]) * (p2[:, 1] - p0[:, 1]) - (p1[:, 1] - p0[:, 1]) * (p2[:, 0] - p0[:, 0])
    if not np.all(area > 0):
        bad = int(np.count_nonzero(area <= 0))
        raise InputError(f"offset stock: the offset surface is not a height field seen "
                         f"from the tool side ({bad} of {len(tri)} triangles fold over); "
                         f"use --stock box or an STL file", key="stock")
    nt = n * n
    walls = []
    for i, j in _boundary_edges(tri):
        walls.append([j, i, i + nt])
        walls.append([j, i + nt, j + nt])
    faces = np.concatenate([tri, tri[:, ::-1] + nt, np.asarray(walls)])
    verts = np.concatenate([top, bottom])
    try:
        man = to_manifold(verts, faces, "offset stock", merge=False)
    except ValueError as e:
        raise InputError(str(e), key="stock") from None
    if man.is_empty() or man.volume() <= 0:
        raise InputError("offset stock came out empty", key="stock")
    return man


def stl_stock(path):
    """A stock from an STL file: merged if it is a triangle soup, refused unless it is a
    closed (watertight), consistently wound mesh.

    Raises
    ------
    InputError
        With the file name: unreadable, empty, open (boundary edges), inconsistent
        winding, or refused by manifold3d (``status()``).
    """
    import trimesh

    src = str(path)
    p = Path(path)
    if not p.is_file():
        raise InputError("stock STL file not found", source=src)
    try:
        raw = trimesh.load(str(p), file_type="stl", force="mesh", process=False)
    except Exception as e:  # noqa: BLE001 - any parser failure is bad input
        raise InputError(f"cannot read the STL stock: {type(e).__name__}: {e}",
                         source=src) from None
    faces = np.asarray(getattr(raw, "faces", np.zeros((0, 3))))
    if len(faces) == 0:
        raise InputError("the STL stock has no triangles", source=src)
    mesh = trimesh.Trimesh(vertices=np.asarray(raw.vertices, float), faces=faces,
                           process=False)
    mesh.merge_vertices(digits_vertex=8)  # an STL is always a soup: weld by position
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.remove_unreferenced_vertices()
    if not mesh.is_watertight:
        open_edges = len(_boundary_edges(np.asarray(mesh.faces))) if len(mesh.faces) else 0
        raise InputError(f"the STL stock is not watertight after merging vertices "
                         f"({open_edges} open or non-manifold edges); a stock must be a "
                         f"closed solid", source=src)
    if not mesh.is_winding_consistent:
        raise InputError("the STL stock's triangles are not consistently oriented",
                         source=src)
    if mesh.volume < 0:
        mesh.invert()
    try:
        man = to_manifold(mesh.vertices, mesh.faces, "STL stock", merge=True)
    except ValueError as e:
        raise InputError(f"manifold3d refuses the STL stock: {e}", source=src) from None
    if man.is_empty():
        raise InputError("the STL stock becomes an empty solid in manifold3d",
                         source=src)
    return man
