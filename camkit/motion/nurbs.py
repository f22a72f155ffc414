"""Exact NURBS curves of cutter-point trajectories, for export (``motion.json``).

Under a rational motion every cutter-frame point ``X`` moves on the piecewise rational
Bezier curve ``sum_k B_k^{2n}(t) [H_k] X`` (Eq. 7,
:meth:`~camkit.motion.rational_motion.RationalMotion.trajectory_controls`). Written as
one rational B-spline of degree ``2n`` over the motion's global parameter ``x``:

* each segment is a Bezier piece, so every interior knot has multiplicity ``2n`` (the
  curve is C0 there, as the motion is at least that);
* the homogeneous control points of a segment may all be scaled by one constant without
  changing the curve; each segment is scaled so that its first weight equals the last
  weight of the one before, so the shared end point is one control point;
* the Bernstein weights ``[H_k]_44 X`` can be negative although ``w(t) > 0``
  (MOTION_MATH.md 2). Many NURBS readers refuse non-positive weights, so a segment whose
  weights are not all positive is split in half (de Casteljau, exact) until they are:
  the weights of the pieces converge to the positive values of ``w(t)``.

The result is the trajectory itself (to rounding), not a fit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.errors import MotionError
from camkit.motion.bezier import de_casteljau_split
from camkit.motion.rational_motion import RationalMotion

__all__ = ["RationalBSpline", "trajectory_nurbs", "MAX_WEIGHT_SPLITS"]

#: Halvings of one segment at most while its weights are not all positive.
MAX_WEIGHT_SPLITS = 12
#: A weight counts as positive above this fraction of the segment's largest weight.
MIN_WEIGHT_FRACTION = 1e-9


@dataclass(frozen=True, eq=False)
class RationalBSpline:
    """A rational B-spline curve (NURBS) in 3-D.

    Attributes
    ----------
    degree : int
    knots : (m + degree + 1,) ndarray
        Clamped, non-decreasing.
    control_points : (m, 3) ndarray
        Cartesian control points.
    weights : (m,) ndarray
        Positive weights.
    """

    degree: int
    knots: np.ndarray
    control_points: np.ndarray
    weights: np.ndarray

    def evaluate(self, x) -> np.ndarray:
        """Points at parameters ``x (k,)``: ``(k, 3)`` (de Boor on the homogeneous net,
        via ``scipy.interpolate.BSpline``; parameters clamped to the knot range)."""
        from scipy.interpolate import BSpline

        x = np.clip(np.asarray(x, dtype=float), self.knots[0], self.knots[-1])
        h = np.column_stack([self.control_points * self.weights[:, None], self.weights])
        v = BSpline(self.knots, h, self.degree, extrapolate=False)(x)
        return v[:, :3] / v[:, 3:]


def _positive_pieces(ctrl: np.ndarray, x0: float, x1: float, depth: int = 0):
    """``[(x0, x1, ctrl (d + 1, 4))]``: the segment split until its weights are positive."""
    w = ctrl[:, 3]
    if np.all(w > MIN_WEIGHT_FRACTION * np.abs(w).max()):
        return [(x0, x1, ctrl)]
    if depth >= MAX_WEIGHT_SPLITS:
        raise MotionError(f"trajectory weights on [{x0:.6g}, {x1:.6g}] stay non-positive after "
                          f"{MAX_WEIGHT_SPLITS} halvings: the motion is near-singular there")
    left, right = de_casteljau_split(ctrl, 0.5)
    xm = 0.5 * (x0 + x1)
    return _positive_pieces(left, x0, xm, depth + 1) + _positive_pieces(right, xm, x1, depth + 1)


def trajectory_nurbs(motion: RationalMotion, point) -> RationalBSpline:
    """The exact trajectory of the cutter-frame ``point (3,)`` as one NURBS curve.

    Parameters
    ----------
    motion : RationalMotion
        Of degree ``n`` in dual-quaternion space.
    point : (3,) array_like
        Cutter-frame point (the tip is ``(0, 0, 0)``).

    Returns
    -------
    RationalBSpline
        Degree ``2n`` over the motion's parameter; see the module notes.
    """
    controls = motion.trajectory_controls(point)          # (L, 2n + 1, 4)
    d = controls.shape[1] - 1
    pieces = []
    for i in range(motion.n_segments):  # per segment: L is small, the splits are recursive
        pieces += _positive_pieces(controls[i], float(motion.knots[i]), float(motion.knots[i + 1]))
    homog = [pieces[0][2]]
    for _, _, ctrl in pieces[1:]:
        scaled = ctrl * (homog[-1][-1, 3] / ctrl[0, 3])   # same curve, matching end weight
        homog.append(scaled[1:])                          # its first point is the last one
    h = np.concatenate(homog)
    knots = np.concatenate([[pieces[0][0]] * (d + 1)]
                           + [[x1] * d for _, x1, _ in pieces[:-1]]
                           + [[pieces[-1][1]] * (d + 1)])
    return RationalBSpline(d, knots, h[:, :3] / h[:, 3:], h[:, 3].copy())
