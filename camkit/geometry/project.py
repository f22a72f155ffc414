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

Every point iterates independently of the others in its batch: the active points are
tracked by index sets, and every per-point array of an iteration (derivatives, gradient,
frozen-parameter and Hessian-fallback flags) is selected with the same index set, so a
point's iteration does not depend on which other points are projected with it (beyond
last-bit differences that BLAS kernels may give for batches of different sizes).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from camkit.geometry.differential import is_degenerate
from camkit.geometry.differential import normal as limit_normal
from camkit.geometry.vectors import dot, unit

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


#: Rows of the stacked derivative arrays ``(6, m, 3)`` of
#: :meth:`~camkit.geometry.surface.Surface._scattered_array` (order 2).
_PT, _SU, _SV, _SUU, _SUV, _SVV = range(6)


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
    normal : ndarray (n, 3) or None
        Unit (limit) normals at ``uv``, the values of
        :meth:`~camkit.geometry.surface.Surface.normal` there; only when asked for with
        ``normals=True`` (else None).
    """

    uv: np.ndarray
    point: np.ndarray
    distance: np.ndarray
    normal: np.ndarray | None = None


def project(surface: Surface, points, uv_seed=None, normals: bool = False,
            converged_step: float = PROJ_CONVERGED_STEP) -> Projection:
    """Closest points on the surface (within the parameter domain); see the module notes.

    Parameters
    ----------
    surface : Surface
    points : array_like (n, 3)
        Length units; a single point ``(3,)`` is treated as ``(1, 3)``.
    uv_seed : array_like (n, 2), optional
        Starting parameters; default: :func:`seed_parameters`.
    normals : bool
        Also return the unit (limit) normals at the closest points
        (:attr:`Projection.normal`). ``Su x Sv`` of the last Newton evaluation is reused
        where it was made at the final parameters; degenerate points get the limit
        normal of :func:`camkit.geometry.differential.normal`.
    converged_step : float
        A Newton step below this fraction of the domain width is taken without a line
        search and ends the iteration for that point (default
        :data:`PROJ_CONVERGED_STEP`). Newton converges quadratically, so after a step
        ``s`` the parameters are off by ``O(s^2)``; a caller that needs only distances
        along the normal (second order in the foot point's error) may stop earlier.

    Returns
    -------
    Projection

    Notes
    -----
    The closest point ``S(uv)`` (and, with ``normals``, ``Su``, ``Sv``) is taken from the
    last Newton evaluation where that was made at the final parameters; only the other
    points (most stop on a step below :data:`PROJ_CONVERGED_STEP`, which is taken without
    an evaluation) are evaluated again, with order 0 (order 1 with ``normals``).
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
    nfields = 3 if normals else 1
    final, have = _newton(surface, P, uv, lo, hi, nfields, converged_step)
    miss = np.flatnonzero(~have)
    if miss.size == uv.shape[0]:
        final = surface._scattered_array(uv[:, 0], uv[:, 1], nfields // 2)
    elif miss.size:
        final[:, miss] = surface._scattered_array(uv[miss, 0], uv[miss, 1], nfields // 2)
    pt = final[_PT]
    dist = np.linalg.norm(pt - P, axis=-1)
    nrm = _unit_normals(surface, uv, final[_SU], final[_SV]) if normals else None
    return Projection(uv=uv, point=pt, distance=dist, normal=nrm)


def _unit_normals(surface: Surface, uv: np.ndarray, su: np.ndarray,
                  sv: np.ndarray) -> np.ndarray:
    """``unit(Su x Sv)`` ``(n, 3)`` from the partials at ``uv``; at degenerate points
    (:func:`~camkit.geometry.differential.is_degenerate`) the limit normal of
    :func:`~camkit.geometry.differential.normal`. Equals ``surface.normal(uv)``."""
    cross = np.cross(su, sv)
    nrm = unit(cross)
    bad = np.flatnonzero(is_degenerate(su, sv, cross, surface._scale))
    if bad.size:
        nrm[bad] = limit_normal(surface, uv[bad, 0], uv[bad, 1])
    return nrm


def seed_parameters(surface: Surface, P: np.ndarray) -> np.ndarray:
    """Parameters ``(n, 2)`` of the nearest sample of a seed grid to each point ``P (n, 3)``.

    The grid has ``max(PROJ_SEEDS_PER_SPAN * spans, PROJ_MIN_SEEDS)`` uniform samples per
    direction plus every knot; the search is a k-d tree query (:func:`camkit.geometry.nearest.point_tree`).
    """
    from camkit.geometry.nearest import (
        point_tree,  # scipy.spatial is costly (about 0.5 s): only where a seed is needed
    )

    (u0, u1), (v0, v1) = surface.domain
    bu, bv = surface._spans("u"), surface._spans("v")
    mu = max(PROJ_SEEDS_PER_SPAN * (len(bu) - 1), PROJ_MIN_SEEDS)
    mv = max(PROJ_SEEDS_PER_SPAN * (len(bv) - 1), PROJ_MIN_SEEDS)
    su = np.unique(np.concatenate([np.linspace(u0, u1, mu), bu]))
    sv = np.unique(np.concatenate([np.linspace(v0, v1, mv), bv]))
    G = surface.evaluate_grid(su, sv, order=0).point.reshape(-1, 3)
    _, k = point_tree(G).query(P)
    return np.stack([su[k // len(sv)], sv[k % len(sv)]], axis=1)


def _derivatives(surface: Surface, x: np.ndarray) -> np.ndarray:
    """Order-2 derivatives at parameters ``x (m, 2)``, stacked ``(6, m, 3)`` (rows
    ``_PT, _SU, _SV, _SUU, _SUV, _SVV``)."""
    return surface._scattered_array(x[:, 0], x[:, 1], 2)


def _objective(surface: Surface, x: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """``f = |S(x) - Q|^2 / 2`` (length^2), ``(m,)``, from order-0 evaluations."""
    s = surface._scattered_array(x[:, 0], x[:, 1], 0)[_PT] - Q
    return 0.5 * dot(s, s)


def _relative_move(new: np.ndarray, x: np.ndarray, width: np.ndarray) -> np.ndarray:
    """``max_i |new_i - x_i| / width_i`` per point, ``(m,)``."""
    a = np.abs(new - x)
    a /= width
    return np.maximum(a[:, 0], a[:, 1])


def _newton(surface: Surface, P: np.ndarray, uv: np.ndarray, lo: np.ndarray,
            hi: np.ndarray, nfields: int,
            converged_step: float = PROJ_CONVERGED_STEP) -> tuple[np.ndarray, np.ndarray]:
    """Refine the parameters ``uv (n, 2)`` of the closest points to ``P (n, 3)`` in place.

    Active points are tracked by their indices ``idx``, parameters ``x`` and stacked
    order-2 derivatives ``D`` ``(6, m, 3)``. The order-2 evaluation at the full Newton
    step is also the line-search test; it is reused as the next iteration's derivatives
    for every point that accepts the full step, so an iteration costs one order-2
    evaluation plus order-0 evaluations for the (few) points that backtrack. Points
    leave the active set by index sets; while none leave, nothing is copied.

    Returns
    -------
    final : ndarray (nfields, n, 3)
        The first ``nfields`` rows (point; su, sv) of the last evaluation at the final
        parameters, where ``have``.
    have : ndarray (n,) of bool
        Points whose last evaluation was made at their final parameters (stopped on a
        step that was not taken or was taken in full, or still active at
        :data:`PROJ_MAX_ITER`); the others must be evaluated again.
    """
    n = P.shape[0]
    width = hi - lo
    lim = PROJ_MAX_STEP * width
    final = np.empty((nfields, n, 3))
    have = np.zeros(n, bool)
    idx = np.arange(n)
    x = uv.copy()
    Q = P
    D = _derivatives(surface, x)
    for _ in range(PROJ_MAX_ITER):
        if idx.size == 0:
            break
        r = D[_PT] - Q
        step, grad, frozen, notpd = _newton_step(D, r, x, lo, hi, lim)
        new = np.clip(x + step, lo, hi)
        # converged: the (Newton) step is at the rounding level -> take it and stop
        # (the line search would only compare rounding noise of f)
        tiny = _relative_move(new, x, width) <= converged_step
        rows = None                      # rows of D of the remaining points (None: all)
        if tiny.any():
            uv[idx[tiny]] = new[tiny]
            go = np.flatnonzero(~tiny)
            idx = idx[go]
            if idx.size == 0:
                break
            x, new, step, r, Q, notpd = x[go], new[go], step[go], r[go], Q[go], notpd[go]
            grad = (grad[0][go], grad[1][go])
            frozen = (frozen[0][go], frozen[1][go])
            rows = go
        f0 = 0.5 * dot(r, r)
        Dn = _derivatives(surface, new)
        rn = Dn[_PT] - Q
        f1 = 0.5 * dot(rn, rn)
        _accept_within_noise(surface, f0, f1, grad, step, frozen, notpd, Q, rn, Dn)
        back = _backtrack(surface, x, step, new, f0, f1, Q, lo, hi)
        worse = f1 > f0
        if worse.any():
            new[worse] = x[worse]
        moved = _relative_move(new, x, width)
        uv[idx] = new
        stop = (moved <= PROJ_STEP_TOL) | worse
        if not stop.any():
            x, D = new, Dn
            redo = back
        else:
            # the last evaluation of a stopping point is at its final parameters unless
            # it backtracked: D for a step not taken, Dn for a full step
            at_x = np.flatnonzero(worse)
            final[:, idx[at_x]] = D[:nfields, at_x if rows is None else rows[at_x]]
            have[idx[at_x]] = True
            full = stop & ~worse
            if back is not None:
                full[back] = False
            at_new = np.flatnonzero(full)
            final[:, idx[at_new]] = Dn[:nfields, at_new]
            have[idx[at_new]] = True
            keep = np.flatnonzero(~stop)
            idx, x, Q, D = idx[keep], new[keep], Q[keep], Dn[:, keep]
            redo = None
            if back is not None:
                # positions among the kept points of those that backtracked
                was_back = np.zeros(stop.size, bool)
                was_back[back] = True
                redo = np.flatnonzero(was_back[keep])
        if redo is not None and redo.size:
            # accepted after backtracking: derivatives at the accepted point
            D[:, redo] = _derivatives(surface, x[redo])
    if idx.size:
        # still active after PROJ_MAX_ITER: D is at the final parameters
        final[:, idx] = D[:nfields]
        have[idx] = True
    return final, have


def _newton_step(D: np.ndarray, r: np.ndarray, x: np.ndarray, lo: np.ndarray,
                 hi: np.ndarray, lim: np.ndarray):
    """Newton step on ``f = |r|^2 / 2`` with the active-set clamp and the step limit.

    Parameters
    ----------
    D : ndarray (6, m, 3)
        Stacked order-2 derivatives at ``x``.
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
    su, sv = D[_SU], D[_SV]
    g0, g1 = dot(r, su), dot(r, sv)
    gn_uu, gn_uv, gn_vv = dot(su, su), dot(su, sv), dot(sv, sv)
    huu = gn_uu + dot(r, D[_SUU])
    huv = gn_uv + dot(r, D[_SUV])
    hvv = gn_vv + dot(r, D[_SVV])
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
                         Dn: np.ndarray) -> None:
    """Accept full steps that look worse only by rounding noise (sets ``f1 = f0`` there).

    Near the minimum the decrease of f predicted by the quadratic model, ``-g.step/2``
    (Newton or reduced Newton), is below the rounding level of f
    (``PROJ_F_NOISE |r| (|coords| + |P|)``): f cannot tell better from worse there. Such a
    full Newton step is accepted if the free gradient norm at least shrinks by
    :data:`PROJ_GRADIENT_DECREASE` (measured with the stacked order-2 evaluation ``Dn``
    ``(6, m, 3)`` at the new point that is there anyway); otherwise it is left to
    :func:`_backtrack`.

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
    go_new = np.hypot(dot(rnw, Dn[_SU, w]) * mu, dot(rnw, Dn[_SV, w]) * mv)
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
