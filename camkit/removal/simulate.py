"""Swept-volume material removal with manifold3d.

The cutter (a flat-end cylinder of radius ``r``) is swept along each pass as the convex
hulls of consecutive poses, the hulls are unioned and subtracted from the stock. What
keeps it fast (``bench/removal.py`` has the figures):

- **only the reaching part of the cutter**: the cutter is modelled as a slab of height
  ``reach`` above the tip (the part that can touch the design surface's band), not the
  full length (``reach=None`` picks it from the poses and the stock; it never exceeds
  ``length``);
- **coarser hulls where the motion is smooth**: consecutive poses are merged while every
  dropped pose stays within ``coarsen_tol`` of the machine interpolation (tip lerp, axis
  slerp) between the kept ones (rim displacement ``|dtip| + max(r, reach) |daxis|``);
- **culling**: hulls that miss the stock's bounding box are skipped;
- **spatial tiles**: the hulls are binned into tiles of the stock's plan view
  (``tiles`` x ``tiles``); each tile unions its own hulls and subtracts them from its part
  of the stock (smaller unions: 10,000 poses 33 s in one tile, 23 s in 2 x 2), optionally
  in ``processes`` worker processes (manifold3d objects cannot be pickled, so workers
  get and return arrays; manifold3d already uses both cores, so the default is 1); the
  machined tiles are then glued with one union.

Resolution (how far the simulated removal can differ from the exact swept volume of the
poses' machine interpolation):

- circle facets: the polygon is **circumscribed** about the circle (vertex radius
  ``r / cos(pi/n)``), so it contains the true disc and over-cuts by at most
  ``r (1/cos(pi/n) - 1)`` radially (1.2 um per mm of radius at n = 64; 0.00036 for
  ``r = 0.3``); the hull of two posed discs contains both discs;
- coarsening: the dropped poses lie within ``coarsen_tol`` of the hull's interpolation,
  so removal may be short by at most ``coarsen_tol``;
- the pairwise hull over-cuts by the sagitta of the axis rotation between poses,
  ``max(r, reach) * dphi^2 / 8`` (reported as ``hull_sagitta``);
- manifold3d computes in double precision; meshes are exported as float64 (STL files
  are float32: ~1e-7 relative, i.e. 5e-7 at 5 mm from the origin).

:attr:`SimulationResult.resolution` is the sum ``facet + coarsen_tol + hull_sagitta``.
"""
from __future__ import annotations

import math
import multiprocessing as mp
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from camkit.interrupt import worker_pool_options
from camkit.motion.linear import axis_frames, interpolate_tip_axis
from camkit.progress import Progress
from camkit.removal.mesh import check_manifold, manifold_arrays, to_manifold, to_trimesh

if TYPE_CHECKING:  # loaded only when a stock is cut (see camkit.removal)
    import manifold3d

__all__ = ["SimulationResult", "machine", "cutter_slab_points", "coarsen_poses",
           "DEFAULT_SEGMENTS"]

#: Facets per circle of the cutter polygon.
DEFAULT_SEGMENTS = 64
#: Rings of a ball-end cutter's lower hemisphere in its slab (:func:`cutter_slab_points`):
#: with 64 segments the slab is at most 5.2e-4 r beyond the ball (its pole).
BALL_LATITUDES = 24
#: Default ``coarsen_tol`` of :func:`machine`, as a fraction of the cutter radius: 0.3 um
#: per mm of radius, a quarter of the facet error at ``DEFAULT_SEGMENTS``, so merging
#: poses costs little resolution.
COARSEN_TOL_FRACTION = 3e-4
#: Longest run of poses one hull may stand for: bounds the cost of a span's error
#: evaluation (linear in its length) and of the bisection.
MAX_COARSEN_SPAN = 4096
#: A span whose tips move less than this (model units) is a rotation in place: its
#: poses are parametrised by index instead of by arc length.
ZERO_ARC_LENGTH = 1e-15
#: Default comparison band of :func:`machine`, as a divisor of the cutter radius
#: (``radius / 10``): the automatic reach covers this much around the design surface.
DEFAULT_BAND_DIVISOR = 10.0
#: Samples per parameter direction of the design surface for the automatic reach. Their
#: spacing is added to the band as a margin, so a coarser grid only makes the slab
#: taller; 81 x 81 keeps the pose-by-sample distance test cheap.
REACH_GRID = 81
#: (pose, surface sample) pairs per block of that test: the ``(k, p, 3)`` float64
#: temporaries stay near 100 MB.
REACH_CHUNK_PAIRS = 4e6
#: Rays from the bottom rim (besides the centre) that find the stock above a pose.
STOCK_REACH_RAYS = 8
#: The slab is at least this many bands (plus ``MIN_REACH``, so that it stays positive
#: for a zero band) high, at most ``length``: a pose whose footprint meets neither a
#: surface sample nor the stock still cuts through the band.
MIN_REACH_BANDS = 10
MIN_REACH = 1e-6
#: Default ``tiles``: one tile below this many hulls, else 2 x 2. Tiling makes the
#: unions smaller (module doc) but adds a glue union, which small jobs do not win back.
TILING_MIN_HULLS = 300
#: Margin of the tiles around the stock's bounding box and overlap of neighbouring tiles,
#: as a fraction of the box's largest side: tiles that only touched would be glued as
#: two shells sharing a face, not merged.
TILE_OVERLAP_FRACTION = 1e-3
#: Interior tile cuts are shifted by this fraction of a tile off the even positions:
#: a symmetric part would put a cut exactly on grid points of the comparison, where the
#: rays graze the seam. An arbitrary, "unround" value.
TILE_CUT_SHIFT = 0.0123456789


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """The machined stock and how it was obtained.

    Attributes
    ----------
    machined : manifold3d.Manifold
        Stock minus the swept cutter.
    vertices, faces : ndarray
        The machined stock as arrays (float64 vertices).
    n_poses : int
        Poses given (all passes).
    n_hulls : int
        Hulls built after coarsening and culling.
    n_culled : int
        Hulls skipped because they miss the stock.
    reach : float
        Largest height of the cutter slab above the tip.
    segments : int
        Facets per circle.
    facet_error, coarsen_tol, hull_sagitta, resolution : float
        The resolution budget (see the module doc).
    tiles, processes : int
    timings_s : dict
        ``coarsen``, ``hulls``, ``union_subtract``, ``glue``, ``total``.
    removed_volume : float
    """

    machined: manifold3d.Manifold
    vertices: np.ndarray
    faces: np.ndarray
    n_poses: int
    n_hulls: int
    n_culled: int
    reach: float
    segments: int
    facet_error: float
    coarsen_tol: float
    hull_sagitta: float
    resolution: float
    tiles: int
    processes: int
    timings_s: dict = field(default_factory=dict)
    removed_volume: float = 0.0

    @property
    def mesh(self):
        """The machined stock as a ``trimesh.Trimesh``."""
        import trimesh

        return trimesh.Trimesh(vertices=self.vertices, faces=self.faces, process=False)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def cutter_slab_points(tips, axes, radius, reach, segments=DEFAULT_SEGMENTS, shape="flat_end"):
    """Vertices ``(n, k, 3)`` of the circumscribed cutter slab at each pose.

    ``flat_end`` (``k = 2 segments``): the bottom polygon at the tip and the top polygon
    ``reach`` (scalar or ``(n,)``) up the axis. ``ball`` (the tip is the ball's lowest
    point, its centre ``radius`` up the axis, as OpenCAMLib's CL points): the bottom
    pole and ``BALL_LATITUDES`` rings of the lower hemisphere on a sphere of radius
    ``r / (cos(pi / segments) cos(pi / (4 BALL_LATITUDES)))``, whose hull contains the
    ball, then the top polygon. Only the vertices: their hull is the slab.
    """
    tips = np.asarray(tips, float)
    axes = _unit(np.asarray(axes, float))
    e1, e2 = axis_frames(axes)
    theta = 2.0 * np.pi * (np.arange(segments) + 0.5) / segments
    rr = radius / math.cos(math.pi / segments)
    unit = (np.cos(theta)[None, :, None] * e1[:, None, :]
            + np.sin(theta)[None, :, None] * e2[:, None, :])
    reach = np.broadcast_to(np.asarray(reach, float), (len(tips),))
    if shape == "flat_end":
        bottom = tips[:, None, :] + rr * unit
        top = bottom + reach[:, None, None] * axes[:, None, :]
        return np.concatenate([bottom, top], axis=1)
    if shape != "ball":
        raise ValueError(f"unknown cutter shape {shape!r}; one of 'flat_end', 'ball'")
    step = 0.5 * math.pi / BALL_LATITUDES
    big = rr / math.cos(0.5 * step)
    centre = tips + radius * axes
    parts = [(centre - big * axes)[:, None, :]]
    for k in range(1, BALL_LATITUDES + 1):
        polar = k * step  # from the bottom pole
        parts.append(centre[:, None, :] - big * math.cos(polar) * axes[:, None, :]
                     + big * math.sin(polar) * unit)
    parts.append(tips[:, None, :] + np.maximum(reach, radius)[:, None, None] * axes[:, None, :]
                 + rr * unit)
    return np.concatenate(parts, axis=1)


def _slerp(a, b, s):
    return interpolate_tip_axis(np.zeros_like(a), a, np.zeros_like(b), b, s)[1]


def _span_error(tips, axes, i, j, lever):
    """Largest rim displacement of poses ``i < k < j`` from the machine interpolation."""
    if j - i < 2:
        return 0.0
    k = np.arange(i + 1, j)
    ti, tj = tips[i], tips[j]
    # parameter by arc length of the tips (what a machine does at constant feed)
    seg = np.linalg.norm(np.diff(tips[i:j + 1], axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    total = cum[-1]
    s = (cum[1:-1] / total) if total > ZERO_ARC_LENGTH else (k - i) / (j - i)
    tl = (1 - s)[:, None] * ti + s[:, None] * tj
    al = _slerp(np.broadcast_to(axes[i], (len(k), 3)), np.broadcast_to(axes[j], (len(k), 3)), s)
    err = np.linalg.norm(tips[k] - tl, axis=1) + lever * np.linalg.norm(axes[k] - al, axis=1)
    return float(err.max())


def coarsen_poses(tips, axes, tol, lever, max_span=MAX_COARSEN_SPAN):
    """Indices of the poses to keep: greedy, as long a span (at most ``max_span``
    poses) as stays within ``tol`` of the machine interpolation, the rotation weighted
    by ``lever`` (doubling then bisection on the span length)."""
    n = len(tips)
    if n <= 2 or tol <= 0:
        return np.arange(n)
    keep = [0]
    i = 0
    while i < n - 1:
        step = 1
        while i + 2 * step < n and 2 * step <= max_span and \
                _span_error(tips, axes, i, i + 2 * step, lever) <= tol:
            step *= 2
        lo, hi = i + step, min(i + 2 * step, n - 1, i + max_span)
        # lo is admissible; bisect for the largest admissible j in (lo, hi]
        while hi > lo:
            mid = (lo + hi + 1) // 2
            if _span_error(tips, axes, i, mid, lever) <= tol:
                lo = mid
            else:
                hi = mid - 1
        keep.append(lo)
        i = lo
    return np.asarray(keep)


def _as_passes(tips, axes):
    if isinstance(tips, np.ndarray) and tips.ndim == 2:
        return [(np.asarray(tips, float), _unit(np.asarray(axes, float)))]
    return [(np.asarray(t, float), _unit(np.asarray(a, float)))
            for t, a in zip(tips, axes, strict=True)]


def _surface_reach(tips, axes, radius, length, points, band):
    """Per pose: the height above the tip of the highest design-surface sample (plus
    ``band``) that lies within ``radius + band`` of the axis and within the cutter's
    length (0 if none)."""
    n = len(tips)
    out = np.zeros(n)
    chunk = max(1, int(REACH_CHUNK_PAIRS // max(len(points), 1)))
    for i in range(0, n, chunk):
        t, a = tips[i:i + chunk], axes[i:i + chunk]
        d = points[None, :, :] - t[:, None, :]
        h = np.einsum("pkc,pc->pk", d, a)
        rho2 = np.einsum("pkc,pkc->pk", d, d) - h * h
        ok = (rho2 <= (radius + band) ** 2) & (h >= -band) & (h <= length)
        out[i:i + chunk] = np.where(ok, h + band, 0.0).max(axis=1)
    return out


def _stock_reach(tips, axes, radius, length, stock_mesh, rim=STOCK_REACH_RAYS):
    """Per pose: the highest exit of the stock along rays up the axis from the centre
    and ``rim`` points of the bottom circle (``length`` if a ray is still inside)."""
    n = len(tips)
    e1, e2 = axis_frames(axes)
    th = 2 * np.pi * np.arange(rim) / rim
    offs = np.concatenate([np.zeros((n, 1, 3)),
                           radius * (np.cos(th)[None, :, None] * e1[:, None]
                                     + np.sin(th)[None, :, None] * e2[:, None])], axis=1)
    orig = (tips[:, None, :] + offs).reshape(-1, 3)
    dirs = np.repeat(axes, rim + 1, axis=0)
    locs, ray_idx, _ = stock_mesh.ray.intersects_location(orig, dirs, multiple_hits=True)
    best = np.zeros(len(orig))
    if len(ray_idx):
        dist = np.einsum("kc,kc->k", locs - orig[ray_idx], dirs[ray_idx])
        np.maximum.at(best, ray_idx, np.clip(dist, 0.0, length))
    return best.reshape(n, rim + 1).max(axis=1)


def _pose_reach(passes, radius, length, surface, band, stock_mesh):
    """Slab height per pose: enough to cover the design surface's band and the stock
    above the footprint; neighbours' maxima (so a hull covers both ends), capped at
    ``length``."""
    pts, spacing = None, 0.0
    if surface is not None:
        (u0, u1), (v0, v1) = surface.domain
        g = REACH_GRID
        uu, vv = np.meshgrid(np.linspace(u0, u1, g), np.linspace(v0, v1, g), indexing="ij")
        grid = surface.evaluate(uu.ravel(), vv.ravel()).reshape(g, g, 3)
        pts = grid.reshape(-1, 3)
        spacing = float(max(np.linalg.norm(np.diff(grid, axis=0), axis=2).max(),
                            np.linalg.norm(np.diff(grid, axis=1), axis=2).max()))
    out = []
    for t, a in passes:
        r = np.zeros(len(t))
        if pts is not None:
            r = np.maximum(r, _surface_reach(t, a, radius, length, pts, band + spacing))
        if stock_mesh is not None:
            r = np.maximum(r, _stock_reach(t, a, radius, length, stock_mesh))
        r = r + band + spacing
        if len(r) > 1:
            r = np.maximum(r, np.maximum(np.r_[r[1:], r[-1]], np.r_[r[0], r[:-1]]))
        out.append(np.clip(r, min(length, MIN_REACH_BANDS * band + MIN_REACH), length))
    return out


def _tile_job(args):
    """Worker: union the hulls of one tile and subtract them from the tile's stock."""
    import manifold3d as m3d

    stock_v, stock_f, box, hull_pts = args
    stock = to_manifold(stock_v, stock_f, "stock", merge=False)
    if box is not None:
        lo, hi = box
        cube = m3d.Manifold.cube(tuple(hi - lo)).translate(tuple(lo))
        stock = stock ^ cube
    if len(hull_pts):
        hulls = [m3d.Manifold.hull_points(p) for p in hull_pts]
        swept = m3d.Manifold.batch_boolean(hulls, m3d.OpType.Add)
        out = stock - swept
    else:
        out = stock
    out.num_tri()
    check_manifold(out, "machined tile")
    return manifold_arrays(out)


def machine(stock, tips, axes, radius, length, *, surface=None, band=None,
            segments=DEFAULT_SEGMENTS, reach=None, coarsen_tol=None, tiles=None,
            processes=None, progress=False, label="simulate", shape="flat_end"):
    """Cut ``stock`` with a flat-end (or ball-end, ``shape``) cutter moving through the
    poses.

    Parameters
    ----------
    stock : manifold3d.Manifold
    tips, axes : (n, 3) array_like, or lists of them (one per pass; no hull joins two
        passes)
        Tip (centre of the flat bottom) and tool axis of each pose; consecutive poses
        are joined the way a machine moves between GOTOs.
    radius, length : float
        The cutter.
    surface : camkit Surface, optional
        The design surface: with it the automatic ``reach`` covers its ``band``.
    band : float, optional
        Half-width of the comparison band (default ``radius / DEFAULT_BAND_DIVISOR``).
    segments : int, optional
        Facets per circle (circumscribed polygon).
    reach : float or (n,) array, optional
        Height of the cutter slab above the tip. Default: per pose, enough to cover the
        design surface's band (if ``surface`` is given) and the stock over the cutter's
        footprint (rays up the axis), plus a margin; at most ``length``.
    coarsen_tol : float, optional
        Pose-merging tolerance on the bottom rim (default
        ``radius * COARSEN_TOL_FRACTION``; 0 disables).
    tiles : int, optional
        Tiles per side of the plan-view grid (default: 1 below ``TILING_MIN_HULLS``
        hulls, else 2).
    processes : int, optional
        Worker processes for the tiles (default 1: in this process; manifold3d's
        booleans already use both cores, and 2 processes measured no faster).
    progress : bool, optional
        Progress on stderr.
    label : str, optional
        Prefix of the progress lines.
    shape : str, optional
        ``flat_end`` (default) or ``ball`` (the tip is the lowest point of the ball, as
        OpenCAMLib writes its CL points): :func:`cutter_slab_points`.

    Returns
    -------
    SimulationResult
    """
    import manifold3d as m3d

    t0 = time.perf_counter()
    radius, length = float(radius), float(length)
    if not (radius > 0 and length > 0):
        raise ValueError("radius and length must be positive")
    check_manifold(stock, "stock")
    if stock.is_empty():
        raise ValueError("stock is empty")
    passes = [(t, a) for t, a in _as_passes(tips, axes) if len(t)]
    n_poses = sum(len(t) for t, _ in passes)
    bb = np.asarray(stock.bounding_box(), float)
    lo, hi = bb[:3], bb[3:]
    if band is None:
        band = radius / DEFAULT_BAND_DIVISOR
    band = float(band)
    lever = radius
    if coarsen_tol is None:
        coarsen_tol = radius * COARSEN_TOL_FRACTION
    coarsen_tol = float(coarsen_tol)

    # 1. coarsen
    kept = []
    with Progress(len(passes), f"{label}: coarsen {n_poses} poses", enabled=progress) as bar:
        for t, a in passes:
            idx = coarsen_poses(t, a, coarsen_tol, lever) if coarsen_tol > 0 else np.arange(len(t))
            kept.append((t[idx], a[idx]))
            bar.update()
    if reach is None:
        stock_mesh = to_trimesh(stock)
        reaches = _pose_reach(kept, radius, length, surface, band, stock_mesh)
    else:
        reaches = [np.minimum(np.broadcast_to(np.asarray(reach, float), (len(t),)), length)
                   for t, _ in kept] if np.ndim(reach) == 0 else None
        if reaches is None:  # per-pose reach given for the uncoarsened poses
            raise ValueError("a per-pose reach needs coarsen_tol=0")
    t1 = time.perf_counter()

    # 2. hull point sets (one per consecutive pair; a single pose is its own slab)
    pts_list, sagitta = [], 0.0
    for (t, a), rch in zip(kept, reaches, strict=True):
        pts = cutter_slab_points(t, a, radius, rch, segments, shape)
        if len(t) == 1:
            pts_list.append(pts[0])
            continue
        cosang = np.clip(np.sum(a[1:] * a[:-1], axis=1), -1, 1)
        dphi = np.arccos(cosang)
        sagitta = max(sagitta, float(max(radius, rch.max()) * np.max(dphi) ** 2 / 8.0))
        pair = np.concatenate([pts[:-1], pts[1:]], axis=1)
        pts_list.extend(pair)
    width = cutter_slab_points(np.zeros((1, 3)), np.array([[0.0, 0.0, 1.0]]), radius, radius,
                               segments, shape).shape[1]
    pts_all = np.asarray(pts_list) if pts_list else np.zeros((0, width, 3))
    hmin, hmax = pts_all.min(axis=1), pts_all.max(axis=1)
    hit = np.all(hmax >= lo, axis=1) & np.all(hmin <= hi, axis=1)
    n_culled = int(np.count_nonzero(~hit))
    pts_all, hmin, hmax = pts_all[hit], hmin[hit], hmax[hit]
    n_hulls = len(pts_all)
    t2 = time.perf_counter()

    # 3. tiles over the plan view (x, y of the stock box)
    if tiles is None:
        tiles = 1 if n_hulls < TILING_MIN_HULLS else 2
    tiles = max(1, int(tiles))
    sv, sf = manifold_arrays(stock)
    jobs = []
    if tiles == 1:
        jobs.append((sv, sf, None, list(pts_all)))
    else:
        pad = TILE_OVERLAP_FRACTION * float(np.max(hi - lo))
        shift = np.r_[0.0, np.full(tiles - 1, TILE_CUT_SHIFT), 0.0]  # interior cuts only
        xs = np.linspace(lo[0] - pad, hi[0] + pad, tiles + 1) + shift * (hi[0] - lo[0]) / tiles
        ys = np.linspace(lo[1] - pad, hi[1] + pad, tiles + 1) + shift * (hi[1] - lo[1]) / tiles
        for ix in range(tiles):
            for iy in range(tiles):
                # neighbouring tiles overlap by `pad`: pieces that only touched would be
                # glued as two shells sharing a face, not merged
                tlo = np.array([xs[ix] - pad, ys[iy] - pad, lo[2] - pad])
                thi = np.array([xs[ix + 1] + pad, ys[iy + 1] + pad, hi[2] + pad])
                sel = np.all(hmax >= tlo, axis=1) & np.all(hmin <= thi, axis=1)
                jobs.append((sv, sf, (tlo, thi), list(pts_all[sel])))
    if processes is None:
        processes = 1  # manifold3d's booleans already use every core (see module doc)
    processes = max(1, int(processes))
    results = []
    with Progress(len(jobs), f"{label}: union and subtract {n_hulls} hulls in "
                             f"{len(jobs)} tile(s)", enabled=progress) as bar:
        if processes == 1 or len(jobs) == 1:
            for job in jobs:
                results.append(_tile_job(job))
                bar.update()
        else:
            ctx = mp.get_context("spawn" if os.name == "nt" else "fork")
            with ProcessPoolExecutor(max_workers=processes, mp_context=ctx,
                                     **worker_pool_options()) as pool:
                for r in pool.map(_tile_job, jobs):
                    results.append(r)
                    bar.update()
    t3 = time.perf_counter()

    # 4. glue the tiles
    if len(results) == 1:
        machined = to_manifold(*results[0], what="machined stock", merge=False)
    else:
        parts = [to_manifold(v, f, "machined tile", merge=False) for v, f in results if len(f)]
        machined = m3d.Manifold.batch_boolean(parts, m3d.OpType.Add) if parts else m3d.Manifold()
    machined.num_tri()
    check_manifold(machined, "machined stock")
    v, f = manifold_arrays(machined)
    t4 = time.perf_counter()
    facet = radius * (1.0 / math.cos(math.pi / segments) - 1.0)
    if shape == "ball":  # the slab's sphere is larger still (cutter_slab_points)
        facet = radius * (1.0 / (math.cos(math.pi / segments)
                                 * math.cos(0.25 * math.pi / BALL_LATITUDES)) - 1.0)
    reach_max = float(max((float(r.max()) for r in reaches if len(r)), default=0.0))
    return SimulationResult(
        machined=machined, vertices=v, faces=f, n_poses=n_poses, n_hulls=n_hulls,
        n_culled=n_culled, reach=reach_max, segments=int(segments), facet_error=facet,
        coarsen_tol=coarsen_tol, hull_sagitta=sagitta,
        resolution=facet + coarsen_tol + sagitta, tiles=tiles, processes=processes,
        timings_s={"coarsen": t1 - t0, "hulls": t2 - t1, "union_subtract": t3 - t2,
                   "glue": t4 - t3, "total": t4 - t0},
        removed_volume=float(stock.volume() - machined.volume()))
