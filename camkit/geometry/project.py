"""Closest-point projection of points onto a :class:`~camkit.geometry.surface.Surface`.

Minimises ``f(u, v) = |S(u, v) - P|^2 / 2`` over the parameter domain for many points at
once:

1. **Seed** (unless given): the nearest sample of a grid with
   :data:`PROJ_SEEDS_PER_SPAN` samples per knot span, found with a kd-tree.
2. **Newton** with the exact Hessian
   ``H = [[Su.Su + r.Suu, Su.Sv + r.Suv], [Su.Sv + r.Suv, Sv.Sv + r.Svv]]``
   (``r = S - P``) on the gradient ``g = (r.Su, r.Sv)``, falling back to damped
   Gauss-Newton where ``H`` is not positive definite.
3. **Active-set clamp** to the domain: a parameter at its bound whose gradient points
   outward is frozen and Newton runs in the other one, which yields the closest point on
   a boundary edge or corner.
4. **Line search**: a step that increases ``f`` beyond its rounding level is halved (at
   most :data:`PROJ_LINE_SEARCH_HALVINGS` times); a point stops when its step is below
   :data:`PROJ_STEP_TOL` of the domain or no step decreases ``f``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from camkit.geometry.vectors import dot

if TYPE_CHECKING:
    from camkit.geometry.surface import Surface

__all__ = ["Projection", "project", "seed_parameters"]

#: Seed grid samples per knot span and direction (at least :data:`PROJ_MIN_SEEDS`
#: per direction overall).
PROJ_SEEDS_PER_SPAN = 8
#: Fewest seed grid samples per direction (a single Bezier patch gets a 33 x 33 grid).
PROJ_MIN_SEEDS = 33
#: At most this many Newton iterations (from a grid seed a handful suffice; the cap
#: bounds the work for pathological points).
PROJ_MAX_ITER = 50
#: Newton stops when the parameter step is below this fraction of the domain width.
PROJ_STEP_TOL = 1e-15
#: The backtracking line search halves a step at most this many times (down to 1/256).
PROJ_LINE_SEARCH_HALVINGS = 8
#: A Newton step below this fraction of the domain width is taken without a line
#: search and ends the iteration for that point (Newton converges quadratically, so the
#: next step would be far below the rounding level of f; the line search would only
#: compare rounding noise).
PROJ_CONVERGED_STEP = 1e-12
#: Rounding level of f = |S - P|^2 / 2 in units of ``eps |S - P| (|coords| + |P|)``;
#: a Newton step whose predicted decrease of f is below it is judged by the gradient.
PROJ_F_NOISE = 1e3 * np.finfo(float).eps
#: A step is limited to this fraction of the domain width in each parameter, so that a
#: poor seed cannot jump across the patch in one step.
PROJ_MAX_STEP = 0.25
#: The Hessian counts as not positive definite when ``huu <= 0`` or
#: ``det <= PROJ_PD_REL_TOL (huu hvv + huv^2)`` (so near-singular that the Newton step
#: would be meaningless).
PROJ_PD_REL_TOL = 1e-12
#: Levenberg damping of the Gauss-Newton fallback, ``lambda = PROJ_GN_DAMPING (Su.Su +
#: Sv.Sv)``: just enough to keep the 2x2 system regular where ``Su`` and ``Sv`` are
#: (nearly) parallel.
PROJ_GN_DAMPING = 1e-9
#: Positive floor for determinants, pivots and the damping (keeps the divisions finite
#: at degenerate points; far below any real value and still a normal double).
PROJ_TINY = 1e-300
#: ``f`` may grow by this relative amount (a few ulp) and the step still counts as no
#: worse.
PROJ_F_REL_TOL = 1e-15
#: A full step whose predicted decrease of f is within rounding noise is accepted if the
#: free gradient norm shrinks at least by this factor.
PROJ_GRADIENT_DECREASE = 0.5


@dataclass(frozen=True, eq=False)
class Projection:
    """Closest points.

    Attributes
    ----------
    uv : ndarray (n, 2)
        Parameters of the closest points, inside the domain.
    point : ndarray (n, 3)
        The closest points ``S(uv)`` (length units).
    distance : ndarray (n,)
        ``|S(uv) - P| >= 0`` (length units).
    """

    uv: np.ndarray
    point: np.ndarray
    distance: np.ndarray


def project(surface: Surface, points, uv_seed=None) -> Projection:
    """Closest points on the surface (within the parameter domain); see the module notes.

    Parameters
    ----------
    surface : Surface
    points : array_like (n, 3)
        Length units; a single point ``(3,)`` is treated as ``(1, 3)``.
    uv_seed : array_like (n, 2), optional
        Starting parameters; default: :func:`seed_parameters`.

    Returns
    -------
    Projection
    """
    P = np.atleast_2d(np.asarray(points, dtype=np.float64))
    (u0, u1), (v0, v1) = surface.domain
    if uv_seed is None:
        uv = seed_parameters(surface, P)
    else:
        uv = np.array(uv_seed, dtype=np.float64).reshape(P.shape[0], 2)
    lo = np.array([u0, v0])
    hi = np.array([u1, v1])
    uv = np.clip(uv, lo, hi)
    _newton(surface, P, uv, lo, hi)
    pt = surface._scattered(uv[:, 0], uv[:, 1], 0).point
    dist = np.linalg.norm(pt - P, axis=-1)
    return Projection(uv=uv, point=pt, distance=dist)


def seed_parameters(surface: Surface, P: np.ndarray) -> np.ndarray:
    """Parameters ``(n, 2)`` of the nearest sample of a seed grid to each point ``P (n, 3)``.

    The grid has ``max(PROJ_SEEDS_PER_SPAN * spans, PROJ_MIN_SEEDS)`` uniform samples per
    direction plus every knot; the search is a ``scipy.spatial.cKDTree`` query.
    """
    from scipy.spatial import cKDTree  # costly (about 0.5 s): only where a seed is needed

    (u0, u1), (v0, v1) = surface.domain
    bu, bv = surface._spans("u"), surface._spans("v")
    mu = max(PROJ_SEEDS_PER_SPAN * (len(bu) - 1), PROJ_MIN_SEEDS)
    mv = max(PROJ_SEEDS_PER_SPAN * (len(bv) - 1), PROJ_MIN_SEEDS)
    su = np.unique(np.concatenate([np.linspace(u0, u1, mu), bu]))
    sv = np.unique(np.concatenate([np.linspace(v0, v1, mv), bv]))
    G = surface.evaluate_grid(su, sv, order=0).point.reshape(-1, 3)
    _, k = cKDTree(G).query(P)
    return np.stack([su[k // len(sv)], sv[k % len(sv)]], axis=1)


def _derivatives(surface: Surface, x: np.ndarray) -> dict[str, np.ndarray]:
    """Order-2 derivatives at parameters ``x (m, 2)`` as a dict of ``(m, 3)`` arrays."""
    return surface._scattered(x[:, 0], x[:, 1], 2).as_dict()


def _objective(surface: Surface, x: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``f = |S(x) - Q|^2 / 2`` (length^2), ``(m,)``, from order-0 evaluations."""
    s = surface._scattered(x[:, 0], x[:, 1], 0).point - Q
    return 0.5 * dot(s, s)


def _newton(surface: Surface, P: np.ndarray, uv: np.ndarray, lo: np.ndarray,
            hi: np.ndarray) -> None:
    """Refine the parameters ``uv (n, 2)`` of the closest points to ``P (n, 3)`` in place.

    Active points are tracked by their indices ``idx``, parameters ``x`` and order-2
    derivatives ``d``. The order-2 evaluation at the full Newton step is also the
    line-search test; it is reused as the next iteration's derivatives for every point
    that accepts the full step, so an iteration costs one order-2 evaluation plus order-0
    evaluations for the (few) points that backtrack.
    """
    width = hi - lo
    lim = PROJ_MAX_STEP * width
    idx = np.arange(P.shape[0])
    x = uv.copy()
    d = _derivatives(surface, x)
    for _ in range(PROJ_MAX_ITER):
        if idx.size == 0:
            break
        Q = P[idx]
        r = d["point"] - Q
        step, grad, frozen, notpd = _newton_step(d, r, x, lo, hi, lim)
        new = np.clip(x + step, lo, hi)
        # converged: the (Newton) step is at the rounding level -> take it and stop
        # (the line search would only compare rounding noise of f)
        tiny = (np.abs(new - x) / width).max(axis=1) <= PROJ_CONVERGED_STEP
        if tiny.any():
            uv[idx[tiny]] = new[tiny]
            go = ~tiny
            # NOTE: grad, frozen and notpd keep their unfiltered rows, so below they are
            # indexed with positions among the remaining points (kept as it was: a pure
            # refactor must not change results).
            idx, x, new, step, r, Q = idx[go], x[go], new[go], step[go], r[go], Q[go]
            if idx.size == 0:
                break
        f0 = 0.5 * dot(r, r)
        dn = _derivatives(surface, new)
        rn = dn["point"] - Q
        f1 = 0.5 * dot(rn, rn)
        _accept_within_noise(surface, f0, f1, grad, step, frozen, notpd, Q, rn, dn)
        back = _backtrack(surface, x, step, new, f0, f1, Q, lo, hi)
        worse = f1 > f0
        new[worse] = x[worse]
        moved = (np.abs(new - x) / width).max(axis=1)
        uv[idx] = new
        keep = ~((moved <= PROJ_STEP_TOL) | worse)
        idx, x = idx[keep], new[keep]
        d = {k: v[keep] for k, v in dn.items()}
        if back is not None:
            # accepted after backtracking: derivatives at the accepted point
            redo = np.zeros(worse.size, bool)
            redo[back] = True
            redo = np.nonzero(redo[keep])[0]
            if redo.size:
                dr = _derivatives(surface, x[redo])
                for k, val in dr.items():
                    d[k][redo] = val


def _newton_step(d: dict[str, np.ndarray], r: np.ndarray, x: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray, lim: np.ndarray):
    """Newton step on ``f = |r|^2 / 2`` with the active-set clamp and the step limit.

    Parameters
    ----------
    d : dict of ndarray (m, 3)
        Order-2 derivatives at ``x``.
    r : ndarray (m, 3)
        ``S(x) - P``.
    x : ndarray (m, 2)
        Current parameters.
    lo, hi : ndarray (2,)
        Domain bounds.
    lim : ndarray (2,)
        Largest step per parameter.

    Returns
    -------
    step : ndarray (m, 2)
        ``-H^-1 g``; a frozen parameter gets 0 and the other the 1-D Newton step
        ``-g_i / H_ii``; clipped to ``+-lim``.
    grad : tuple of 2 ndarray (m,)
        ``g = (r.Su, r.Sv)``.
    frozen : tuple of 2 ndarray (m,) of bool
        Parameters on a bound with the gradient pushing out.
    notpd : ndarray (m,) of bool
        Where the exact Hessian was replaced by damped Gauss-Newton.
    """
    su, sv = d["su"], d["sv"]
    g0, g1 = dot(r, su), dot(r, sv)
    gn_uu, gn_uv, gn_vv = dot(su, su), dot(su, sv), dot(sv, sv)
    huu = gn_uu + dot(r, d["suu"])
    huv = gn_uv + dot(r, d["suv"])
    hvv = gn_vv + dot(r, d["svv"])
    det = huu * hvv - huv * huv
    notpd = (huu <= 0) | (det <= PROJ_PD_REL_TOL * (huu * hvv + huv * huv))
    if notpd.any():
        # damped Gauss-Newton where the Hessian is not positive definite
        lam = PROJ_GN_DAMPING * (gn_uu + gn_vv) + PROJ_TINY
        huu = np.where(notpd, gn_uu + lam, huu)
        huv = np.where(notpd, gn_uv, huv)
        hvv = np.where(notpd, gn_vv + lam, hvv)
        det = huu * hvv - huv * huv
    det = np.where(det > 0, det, PROJ_TINY)
    step = np.empty_like(x)
    step[:, 0] = -(hvv * g0 - huv * g1) / det
    step[:, 1] = -(huu * g1 - huv * g0) / det
    # active set: frozen coordinates sit on a bound with the gradient pushing out
    xu, xv = x[:, 0], x[:, 1]
    fz_u = ((xu <= lo[0]) & (g0 > 0)) | ((xu >= hi[0]) & (g0 < 0))
    fz_v = ((xv <= lo[1]) & (g1 > 0)) | ((xv >= hi[1]) & (g1 < 0))
    if fz_u.any() or fz_v.any():
        only_v = fz_u & ~fz_v
        only_u = fz_v & ~fz_u
        step[only_v, 0] = 0.0
        step[only_v, 1] = -g1[only_v] / np.maximum(hvv[only_v], PROJ_TINY)
        step[only_u, 0] = -g0[only_u] / np.maximum(huu[only_u], PROJ_TINY)
        step[only_u, 1] = 0.0
        step[fz_u & fz_v] = 0.0
    np.clip(step, -lim, lim, out=step)
    return step, (g0, g1), (fz_u, fz_v), notpd


def _accept_within_noise(surface: Surface, f0: np.ndarray, f1: np.ndarray, grad, step,
                         frozen, notpd, Q: np.ndarray, rn: np.ndarray,
                         dn: dict[str, np.ndarray]) -> None:
    """Accept full steps that look worse only by rounding noise (sets ``f1 = f0`` there).

    Near the minimum the decrease of f predicted by the quadratic model, ``-g.step/2``
    (Newton or reduced Newton), is below the rounding level of f
    (``PROJ_F_NOISE |r| (|coords| + |P|)``): f cannot tell better from worse there. Such a
    full Newton step is accepted if the free gradient norm at least shrinks by
    :data:`PROJ_GRADIENT_DECREASE` (measured with the order-2 evaluation ``dn`` at the new
    point that is there anyway); otherwise it is left to :func:`_backtrack`.

    ``f1`` is modified in place; ``grad``, ``frozen`` and ``notpd`` are as returned by
    :func:`_newton_step`.
    """
    worse = f1 > f0
    if not worse.any():
        return
    g0, g1 = grad
    fz_u, fz_v = frozen
    w = np.nonzero(worse)[0]
    pred = -0.5 * (g0[w] * step[w, 0] + g1[w] * step[w, 1])
    rw = np.sqrt(2.0 * f0[w])
    noise = PROJ_F_NOISE * rw * (surface._coord_scale + np.abs(Q[w]).max(axis=1))
    mu, mv = ~fz_u[w], ~fz_v[w]
    go_old = np.hypot(g0[w] * mu, g1[w] * mv)
    rnw = rn[w]
    go_new = np.hypot(dot(rnw, dn["su"][w]) * mu, dot(rnw, dn["sv"][w]) * mv)
    ok = ~notpd[w] & (pred <= noise) & (go_new <= PROJ_GRADIENT_DECREASE * go_old)
    f1[w[ok]] = f0[w[ok]]


def _backtrack(surface: Surface, x: np.ndarray, step: np.ndarray, new: np.ndarray,
               f0: np.ndarray, f1: np.ndarray, Q: np.ndarray, lo: np.ndarray,
               hi: np.ndarray) -> np.ndarray | None:
    """Halve the step of every point whose ``f`` got worse (order-0 evaluations only).

    A point counts as worse when ``f1 > f0 (1 + PROJ_F_REL_TOL) + PROJ_TINY``; its step
    ``t step`` is halved until it is not or :data:`PROJ_LINE_SEARCH_HALVINGS` halvings
    are used. ``new`` (the clamped parameters) and ``f1`` are updated in place.

    Returns
    -------
    ndarray of int or None
        Positions of the points that backtracked (None if none did).
    """
    worse = f1 > f0 * (1 + PROJ_F_REL_TOL) + PROJ_TINY
    if not worse.any():
        return None
    back = np.nonzero(worse)[0]
    xb, sb, f0b, Qb = x[back], step[back], f0[back], Q[back]
    newb, f1b = new[back], f1[back]
    t = np.ones(back.size)
    for _h in range(PROJ_LINE_SEARCH_HALVINGS):
        wb = f1b > f0b * (1 + PROJ_F_REL_TOL) + PROJ_TINY
        if not wb.any():
            break
        t[wb] *= 0.5
        cand = np.clip(xb[wb] + t[wb, None] * sb[wb], lo, hi)
        newb[wb] = cand
        f1b[wb] = _objective(surface, cand, Qb[wb])
    new[back] = newb
    f1[back] = f1b
    return back
