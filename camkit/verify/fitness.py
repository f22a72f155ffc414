"""Fitness: the surface error the cutter leaves along the pass (paper section 4.3.1).

The surface left behind by a gouge-free motion is the swept surface of the bottom circle
(type II, Eq. 9). At a design point ``c = C(w)`` of the pass with tool-side normal ``n``
the error left is the height ``h`` at which the normal line ``c + h n`` meets that swept
surface::

    S(s, x) = c + h n        (3 equations, unknowns s, x, h)

solved by Newton's method on the exact rational patches (:class:`~camkit.motion.swept.SweptCircle`,
``s`` over the whole real line covers the circle: ``[0, 1]`` the half C1, outside it C2).
``h > 0`` is material left, ``h < 0`` the rim below the surface.

:func:`sampled_deviation` measures the same quantity for a path given only as poses (a
machine's poly-line), by intersecting the normal line with each pose's bottom disc.
"""
from __future__ import annotations

import numpy as np

from camkit.motion.swept import SweptCircle

__all__ = ["swept_deviation", "sampled_deviation", "NEWTON_ITERATIONS"]

#: Newton iterations of the swept-surface intersection (quadratic convergence).
NEWTON_ITERATIONS = 12
#: A point's Newton iteration stops on a step below this (relative to the circle
#: parameter's range 1, the motion's domain and ``max(1, radius)``): the next would move it
#: by the square of that.
STEP_TOL = 1e-12
#: Residual (model units) under which the intersection counts as converged.
RESIDUAL_TOL = 1e-9


def swept_deviation(motion, radius, points, normals, x_seed):
    """Height of the swept bottom circle above design points, along their normals.

    Parameters
    ----------
    motion : RationalMotion
    radius : float
    points, normals : (k, 3) ndarray
        Design points and unit tool-side normals.
    x_seed : (k,) ndarray
        Motion parameters at which the CC point passes near each design point.

    Returns
    -------
    h : (k,) ndarray
        Material left (``nan`` where the normal line misses the swept surface).
    x : (k,) ndarray
        Motion parameter of the intersection.
    """
    sw = SweptCircle.from_motion(motion, radius, "lower")
    p = np.asarray(points, dtype=float)
    n = np.asarray(normals, dtype=float)
    x = np.clip(np.asarray(x_seed, dtype=float), *motion.domain)
    s = np.zeros(len(p))
    tip, _ = motion.tip_axis(x)
    h = np.sum((tip - p) * n, axis=1)
    lo, hi = motion.domain
    # a point whose step is below STEP_TOL (of s, of the domain, of the radius) stops
    scale = np.array([1.0, hi - lo, max(1.0, radius)]) * STEP_TOL
    act = np.arange(len(p))
    # a step from a poor seed may send s (the circle's parameter, unbounded) far out, where
    # its powers overflow: such a point ends unconverged (nan), which is its answer
    with np.errstate(over="ignore", invalid="ignore"):
        return _intersect(motion, sw, radius, p, n, x, s, h, act, scale)


def _intersect(motion, sw, radius, p, n, x, s, h, act, scale):
    """The Newton iteration of :func:`swept_deviation` (arrays updated in place)."""
    lo, hi = motion.domain
    for _ in range(NEWTON_ITERATIONS):
        if act.size == 0:
            break
        seg, t = motion.locate(x[act])
        dx = np.diff(motion.knots)[seg]
        pt, ps, pt_t = sw.evaluate(seg, s[act], t, derivatives=True)
        na = n[act]
        f = pt - p[act] - h[act, None] * na
        jac = np.stack([ps, pt_t / dx[:, None], -na], axis=2)       # (k, 3, 3)
        ok = np.abs(np.linalg.det(jac)) > 1e-300
        step = np.zeros_like(f)
        step[ok] = np.linalg.solve(jac[ok], f[ok][..., None])[..., 0]
        s[act] -= step[:, 0]
        x[act] = np.clip(x[act] - step[:, 1], lo, hi)
        h[act] -= step[:, 2]
        act = act[np.any(np.abs(step) > scale, axis=1)]
    seg, t = motion.locate(x)
    res = np.linalg.norm(sw.evaluate(seg, s, t) - p - h[:, None] * n, axis=1)
    return np.where(res < RESIDUAL_TOL * max(1.0, radius), h, np.nan), x


def sampled_deviation(tip_axis_at, s, radius, points, normals):
    """Material left at design points by a path given only as poses (a poly-line).

    The normal line ``c + h n`` of each design point is intersected with the bottom disc
    of the pose at every sample ``s_k`` (plane ``(X - tip) . axis = 0`` within
    ``radius`` of the tip); around the best sample, and around the lowest samples where
    the rim arrives over the point (``REFINE_CANDIDATES`` brackets in all), the bracket
    is resampled and narrowed ``REFINE_ROUNDS`` times, since between samples the tilted
    disc can pass lower than at any of them (by ``tan(lead)`` times the spacing just after
    the rim arrives), in a window other than the best sample's.

    Parameters
    ----------
    tip_axis_at : callable
        ``(k,) -> ((k, 3), (k, 3))``: tips and unit axes at path parameters (the disc
        needs no more of the pose).
    s : (m,) ndarray
        Increasing sample parameters.
    radius : float
    points, normals : (k, 3) ndarray

    Returns
    -------
    (k,) ndarray
        ``inf`` where no pose's disc is above the point.
    """
    s = np.asarray(s, dtype=float)
    tips, axes = tip_axis_at(s)
    best = np.full(len(points), np.inf)
    cand = np.zeros((len(points), REFINE_CANDIDATES), dtype=int)
    chunk = max(1, PAIRS_BLOCK // max(1, len(s)))
    for j in range(0, len(points), chunk):  # chunks keep the (chunk, m, 3) temporaries small
        h = _disc_heights(points[j:j + chunk, None], normals[j:j + chunk, None],
                          tips[None], axes[None], radius)
        rows = np.arange(h.shape[0])
        arg = np.argmin(h, axis=1)
        best[j:j + chunk] = h[rows, arg]
        # the rim's arrivals (a sample under the disc after one that is not): the lowest
        # height is usually just before one of them, and a point the disc covers twice
        # (two windows) may have its lowest in the window whose samples are not
        fin = np.isfinite(h)
        entry = np.where(fin & ~np.concatenate([np.zeros((len(h), 1), bool), fin[:, :-1]], axis=1),
                         h, np.inf)
        k = REFINE_CANDIDATES - 1
        first = np.argpartition(entry, k - 1, axis=1)[:, :k] if h.shape[1] > k else \
            np.broadcast_to(arg[:, None], (len(h), k))
        first = np.where(np.isfinite(entry[rows[:, None], first]), first, arg[:, None])
        cand[j:j + chunk] = np.concatenate([arg[:, None], first], axis=1)
    point_of = np.repeat(np.arange(len(points)), REFINE_CANDIDATES)
    cand = cand.ravel()
    # the lowest disc height is usually where the rim leaves the point (a jump to inf),
    # so refine by resampling the bracket rather than by a unimodal search; in blocks of
    # brackets, so that the (brackets, REFINE_POINTS, 3) temporaries stay small
    frac = np.linspace(0.0, 1.0, REFINE_POINTS)
    for j0 in range(0, len(cand), REFINE_BLOCK):
        c, rows = cand[j0:j0 + REFINE_BLOCK], point_of[j0:j0 + REFINE_BLOCK]
        lo = s[np.clip(c - 2, 0, len(s) - 1)]
        hi = s[np.clip(c + 2, 0, len(s) - 1)]
        pts, nrm = points[rows], normals[rows]
        for _ in range(REFINE_ROUNDS):
            x = lo[:, None] + frac[None, :] * (hi - lo)[:, None]             # (b, m)
            tx, ax = tip_axis_at(x.ravel())
            h = _disc_heights(pts[:, None], nrm[:, None], tx.reshape(x.shape + (3,)),
                              ax.reshape(x.shape + (3,)), radius)
            j = np.argmin(h, axis=1)
            np.minimum.at(best, rows, h[np.arange(len(j)), j])
            step = (hi - lo) / (REFINE_POINTS - 1)
            centre = x[np.arange(len(j)), j]
            lo, hi = centre - step, centre + step
    return best


#: Relative slack of the on-disc test, so that the CC point itself (on the rim) counts.
RIM_SLACK = 1e-9
#: (design point, sample) pairs per block of :func:`sampled_deviation` (its temporaries
#: are a few ``(pairs, 3)`` arrays: about 1.5 MB each).
PAIRS_BLOCK = 2**16
#: Points and rounds of the bracket resampling (the bracket shrinks REFINE_POINTS / 2
#: times a round).
REFINE_POINTS = 65
REFINE_ROUNDS = 4
#: Brackets refined per design point: around the best sample and the lowest of the rim's
#: arrivals.
REFINE_CANDIDATES = 3
#: Brackets refined at a time (``REFINE_POINTS`` samples each: about PAIRS_BLOCK pairs).
REFINE_BLOCK = PAIRS_BLOCK // REFINE_POINTS


def _disc_heights(points, normals, tips, axes, radius):
    """Height along ``normals`` of the bottom discs above ``points`` (``inf`` off the disc)."""
    den = np.sum(normals * axes, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = np.sum((tips - points) * axes, axis=-1) / den
    hit = points + h[..., None] * normals
    inside = np.sum((hit - tips) ** 2, axis=-1) <= (radius * (1.0 + RIM_SLACK)) ** 2
    return np.where(inside & np.isfinite(h), h, np.inf)
