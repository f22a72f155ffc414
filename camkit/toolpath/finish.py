"""Whole-surface finishing at a scallop height: where the passes go, and what they leave.

:func:`initial_passes` lays iso-parametric passes across a region, the first and last on
its boundary (a cutter centred on the boundary curve cuts it), each next one a strip
width further (:func:`camkit.toolpath.stepover.strip_width` with the default posture and
the surface's normal curvature across the feed), conservatively: per pass the smallest
strip along it, turned into a parameter step with the largest cross-feed speed
``|S_p x S_w| / |S_w|`` along it.

:func:`strip_scallop` then measures what two neighbouring planned passes leave between
them on their exact swept bottom circles (:func:`camkit.verify.fitness.swept_deviation`):
at a grid of design points between the two pass curves, the material left is the lower
of the two heights along the normal; the strip's scallop is its largest value (``inf``
where neither pass reaches a point). The planner inserts a pass where it exceeds the
limit (:func:`camkit.pipeline.plan`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.toolpath.stepover import strip_width
from camkit.verify.fitness import swept_deviation

__all__ = ["initial_passes", "strip_scallop", "Strip", "ALONG_SAMPLES", "ACROSS_SAMPLES",
           "MAX_INITIAL_PASSES", "FIRST_GUESS_FRACTION"]

#: Samples along each pass of the first guess, and along / across each measured strip.
ALONG_SAMPLES = 64
ACROSS_SAMPLES = 9
#: The first guess lays passes this fraction of the formula's strip apart: the formula is
#: second order, and the cusps measured one formula strip apart came out up to 4 % (plane,
#: h = 2e-3) and 11 % (concave cylinder, h = 1e-3) above h; 0.9 of the width is 0.81 of
#: the height.
FIRST_GUESS_FRACTION = 0.9
#: Where a pass lies on a pole, its strip is estimated this fraction of the region
#: beside it.
POLE_PROBE = 1e-3
#: A first guess with more passes than this is refused (the scallop is too small for
#: the cutter and region).
MAX_INITIAL_PASSES = 2000


def _cross_feed(surface, direction, p, w, side):
    """Normal curvature across the feed (positive: bending away from the tool) and the
    cross-feed speed ``|S_p x S_w| / |S_w|`` at ``(p, w)`` samples of iso-curves."""
    u, v = (p, w) if direction == "v" else (w, p)
    d = surface.derivatives(u, v, order=2)
    s_p, s_w = (d.su, d.sv) if direction == "v" else (d.sv, d.su)
    s_pp = d.suu if direction == "v" else d.svv
    s_pw = d.suv
    s_ww = d.svv if direction == "v" else d.suu
    n = side * np.cross(d.su, d.sv)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    t = s_w / np.linalg.norm(s_w, axis=-1, keepdims=True)
    # the cross-feed direction in the tangent plane: c = n x t, as a combination of S_p, S_w
    c = np.cross(n, t)
    E, F, G = (np.sum(a * b, -1) for a, b in ((s_p, s_p), (s_p, s_w), (s_w, s_w)))
    cp, cw = np.sum(c * s_p, -1), np.sum(c * s_w, -1)
    det = E * G - F * F
    a = (G * cp - F * cw) / det          # c = a S_p + b S_w
    b = (E * cw - F * cp) / det
    L, M, N = (np.sum(x * n, -1) for x in (s_pp, s_pw, s_ww))
    kappa = -(a * a * L + 2 * a * b * M + b * b * N)   # |c| = 1; minus: away from the tool
    speed = np.linalg.norm(np.cross(s_p, s_w), axis=-1) / np.linalg.norm(s_w, axis=-1)
    return kappa, speed


def initial_passes(surface, direction, region, scallop, radius, lead, tilt, side):
    """First-guess pass parameters across ``region`` (sorted, both ends included).

    Parameters
    ----------
    surface : Surface
    direction : str
        ``'v'``: passes at constant ``u`` (the cutter runs along ``v``), else the other way.
    region : ((u0, u1), (v0, v1))
    scallop : float
    radius, lead, tilt : float
        Cutter radius; default lead and tilt (degrees).
    side : float
        Tool side as a multiple of ``Su x Sv``.
    """
    (pa, pb), (wa, wb) = region if direction == "v" else region[::-1]
    w = np.linspace(wa, wb, ALONG_SAMPLES)
    out = [pa]
    while out[-1] < pb:
        p = out[-1]
        for probe in (p, p + POLE_PROBE * (pb - pa)):  # along a pole: just beside it
            with np.errstate(divide="ignore", invalid="ignore"):  # no normal, no speed there
                kappa, speed = _cross_feed(surface, direction, np.full_like(w, probe), w, side)
                widths = strip_width(scallop, radius, lead, tilt, kappa)
            ok = np.isfinite(widths) & np.isfinite(speed) & (speed > 0)
            if ok.any():
                break
        else:
            raise ValueError(f"the first guess of the passes: {direction}-pass at {p:g} is "
                             f"degenerate along its whole length")
        width = FIRST_GUESS_FRACTION * widths[ok].min()
        step = width / speed[ok].max()
        if len(out) > MAX_INITIAL_PASSES:
            raise ValueError(f"more than {MAX_INITIAL_PASSES} passes for scallop {scallop:g}")
        out.append(min(pb, p + step))
    return np.array(out)


@dataclass(frozen=True, eq=False)
class Strip:
    """What :func:`strip_scallop` measured on one strip.

    Attributes
    ----------
    scallop : float
        The largest material left over the grid points some pass reaches (0 if none).
    worst_uv : (float, float) or None
        Where (None: nothing reached).
    reached, points : float
        The strip's area some pass reaches, and all of it (each grid point weighted by
        its share, ``|S_u x S_v| du dv``).
    uv : (k, 2) ndarray
        The grid points' surface parameters.
    left : (k,) ndarray
        Material left at each (``inf``: no pass reaches it; NaN: a pole, not measured).
    end_trim : float
        The running parameter left unmeasured at the passes' ends (a cutter radius: the
        lead-in/out's).
    """

    scallop: float
    worst_uv: tuple | None
    reached: float
    points: float
    uv: np.ndarray
    left: np.ndarray
    end_trim: float = 0.0

    @property
    def missed_uv(self) -> np.ndarray:
        """``(k, 2)``: the grid points no pass reaches (a pole's are not counted)."""
        return self.uv[np.isinf(self.left)]


def strip_scallop(surface, direction, side, radius, pa, pb, results):
    """Largest material left between two planned passes at ``pa < pb`` (or beside one:
    the strip from a region's edge to its first or last pass).

    ``results``: the passes' ``PassResult`` (motion and CLs), the along-range taken from
    the first. Returns a :class:`Strip`: the scallop is the largest over the points some
    pass reaches, the points no pass reaches are counted apart.
    """
    f = (np.arange(ACROSS_SAMPLES) + 1) / (ACROSS_SAMPLES + 1)
    p = pa + f * (pb - pa)
    # the surface parameter along each pass at its CLs, increasing (a pass cut against the
    # parameter, ``order: zigzag``, has its CLs the other way round)
    along = []
    for r in results:
        ws = r.cls.uv[:, 1 if direction == "v" else 0]
        knots = np.asarray(r.motion.knots, float)
        along.append((ws, knots) if ws[0] <= ws[-1] else (ws[::-1], knots[::-1]))
    w0, w1 = along[0][0][0], along[0][0][-1]
    # a pass starts and ends with its CC point on the boundary, where the rim beside the
    # CC point lags behind it: the last cutter radius of each end is the lead-in/out's
    u_e, v_e = ((np.full(2, pa), np.array([w0, w1])) if direction == "v" else
                (np.array([w0, w1]), np.full(2, pa)))
    d_e = surface.derivatives(u_e, v_e, order=1)
    speed = np.linalg.norm(d_e.sv if direction == "v" else d_e.su, axis=1)
    w = np.linspace(w0 + radius / speed[0], w1 - radius / speed[1], ALONG_SAMPLES)
    P, W = np.meshgrid(p, w, indexing="ij")
    u, v = (P.ravel(), W.ravel()) if direction == "v" else (W.ravel(), P.ravel())
    d = surface.derivatives(u, v, order=1)
    n = side * np.cross(d.su, d.sv)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    left = np.full(len(u), np.inf)
    for r, (ws, knots) in zip(results, along, strict=True):
        x_seed = np.interp(W.ravel(), ws, knots)
        h, _ = swept_deviation(r.motion, radius, d.point, n, x_seed)
        left = np.minimum(left, np.where(np.isfinite(h), h, np.inf))
    # each grid point stands for its share of the strip's area (a pole's points none)
    area = np.linalg.norm(np.cross(d.su, d.sv), axis=1) * (pb - pa) / ACROSS_SAMPLES \
        * (w[-1] - w[0]) / max(ALONG_SAMPLES - 1, 1)
    area = np.where(np.isfinite(area) & np.all(np.isfinite(n), axis=1), area, 0.0)
    reached = np.isfinite(left) & (area > 0)
    k = int(np.argmax(np.where(reached, left, -np.inf))) if reached.any() else 0
    worst = float(left[k]) if reached.any() else 0.0
    left = np.where(area > 0, left, np.nan)   # a pole's points: not measured
    return Strip(worst, (float(u[k]), float(v[k])) if reached.any() else None,
                 float(area[reached].sum()), float(area.sum()), np.stack([u, v], axis=1), left,
                 float(min(radius / speed[0], radius / speed[1])))
