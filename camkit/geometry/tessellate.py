"""Tessellation of a :class:`~camkit.geometry.surface.Surface` into a conforming triangle
mesh with a chordal error bound.

The mesh is a tensor grid of parameters refined per knot span until the bound holds:

1. Per knot span, sample ``|Suu|, |Suv|, |Svv|`` on a
   ``TESS_SAMPLES_PER_SPAN``-squared grid (times :data:`TESS_SAFETY`) and choose cell
   sizes with ``(1/8)(Muu hu^2 + 2 Muv hu hv + Mvv hv^2) <= tol`` (the error of linear
   interpolation on a triangle of the cell; the cross term follows from
   ``2|du dv| <= du^2 hv/hu + dv^2 hu/hv``). Counts per u-span are the maximum over the
   v-spans (and vice versa), so the grid is a conforming tensor grid.
2. Per cell, re-sample the second derivatives on a 3x3 sub-grid and evaluate the bound;
   measure the true deviation ``|mesh(x) - S(x)|`` at every edge midpoint and triangle
   centroid. Spans whose cells exceed ``tol`` are subdivided (in the dominant direction)
   and the round repeats.
3. Each quad ``(i,j),(i+1,j),(i+1,j+1),(i,j+1)`` gives two triangles whose vertex order
   is counter-clockwise in (u, v), so face normals follow ``Su x Sv``. Zero-area
   triangles (collapsed edges) are dropped.

A ``region`` ``((u0, u1), (v0, v1))`` inside the domain tessellates only that rectangle:
its edges and the knots inside it are the span breakpoints, and everything else is the
same (the bound is still measured per cell). The order-2 evaluation of step 2 and the
area test of step 3 run in blocks (:data:`TESS_BLOCK_POINTS`, :data:`TESS_BLOCK_FACES`)
so that the peak memory does not grow with the half-grid; the results are those of one
evaluation of the whole grid.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import trimesh

    from camkit.geometry.surface import Surface

__all__ = ["Tessellation", "tessellate"]

#: Sampled second-derivative maxima are multiplied by this before use in the bound.
TESS_SAFETY = 1.25
#: Samples per knot span and direction for the initial second-derivative estimate.
TESS_SAMPLES_PER_SPAN = 9
#: At most this many refinement rounds.
TESS_MAX_ROUNDS = 12
#: Refinement stops (``chordal_error`` stays honest) once the grid has more than
#: ``TESS_MAX_VERTICES / TESS_ROUND_VERTEX_GROWTH`` vertices. It is a soft cap: the last
#: round may still grow each direction up to :data:`TESS_MAX_GROWTH`-fold.
TESS_MAX_VERTICES = 4_000_000
#: Vertex-count growth assumed for one more round (:data:`TESS_MIN_GROWTH`-fold in both
#: directions) in the :data:`TESS_MAX_VERTICES` test.
TESS_ROUND_VERTEX_GROWTH = 4
#: A triangle whose area is below this fraction of its longest edge squared is dropped.
TESS_DEGENERATE_AREA_REL = 1e-10
#: A failing cell refines along u (v) where the u (v) part of its bound is at least this
#: fraction of the larger part: the dominant direction, or both when they are comparable.
TESS_DOMINANT_FRACTION = 0.5
#: Refined spans grow by ``ceil(sqrt(err / tol) * TESS_GROWTH_MARGIN)`` (the bound scales
#: with ``h^2``): a 5 % margin so that one round usually suffices.
TESS_GROWTH_MARGIN = 1.05
#: Smallest growth factor of a refined span (progress every round).
TESS_MIN_GROWTH = 2
#: Largest growth factor of a refined span per round (a wild estimate cannot explode the
#: mesh in one round).
TESS_MAX_GROWTH = 8
#: Stand-in for a zero second-derivative maximum in divisions (a straight direction):
#: positive, far below any real magnitude, still a normal double.
TESS_DIVISION_FLOOR = 1e-300
#: The cell errors are evaluated in blocks of whole cell rows (along u) of about this
#: many half-grid points: the order-2 fields of a block take ``144 bytes`` a point (six
#: ``(.., 3)`` float64 arrays), about 38 MB here, instead of the whole half-grid's
#: (2.4 million points, 340 MB, for the paper surface at a 3.75e-5 tolerance).
TESS_BLOCK_POINTS = 1 << 18
#: The zero-area test of the triangulation runs on blocks of this many faces.
TESS_BLOCK_FACES = 1 << 16


@dataclass(frozen=True, eq=False)
class Tessellation:
    """A triangle mesh of a surface.

    Attributes
    ----------
    vertices : ndarray (n_vertices, 3)
        Points on the surface (length units), the parameter grid in row-major ``(u, v)``
        order. Not merged: collapsed edges keep one vertex per grid node.
    faces : ndarray (n_faces, 3) of int
        Vertex indices, ordered so that face normals agree with ``Su x Sv``. Zero-area
        triangles (at poles) are excluded.
    uv : ndarray (n_vertices, 2)
        Parameters of each vertex.
    chordal_error : float
        Upper bound (length units) of the distance of the mesh from the surface: the
        larger of the second-derivative bound ``(1/8)(Muu hu^2 + 2 Muv hu hv + Mvv hv^2)``
        per cell (maxima sampled on the cell, times :data:`TESS_SAFETY`) and the measured
        deviation at every edge midpoint and triangle centroid.
    """

    vertices: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    chordal_error: float

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        """The same mesh as a ``trimesh.Trimesh`` (built on first use, not processed)."""
        import trimesh  # costly (about 1 s): only where a mesh object is wanted

        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False,
                               validate=False)


def tessellate(surface: Surface, chordal_tolerance: float, region=None) -> Tessellation:
    """Triangle mesh within ``chordal_tolerance`` of the surface (see the module notes).

    Parameters
    ----------
    surface : Surface
    chordal_tolerance : float
        Largest allowed distance of the mesh from the surface (length units, > 0).
    region : ((u0, u1), (v0, v1)), optional
        Parameter rectangle inside :attr:`Surface.domain` (``u0 < u1``, ``v0 < v1``) to
        tessellate instead of the whole domain (default ``None``: the whole domain). The
        vertices' ``uv`` then lie in it and the grid's outer rows and columns are its
        edges.

    Returns
    -------
    Tessellation
        ``chordal_error <= chordal_tolerance`` unless refinement stopped at
        :data:`TESS_MAX_ROUNDS` or :data:`TESS_MAX_VERTICES`.
    """
    tol = float(chordal_tolerance)
    if not (tol > 0 and np.isfinite(tol)):
        raise ValueError("chordal_tolerance must be a positive finite number")
    bu, bv = _breakpoints(surface, region)
    cu, cv = _initial_counts(surface, tol, bu, bv)
    for _round in range(TESS_MAX_ROUNDS):
        u, v, span_u, span_v = _grid_params(bu, bv, cu, cv)
        (Muu, Muv, Mvv), P, dev = _cell_errors(surface, u, v)
        hu = np.diff(u)[:, None]
        hv = np.diff(v)[None, :]
        tu = Muu * hu * hu + Muv * hu * hv
        tv = Mvv * hv * hv + Muv * hu * hv
        bound = (tu + tv) / 8.0
        cell_err = np.maximum(bound, dev)
        fail = cell_err > tol
        too_big = (len(u) * len(v) * TESS_ROUND_VERTEX_GROWTH > TESS_MAX_VERTICES)
        if not fail.any() or too_big:
            break
        dominant = TESS_DOMINANT_FRACTION * np.maximum(tu, tv)
        ref_u = fail & (tu >= dominant)
        ref_v = fail & (tv >= dominant)
        grow_u = np.zeros(len(cu), bool)
        grow_v = np.zeros(len(cv), bool)
        grow_u[np.unique(span_u[np.nonzero(ref_u)[0]])] = True
        grow_v[np.unique(span_v[np.nonzero(ref_v)[1]])] = True
        factor = np.sqrt(cell_err.max() / tol)
        f = int(np.clip(np.ceil(factor * TESS_GROWTH_MARGIN), TESS_MIN_GROWTH, TESS_MAX_GROWTH))
        cu = np.where(grow_u, cu * f, cu)
        cv = np.where(grow_v, cv * f, cv)
    chordal_error = float(cell_err.max())
    del Muu, Muv, Mvv, dev, tu, tv, bound, cell_err, fail    # before the mesh arrays
    vertices, faces, uv = _triangulate(u, v, P)
    return Tessellation(vertices=vertices, faces=faces, uv=uv, chordal_error=chordal_error)


def _breakpoints(surface: Surface, region) -> tuple[np.ndarray, np.ndarray]:
    """Span breakpoints ``(bu, bv)`` of the tessellated rectangle.

    The distinct knots of the domain (``region`` None), or the edges of ``region`` and
    the distinct knots strictly inside it.
    """
    bu, bv = surface._spans("u"), surface._spans("v")
    if region is None:
        return bu, bv
    try:
        (a0, a1), (b0, b1) = ((float(a), float(b)) for a, b in region)
    except (TypeError, ValueError) as exc:
        raise ValueError("region must be ((u0, u1), (v0, v1))") from exc
    out = []
    for lo, hi, b, name in ((a0, a1, bu, "u"), (b0, b1, bv, "v")):
        if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(f"region: need finite {name}0 < {name}1, got ({lo}, {hi})")
        if lo < b[0] or hi > b[-1]:
            raise ValueError(f"region: ({lo}, {hi}) is not inside the {name} domain "
                             f"({b[0]}, {b[-1]})")
        out.append(np.concatenate([[lo], b[(b > lo) & (b < hi)], [hi]]))
    return out[0], out[1]


def _initial_counts(surface: Surface, tol: float, bu: np.ndarray,
                    bv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cells per span of the breakpoints ``bu``, ``bv`` (:func:`_breakpoints`),
    ``(len(bu) - 1,)`` and ``(len(bv) - 1,)``, from sampled maxima.

    Each of the three terms of ``(1/8)(Muu hu^2 + 2 Muv hu hv + Mvv hv^2) <= tol`` gets a
    third of the budget, ``M h^2 <= 8 tol / 3``.
    """
    k = TESS_SAMPLES_PER_SPAN
    su = np.concatenate([np.linspace(bu[i], bu[i + 1], k) for i in range(len(bu) - 1)])
    sv = np.concatenate([np.linspace(bv[i], bv[i + 1], k) for i in range(len(bv) - 1)])
    d = surface.evaluate_grid(su, sv, order=2)
    nsu, nsv = len(bu) - 1, len(bv) - 1
    Muu, Muv, Mvv = [np.linalg.norm(x, axis=-1).reshape(nsu, k, nsv, k).max(axis=(1, 3))
                     * TESS_SAFETY for x in (d.suu, d.suv, d.svv)]
    budget = 8.0 * tol / 3.0
    du = np.diff(bu)[:, None]
    dv = np.diff(bv)[None, :]
    # cap the steps at the span widths first, so that a straight direction (zero
    # second derivative) gives a finite cross term
    hu = np.minimum(np.sqrt(budget / np.maximum(Muu, TESS_DIVISION_FLOOR)), du)
    hv = np.minimum(np.sqrt(budget / np.maximum(Mvv, TESS_DIVISION_FLOOR)), dv)
    cross = 2.0 * Muv * hu * hv
    s = np.sqrt(np.minimum(1.0, budget / np.maximum(cross, TESS_DIVISION_FLOOR)))
    hu, hv = hu * s, hv * s
    cu = np.ceil(du / np.minimum(hu, du)).astype(int)
    cv = np.ceil(dv / np.minimum(hv, dv)).astype(int)
    return np.maximum(cu.max(axis=1), 1), np.maximum(cv.max(axis=0), 1)


def _grid_params(bu: np.ndarray, bv: np.ndarray, counts_u: np.ndarray,
                 counts_v: np.ndarray):
    """Grid parameters with ``counts`` equal cells per span of the breakpoints ``bu``,
    ``bv``.

    Returns
    -------
    u : ndarray (sum(counts_u) + 1,)
    v : ndarray (sum(counts_v) + 1,)
    span_u, span_v : ndarray of int
        The span of each cell, ``(sum(counts_u),)`` and ``(sum(counts_v),)``.
    """
    u = np.concatenate([np.linspace(bu[i], bu[i + 1], c + 1)[:-1]
                        for i, c in enumerate(counts_u)] + [bu[-1:]])
    v = np.concatenate([np.linspace(bv[i], bv[i + 1], c + 1)[:-1]
                        for i, c in enumerate(counts_v)] + [bv[-1:]])
    span_u = np.repeat(np.arange(len(counts_u)), counts_u)   # cell -> span
    span_v = np.repeat(np.arange(len(counts_v)), counts_v)
    return u, v, span_u, span_v


def _cell_errors(surface: Surface, u: np.ndarray, v: np.ndarray):
    """Second-derivative maxima, grid points and measured deviation of every cell,
    evaluated in blocks of cell rows (:data:`TESS_BLOCK_POINTS` half-grid points each).

    Each block is :func:`_second_maxima_cells` and :func:`_measured_deviation` on its
    rows ``u[i0:i1 + 1]``; every point and cell value depends only on its own
    parameters, so the result is that of the whole grid at once.

    Returns
    -------
    maxima : tuple of 3 ndarray (m - 1, n - 1)
        ``Muu, Muv, Mvv`` of :func:`_second_maxima_cells`.
    points : ndarray (m, n, 3)
        Surface points of the grid.
    deviation : ndarray (m - 1, n - 1)
        :func:`_measured_deviation`.
    """
    m, n = len(u), len(v)
    rows = max(1, TESS_BLOCK_POINTS // ((2 * n - 1) * 2))     # cell rows per block
    maxima = tuple(np.empty((m - 1, n - 1)) for _ in range(3))
    P = np.empty((m, n, 3))
    dev = np.empty((m - 1, n - 1))
    for i0 in range(0, m - 1, rows):
        i1 = min(m - 1, i0 + rows)
        ub = u[i0:i1 + 1]
        mb, Pb, Phb = _second_maxima_cells(surface, ub, v)
        for out, x in zip(maxima, mb, strict=True):
            out[i0:i1] = x
        P[i0:i1 + 1] = Pb
        dev[i0:i1] = _measured_deviation(surface, ub, v, Pb, Phb)
    return maxima, P, dev


def _second_maxima_cells(surface: Surface, u: np.ndarray, v: np.ndarray):
    """Per-cell maxima of ``|Suu|, |Suv|, |Svv|`` over a 3x3 sample of each cell.

    Parameters
    ----------
    u : ndarray (m,)
    v : ndarray (n,)
        Grid parameters.

    Returns
    -------
    maxima : tuple of 3 ndarray (m - 1, n - 1)
        ``Muu, Muv, Mvv`` (length / parameter^2), times :data:`TESS_SAFETY`.
    points : ndarray (m, n, 3)
        Surface points of the grid.
    half_points : ndarray (2m - 1, 2n - 1, 3)
        Surface points of the grid with every cell halved in both directions.
    """
    uh = np.empty(2 * len(u) - 1)
    uh[0::2], uh[1::2] = u, 0.5 * (u[:-1] + u[1:])
    vh = np.empty(2 * len(v) - 1)
    vh[0::2], vh[1::2] = v, 0.5 * (v[:-1] + v[1:])
    d = surface.evaluate_grid(uh, vh, order=2)
    out = []
    for x in (d.suu, d.suv, d.svv):
        mag = np.linalg.norm(x, axis=-1)
        cm = np.zeros((len(u) - 1, len(v) - 1))
        for a in range(3):
            for b in range(3):
                sl = mag[a:a + 2 * (len(u) - 1):2, b:b + 2 * (len(v) - 1):2]
                cm = np.maximum(cm, sl)
        out.append(cm * TESS_SAFETY)
    return tuple(out), d.point[0::2, 0::2], d.point


def _measured_deviation(surface: Surface, u: np.ndarray, v: np.ndarray, P: np.ndarray,
                        Ph: np.ndarray) -> np.ndarray:
    """Per-cell max of ``|mesh - S|`` (length units, ``(m - 1, n - 1)``) at the edge
    midpoints, the diagonal midpoint and the two triangle centroids.

    ``P`` (m, n, 3) are the grid points, ``Ph`` (2m - 1, 2n - 1, 3) the half-grid points.
    """
    mid_u_edge = np.linalg.norm(0.5 * (P[:-1] + P[1:]) - Ph[1::2, 0::2], axis=-1)
    mid_v_edge = np.linalg.norm(0.5 * (P[:, :-1] + P[:, 1:]) - Ph[0::2, 1::2], axis=-1)
    diag = np.linalg.norm(0.5 * (P[:-1, :-1] + P[1:, 1:]) - Ph[1::2, 1::2], axis=-1)
    dev = np.maximum.reduce([mid_u_edge[:, :-1], mid_u_edge[:, 1:],
                             mid_v_edge[:-1, :], mid_v_edge[1:, :], diag])
    hu, hv = np.diff(u), np.diff(v)
    # triangle (00, 10, 11): centroid (2/3, 1/3); triangle (00, 11, 01): (1/3, 2/3)
    c1 = surface.evaluate_grid(u[:-1] + hu * (2 / 3), v[:-1] + hv / 3, order=0).point
    c2 = surface.evaluate_grid(u[:-1] + hu / 3, v[:-1] + hv * (2 / 3), order=0).point
    m1 = (P[:-1, :-1] + P[1:, :-1] + P[1:, 1:]) / 3.0
    m2 = (P[:-1, :-1] + P[1:, 1:] + P[:-1, 1:]) / 3.0
    dev = np.maximum(dev, np.linalg.norm(m1 - c1, axis=-1))
    return np.maximum(dev, np.linalg.norm(m2 - c2, axis=-1))


def _triangulate(u: np.ndarray, v: np.ndarray, P: np.ndarray):
    """Two triangles per grid cell, counter-clockwise in ``(u, v)``; zero-area ones dropped.

    A triangle is dropped when twice its area is at most
    ``2 TESS_DEGENERATE_AREA_REL * (longest edge)^2``.

    Returns
    -------
    vertices : ndarray (m n, 3)
    faces : ndarray (n_faces, 3) of int
    uv : ndarray (m n, 2)
    """
    m, n = len(u), len(v)
    verts = P.reshape(-1, 3)
    uv = np.empty((m, n, 2))
    uv[..., 0] = u[:, None]
    uv[..., 1] = v[None, :]
    idx = np.arange(m * n).reshape(m, n)
    # faces (a, b, c) of every cell, then (a, c, d), written in place (no temporaries of
    # the size of the face list)
    faces = np.empty((2, m - 1, n - 1, 3), dtype=idx.dtype)
    faces[:, :, :, 0] = idx[:-1, :-1]
    faces[0, :, :, 1] = idx[1:, :-1]
    faces[0, :, :, 2] = faces[1, :, :, 1] = idx[1:, 1:]
    faces[1, :, :, 2] = idx[:-1, 1:]
    faces = faces.reshape(-1, 3)
    del idx
    keep = np.empty(len(faces), bool)
    for f0 in range(0, len(faces), TESS_BLOCK_FACES):
        fb = slice(f0, f0 + TESS_BLOCK_FACES)
        keep[fb] = _nondegenerate(verts[faces[fb]])
    return verts, (faces if keep.all() else faces[keep]), uv.reshape(-1, 2)


def _nondegenerate(tri: np.ndarray) -> np.ndarray:
    """Triangles ``(k, 3, 3)`` whose twice area exceeds
    ``2 TESS_DEGENERATE_AREA_REL * (longest edge)^2``, ``(k,)`` of bool."""
    e = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
    area2 = np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=-1)
    lmax2 = (np.linalg.norm(e, axis=-1) ** 2).max(axis=1)
    return area2 > 2.0 * TESS_DEGENERATE_AREA_REL * np.maximum(lmax2, np.finfo(float).tiny)
