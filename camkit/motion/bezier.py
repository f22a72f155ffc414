"""Bernstein polynomials and de Casteljau subdivision, vectorised over parameters.

Written by hand because scipy has no batched Bernstein basis with derivatives; it is
a few lines of binomial arithmetic (Farin, *Curves and Surfaces for CAGD*, ch. 4-5).
"""
from __future__ import annotations

import numpy as np

from camkit.geometry import basis
from camkit.geometry.basis import binomials

__all__ = ["bernstein", "bernstein_derivative", "de_casteljau_split", "binomials",
           "bernstein_to_power"]


def bernstein(n, t):
    """Bernstein basis ``B_i^n(t) = C(n,i) t^i (1-t)^(n-i)``.

    Parameters
    ----------
    n : int
        Degree, ``>= 0``.
    t : (...) array_like
        Parameters (any real; ``[0, 1]`` is the segment).

    Returns
    -------
    (..., n + 1) ndarray
    """
    t = np.asarray(t, dtype=float)
    # the surface evaluation's basis (:func:`camkit.geometry.basis.bernstein`), any shape
    return basis.bernstein(t.reshape(-1), n, 0)[0].T.reshape(t.shape + (n + 1,))


def bernstein_derivative(n, t, order=1):
    """Derivatives ``d^k/dt^k B_i^n(t)`` of the Bernstein basis.

    Uses ``d/dt B_i^n = n (B_{i-1}^{n-1} - B_i^{n-1})`` applied ``order`` times.

    Returns
    -------
    (..., n + 1) ndarray
    """
    if order == 0:
        return bernstein(n, t)
    if order > n:
        return np.zeros(np.shape(t) + (n + 1,))
    lower = bernstein_derivative(n - 1, t, order - 1)
    pad = np.zeros(lower.shape[:-1] + (1,))
    return n * (np.concatenate([pad, lower], axis=-1) - np.concatenate([lower, pad], axis=-1))


def de_casteljau_split(control, t):
    """Split Bezier control polygons at ``t`` (de Casteljau).

    Parameters
    ----------
    control : (..., n + 1, d) array_like
        Control points along axis -2.
    t : float
        Split parameter in ``(0, 1)``.

    Returns
    -------
    left, right : (..., n + 1, d) ndarray
        Polygons of the pieces over ``[0, t]`` and ``[t, 1]``, each reparametrised to
        ``[0, 1]``.
    """
    pts = np.array(control, dtype=float)
    n = pts.shape[-2] - 1
    left = [pts[..., 0, :]]
    right = [pts[..., n, :]]
    for _ in range(n):
        pts = (1.0 - t) * pts[..., :-1, :] + t * pts[..., 1:, :]
        left.append(pts[..., 0, :])
        right.append(pts[..., -1, :])
    return np.stack(left, axis=-2), np.stack(right[::-1], axis=-2)


def bernstein_to_power(n):
    """Matrix ``M (n + 1, n + 1)`` with ``c = M b``: Bernstein to ascending power coefficients.

    ``c_j = C(n, j) sum_{i<=j} (-1)^(j-i) C(j, i) b_i``.
    """
    m = np.zeros((n + 1, n + 1))
    bn = binomials(n)
    for j in range(n + 1):
        bj = binomials(j)
        for i in range(j + 1):
            m[j, i] = bn[j] * bj[i] * (-1.0) ** (j - i)
    return m
