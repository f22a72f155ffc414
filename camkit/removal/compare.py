"""Machined stock versus design: signed deviation along the surface normal (AUTO-DIFF).

For each point ``p`` of a dense parameter grid of the design surface with tool-side unit
normal ``n``, a ray from ``p - band n`` along ``n`` is cast into the machined stock
(trimesh; fast with ``embreex``); hit distances are recomputed in float64 on the hit
triangle's plane. If the ray starts inside material, the first hit is where it leaves it,
the machined surface at ``p + d n``: ``d`` is the signed deviation (negative = gouge,
positive = material left). If it starts in air (a gouge deeper than ``band``) or leaves
only beyond ``p + band n`` (material left beyond ``band``), the point is *out of band*
and ``d`` is clipped to ``-band`` / ``+band``.

:func:`analytic_deviation` computes the same quantity without a mesh: the ray against
every posed cylinder (exact quadric-and-planes intersection), for the cross-check.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from camkit.geometry.nearest import point_tree
from camkit.options import OPERATION_DEFAULTS
from camkit.progress import Progress

__all__ = ["DeviationMap", "deviation_map", "analytic_deviation", "grid_regions",
           "DEFAULT_GRID"]

#: Grid points per parameter direction of the deviation map (also the default of
#: ``camkit verify`` and of the run report): a ray every 1/200 of each parameter range,
#: about 40,000 rays in all.
DEFAULT_GRID = 201


@dataclass(frozen=True, eq=False)
class DeviationMap:
    """Signed deviation of the machined stock from the design surface.

    Attributes
    ----------
    shape : (int, int)
        Grid size ``(nu, nv)``; the flat arrays are in ``ij`` order.
    uv, points, normals : ndarray (k, 2), (k, 3), (k, 3)
        Grid parameters, design points and tool-side unit normals.
    deviation : ndarray (k,)
        Signed deviation, clipped to ``[-band, band]`` (negative = gouge); NaN where the
        stock does not cover the point.
    in_band : ndarray (k,) bool
        Within the band and reached by the cutter (with a stock mesh given, points that
        keep the stock's own allowance are counted as ``n_unmachined`` instead).
    band, gouge_tolerance, tolerance : float
    stats : dict
        Over the in-band points: ``min, max, mean, std, p01, p99``, counts
        ``n_points, n_in_band, n_unmachined, n_gouge_beyond_band, n_excess_beyond_band, gouge_points``
        (deviation < -gouge_tolerance, all points), ``excess_points`` (in band, >
        tolerance), ``max_gouge`` (>= 0), ``max_excess`` (in band).
    histogram : (counts, edges)
    gouge_regions, excess_regions : list of dict
        Connected grid regions beyond tolerance, deepest first: ``n_points, depth``
        (gouge: positive depth), ``uv, point`` of the worst point, ``uv_min, uv_max``.
    worst : dict or None
        The deepest gouge: ``depth, uv, point``.
    """

    shape: tuple
    uv: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    deviation: np.ndarray
    in_band: np.ndarray
    band: float
    gouge_tolerance: float
    tolerance: float
    stats: dict = field(default_factory=dict)
    histogram: tuple = ()
    gouge_regions: list = field(default_factory=list)
    excess_regions: list = field(default_factory=list)
    worst: dict | None = None


def _ray_first_exit(mesh, origins, dirs):
    """Per ray: (t of the first hit, +1 if it is an exit / -1 an entry / 0 none)."""
    n = len(origins)
    t_first = np.full(n, np.inf)
    kind = np.zeros(n, dtype=np.int8)
    locs, ray_idx, tri_idx = mesh.ray.intersects_location(origins, dirs, multiple_hits=True)
    if len(ray_idx) == 0:
        return t_first, kind
    fn = np.asarray(mesh.face_normals)[tri_idx]
    v0 = np.asarray(mesh.vertices)[np.asarray(mesh.faces)[tri_idx, 0]]
    d = dirs[ray_idx]
    den = np.einsum("kc,kc->k", fn, d)
    safe = np.where(np.abs(den) > 1e-12, den, 1.0)
    t = np.einsum("kc,kc->k", v0 - origins[ray_idx], fn) / safe  # float64 re-intersection
    t_loc = np.einsum("kc,kc->k", locs - origins[ray_idx], d)
    t = np.where(np.abs(den) > 1e-12, t, t_loc)
    order = np.lexsort((t, ray_idx))
    ray_s, t_s, den_s = ray_idx[order], t[order], den[order]
    first = np.ones(len(ray_s), bool)
    first[1:] = ray_s[1:] != ray_s[:-1]
    rf = ray_s[first]
    t_first[rf] = t_s[first]
    kind[rf] = np.where(den_s[first] > 0, 1, -1)
    return t_first, kind


def grid_regions(mask2d, values2d, uv2d, points2d, sign):
    """Connected regions of ``mask2d`` (8-connectivity), worst first."""
    labels, count = ndimage.label(mask2d, structure=np.ones((3, 3), int))
    out = []
    for lab in range(1, count + 1):
        ii, jj = np.nonzero(labels == lab)
        vals = values2d[ii, jj] * sign
        w = int(np.argmax(vals))
        uvs = uv2d[ii, jj]
        out.append({"n_points": int(len(ii)), "depth": float(vals[w]),
                    "uv": [float(x) for x in uv2d[ii[w], jj[w]]],
                    "point": [float(x) for x in points2d[ii[w], jj[w]]],
                    "uv_min": [float(x) for x in uvs.min(axis=0)],
                    "uv_max": [float(x) for x in uvs.max(axis=0)]})
    out.sort(key=lambda r: -r["depth"])
    return out


#: A point whose machined deviation is within this fraction of the band of the stock's
#: own (the allowance) was not reached by the cutter.
UNTOUCHED_TOL = 1e-3


def deviation_map(machined_mesh, surface, side, n=DEFAULT_GRID, *, band,
                  gouge_tolerance=OPERATION_DEFAULTS["gouge_tolerance"],
                  tolerance=OPERATION_DEFAULTS["tolerance"], bins=60, stock_mesh=None,
                  progress=False):
    """Signed deviation of ``machined_mesh`` from ``surface`` on an ``n`` x ``n`` grid.

    Parameters
    ----------
    machined_mesh : trimesh.Trimesh (or anything with ``vertices``/``faces``)
    surface : Surface
    side : float
        +1/-1, the tool side as a multiple of ``Su x Sv``.
    n : int or (int, int)
        Grid points per parameter direction.
    band : float
        Half-width of the band (:func:`camkit.options.comparison_band` is the default the
        command line and the report use).
    gouge_tolerance, tolerance : float
        Limits for the counts and regions.
    bins : int
        Bins of the histogram over ``[-band, band]``.
    stock_mesh : trimesh.Trimesh, optional
        The unmachined stock: grid points whose ray starts outside it are *not covered*
        (the stock does not reach there) and are left out of everything (``in_band``
        False, deviation NaN).
    progress : bool
        Progress on stderr.

    Returns
    -------
    DeviationMap
    """
    import trimesh

    if not isinstance(machined_mesh, trimesh.Trimesh):
        machined_mesh = trimesh.Trimesh(vertices=np.asarray(machined_mesh.vertices, float),
                                        faces=np.asarray(machined_mesh.faces), process=False)
    nu, nv = (n, n) if np.ndim(n) == 0 else tuple(int(x) for x in n)
    gouge_tolerance, tolerance = float(gouge_tolerance), float(tolerance)
    band = float(band)
    side = 1.0 if side >= 0 else -1.0
    (u0, u1), (v0, v1) = surface.domain
    uu, vv = np.meshgrid(np.linspace(u0, u1, nu), np.linspace(v0, v1, nv), indexing="ij")
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    with Progress(3, "compare: deviation map", enabled=progress) as bar:
        pts = surface.evaluate(uv[:, 0], uv[:, 1])
        nrm = side * surface.normal(uv[:, 0], uv[:, 1])
        bar.update()
        origins = pts - band * nrm
        t, kind = _ray_first_exit(machined_mesh, origins, nrm)
        bar.update()
        dev = t - band
        covered = np.ones(len(dev), bool)
        touched = covered
        if stock_mesh is not None:
            ts, skind = _ray_first_exit(stock_mesh, origins, nrm)
            covered = skind > 0
            # points the cutter never reached keep the stock's allowance: they are
            # unmachined, not excess of the path
            touched = covered & (dev < (ts - band) - UNTOUCHED_TOL * band)
        gouge_out = covered & (kind <= 0)    # starts in air (or nothing): gouge > band
        excess_out = covered & (kind > 0) & (dev > band)
        in_band = covered & ~gouge_out & ~excess_out
        dev = np.where(gouge_out, -band, np.where(excess_out, band, dev))
        dev = np.where(covered, dev, np.nan)
        bar.update()

    gouge_mask = covered & (np.nan_to_num(dev, nan=0.0) < -gouge_tolerance)
    in_band = in_band & (touched | gouge_mask)
    ib = dev[in_band]
    excess_mask = in_band & (dev > tolerance)
    stats = {
        "n_points": int(len(dev)), "n_not_covered": int((~covered).sum()),
        "n_unmachined": int((covered & ~touched & ~gouge_mask).sum()),
        "n_in_band": int(in_band.sum()),
        "n_gouge_beyond_band": int(gouge_out.sum()),
        "n_excess_beyond_band": int(excess_out.sum()),
        "gouge_points": int(gouge_mask.sum()), "excess_points": int(excess_mask.sum()),
        "max_gouge": float(max(0.0, -np.nanmin(dev))) if covered.any() else 0.0,
        "max_excess": float(ib.max()) if len(ib) else None,
        "min": float(ib.min()) if len(ib) else None,
        "max": float(ib.max()) if len(ib) else None,
        "mean": float(ib.mean()) if len(ib) else None,
        "std": float(ib.std()) if len(ib) else None,
        "p01": float(np.percentile(ib, 1)) if len(ib) else None,
        "p99": float(np.percentile(ib, 99)) if len(ib) else None,
        "band": band, "gouge_tolerance": gouge_tolerance, "tolerance": tolerance,
    }
    counts, edges = np.histogram(ib, bins=bins, range=(-band, band))
    shape = (nu, nv)
    d2, uv2, p2 = np.nan_to_num(dev, nan=0.0).reshape(shape), uv.reshape(nu, nv, 2), pts.reshape(nu, nv, 3)
    gouge_regions = grid_regions(gouge_mask.reshape(shape), d2, uv2, p2, -1.0)
    excess_regions = grid_regions(excess_mask.reshape(shape), d2, uv2, p2, 1.0)
    worst = None
    if gouge_mask.any():
        k = int(np.nanargmin(dev))
        worst = {"depth": float(-dev[k]), "uv": [float(x) for x in uv[k]],
                 "point": [float(x) for x in pts[k]], "beyond_band": bool(gouge_out[k])}
    return DeviationMap(shape=shape, uv=uv, points=pts, normals=nrm, deviation=dev,
                        in_band=in_band, band=band, gouge_tolerance=gouge_tolerance,
                        tolerance=tolerance, stats=stats, histogram=(counts, edges),
                        gouge_regions=gouge_regions, excess_regions=excess_regions,
                        worst=worst)


def _ray_cylinder_entry(o, d, tip, axis, radius, length):
    """Lower end of ``{t : o + t d in cylinder}`` per pair (inf if none) and whether it
    lies on the flat bottom (vectorised over pairs)."""
    w = o - tip
    wa = np.einsum("kc,kc->k", w, axis)
    da = np.einsum("kc,kc->k", d, axis)
    wp = w - wa[:, None] * axis
    dp = d - da[:, None] * axis
    A = np.einsum("kc,kc->k", dp, dp)
    B = np.einsum("kc,kc->k", wp, dp)
    C = np.einsum("kc,kc->k", wp, wp) - radius * radius
    disc = B * B - A * C
    par = A < 1e-14
    sq = np.sqrt(np.maximum(disc, 0.0))
    As = np.where(par, 1.0, A)
    t1 = np.where(par, np.where(C <= 0, -np.inf, np.inf), (-B - sq) / As)
    t2 = np.where(par, np.where(C <= 0, np.inf, -np.inf), (-B + sq) / As)
    miss = (~par) & (disc < 0)
    t1 = np.where(miss, np.inf, t1)
    t2 = np.where(miss, -np.inf, t2)
    # slab 0 <= wa + t da <= length
    dz = np.where(np.abs(da) < 1e-14, 1e-14, da)
    s1 = (0.0 - wa) / dz
    s2 = (length - wa) / dz
    lo_s = np.minimum(s1, s2)
    hi_s = np.maximum(s1, s2)
    inside_slab = (wa >= 0) & (wa <= length)
    lo_s = np.where(np.abs(da) < 1e-14, np.where(inside_slab, -np.inf, np.inf), lo_s)
    hi_s = np.where(np.abs(da) < 1e-14, np.where(inside_slab, np.inf, -np.inf), hi_s)
    lo = np.maximum(t1, lo_s)
    hi = np.minimum(t2, hi_s)
    ok = lo <= hi
    entry = np.where(ok, lo, np.inf)
    bottom = ok & (lo_s >= t1) & (np.abs(lo - s1) <= 1e-12 + 1e-9 * np.abs(lo))
    return entry, bottom


def analytic_deviation(points, normals, tips, axes, radius, length, band,
                       search_radius=None, chunk=2_000_000):
    """Signed deviation of the exact swept cutter (discrete poses), no mesh.

    For each point, the ray ``p + t n`` is intersected with every posed solid cylinder
    whose tip is within ``search_radius`` (default ``radius + 3 band``); the deviation is
    the lowest entry ``t`` (negative = the point is inside the cutter: gouge), clipped to
    ``[-band, band]``; ``band`` where no cylinder is met. Sample the poses densely (the
    discrete poses miss the envelope between them by the scallop of the step).

    Returns
    -------
    deviation : (k,) ndarray
    on_bottom : (k,) bool
        The lowest entry is on the flat bottom (not the cylindrical side).
    """
    points = np.asarray(points, float)
    normals = np.asarray(normals, float)
    tips = np.asarray(tips, float)
    axes = np.asarray(axes, float)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    if search_radius is None:
        search_radius = radius + 3.0 * band
    tree = point_tree(tips)
    lists = tree.query_ball_point(points, search_radius)
    counts = np.array([len(x) for x in lists])
    pi = np.repeat(np.arange(len(points)), counts)
    qi = np.fromiter((j for x in lists for j in x), dtype=np.int64, count=int(counts.sum()))
    best = np.full(len(points), np.inf)
    best_bottom = np.zeros(len(points), bool)
    for s in range(0, len(pi), chunk):
        a, b = pi[s:s + chunk], qi[s:s + chunk]
        o = points[a] - band * normals[a]
        e, bot = _ray_cylinder_entry(o, normals[a], tips[b], axes[b], radius, length)
        e = e - band
        order = np.lexsort((e, a))
        a_s, e_s, bot_s = a[order], e[order], bot[order]
        first = np.ones(len(a_s), bool)
        first[1:] = a_s[1:] != a_s[:-1]
        fa = a_s[first]
        better = e_s[first] < best[fa]
        best[fa[better]] = e_s[first][better]
        best_bottom[fa[better]] = bot_s[first][better]
    return np.clip(best, -band, band), best_bottom
