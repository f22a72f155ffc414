"""C2 cubic interpolation of cutter poses in dual-quaternion space (paper section 4.2).

Given poses ``Q_0..Q_L`` (unit, Study-conform, sign-aligned) at knots
``x_0 < ... < x_L``, find the piecewise cubic Bezier curve of dual quaternions that is
C2 and passes through every ``Q_i`` (so the motion passes exactly through every CL,
since ``H`` is homogeneous). We solve for the Hermite tangents ``m_i`` (MOTION_MATH.md
section 3)::

    D_i m_{i-1} + 2 (D_{i-1} + D_i) m_i + D_{i-1} m_{i+1}
        = 3 [D_i (Q_i - Q_{i-1}) / D_{i-1} + D_{i-1} (Q_{i+1} - Q_i) / D_i]

and the segment ``i`` has Bezier points ``Q_i, Q_i + D_i m_i / 3, Q_{i+1} - D_i m_{i+1} / 3,
Q_{i+1}``. This is the same curve as the paper's control dual quaternions
``d_{-1}..d_{L+1}`` in Farin's B-spline form.

End conditions: ``"bessel"`` (default; the end tangent of the parabola through the
first / last three poses, which keeps the fourth-order accuracy at the ends that the
``"natural"`` condition loses) or ``"natural"`` (zero second derivative).

Knot parametrisation (:func:`pose_knots`): the CL chord length plus a characteristic
length times the rotation angle between consecutive poses. Both terms are invariant
under a change of the world frame; the rotation term also under a change of tool frame.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import solve_banded

from camkit import options
from camkit.errors import MotionError
from camkit.geometry import dualquat as dqm
from camkit.motion.rational_motion import RationalMotion

__all__ = ["interpolate_poses", "pose_knots", "END_CONDITIONS"]

#: Re-exported from :mod:`camkit.options`.
END_CONDITIONS = options.END_CONDITIONS


def pose_knots(dq, characteristic_length):
    """Knots from CL chord length plus ``characteristic_length`` times the rotation angle.

    Parameters
    ----------
    dq : (m, 8) array_like
        Poses (any representative).
    characteristic_length : float
        Length (model units) that converts a rotation angle (radians) into a distance;
        camkit uses the cutter radius.

    Returns
    -------
    (m,) ndarray
        ``x_0 = 0``, ``x_{i+1} - x_i = |d_{i+1} - d_i| + c * angle(q_i, q_{i+1})``.
    """
    dq = dqm.align_signs(dqm.dq_normalize(dq))
    d = dqm.dq_translation(dq)
    q = dq[:, :4]
    cos_half = np.clip(np.abs(np.sum(q[1:] * q[:-1], axis=1)), 0.0, 1.0)
    angle = 2.0 * np.arccos(cos_half)
    step = np.linalg.norm(np.diff(d, axis=0), axis=1) + characteristic_length * angle
    return np.concatenate([[0.0], np.cumsum(step)])


def interpolate_poses(dq, knots, end_condition=options.OPERATION_DEFAULTS["end_condition"]):
    """The C2 piecewise cubic rational motion through the given poses.

    Parameters
    ----------
    dq : (m, 8) array_like, m >= 2
        Poses; normalised and sign-aligned here (the motion between poses depends on
        the representative, MOTION_MATH.md 3d, so camkit fixes unit, Study-conform,
        aligned ones).
    knots : (m,) array_like
        Strictly increasing parameters of the poses.
    end_condition : {"bessel", "natural"}

    Returns
    -------
    RationalMotion
        ``m - 1`` cubic segments with ``motion.poses(knots[i]) == Q_i``.
    """
    q = dqm.align_signs(dqm.dq_normalize(np.asarray(dq, dtype=float)))
    x = np.asarray(knots, dtype=float)
    m = len(q)
    if m < 2 or x.shape != (m,):
        raise MotionError(f"need at least 2 poses and one knot per pose, got {m} poses, "
                          f"knots of shape {x.shape}")
    if np.any(np.diff(x) <= 0):
        raise MotionError("pose knots must be strictly increasing (two CLs coincide)")
    if end_condition not in END_CONDITIONS:
        raise MotionError(f"end condition {end_condition!r} is not one of {END_CONDITIONS}")
    h = np.diff(x)
    slopes = np.diff(q, axis=0) / h[:, None]  # (m-1, 8)
    if m == 2:
        tangents = np.vstack([slopes[0], slopes[0]])
    else:
        tangents = _solve_tangents(q, h, slopes, end_condition)
    control = np.stack([q[:-1], q[:-1] + h[:, None] * tangents[:-1] / 3.0,
                        q[1:] - h[:, None] * tangents[1:] / 3.0, q[1:]], axis=1)
    return RationalMotion(x, control)


def _bessel_ends(q, h):
    """End tangents of the parabolas through the first and last three poses."""
    h0, h1 = h[0], h[1]
    m0 = (-(2 * h0 + h1) / (h0 * (h0 + h1)) * q[0] + (h0 + h1) / (h0 * h1) * q[1]
          - h0 / (h1 * (h0 + h1)) * q[2])
    g0, g1 = h[-1], h[-2]  # mirrored at the far end
    mL = ((2 * g0 + g1) / (g0 * (g0 + g1)) * q[-1] - (g0 + g1) / (g0 * g1) * q[-2]
          + g0 / (g1 * (g0 + g1)) * q[-3])
    return m0, mL


def _solve_tangents(q, h, slopes, end_condition):
    """Tridiagonal C2 system for the Hermite tangents ``(m, 8)``."""
    m = len(q)
    ab = np.zeros((3, m))  # banded: ab[0, j+1] super, ab[1, j] diag, ab[2, j-1] sub
    rhs = np.zeros((m, 8))
    i = np.arange(1, m - 1)
    ab[1, i] = 2 * (h[i - 1] + h[i])
    ab[0, i + 1] = h[i - 1]      # coefficient of m_{i+1} in row i
    ab[2, i - 1] = h[i]          # coefficient of m_{i-1} in row i
    rhs[i] = 3 * (h[i, None] * slopes[i - 1] + h[i - 1, None] * slopes[i])
    if end_condition == "natural":
        ab[1, 0], ab[0, 1] = 2.0, 1.0
        rhs[0] = 3 * slopes[0]
        ab[1, m - 1], ab[2, m - 2] = 2.0, 1.0
        rhs[m - 1] = 3 * slopes[-1]
    else:  # bessel: end tangents given
        m0, mL = _bessel_ends(q, h)
        ab[1, 0], ab[0, 1] = 1.0, 0.0
        rhs[0] = m0
        ab[1, m - 1], ab[2, m - 2] = 1.0, 0.0
        rhs[m - 1] = mL
    return solve_banded((1, 1), ab, rhs)
