"""Pass spacing for a scallop height: the exact cutting profile of a tilted flat-end
cutter across the feed, combined with the surface's normal curvature there.

A flat-end cutter of radius ``R`` placed by Eq. (10) (lead ``lambda`` about ``Y_L``, then
tilt ``omega`` about ``Z_L``; :mod:`camkit.toolpath.frames`) and moved along the feed
``X_L`` cuts, in the plane normal to the feed, the lower boundary of its bottom disc
projected along ``X_L``: an ellipse through the CC point, which is its lowest point. In
``(y, z)`` (``Y_L``, ``Z_L``; the CC point at the origin) that boundary is::

    z(y) = R sin(l) (1 - a c sin(w) / n - sqrt(1 - a^2) |cos(w)| / n),
    a = (y + R c sin(w)) / (R n),   n = sqrt(c^2 sin^2(w) + cos^2(w)),  c = cos(l)

for ``|a| <= 1`` (``l = lambda``, ``w = omega``; the disc's basis ``X_T, Y_T`` projected,
the lowest point of each chord ``y = const``), its radius of curvature at the CC point
``R cos^2(omega) / sin(lambda)`` (MOTION_MATH.md section 5; :func:`effective_radius`).

Two neighbouring passes ``w`` apart on a surface whose normal curvature across the feed
is ``kappa`` (positive where the surface bends away from the tool, convex) leave between
them the material under the crossing of their profiles. Across the feed the surface is
taken as its circle of curvature (exact for a cylinder along the feed, second order
elsewhere), on which the neighbour is this pass turned about the circle's centre, so the
cusp is at most ``h`` exactly when the neighbour's CC point lies within the set of
surface points left within ``h`` by this pass (those whose point ``h`` up the normal the
cutter sweeps). The widest spacing is that set's arc length, :func:`strip_width` (a
tilted profile is not symmetric: the cusp is not half way). On a plane it is the width of
``{y : z(y) <= h}``; to second order it is the osculating-circle formula
``w = sqrt(8 h / (1 / R_e + kappa))``, which overestimates the width where ``h`` is not
small against the profile's depth ``R sin(lambda)`` (11 % for ``R = 0.3``, lead 5 deg and
``h = 0.01``). The planner uses the width as a first guess and measures the cusp on the
exact swept surfaces (:mod:`camkit.toolpath.finish`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["effective_radius", "profile_height", "strip_width", "PROFILE_SAMPLES", "BISECTIONS"]

#: Samples of arc length on each side of the CC point at which the first surface point
#: left more than ``h`` is bracketed (the material left need not grow monotonically on a
#: concave surface), and the bisections that then find it (the bracket shrinks to
#: ``2^-BISECTIONS`` of a sample).
PROFILE_SAMPLES = 256
BISECTIONS = 30


def effective_radius(radius, lead_deg, tilt_deg):
    """Radius of curvature of the cross-feed cutting profile at the CC point.

    Parameters
    ----------
    radius : float
        Cutter radius ``R``.
    lead_deg, tilt_deg : array_like
        Lead ``lambda`` (> 0) and tilt ``omega`` (about the normal), degrees.

    Returns
    -------
    ndarray
        ``R cos^2(omega) / sin(lambda)``; ``inf`` for ``lambda = 0`` (the flat bottom: no
        curvature across the feed).
    """
    sl = np.sin(np.radians(np.asarray(lead_deg, dtype=float)))
    co = np.cos(np.radians(np.asarray(tilt_deg, dtype=float)))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sl > 0, radius * co * co / sl, np.inf)


def _profile(radius, lead_deg, tilt_deg):
    """Constants of the profile (module docstring): ``(R sin l, c sin w, |cos w|, n,
    R c sin w)``, each broadcast to the postures' shape."""
    lam = np.radians(np.asarray(lead_deg, dtype=float))
    om = np.radians(np.asarray(tilt_deg, dtype=float))
    lam, om = np.broadcast_arrays(lam, om)
    c = np.cos(lam)
    cs = c * np.sin(om)
    co = np.abs(np.cos(om))
    n = np.sqrt(cs * cs + co * co)
    return radius * np.sin(lam), cs, co, n, radius * cs


def _height(y, radius, depth, cs, co, n, shift):
    """``(z(y), |a| <= 1)`` from the constants of :func:`_profile`: the profile's height
    (``a`` clipped to the disc's extent) and whether ``y`` lies within that extent."""
    a = (y + shift) / (radius * n)
    ac = np.clip(a, -1.0, 1.0)
    return depth * (1.0 - ac * cs / n - np.sqrt(1.0 - ac * ac) * co / n), np.abs(a) <= 1.0


def profile_height(y, radius, lead_deg, tilt_deg):
    """Height above the CC point of the cross-feed cutting profile (module docstring).

    Parameters
    ----------
    y : array_like
        Offsets along ``Y_L`` from the CC point (model units), broadcast with the postures.
    radius : float
    lead_deg, tilt_deg : array_like
        Posture, degrees.

    Returns
    -------
    ndarray
        ``z(y)``; ``inf`` beyond the disc's extent across the feed.
    """
    z, within = _height(np.asarray(y, dtype=float), radius,
                        *_profile(radius, lead_deg, tilt_deg))
    return np.where(within, z, np.inf)


def strip_width(scallop, radius, lead_deg, tilt_deg, kappa):
    """Widest pass spacing for the scallop height ``h`` on a surface that is, across the
    feed, the circle of curvature ``kappa`` (exact for a cylinder along the feed; module
    docstring).

    The surface point at arc length ``s`` from the CC point is
    ``S(s) = (sin(k s) / k, (cos(k s) - 1) / k)`` in ``(y, z)`` (``k = kappa``, the tool
    above), its normal ``N(s) = (sin(k s), cos(k s))``; at most ``h`` is left there iff
    ``S + h N`` lies in the region the cutter sweeps (on or above the profile ``z(y)``,
    within the disc's extent). The neighbouring pass is this one turned about the
    circle's centre by ``k w`` (a cylinder looks the same from every pass), so the cusp
    is at most ``h`` iff ``w`` is at most the arc length of the set of such ``s`` around
    the CC point: that is the width returned (to second order the width of
    ``{y : z(y) + kappa y^2 / 2 <= h}``).

    Parameters
    ----------
    scallop : float
        Scallop height ``h`` (model units, ``0 < h < radius``).
    radius : float
    lead_deg, tilt_deg : array_like
    kappa : array_like
        Normal curvature of the surface across the feed, positive where it bends away
        from the tool (1 / model units).

    Returns
    -------
    ndarray
        Spacing (arc length), at most the disc's extent across the feed (``<= 2 R``):
        where the set reaches the disc's edge on a side (a flat bottom, or a concave
        surface tighter than the profile, where the profile gouges before it scallops,
        which the planner's checks decide) it ends there. NaN where ``kappa`` or ``h``
        is not finite.
    """
    kappa = np.asarray(kappa, dtype=float)
    depth, cs, co, n, shift = _profile(radius, lead_deg, tilt_deg)
    shape = np.broadcast_shapes(kappa.shape, depth.shape)
    finite = np.isfinite(kappa) & np.isfinite(scallop)
    kappa = np.where(finite, kappa, 0.0)
    depth, cs, co, n, shift, kappa = (np.broadcast_to(x, shape)[..., None]
                                      for x in (depth, cs, co, n, shift, kappa))
    t = np.arange(PROFILE_SAMPLES + 1) / PROFILE_SAMPLES         # fractions out to the edge
    width = np.zeros(shape)
    for sign in (1.0, -1.0):
        edge = radius * n - sign * shift                          # the disc's extent this side

        def left_over(d, sign=sign):
            """More than ``h`` left at the arc length ``d`` from the CC point this side."""
            s_ = sign * d
            ks = kappa * s_
            # sin(ks) / k and (cos(ks) - 1) / k without dividing by a small k
            py = s_ * np.sinc(ks / np.pi) + scallop * np.sin(ks)
            pz = -0.5 * kappa * s_ * s_ * np.sinc(ks / (2.0 * np.pi)) ** 2 \
                + scallop * np.cos(ks)
            z, within = _height(py, radius, depth, cs, co, n, shift)
            return ~within | (z > pz)

        over = left_over(edge * t)
        j = np.maximum(np.argmax(over, axis=-1)[..., None], 1)    # first sample over h
        hi, lo = edge * t[j], edge * t[j - 1]                     # (none at the CC point)
        for _ in range(BISECTIONS):
            mid = 0.5 * (lo + hi)
            above = left_over(mid)
            lo, hi = np.where(above, lo, mid), np.where(above, mid, hi)
        width += np.where(over.any(axis=-1, keepdims=True), 0.5 * (lo + hi), edge)[..., 0]
    return np.where(np.broadcast_to(finite, shape), width, np.nan)
