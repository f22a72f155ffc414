"""Piecewise rational Bezier motions: Bezier curves in dual-quaternion space (Eqs. 6-7).

A segment ``Q(t) = sum_i B_i^n(t) D_i`` of dual quaternions moves every point ``X`` of
the cutter frame on the rational curve ``H(Q(t)) X = sum_k B_k^{2n}(t) [H_k] X`` of
degree ``2n`` (Eq. 7), with

    [H_k] = sum_{i+j=k} C(n,i) C(n,j) / C(2n,k) Hsym(D_i, D_j)

(MOTION_MATH.md section 2). :meth:`RationalMotion.h_controls` returns these matrices,
so the trajectory of any cutter point is known exactly, not sampled.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.errors import MotionError
from camkit.geometry import dualquat as dqm
from camkit.motion.bezier import bernstein, bernstein_to_power, binomials, de_casteljau_split

__all__ = ["RationalMotion", "MIN_WEIGHT_RATIO"]

#: A motion whose weight ``|q(t)|^2`` falls below this fraction of its largest value
#: on a segment is refused: the pose there is numerically undefined (MOTION_MATH.md 3e).
MIN_WEIGHT_RATIO = 1e-3


@dataclass(frozen=True, eq=False)
class RationalMotion:
    """A piecewise Bezier curve of dual quaternions.

    Parameters
    ----------
    knots : (L + 1,) ndarray
        Strictly increasing global parameters ``x_0 < ... < x_L`` of the segment ends.
    control : (L, n + 1, 8) ndarray
        Control dual quaternions of each segment (degree ``n``); segment ``i`` is used
        on ``[knots[i], knots[i+1]]`` with local ``t = (x - knots[i]) / (knots[i+1] - knots[i])``.
    """

    knots: np.ndarray
    control: np.ndarray

    def __post_init__(self):
        knots = np.asarray(self.knots, dtype=float)
        control = np.asarray(self.control, dtype=float)
        if control.ndim != 3 or control.shape[2] != 8 or control.shape[1] < 2:
            raise MotionError(f"motion control must have shape (L, n+1, 8), got {control.shape}")
        if knots.shape != (control.shape[0] + 1,) or np.any(np.diff(knots) <= 0):
            raise MotionError("motion knots must be strictly increasing, one more than segments")
        if not (np.all(np.isfinite(knots)) and np.all(np.isfinite(control))):
            raise MotionError("motion knots and control dual quaternions must be finite")
        object.__setattr__(self, "knots", knots)
        object.__setattr__(self, "control", control)

    # ------------------------------------------------------------------ structure
    @property
    def degree(self) -> int:
        """Degree ``n`` of every segment in dual-quaternion space."""
        return self.control.shape[1] - 1

    @property
    def n_segments(self) -> int:
        return self.control.shape[0]

    @property
    def domain(self) -> tuple[float, float]:
        return float(self.knots[0]), float(self.knots[-1])

    def locate(self, x):
        """Segment index and local parameter of global parameters.

        Parameters
        ----------
        x : (...) array_like
            Global parameters, clamped to the domain.

        Returns
        -------
        seg : (...) int ndarray
        t : (...) float ndarray in ``[0, 1]``
        """
        x = np.clip(np.asarray(x, dtype=float), self.knots[0], self.knots[-1])
        seg = np.clip(np.searchsorted(self.knots, x, side="right") - 1, 0, self.n_segments - 1)
        t = (x - self.knots[seg]) / (self.knots[seg + 1] - self.knots[seg])
        return seg, t

    # ------------------------------------------------------------------ evaluation
    def _power_coefficients(self):
        """Per-segment power-basis coefficients ``(L, n + 1, 8)``: ``Q(t) = sum_j c_j t^j``."""
        return np.einsum("ji,lic->ljc", bernstein_to_power(self.degree), self.control)

    def dual_quaternions(self, x):
        """Raw (not normalised) dual quaternions ``Q(x)`` at global parameters.

        Horner evaluation of the power form, vectorised over ``x``.

        Parameters
        ----------
        x : (...) array_like

        Returns
        -------
        (..., 8) ndarray
        """
        seg, t = self.locate(x)
        coef = self._power_coefficients()
        out = coef[seg, self.degree]
        for j in range(self.degree - 1, -1, -1):
            out = out * t[..., None] + coef[seg, j]
        return out

    def poses(self, x):
        """Unit, Study-conform dual quaternions at ``x``: ``(...) -> (..., 8)``."""
        return dqm.dq_normalize(self.dual_quaternions(x))

    def matrices(self, x):
        """Rigid 4x4 cutter-to-workpiece matrices at ``x``: ``(...) -> (..., 4, 4)``."""
        return dqm.dq_to_matrix(self.dual_quaternions(x))

    def transform(self, x, points):
        """Workpiece positions of cutter-frame ``points`` at ``x`` (Eq. 5).

        ``x`` (...) and ``points`` (..., 3) broadcast; returns (..., 3).
        """
        return dqm.dq_transform_points(self.dual_quaternions(x), points)

    def tip_axis(self, x):
        """CL points and unit tool axes at ``x``.

        Returns
        -------
        tip : (..., 3) ndarray
            The image of the cutter-frame origin, ``2 vec(q0 q*) / |q|^2``.
        axis : (..., 3) ndarray
            The image of ``+Z``: third column of ``R(q)``.
        """
        dq = self.dual_quaternions(x)
        q1, q2, q3, q4, p1, p2, p3, p4 = np.moveaxis(dq, -1, 0)
        n = q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4
        # tip = 2 vec(q0 q*) / |q|^2 = 2 (q4 p_v - p4 q_v - p_v x q_v) / |q|^2
        tip = np.stack([q4 * p1 - p4 * q1 - (p2 * q3 - p3 * q2),
                        q4 * p2 - p4 * q2 - (p3 * q1 - p1 * q3),
                        q4 * p3 - p4 * q3 - (p1 * q2 - p2 * q1)], axis=-1) * (2.0 / n)[..., None]
        axis = np.stack([2 * (q1 * q3 + q2 * q4), 2 * (q2 * q3 - q1 * q4),
                         q4 * q4 - q1 * q1 - q2 * q2 + q3 * q3], axis=-1) / n[..., None]
        return tip, axis

    # ------------------------------------------------------------------ exact forms
    def h_controls(self):
        """The matrices ``[H_k]`` of Eq. (7) for every segment.

        Returns
        -------
        (L, 2n + 1, 4, 4) ndarray
            ``H(Q(t)) = sum_k B_k^{2n}(t) [H_k]`` on each segment.
        """
        n = self.degree
        d = self.control
        pair = dqm.h_polar(d[:, :, None, :], d[:, None, :, :])  # (L, n+1, n+1, 4, 4)
        bn = binomials(n)
        b2n = binomials(2 * n)
        i = np.arange(n + 1)
        coef = bn[:, None] * bn[None, :] / b2n[i[:, None] + i[None, :]]
        out = np.zeros((self.n_segments, 2 * n + 1, 4, 4))
        for a in range(n + 1):
            for b in range(n + 1):
                out[:, a + b] += coef[a, b] * pair[:, a, b]
        return out

    def trajectory_controls(self, point):
        """Exact rational Bezier control points of the trajectory of a cutter-frame point.

        Parameters
        ----------
        point : (3,) or (4,) array_like
            Cutter-frame point (Cartesian, or homogeneous ``(x, y, z, p4)``).

        Returns
        -------
        (L, 2n + 1, 4) ndarray
            Homogeneous control points ``[H_k] P`` per segment (weights in the last
            column; they can be negative although ``w(t) > 0``, MOTION_MATH.md 2).
        """
        p = np.asarray(point, dtype=float)
        if p.shape == (3,):
            p = np.append(p, 1.0)
        return np.einsum("lkij,j->lki", self.h_controls(), p)

    def min_weight(self):
        """Smallest ``|q(t)|^2 / max(|q(0)|^2, |q(1)|^2)`` on each segment, exactly.

        ``|q(t)|^2`` is a polynomial of degree ``2n`` with Bernstein coefficients
        ``[H_k]_44``; its minimum on ``[0, 1]`` is taken at an end or at a real root of
        its derivative.

        Returns
        -------
        (L,) ndarray
        """
        w = self.h_controls()[:, :, 3, 3]  # Bernstein coefficients (L, 2n+1)
        m = 2 * self.degree
        ts = np.linspace(0.0, 1.0, 4 * m + 1)
        basis = bernstein(m, ts)
        out = np.empty(self.n_segments)
        for seg in range(self.n_segments):  # per segment: L is small, np.roots is scalar
            wt = basis @ w[seg]
            deriv = m * np.diff(w[seg])
            power = np.polynomial.polynomial.Polynomial(
                bernstein_to_power(m - 1) @ deriv).roots()
            real = power.real[(np.abs(power.imag) < 1e-12) & (power.real > 0) & (power.real < 1)]
            cand = np.concatenate([wt, bernstein(m, real) @ w[seg]]) if real.size else wt
            out[seg] = cand.min() / max(w[seg, 0], w[seg, -1])
        return out

    def check_weights(self, ratio=MIN_WEIGHT_RATIO):
        """Raise :class:`MotionError` if some segment's weight comes near zero."""
        mw = self.min_weight()
        bad = np.flatnonzero(mw < ratio)
        if bad.size:
            s = int(bad[0])
            raise MotionError(
                f"rational motion is near-singular on segment {s} "
                f"[{self.knots[s]:.6g}, {self.knots[s + 1]:.6g}]: |q(t)|^2 falls to "
                f"{mw[s]:.3g} of its value at the segment ends (limit {ratio:g}); poses there "
                f"are undefined")
        return mw

    def split(self, x):
        """The same motion with an extra knot at global parameter ``x`` (de Casteljau)."""
        seg, t = self.locate(x)
        seg, t = int(seg), float(t)
        if t <= 0.0 or t >= 1.0:
            return self
        left, right = de_casteljau_split(self.control[seg], t)
        control = np.concatenate([self.control[:seg], left[None], right[None],
                                  self.control[seg + 1:]])
        knots = np.insert(self.knots, seg + 1, float(x))
        return RationalMotion(knots, control)

