"""Curvature-adaptive CC points along a pass (paper section 4.1.1, Eqs. 11-12).

From the current CC point ``C_i = C(w_i)``:

1. the step length of Eq. (11), ``L_i = sqrt((8 tau - 4 tau^2 kappa) / kappa)``, the exact
   chord of a circle of radius ``1 / kappa`` with sagitta ``tau`` (``kappa = |kappa_n|``,
   the normal curvature along the feed); for ``kappa -> 0`` it is capped at ``max_step``;
2. the parameter step of Eq. (12), ``dw = L_i / (C'(w_i) . X_L) = L_i / |C'(w_i)|``;
3. the chord-deviation check: the largest distance ``d`` of ``C(w), w_i <= w <= w_i + dw``
   from the chord ``C(w_i) C(w_i + dw)`` must be ``<= tau`` (to a relative ``CHORD_SLACK``,
   so that the exact step on a circle is kept); otherwise ``dw`` shrinks by
   ``SHRINK_SAFETY sqrt(tau / d)`` (the sagitta grows as the square of the chord), but
   never below ``MIN_SHRINK``, until it is.

The last CC point is the domain end.
"""
from __future__ import annotations

import numpy as np

__all__ = ["cc_parameters", "chord_deviation", "curve_length"]

#: Smallest factor by which a parameter step whose chord deviation exceeds tau shrinks.
MIN_SHRINK = 0.1
#: Safety factor of the square-root shrink.
SHRINK_SAFETY = 0.98
#: Relative slack of the chord-deviation test (round-off on an exact circle step).
CHORD_SLACK = 1e-9
#: Points per step at which the chord deviation is measured.
CHORD_SAMPLES = 24
#: A final step shorter than this fraction of the previous one is merged into it.
MIN_LAST_FRACTION = 0.25
#: Minimum number of CC points on a pass with zero curvature.
MIN_CC_PER_PASS = 3


def chord_deviation(curve, w0, w1, samples=CHORD_SAMPLES):
    """Max distance of ``C(w), w0 <= w <= w1`` from the chord ``C(w0) C(w1)``."""
    ws = np.linspace(w0, w1, samples + 1)
    pts = curve.points(ws)
    a, b = pts[0], pts[-1]
    ab = b - a
    t = np.clip((pts - a) @ ab / max(ab @ ab, np.finfo(float).tiny), 0.0, 1.0)
    return float(np.max(np.linalg.norm(pts - (a + t[:, None] * ab), axis=1)))


def curve_length(curve, samples=256):
    """Length of a pass curve over its domain (a poly-line of ``samples`` chords)."""
    w = np.linspace(*curve.domain, samples + 1)
    return float(np.sum(np.linalg.norm(np.diff(curve.points(w), axis=0), axis=1)))


def cc_parameters(curve, tau, max_step=None):
    """Running parameters of the CC points of one pass.

    Parameters
    ----------
    curve : PassCurve
    tau : float
        Fitting tolerance ``tau`` of the search (``cc_tolerance``), model units.
    max_step : float, optional
        Cap of ``L_i`` where the curvature vanishes; default the curve length over
        ``MIN_CC_PER_PASS - 1``.

    Returns
    -------
    (m,) ndarray
        Increasing parameters, the first and last at the ends of the domain.
    """
    w_start, w_end = curve.domain
    if max_step is None:
        max_step = curve_length(curve) / (MIN_CC_PER_PASS - 1)
    ws = [w_start]
    w = w_start
    while w < w_end:
        _, dw_vec, _, _ = curve.derivatives(np.array(w))
        kappa = abs(float(curve.feed_curvature(np.array(w))))
        if kappa * tau < 2.0 and kappa > 0:  # Eq. (11); beyond 2 tau > diameter, no chord
            step_len = np.sqrt((8 * tau - 4 * tau * tau * kappa) / kappa)
        else:
            step_len = max_step if kappa == 0 else 2 * tau
        step_len = min(step_len, max_step)
        dw = step_len / max(np.linalg.norm(dw_vec), np.finfo(float).tiny)  # Eq. (12)
        dw = min(dw, w_end - w)
        dev = chord_deviation(curve, w, w + dw)
        while dev > tau * (1 + CHORD_SLACK):
            dw *= max(MIN_SHRINK, SHRINK_SAFETY * np.sqrt(tau / dev))
            dev = chord_deviation(curve, w, w + dw)
        w_next = w + dw
        if (w_end - w_next < MIN_LAST_FRACTION * dw
                and chord_deviation(curve, w, w_end) <= tau * (1 + CHORD_SLACK)):
            w_next = w_end
        ws.append(w_next)
        w = w_next
    return np.array(ws)
