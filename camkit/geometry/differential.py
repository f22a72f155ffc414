"""Differential geometry of a :class:`~camkit.geometry.surface.Surface`: unit (limit)
normals, the first and second fundamental forms, normal and principal curvatures.

Conventions
-----------
- The normal is ``n = (Su x Sv) / |Su x Sv|``. At degenerate points (a collapsed edge, a
  pole, where ``Su x Sv = 0``) the **limit normal** is used: the normal at a point moved
  a small distance into the domain (see :data:`DEGENERATE_OFFSETS`).
- ``L = Suu . n``, ``M = Suv . n``, ``N = Svv . n``. Normal and principal curvatures are
  **positive where the surface bends toward n** (a sphere whose ``Su x Sv`` points
  outward has ``k1 = k2 = -1/R``; inward, ``+1/R``).

After do Carmo, *Differential Geometry of Curves and Surfaces*, sections 2.5 and 3.3.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from camkit.geometry.vectors import dot, unit

if TYPE_CHECKING:
    from camkit.geometry.surface import Surface

__all__ = [
    "FundamentalForms", "PrincipalCurvatures", "DEGENERATE_REL_TOL", "DEGENERATE_OFFSETS",
    "is_degenerate", "regularised_derivatives", "unit_normals", "normal",
    "fundamental_forms", "normal_curvature", "principal_curvatures",
]

#: A point is degenerate when ``|Su x Sv| <= DEGENERATE_REL_TOL * (|Su|^2 + |Sv|^2)``
#: (plus a tiny absolute floor from the size of the control net).
DEGENERATE_REL_TOL = 1e-9
#: Inward parameter offsets (fractions of the domain width) tried, in order, to obtain
#: the limit normal at a degenerate point.
DEGENERATE_OFFSETS = (1e-7, 1e-5, 1e-3, 1e-2)
#: The absolute floor of the degeneracy test is ``(DEGENERATE_ABS_REL * size)^2`` with
#: ``size`` the control-net diagonal: a tangent shorter than a millionth of the part
#: counts as vanished even where both partials are tiny.
DEGENERATE_ABS_REL = 1e-6
#: Direction used as the normal where no regular point is found near a degenerate one
#: (and, crossed with ``Su``, to build a finite fallback): the z axis.
FALLBACK_NORMAL = np.array([0.0, 0.0, 1.0])
FALLBACK_NORMAL.setflags(write=False)
#: Added along :data:`FALLBACK_NORMAL` to ``Su x z`` in the fallback so that it is never
#: exactly zero (a ``Su`` along z then gives z); far below any real length.
FALLBACK_TIE_BREAK = 1e-300
#: An umbilic (``k1 = k2``, every direction principal) is declared where the computed
#: principal direction is shorter than this times its natural size; ``d1 = Su`` there.
UMBILIC_REL_TOL = 1e-12

_SECOND = ("su", "sv", "suu", "suv", "svv")


@dataclass(frozen=True, eq=False)
class FundamentalForms:
    """First (E, F, G) and second (L, M, N) fundamental form coefficients, each ``(S...)``.

    ``E = Su.Su``, ``F = Su.Sv``, ``G = Sv.Sv`` (length^2 / parameter^2) and
    ``L = Suu . n`` etc. (length / parameter^2) with ``n`` the unit (limit) normal of
    ``Su x Sv``.
    """

    E: np.ndarray
    F: np.ndarray
    G: np.ndarray
    L: np.ndarray
    M: np.ndarray
    N: np.ndarray


@dataclass(frozen=True, eq=False)
class PrincipalCurvatures:
    """Principal curvatures ``k1 >= k2`` (1/length, shape ``(S...)``) and unit 3-D
    principal directions ``d1``, ``d2`` (``(S..., 3)``), with ``d2 = n x d1`` so that
    ``(d1, d2, n)`` is right-handed. At umbilics ``d1`` is ``Su`` normalised."""

    k1: np.ndarray
    k2: np.ndarray
    d1: np.ndarray
    d2: np.ndarray


def is_degenerate(su: np.ndarray, sv: np.ndarray, cross: np.ndarray,
                  size: float) -> np.ndarray:
    """Where the tangent plane is undefined.

    ``|Su x Sv| <= DEGENERATE_REL_TOL (|Su|^2 + |Sv|^2 + (DEGENERATE_ABS_REL size)^2)``.

    Parameters
    ----------
    su, sv : ndarray (m, 3)
        First partials (length / parameter).
    cross : ndarray (m, 3)
        ``Su x Sv``.
    size : float
        Control-net diagonal (length units, > 0).

    Returns
    -------
    ndarray (m,) of bool
    """
    ref = dot(su, su) + dot(sv, sv) + (DEGENERATE_ABS_REL * size) ** 2
    return np.linalg.norm(cross, axis=-1) <= DEGENERATE_REL_TOL * ref


def regularised_derivatives(surface: Surface, u, v, order: int):
    """Derivatives at ``(u, v)``, with degenerate points moved slightly into the domain.

    A degenerate point is moved toward the domain centre in both parameters by the first
    of :data:`DEGENERATE_OFFSETS` (fractions of the domain widths) at which it is regular;
    its partials (not its point) are replaced by those there.

    Parameters
    ----------
    surface : Surface
    u, v : array_like
        Broadcast to a common shape ``S``; clamped to the domain.
    order : {1, 2}

    Returns
    -------
    shape : tuple
        ``S``.
    fields : dict of str to ndarray (prod(S), 3) or None
        ``point, su, sv, suu, suv, svv`` (second partials None for ``order = 1``).
    bad : ndarray (prod(S),) of bool
        Points still degenerate at every offset.
    """
    u = np.asarray(u, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    u, v = np.broadcast_arrays(u, v)
    shape = u.shape
    u, v = surface._clamp(u.ravel().copy(), v.ravel().copy())
    d = surface._scattered(u, v, order)
    fields = {k: (None if x is None else x.copy()) for k, x in d.as_dict().items()}
    size = surface._scale
    bad = is_degenerate(fields["su"], fields["sv"], np.cross(fields["su"], fields["sv"]),
                        size)
    (u0, u1), (v0, v1) = surface.domain
    uc, vc = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
    for frac in DEGENERATE_OFFSETS:
        idx = np.nonzero(bad)[0]
        if idx.size == 0:
            break
        # move toward the domain centre along both parameters
        uu = u[idx] + np.sign(uc - u[idx]) * frac * (u1 - u0)
        vv = v[idx] + np.sign(vc - v[idx]) * frac * (v1 - v0)
        dd = surface._scattered(uu, vv, order)
        cr = np.cross(dd.su, dd.sv)
        ok = ~is_degenerate(dd.su, dd.sv, cr, size)
        for k in _SECOND:
            if fields[k] is not None:
                fields[k][idx[ok]] = getattr(dd, k)[ok]
        bad[idx[ok]] = False
    return shape, fields, bad


def unit_normals(su: np.ndarray, sv: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """``n = (Su x Sv) / |Su x Sv|``, with a finite fallback where ``bad``.

    Parameters
    ----------
    su, sv : ndarray (m, 3)
        First partials (at regularised parameters).
    bad : ndarray (m,) of bool
        Points degenerate at every offset: their normal is ``Su x z`` normalised, or z
        (:data:`FALLBACK_NORMAL`) where that vanishes.

    Returns
    -------
    ndarray (m, 3)
        Unit normals, never NaN.
    """
    n = unit(np.cross(su, sv))
    if np.any(bad):   # still degenerate everywhere nearby: a defined, finite fallback
        n[bad] = unit(np.where(np.linalg.norm(su[bad], axis=-1, keepdims=True) > 0,
                               np.cross(su[bad], FALLBACK_NORMAL)
                               + FALLBACK_NORMAL * FALLBACK_TIE_BREAK,
                               FALLBACK_NORMAL[None]))
        n[bad & (np.linalg.norm(n, axis=-1) == 0)] = FALLBACK_NORMAL
    return n


def normal(surface: Surface, u, v) -> np.ndarray:
    """Unit normal ``(Su x Sv)/|Su x Sv|``.

    At degenerate points (collapsed edge, pole) the limit normal is returned: the normal
    at the nearest point moved inward by the first of :data:`DEGENERATE_OFFSETS`
    (fractions of the domain) that is regular. Never NaN.

    Parameters
    ----------
    surface : Surface
    u, v : array_like
        Broadcast to a common shape ``S``.

    Returns
    -------
    ndarray (S..., 3)
    """
    shape, f, bad = regularised_derivatives(surface, u, v, 1)
    return unit_normals(f["su"], f["sv"], bad).reshape(shape + (3,))


def _forms_flat(surface: Surface, u, v):
    """Flat fundamental forms: ``(shape, fields, n, (E, F, G, L, M, N))``, each (m,)."""
    shape, f, bad = regularised_derivatives(surface, u, v, 2)
    n = unit_normals(f["su"], f["sv"], bad)
    E, F, G = dot(f["su"], f["su"]), dot(f["su"], f["sv"]), dot(f["sv"], f["sv"])
    L, M, N = dot(f["suu"], n), dot(f["suv"], n), dot(f["svv"], n)
    return shape, f, n, (E, F, G, L, M, N)


def fundamental_forms(surface: Surface, u, v) -> FundamentalForms:
    """First and second fundamental forms (do Carmo 2.5, 3.3).

    ``E = Su.Su``, ``F = Su.Sv``, ``G = Sv.Sv``, ``L = Suu.n``, ``M = Suv.n``,
    ``N = Svv.n``. At degenerate points the values at the regularised parameters (see
    :func:`normal`) are returned.

    Parameters
    ----------
    surface : Surface
    u, v : array_like
        Broadcast to a common shape ``S``.

    Returns
    -------
    FundamentalForms
        Each coefficient of shape ``(S...)``.
    """
    shape, _, _, forms = _forms_flat(surface, u, v)
    return FundamentalForms(*(x.reshape(shape) for x in forms))


def normal_curvature(surface: Surface, u, v, du, dv) -> np.ndarray:
    """Normal curvature of the tangent ``d = du Su + dv Sv``.

    ``k_n = II(d, d) / I(d, d) = (L du^2 + 2 M du dv + N dv^2) / (E du^2 + 2 F du dv + G dv^2)``.

    Parameters
    ----------
    surface : Surface
    u, v : array_like
        Broadcast to a common shape ``S``.
    du, dv : array_like
        Tangent components in parameter space, broadcastable to ``S``.

    Returns
    -------
    ndarray (S...)
        1/length; positive where the surface bends toward ``n = Su x Sv``.
    """
    shape, _, _, (E, F, G, L, M, N) = _forms_flat(surface, u, v)
    du = np.broadcast_to(np.asarray(du, dtype=np.float64), shape).ravel()
    dv = np.broadcast_to(np.asarray(dv, dtype=np.float64), shape).ravel()
    two = L * du * du + 2 * M * du * dv + N * dv * dv
    one = E * du * du + 2 * F * du * dv + G * dv * dv
    return (two / one).reshape(shape)


def principal_curvatures(surface: Surface, u, v) -> PrincipalCurvatures:
    """Principal curvatures and directions (do Carmo 3.3).

    The roots of ``det(II - k I) = 0``: with the mean curvature
    ``H = (E N + G L - 2 F M) / (2 (E G - F^2))`` and the Gaussian curvature
    ``K = (L N - M^2) / (E G - F^2)``, ``k1,2 = H +- sqrt(H^2 - K)``. ``d1`` is the
    eigenvector of ``II - k1 I`` mapped to 3-D; Euler's formula holds between them.

    Parameters
    ----------
    surface : Surface
    u, v : array_like
        Broadcast to a common shape ``S``.

    Returns
    -------
    PrincipalCurvatures
        ``k1 >= k2`` (S...) in 1/length, ``d1``, ``d2`` (S..., 3) unit 3-D tangents,
        ``d2 = n x d1``.
    """
    shape, f, n, (E, F, G, L, M, N) = _forms_flat(surface, u, v)
    det1 = E * G - F * F
    det1 = np.where(det1 > 0, det1, np.finfo(float).tiny)
    H = (E * N + G * L - 2 * F * M) / (2 * det1)
    K = (L * N - M * M) / det1
    disc = np.sqrt(np.maximum(H * H - K, 0.0))
    k1, k2 = H + disc, H - disc
    # eigenvector of (II - k1 I): pick the better-conditioned row
    a, b, c = L - k1 * E, M - k1 * F, N - k1 * G
    r1 = np.stack([-b, a], axis=-1)        # from row (a, b)
    r2 = np.stack([c, -b], axis=-1)        # from row (b, c)
    use2 = (b * b + c * c) > (a * a + b * b)
    duv = np.where(use2[:, None], r2, r1)
    d1 = duv[:, :1] * f["su"] + duv[:, 1:] * f["sv"]
    scale = (np.abs(L) + np.abs(M) + np.abs(N) + np.abs(k1) * (E + np.abs(F) + G))
    umb = ((np.linalg.norm(d1, axis=-1) <= UMBILIC_REL_TOL * scale * np.sqrt(E + G))
           | (scale == 0))
    d1 = np.where(umb[:, None], f["su"], d1)
    # keep d1 tangent: remove any normal component, then normalise
    d1 = d1 - dot(d1, n)[:, None] * n
    d1 = unit(d1)
    d2 = np.cross(n, d1)
    return PrincipalCurvatures(k1.reshape(shape), k2.reshape(shape),
                               d1.reshape(shape + (3,)), d2.reshape(shape + (3,)))
