"""A NURBS surface as its rational Bezier patches, with the Bernstein form of its normal.

Bezier extraction inserts every interior knot until its multiplicity is the degree
(Boehm's knot insertion, done by ``scipy.interpolate.BSpline.insert_knot`` on the
homogeneous net, first along ``u`` then along ``v``); each span is then one patch whose
homogeneous control net ``(w x, w y, w z, w)`` reproduces the surface exactly.

The normal of a patch ``S = X / W`` (``X`` the first three homogeneous coordinates) is
parallel to ``A_u x A_v`` with ``A_u = X_u W - X W_u`` (the numerator of ``S_u``; ``S_u =
A_u / W^2``), a polynomial of degree ``(4p - 1, 4q - 1)`` (``(2p - 1, 2q - 1)`` for a
polynomial patch, ``A_u = X_u``). :func:`normal_net` gives its Bernstein coefficients
(products of Bernstein polynomials, NURBS Book 2nd ed. section 5.6 and Farin, *Curves
and Surfaces for CAGD*, the product formula). As a polynomial it subdivides by de
Casteljau together with the patch, and every normal of a piece is a non-negative
combination of its coefficients: their cone bounds the piece's normals.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.geometry.surface import Surface

__all__ = ["BezierPatches", "bezier_patches", "normal_net", "bernstein_product", "creases"]

#: Spans narrower than this fraction of the domain are left out (see :func:`_extract`).
MIN_SPAN_FRACTION = 1e-12


@dataclass(frozen=True, eq=False)
class BezierPatches:
    """The Bezier patches of a surface.

    Attributes
    ----------
    nets : (N, p + 1, q + 1, 4) ndarray
        Homogeneous control nets (positive weights in the last column).
    boxes : (N, 4) ndarray
        Parameter boxes ``(u0, u1, v0, v1)`` of the patches in the surface's domain.
    """

    nets: np.ndarray
    boxes: np.ndarray


def _extract(knots, coef, degree):
    """Bezier pieces along axis 0 of ``coef``: ``(spans, degree + 1, ...)`` and the spans'
    parameter ranges ``(spans, 2)``."""
    knots = np.asarray(knots, float)
    if len(knots) == 2 * (degree + 1):  # one span: the net is already its Bezier net
        return np.asarray(coef, float)[None], np.array([[knots[degree], knots[degree + 1]]])
    from scipy.interpolate import BSpline  # costly (about 0.25 s): only where knots go in

    spline = BSpline(np.asarray(knots, float), np.asarray(coef, float), degree, extrapolate=False)
    breaks = np.unique(knots[degree:len(knots) - degree])
    for x in breaks[1:-1]:
        have = int(np.sum(spline.t == x))
        if have < degree:
            spline = spline.insert_knot(x, degree - have)
    c = spline.c
    spans = len(breaks) - 1
    # after insertion the net is the spans' Bezier nets sharing end points
    idx = np.arange(spans)[:, None] * degree + np.arange(degree + 1)[None, :]
    # a span between two knots a rounding apart (0.15 and 0.15000000000000002) is a
    # curve, not a patch: its points are its neighbours' edge to within that rounding
    keep = np.diff(breaks) > MIN_SPAN_FRACTION * (breaks[-1] - breaks[0])
    return c[idx][keep], np.stack([breaks[:-1], breaks[1:]], axis=1)[keep]


def bezier_patches(surface: Surface) -> BezierPatches:
    """Split ``surface`` into its rational Bezier patches (exact).

    Returns
    -------
    BezierPatches
        Patches in the order ``(span_u, span_v)``.
    """
    p, q = surface.degree
    hom = np.concatenate([surface.control_points * surface.weights[..., None],
                          surface.weights[..., None]], axis=2)          # (nu, nv, 4)
    cu, bu = _extract(surface.knots_u, hom, p)                          # (su, p+1, nv, 4)
    cv, bv = _extract(surface.knots_v, np.moveaxis(cu, 2, 0), q)         # (sv, q+1, su, p+1, 4)
    nets = np.transpose(cv, (2, 0, 3, 1, 4))                            # (su, sv, p+1, q+1, 4)
    su, sv = len(bu), len(bv)
    boxes = np.stack(np.broadcast_arrays(bu[:, None, 0], bu[:, None, 1], bv[None, :, 0],
                                         bv[None, :, 1]), axis=-1)
    return BezierPatches(np.ascontiguousarray(nets.reshape(su * sv, p + 1, q + 1, 4)),
                         boxes.reshape(su * sv, 4).astype(float))


def _binom(n):
    from math import comb

    return np.array([comb(n, k) for k in range(n + 1)], dtype=float)


def bernstein_product(f, g):
    """Bernstein coefficients of the product of two tensor-product Bernstein polynomials.

    Parameters
    ----------
    f : (..., m1 + 1, n1 + 1) ndarray
    g : (..., m2 + 1, n2 + 1) ndarray
        Batch dimensions broadcast.

    Returns
    -------
    (..., m1 + m2 + 1, n1 + n2 + 1) ndarray
        ``h_kl = sum C(m1,i) C(m2,k-i) C(n1,j) C(n2,l-j) / (C(m1+m2,k) C(n1+n2,l)) f_ij g_(k-i)(l-j)``.
    """
    m1, n1 = f.shape[-2] - 1, f.shape[-1] - 1
    m2, n2 = g.shape[-2] - 1, g.shape[-1] - 1
    fs = f * _binom(m1)[:, None] * _binom(n1)[None, :]
    gs = g * _binom(m2)[:, None] * _binom(n2)[None, :]
    shape = np.broadcast_shapes(f.shape[:-2], g.shape[:-2]) + (m1 + m2 + 1, n1 + n2 + 1)
    out = np.zeros(shape)
    for i in range(m1 + 1):  # over the small first factor's coefficients: (p+1)(q+1) at most
        for j in range(n1 + 1):
            out[..., i:i + m2 + 1, j:j + n2 + 1] += fs[..., i, j, None, None] * gs
    return out / (_binom(m1 + m2)[:, None] * _binom(n1 + n2)[None, :])


def _cross(a, b):
    """Bernstein coefficients of ``a x b`` for vector fields ``(..., i, j, 3)``."""
    comp = [[bernstein_product(a[..., x], b[..., y]) for y in range(3)] for x in range(3)]
    return np.stack([comp[1][2] - comp[2][1], comp[2][0] - comp[0][2], comp[0][1] - comp[1][0]],
                    axis=-1)


def normal_net(nets) -> np.ndarray:
    """Bernstein coefficients of a normal field ``(..., a, b, 3)`` of patches
    ``(..., p + 1, q + 1, 4)``: positive multiples of ``S_u x S_v`` (see the module notes).

    Polynomial patches (all weights of a patch equal) give degree ``(2p - 1, 2q - 1)``,
    rational ones ``(4p - 1, 4q - 1)``; a batch is rational if any of its patches is.
    """
    nets = np.asarray(nets, float)
    p, q = nets.shape[-3] - 1, nets.shape[-2] - 1
    w = nets[..., 3]
    if np.all(np.abs(w - w[..., :1, :1]) <= 1e-15 * np.abs(w[..., :1, :1])):
        x = nets[..., :3] / w[..., None]
        xu = p * (x[..., 1:, :, :] - x[..., :-1, :, :])
        xv = q * (x[..., :, 1:, :] - x[..., :, :-1, :])
        return _cross(xu, xv)
    x = nets[..., :3]
    xu = p * (x[..., 1:, :, :] - x[..., :-1, :, :])
    xv = q * (x[..., :, 1:, :] - x[..., :, :-1, :])
    wu = p * (w[..., 1:, :] - w[..., :-1, :])
    wv = q * (w[..., :, 1:] - w[..., :, :-1])
    au = np.stack([bernstein_product(xu[..., c], w) - bernstein_product(x[..., c], wu)
                   for c in range(3)], axis=-1)
    av = np.stack([bernstein_product(xv[..., c], w) - bernstein_product(x[..., c], wv)
                   for c in range(3)], axis=-1)
    return _cross(au, av)


def creases(surface: Surface, patches: BezierPatches, normals: np.ndarray):
    """The surface's C0 creases as degenerate patches, with the fan of normals there.

    Where an interior knot has multiplicity of at least the degree, the surface may kink:
    a point in the concave side's material can have its nearest surface point on the
    crease, with an offset that is along neither face's normal but in the fan between
    them. Each crease segment (the shared edge of two neighbouring patches) becomes a
    patch that is the edge itself in every row, whose normal net is the linear blend
    (exactly, in Bernstein form of the normal nets' degree) from one face's normals
    along the edge to the other's.

    Parameters
    ----------
    surface : Surface
    patches : BezierPatches
        :func:`bezier_patches` of ``surface``.
    normals : (N, a, b, 3) ndarray
        :func:`normal_net` of the patches.

    Returns
    -------
    nets : (k, p + 1, q + 1, 4) ndarray
    normal_nets : (k, a, b, 3) ndarray
    boxes : (k, 4) ndarray
        Zero width across the crease.
    """
    p, q = surface.degree
    nets, nrm, boxes = [], [], []
    b = patches.boxes
    for axis, knots, deg in ((0, surface.knots_u, p), (1, surface.knots_v, q)):
        lo_col, hi_col = (0, 1) if axis == 0 else (2, 3)
        other = (2, 3) if axis == 0 else (0, 1)
        inner = knots[(knots > knots[0]) & (knots < knots[-1])]
        values, counts = np.unique(inner, return_counts=True)
        for k in values[counts >= deg]:  # per crease: a handful
            for i in np.flatnonzero(b[:, hi_col] == k):
                j = np.flatnonzero((b[:, lo_col] == k) & (b[:, other[0]] == b[i, other[0]])
                                   & (b[:, other[1]] == b[i, other[1]]))
                if j.size == 0:
                    continue
                j = int(j[0])
                if axis == 0:
                    edge = patches.nets[i, -1]                                  # (q+1, 4)
                    net = np.broadcast_to(edge, patches.nets.shape[1:])
                    na, nb = normals[i, -1], normals[j, 0]                      # (b, 3)
                    t = np.linspace(0.0, 1.0, normals.shape[1])[:, None, None]
                    box = (k, k, b[i, 2], b[i, 3])
                else:
                    edge = patches.nets[i, :, -1]                               # (p+1, 4)
                    net = np.broadcast_to(edge[:, None, :], patches.nets.shape[1:])
                    na, nb = normals[i, :, -1], normals[j, :, 0]                # (a, 3)
                    t = np.linspace(0.0, 1.0, normals.shape[2])[None, :, None]
                    na, nb = na[:, None, :], nb[:, None, :]
                nets.append(np.array(net))
                nrm.append((1.0 - t) * na + t * nb)
                boxes.append(box if axis == 0 else (b[i, 0], b[i, 1], k, k))
    if not nets:
        shape = patches.nets.shape[1:]
        return np.zeros((0,) + shape), np.zeros((0,) + normals.shape[1:]), np.zeros((0, 4))
    return np.stack(nets), np.stack(nrm), np.array(boxes, dtype=float)
