"""Whole-surface finishing at a scallop height: where the passes go, and what they leave.

:func:`initial_passes` lays iso-parametric passes across a region, the first and last on
its boundary (a cutter centred on the boundary curve cuts it), each next one a strip
width further (:func:`camkit.toolpath.stepover.strip_width` with the surface's normal
curvature across the feed and the posture the planner can be expected to take: the
default tilt, and the default lead or, where the surface curves up along the feed or
across it, the smallest lead of the local gouge condition,
:func:`camkit.toolpath.orientation.local_min_lead`), conservatively: per pass the
smallest strip along it, turned into a parameter step with the largest cross-feed speed
``|S_p x S_w| / |S_w|`` along it.

:func:`strip_scallop` then measures what two neighbouring planned passes leave between
them on their exact swept bottom circles (:func:`camkit.verify.fitness.swept_deviation`):
at a grid of design points between the two pass curves, the material left is the lower
of the two heights along the normal; the strip's scallop is its largest value (``inf``
where neither pass reaches a point), searched again around the highest grid points (the
cusps peak between them; ``PEAK_*``). The planner inserts a pass where it exceeds the
limit (:func:`camkit.pipeline.plan`).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.toolpath.cc_points import curve_length
from camkit.toolpath.frames import ACROSS_DEGREE, AcrossCurve, PassCurve
from camkit.toolpath.orientation import local_min_lead
from camkit.toolpath.stepover import strip_width
from camkit.verify.fitness import swept_deviation

__all__ = ["initial_passes", "strip_scallop", "Strip", "next_scallop_curve", "fixed_parameter",
           "blend_curves", "blend_trimmed", "trimmed", "ALONG_SAMPLES", "ACROSS_SAMPLES",
           "MAX_INITIAL_PASSES", "FIRST_GUESS_FRACTION"]

#: Samples along each pass of the first guess, and along / across each measured strip.
ALONG_SAMPLES = 64
ACROSS_SAMPLES = 9
#: The first guess lays passes this fraction of the exact profile's strip apart (0.81 of
#: the height): room for what the width does not see, the posture and the curvature
#: changing across the strip, and what the passes leave along themselves there (at most
#: ``FINISH_DEVIATION_SHARE`` of ``h``).
FIRST_GUESS_FRACTION = 0.9
#: The cusp between two passes peaks between the grid points: around the ``PEAK_POINTS``
#: highest a ``PEAK_GRID`` square of points one grid step either way is measured, then
#: around each best one again ``PEAK_SHRINK`` times closer, ``PEAK_ROUNDS`` rounds.
PEAK_POINTS = 8
PEAK_GRID = 5
PEAK_ROUNDS = 3
PEAK_SHRINK = 4.0
#: The running range left unmeasured at each pass end (the lead-in/out's cutter radius)
#: is at most this fraction of the pass.
END_TRIM_MAX = 0.25
#: Motion parameters from which a lead-in's or lead-out's swept disc is intersected with
#: each normal (the move is straight: the lowest of these answers).
LEAD_SEEDS = (0.0, 0.5, 1.0)
#: Where a pass lies on a pole, its strip is estimated this fraction of the region
#: beside it.
POLE_PROBE = 1e-3
#: A first guess with more passes than this is refused (the scallop is too small for
#: the cutter and region).
MAX_INITIAL_PASSES = 2000


def _cross_feed(surface, direction, p, w, side, slope=0.0):
    """Normal curvature across the feed (positive: bending away from the tool) and the
    cross-feed speed ``|S_p x T|`` (``T`` the unit feed direction: the distance across
    the feed per unit of ``p``) at ``(p, w)`` samples of pass curves whose fixed
    parameter ``p`` changes by ``slope = dp/dw`` along them (0: iso-curves)."""
    u, v = (p, w) if direction == "v" else (w, p)
    d = surface.derivatives(u, v, order=2)
    s_p, s_w = (d.su, d.sv) if direction == "v" else (d.sv, d.su)
    s_pp = d.suu if direction == "v" else d.svv
    s_pw = d.suv
    s_ww = d.svv if direction == "v" else d.suu
    n = side * np.cross(d.su, d.sv)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    feed = s_w + np.asarray(slope, dtype=float)[..., None] * s_p
    t = feed / np.linalg.norm(feed, axis=-1, keepdims=True)
    # the cross-feed direction in the tangent plane: c = n x t, as a combination of S_p, S_w
    c = np.cross(n, t)
    E, F, G = (np.sum(a * b, -1) for a, b in ((s_p, s_p), (s_p, s_w), (s_w, s_w)))
    cp, cw = np.sum(c * s_p, -1), np.sum(c * s_w, -1)
    det = E * G - F * F
    a = (G * cp - F * cw) / det          # c = a S_p + b S_w
    b = (E * cw - F * cp) / det
    L, M, N = (np.sum(x * n, -1) for x in (s_pp, s_pw, s_ww))
    kappa = -(a * a * L + 2 * a * b * M + b * b * N)   # |c| = 1; minus: away from the tool
    speed = np.linalg.norm(np.cross(s_p, t), axis=-1)
    return kappa, speed


def initial_passes(surface, direction, region, scallop, radius, lead, tilt, side, max_lead,
                   smooth):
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
    max_lead : float
        The machine's lead limit (degrees): the lead where no smaller one meets the local
        gouge condition.
    smooth : bool
        ``smooth_postures``: the planner gives a pass one posture along its whole length
        (the largest any of its CC points needs), so the strip is taken with the largest
        predicted lead of the pass at every sample; else each sample's own.
    """
    (pa, pb), (wa, wb) = region if direction == "v" else region[::-1]
    w = np.linspace(wa, wb, ALONG_SAMPLES)
    out = [pa]
    while out[-1] < pb:
        p = out[-1]
        for probe in (p, p + POLE_PROBE * (pb - pa)):  # along a pole: just beside it
            with np.errstate(divide="ignore", invalid="ignore"):  # no normal, no speed there
                kappa, speed = _cross_feed(surface, direction, np.full_like(w, probe), w, side)
                need = local_min_lead(PassCurve(surface, direction, float(probe), side), w,
                                      radius, tilt, max_lead, lead)
                # no lead up to max_lead meets the condition: max_lead (a pole: no lead)
                need = np.where(np.isnan(need) & np.isfinite(kappa), max_lead, need)
                if smooth and np.isfinite(need).any():
                    need = np.full_like(need, np.nanmax(need))
                widths = strip_width(scallop, radius, need, tilt, kappa)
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
        The running parameter of the range to measure left unmeasured at an end, the
        larger of the two (where a pass has no lead-in and lead-out: up to a cutter
        radius, at most ``END_TRIM_MAX`` of the pass, less what it runs on beyond).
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


def fixed_parameter(c, s):
    """The fixed parameter of a pass at running surface parameters ``s (...)``: ``c``
    itself (a float: an iso-parametric pass) or ``c(s)`` (an :class:`AcrossCurve`)."""
    s = np.asarray(s, dtype=float)
    return np.full_like(s, float(c)) if isinstance(c, (int, float, np.floating)) else c(s)


def strip_scallop(surface, direction, side, radius, pa, pb, results, leads=None, span=None,
                  led=None):
    """Largest material left between two planned passes at ``pa < pb`` (or beside one:
    the strip from a region's edge to its first or last pass).

    ``pa``, ``pb``: the passes' fixed parameters, floats or :class:`AcrossCurve` (curved
    passes; the strip is then the points ``p = pa(s) + f (pb(s) - pa(s))``, ``0 < f < 1``).
    ``results``: the passes' ``PassResult`` (motion and CLs), the along-range the widest
    of theirs. ``leads``: one per result, the straight motions of its feed lead-in and
    lead-out along the surface (:func:`camkit.motion.linear.translated_motion`; empty:
    none). ``span``: the running range to measure, ``(w0, w1)`` (the region's; default:
    the passes' own). ``led``: one per result, ``(low, high)``: whether its end at the
    low / high running parameter has its feed lead among ``leads`` (default: neither).
    Returns a :class:`Strip`: the scallop is the largest over the points some
    pass reaches, the points no pass reaches are counted apart.

    A pass's disc trails its CC point by up to a diameter (Eq. 10), and the region's
    edge need not be square to the feed: at an end where some pass has no lead at feed,
    the last cutter radius of the passes is left out of the measure (``end_trim``); at
    an end where every pass is led in or out, the strip is measured to the region's edge
    (and within it wherever the passes run on beyond it).
    """
    leads = [()] * len(results) if leads is None else [tuple(x) for x in leads]
    f = (np.arange(ACROSS_SAMPLES) + 1) / (ACROSS_SAMPLES + 1)
    # the surface parameter along each pass at its CLs, increasing (a pass cut against the
    # parameter, ``order: zigzag``, has its CLs the other way round)
    along = []
    for r in results:
        ws = r.cls.uv[:, 1 if direction == "v" else 0]
        knots = np.asarray(r.motion.knots, float)
        along.append((ws, knots) if ws[0] <= ws[-1] else (ws[::-1], knots[::-1]))
    w0, w1 = min(a[0][0] for a in along), max(a[0][-1] for a in along)  # trimmed: the widest
    # a pass starts and ends with its CC point on the boundary, where the rim beside the
    # CC point lags behind it: without a lead-out, the last cutter radius of each end
    ends = np.array([w0, w1])
    u_e, v_e = ((fixed_parameter(pa, ends), ends) if direction == "v" else
                (ends, fixed_parameter(pa, ends)))
    d_e = surface.derivatives(u_e, v_e, order=1)
    speed = np.linalg.norm(d_e.sv if direction == "v" else d_e.su, axis=1)
    # (at most END_TRIM_MAX of the pass each: a pass shorter than the cutter's diameter is
    # measured over its middle half)
    trim = np.minimum(radius / speed, END_TRIM_MAX * (w1 - w0))
    led = [(False, False)] * len(results) if led is None else [tuple(map(bool, x)) for x in led]
    trim = np.where([all(x[0] for x in led), all(x[1] for x in led)], 0.0, trim)
    want = (w0, w1) if span is None else (float(span[0]), float(span[1]))
    m0, m1 = max(w0 + trim[0], want[0]), min(w1 - trim[1], want[1])
    w = np.linspace(m0, m1, ALONG_SAMPLES)
    lo, hi = fixed_parameter(pa, w), fixed_parameter(pb, w)
    P = lo[None, :] + f[:, None] * (hi - lo)[None, :]
    W = np.broadcast_to(w[None, :], P.shape)
    u, v = (P.ravel(), W.ravel()) if direction == "v" else (W.ravel(), P.ravel())

    def left_at(fp, ws_):
        """Material left (lowest over the passes) at strip coordinates: the fraction
        ``fp`` across and the running surface parameter ``ws_``; with the derivatives."""
        p0 = fixed_parameter(pa, ws_)
        pp = p0 + fp * (fixed_parameter(pb, ws_) - p0)
        uu, vv = (pp, ws_) if direction == "v" else (ws_, pp)
        dd = surface.derivatives(uu, vv, order=1)
        nn = side * np.cross(dd.su, dd.sv)
        nn /= np.linalg.norm(nn, axis=1, keepdims=True)
        out = np.full(len(uu), np.inf)
        for r, (ws, knots) in zip(results, along, strict=True):
            hh, _ = swept_deviation(r.motion, radius, dd.point, nn, np.interp(ws_, ws, knots))
            out = np.minimum(out, np.where(np.isfinite(hh), hh, np.inf))
        for m in (m for x in leads for m in x):   # straight: seeded at its start, middle, end
            for x0 in LEAD_SEEDS:
                hh, _ = swept_deviation(m, radius, dd.point, nn, np.full(len(uu), x0))
                out = np.minimum(out, np.where(np.isfinite(hh), hh, np.inf))
        return out, dd, nn, uu, vv

    left, d, n, _, _ = left_at(np.broadcast_to(f[:, None], P.shape).ravel(), W.ravel())
    # each grid point stands for its share of the strip's area (a pole's points none):
    # |S_u x S_v| times the Jacobian (pb(s) - pa(s)) of (f, s) -> (p, s)
    area = np.linalg.norm(np.cross(d.su, d.sv), axis=1) \
        * np.broadcast_to((hi - lo)[None, :], P.shape).ravel() / ACROSS_SAMPLES \
        * (w[-1] - w[0]) / max(ALONG_SAMPLES - 1, 1)
    area = np.where(np.isfinite(area) & np.all(np.isfinite(n), axis=1), area, 0.0)
    reached = np.isfinite(left) & (area > 0)
    k = int(np.argmax(np.where(reached, left, -np.inf))) if reached.any() else 0
    worst = float(left[k]) if reached.any() else 0.0
    worst_uv = (float(u[k]), float(v[k])) if reached.any() else None
    if reached.any():  # the cusps peak between grid points: search around the highest
        top = np.argsort(np.where(reached, left, -np.inf))[::-1][:PEAK_POINTS]
        top = top[reached[top]]
        fc = np.broadcast_to(f[:, None], P.shape).ravel()[top]
        wc = W.ravel()[top]
        df, dw = 1.0 / (ACROSS_SAMPLES + 1), (w[-1] - w[0]) / max(ALONG_SAMPLES - 1, 1)
        off = np.linspace(-1.0, 1.0, PEAK_GRID)
        of, ow = (a.ravel() for a in np.meshgrid(off, off, indexing="ij"))
        for _ in range(PEAK_ROUNDS):
            fp = np.clip(fc[:, None] + df * of[None, :], 0.0, 1.0).ravel()
            wp = np.clip(wc[:, None] + dw * ow[None, :], w[0], w[-1]).ravel()
            got, _, nn, uu, vv = left_at(fp, wp)
            got = np.where(np.all(np.isfinite(nn), axis=1), got, -np.inf)   # not a pole
            got = np.where(np.isfinite(got), got, -np.inf).reshape(len(top), -1)
            j = np.argmax(got, axis=1)
            fc, wc = fp.reshape(len(top), -1)[np.arange(len(top)), j], \
                wp.reshape(len(top), -1)[np.arange(len(top)), j]
            b = int(np.argmax(got[np.arange(len(top)), j]))
            if got[b, j[b]] > worst:
                worst = float(got[b, j[b]])
                worst_uv = (float(uu.reshape(len(top), -1)[b, j[b]]),
                            float(vv.reshape(len(top), -1)[b, j[b]]))
            df, dw = df / PEAK_SHRINK, dw / PEAK_SHRINK
    left = np.where(area > 0, left, np.nan)   # a pole's points: not measured
    return Strip(worst, worst_uv,
                 float(area[reached].sum()), float(area.sum()), np.stack([u, v], axis=1), left,
                 max(0.0, m0 - want[0], want[1] - m1))


#: Knot spans of an iso-scallop pass's B-spline (:class:`AcrossCurve`) over the region.
ACROSS_SPANS = 8
#: Samples over which the strip width of an iso-scallop step is taken at its smallest
#: (a CL's posture holds about one CL spacing either side of it).
WIDTH_WINDOW = 5
#: The step of an iso-scallop curve is at least this fraction of its smallest planned
#: step everywhere (its B-spline's control steps are kept positive: passes never cross).
MIN_STEP_FRACTION = 0.25


def next_scallop_curve(surface, direction, region, scallop, radius, side, prev, results,
                       lead, tilt):
    """The next iso-scallop pass beyond ``prev``: offset across the feed by the local
    strip width (beyond the paper: a constant-scallop step), fitted as a B-spline.

    At ``ALONG_SAMPLES`` points of the previous pass the strip width
    :func:`~camkit.toolpath.stepover.strip_width` is taken with that pass's own planned
    posture there (its CLs' lead and tilt, interpolated; the default ``lead``, ``tilt``
    if it was not planned, and beyond the ends of its pieces) and the surface's normal
    curvature across its feed, at ``FIRST_GUESS_FRACTION`` of it and its smallest over
    ``WIDTH_WINDOW`` samples, then turned into a step of the fixed parameter
    ``dp = width / |S_p x T|``. The step is fitted by least squares as a cubic B-spline
    on ``ACROSS_SPANS`` spans, its control steps kept at least ``MIN_STEP_FRACTION`` of
    the smallest ``dp`` (the passes never cross), and scaled down wherever it overshoots
    ``dp``; the curve's control values are clipped to the region (a B-spline lies within
    its control values' range).

    Parameters
    ----------
    surface : Surface
    direction : str
    region : ((u0, u1), (v0, v1))
    scallop, radius : float
    side : float
    prev : float or AcrossCurve
        The previous pass's fixed parameter.
    results : list of PassResult
        The previous pass as planned (its pieces; empty: skipped, the default posture is
        used).
    lead, tilt : float
        Default posture, degrees.

    Returns
    -------
    AcrossCurve or None
        None where the previous pass already lies on the region's far edge.
    """
    from scipy.interpolate import make_lsq_spline
    from scipy.ndimage import minimum_filter1d

    (pa, pb), (wa, wb) = region if direction == "v" else region[::-1]
    s = np.linspace(wa, wb, ALONG_SAMPLES)
    template = prev if isinstance(prev, AcrossCurve) else \
        AcrossCurve.constant(prev, (wa, wb), ACROSS_SPANS)
    p = template(s)
    lead_s, tilt_s = np.full_like(s, lead), np.full_like(s, tilt)
    for r in results:
        sc = r.cls.uv[:, 1 if direction == "v" else 0]
        order = np.argsort(sc)
        on = (s >= sc.min()) & (s <= sc.max())
        lead_s[on] = np.interp(s[on], sc[order], r.cls.lead[order])
        tilt_s[on] = np.interp(s[on], sc[order], r.cls.tilt[order])
    with np.errstate(divide="ignore", invalid="ignore"):  # a pole: no normal, no speed
        kappa, speed = _cross_feed(surface, direction, p, s, side, template(s, 1))
        width = strip_width(scallop, radius, lead_s, tilt_s, kappa)
        dp = FIRST_GUESS_FRACTION * width / speed
    ok = np.isfinite(dp) & (dp > 0)
    if not ok.any():
        raise ValueError(f"the iso-scallop pass beyond {direction}~{float(template(0.5 * (wa + wb))):g} "
                         f"is degenerate along its whole length")
    dp = np.interp(s, s[ok], dp[ok])
    dp = minimum_filter1d(dp, WIDTH_WINDOW, mode="nearest")
    step = make_lsq_spline(s, dp, template.knots, k=ACROSS_DEGREE).c
    step = np.maximum(step, MIN_STEP_FRACTION * dp.min())
    over = float(np.max(template.with_coefficients(step)(s) / dp))
    if over > 1.0:
        step = step / over
    if np.all(template.coefficients >= pb):
        return None
    return trimmed(template.with_coefficients(np.minimum(template.coefficients + step, pb)),
                   (pa, pb), (wa, wb), radius, surface, direction)


#: A curved pass is trimmed where it lies within this fraction of the region's width of
#: its far edge (the edge's own pass cuts there).
EDGE_GAP = 1e-3
#: Samples along a curved pass at which its trim is decided.
TRIM_SAMPLES = 257


def trimmed(curve, across_range, along_range, radius, surface, direction):
    """``curve`` with its ``span`` cut back at either end where it runs within
    ``EDGE_GAP`` of the far edge ``across_range[1]`` (the region's last pass cuts
    there); None where nothing longer than a cutter diameter remains. A curve that
    touches the edge only inside its span keeps its whole span.
    """
    pa, pb = across_range
    s = np.linspace(*along_range, TRIM_SAMPLES)
    inside = pb - curve(s) > EDGE_GAP * (pb - pa)
    if not inside.any():
        return None
    idx = np.flatnonzero(inside)
    i0, i1 = int(idx[0]), int(idx[-1])
    if not inside[i0:i1 + 1].all() or (i0 == 0 and i1 == len(s) - 1):
        return curve.with_coefficients(curve.coefficients)
    span = (float(s[max(i0 - 1, 0)]), float(s[min(i1 + 1, len(s) - 1)]))
    piece = curve.with_coefficients(curve.coefficients, span)
    if curve_length(PassCurve(surface, direction, 0.0, 1.0, across=piece)) < 2.0 * radius:
        return None
    return piece


def blend_curves(a, b, f):
    """The pass a fraction ``f`` of the way from ``a`` to ``b`` (floats or
    :class:`AcrossCurve` on the same knots): an inserted pass of a finish."""
    if isinstance(a, AcrossCurve) or isinstance(b, AcrossCurve):
        tmpl = a if isinstance(a, AcrossCurve) else b
        ca = a.coefficients if isinstance(a, AcrossCurve) else np.full_like(tmpl.coefficients, a)
        cb = b.coefficients if isinstance(b, AcrossCurve) else np.full_like(tmpl.coefficients, b)
        return tmpl.with_coefficients((1.0 - f) * ca + f * cb)
    return float(a) + f * (float(b) - float(a))


def blend_trimmed(a, b, f, across_range, along_range, radius, surface, direction):
    """:func:`blend_curves`, a curved result trimmed at the far edge as :func:`trimmed`
    (None: nothing left to cut beside the edge's pass)."""
    c = blend_curves(a, b, f)
    if isinstance(c, AcrossCurve):
        return trimmed(c, across_range, along_range, radius, surface, direction)
    return c
