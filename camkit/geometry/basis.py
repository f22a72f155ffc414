"""B-spline and Bernstein basis functions with their derivatives, vectorised over points.

Algorithms: NURBS Book (Piegl & Tiller, 2nd ed.) A2.1 (knot span) and A2.3 (non-zero
basis functions and derivatives).

scipy has no public routine returning only the ``p + 1`` non-zero basis functions *and
their derivatives* per point in one vectorised call (``BSpline.design_matrix`` gives
values only, as a sparse matrix; derivatives need one ``BSpline`` per basis function).
A2.3 written over numpy arrays costs ``O(p^2)`` array operations, independent of the
number of points.
"""
from __future__ import annotations

from functools import cache
from math import comb, factorial

import numpy as np

__all__ = ["find_span", "basis_derivatives", "dense_basis", "bernstein", "binomials"]


def find_span(knots: np.ndarray, p: int, n_ctrl: int, t: np.ndarray) -> np.ndarray:
    """Knot span index ``i`` with ``knots[i] <= t < knots[i+1]`` (NURBS Book A2.1).

    Parameters
    ----------
    knots : ndarray (n_ctrl + p + 1,)
        Clamped knot vector.
    p : int
        Degree.
    n_ctrl : int
        Number of control points along this direction.
    t : ndarray (m,)
        Parameters, already clamped to the domain ``[knots[p], knots[n_ctrl]]``.

    Returns
    -------
    ndarray (m,) of int
        Spans in ``[p, n_ctrl - 1]``; ``t = knots[n_ctrl]`` (the domain end) gives the last
        non-empty span ``n_ctrl - 1``.
    """
    span = np.searchsorted(knots, t, side="right") - 1
    return np.clip(span, p, n_ctrl - 1)


def basis_derivatives(knots: np.ndarray, p: int, span: np.ndarray, t: np.ndarray,
                      nd: int) -> np.ndarray:
    """Non-zero B-spline basis functions and their derivatives (NURBS Book A2.3).

    Parameters
    ----------
    knots : ndarray (n_ctrl + p + 1,)
    p : int
        Degree.
    span : ndarray (m,) of int
        Spans from :func:`find_span`.
    t : ndarray (m,)
        Parameters (inside the domain).
    nd : int
        Highest derivative order.

    Returns
    -------
    ndarray (nd + 1, p + 1, m)
        ``ders[k, r]`` is the k-th derivative ``d^k N_{span-p+r, p} / dt^k`` at ``t``
        (parameter^-k); orders above ``p`` are zero.
    """
    m = t.shape[0]
    # ndu[j][r]: upper triangle (r <= j) basis functions of degree j, lower triangle
    # (r > j... stored as ndu[j][r] with r < j) knot differences, as in A2.3.
    ndu = [[None] * (p + 1) for _ in range(p + 1)]
    ndu[0][0] = np.ones(m)
    left = [None] * (p + 1)
    right = [None] * (p + 1)
    for j in range(1, p + 1):
        left[j] = t - knots[span + 1 - j]
        right[j] = knots[span + j] - t
        saved = 0.0
        for r in range(j):
            ndu[j][r] = right[r + 1] + left[j - r]          # knot differences
            temp = ndu[r][j - 1] / ndu[j][r]
            ndu[r][j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j][j] = saved
    ders = np.zeros((nd + 1, p + 1, m))
    for r in range(p + 1):
        ders[0, r] = ndu[r][p]
    kmax = min(nd, p)
    # reciprocals of the knot differences are shared by every r: compute once
    inv = {}

    def rec(i, j):
        key = (i, j)
        if key not in inv:
            inv[key] = 1.0 / ndu[i][j]
        return inv[key]

    for r in range(p + 1):
        a_prev = {0: 1.0}                 # a[s1][j], scalars or arrays
        for k in range(1, kmax + 1):
            a_new = {}
            d = 0.0
            rk, pk = r - k, p - k
            if r >= k:
                a_new[0] = a_prev[0] * rec(pk + 1, rk)
                d = a_new[0] * ndu[rk][pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                a_new[j] = (a_prev.get(j, 0.0) - a_prev.get(j - 1, 0.0)) * rec(pk + 1, rk + j)
                d = d + a_new[j] * ndu[rk + j][pk]
            if r <= pk:
                a_new[k] = -a_prev.get(k - 1, 0.0) * rec(pk + 1, r)
                d = d + a_new[k] * ndu[r][pk]
            ders[k, r] = d
            a_prev = a_new
    for k in range(1, kmax + 1):
        ders[k] *= factorial(p) / factorial(p - k)
    return ders


def dense_basis(knots: np.ndarray, p: int, n_ctrl: int, t: np.ndarray,
                nd: int) -> np.ndarray:
    """Dense basis matrices (all ``n_ctrl`` functions, mostly zeros) for a parameter array.

    Parameters
    ----------
    knots : ndarray (n_ctrl + p + 1,)
    p : int
        Degree.
    n_ctrl : int
        Number of control points along this direction.
    t : ndarray (m,)
        Parameters, clamped to the domain.
    nd : int
        Highest derivative order.

    Returns
    -------
    ndarray (nd + 1, m, n_ctrl)
        ``out[k, i, c] = d^k N_{c, p}(t_i) / dt^k``.
    """
    span = find_span(knots, p, n_ctrl, t)
    ders = basis_derivatives(knots, p, span, t, nd)       # (nd+1, p+1, m)
    m = t.shape[0]
    out = np.zeros((nd + 1, m, n_ctrl))
    cols = span[:, None] - p + np.arange(p + 1)[None, :]   # (m, p+1)
    rows = np.arange(m)[:, None]
    for k in range(nd + 1):
        out[k, rows, cols] = ders[k].T
    return out


@cache
def binomials(n: int) -> np.ndarray:
    """Binomial coefficients ``C(n, i)``, ``i = 0..n``, as a read-only float array ``(n + 1,)``."""
    out = np.array([float(comb(n, i)) for i in range(n + 1)])
    out.setflags(write=False)
    return out


def bernstein(t: np.ndarray, n: int, kmax: int) -> list[np.ndarray]:
    """Bernstein bases of degrees ``n, n - 1, ..., n - kmax`` on ``[0, 1]``.

    ``B_i^d(t) = C(d, i) t^i (1 - t)^(d - i)``, computed from shared powers of ``t`` and
    ``1 - t``. The derivatives of a Bezier patch are Bezier patches of lower degree with
    differenced control nets, so these lower-degree bases are what derivative evaluation
    needs.

    Parameters
    ----------
    t : ndarray (m,)
        Parameters in ``[0, 1]``.
    n : int
        Degree, ``>= 0``.
    kmax : int
        Lowest degree wanted is ``n - kmax`` (capped at degree 0).

    Returns
    -------
    list of ndarray
        Entry ``k`` (``k = 0..min(kmax, n)``) has shape ``(n - k + 1, m)``: row ``i`` is
        ``B_i^(n-k)(t)``.
    """
    m = t.shape[0]
    tp = np.empty((n + 1, m))
    sp = np.empty((n + 1, m))
    tp[0] = 1.0
    sp[0] = 1.0
    if n >= 1:
        tp[1] = t
        np.subtract(1.0, t, out=sp[1])
    for k in range(2, n + 1):
        np.multiply(tp[k - 1], t, out=tp[k])
        np.multiply(sp[k - 1], sp[1], out=sp[k])
    out = []
    for k in range(min(kmax, n) + 1):
        d = n - k
        b = tp[:d + 1] * sp[d::-1]
        b *= binomials(d)[:, None]
        out.append(b)
    return out
