"""Pass spacing for a scallop height: the effective cutting profile of a tilted flat-end
cutter across the feed, combined with the surface's normal curvature there.

A flat-end cutter of radius ``R`` inclined by the lead ``lambda`` (about the cross-feed
axis) and the tilt ``omega`` (about the feed axis, paper Eq. 10) cuts, across the feed,
with its rim projected onto the plane normal to the feed: an ellipse. At its lowest
point the radius of curvature of that profile is::

    R_e = R sin^2(lambda) / (sin^2(omega) + sin^2(lambda) cos^2(omega))^(3/2)

(``R / sin(lambda)`` for lead only). Two neighbouring profiles touching a surface whose
normal curvature across the feed is ``kappa`` (positive where the surface bends away from
the tool, convex) leave, for a pass spacing ``w`` small against both radii, a cusp of
height ``h = w^2 (1/R_e + kappa) / 8``: two circles of curvature ``1/R_e`` rolling on a
curve of curvature ``kappa`` separate from it as ``(1/R_e + kappa) d^2 / 2`` at distance
``d``, and the cusp lies at ``d = w / 2``. So::

    w = sqrt(8 h / (1 / R_e + kappa))

It is exact to second order; the planner uses it only as a first guess and measures the
cusp on the exact swept surfaces (:mod:`camkit.toolpath.finish`).
"""
from __future__ import annotations

import numpy as np

__all__ = ["effective_radius", "strip_width"]


def effective_radius(radius, lead_deg, tilt_deg):
    """Radius of curvature ``R_e`` of the cross-feed cutting profile at its lowest point.

    Parameters
    ----------
    radius : float
        Cutter radius ``R``.
    lead_deg, tilt_deg : array_like
        Lead ``lambda`` (> 0) and tilt ``omega``, degrees.

    Returns
    -------
    ndarray
        ``R sin^2 lambda / (sin^2 omega + sin^2 lambda cos^2 omega)^(3/2)``; ``inf`` for
        ``lambda = 0`` (the flat bottom: no curvature across the feed).
    """
    sl = np.sin(np.radians(np.asarray(lead_deg, dtype=float)))
    so, co = np.sin(np.radians(tilt_deg)), np.cos(np.radians(tilt_deg))
    den = (so * so + sl * sl * co * co) ** 1.5
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(sl > 0, radius * sl * sl / den, np.inf)


def strip_width(scallop, radius, lead_deg, tilt_deg, kappa):
    """Pass spacing ``w = sqrt(8 h / (1/R_e + kappa))`` for the scallop height ``h``.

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
        Spacing, at most the cutter's diameter (the profile's chord at the cusp height
        cannot be wider than the cutter); where ``1/R_e + kappa <= 0`` (a concave
        surface tighter than the profile) the diameter as well: the profile gouges
        there before it scallops, which the planner's checks decide.
    """
    c = 1.0 / effective_radius(radius, lead_deg, tilt_deg) + np.asarray(kappa, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        w = np.where(c > 0, np.sqrt(8.0 * scallop / c), np.inf)
    return np.minimum(w, 2.0 * radius)
