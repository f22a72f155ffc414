"""The surface swept by the cutter's bottom circle under a rational motion (Eqs. 8-9).

In the cutter frame the bottom circle of radius ``r`` is two rational quadratic half
circles (Eq. 8)::

    C(s) = sum_l B_l^2(s) P_l,  P_0 = (r, 0, 0, 1), P_1 = (0, -+r, 0, 0), P_2 = (-r, 0, 0, 1)

(``-r``: the half ``C1`` with ``y <= 0``; ``+r``: ``C2`` with ``y >= 0``). ``s = 0`` is the
CC point ``(r, 0, 0)``. Under the motion each half sweeps the rational tensor-product
surface (Eq. 9)::

    S(s, t) = sum_l sum_k B_l^2(s) B_k^{2n}(t) S_lk,   S_lk = [H_k] P_l

of degree ``(2, 2n)`` per motion segment: the paper's type-II surface.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.motion.bezier import bernstein, bernstein_derivative
from camkit.motion.rational_motion import RationalMotion

__all__ = ["SweptCircle", "HALVES"]

#: The two half circles of the bottom rim: name -> sign of ``y`` on it.
HALVES = {"lower": -1.0, "upper": +1.0}


def circle_net(radius, half="lower"):
    """Homogeneous control points ``(3, 4)`` of a rational quadratic half circle (Eq. 8)."""
    sign = HALVES[half]
    return np.array([[radius, 0.0, 0.0, 1.0], [0.0, sign * radius, 0.0, 0.0],
                     [-radius, 0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class SweptCircle:
    """Exact swept surface of one half of the bottom circle.

    Attributes
    ----------
    knots : (L + 1,) ndarray
        The motion's knots; patch ``i`` spans ``[knots[i], knots[i+1]]`` in ``t``.
    net : (L, 3, 2n + 1, 4) ndarray
        Homogeneous control points ``S_lk`` of each patch (row ``l = 1`` has weight 0).
    radius : float
    half : str
        ``"lower"`` (C1) or ``"upper"`` (C2).
    """

    knots: np.ndarray
    net: np.ndarray
    radius: float
    half: str

    @classmethod
    def from_motion(cls, motion: RationalMotion, radius: float, half: str = "lower"):
        """Build the patches ``S_lk = [H_k] P_l`` of Eq. (9)."""
        h = motion.h_controls()                      # (L, 2n+1, 4, 4)
        net = np.einsum("lkij,pj->lpki", h, circle_net(radius, half))
        return cls(motion.knots, net, float(radius), half)

    @property
    def degree(self) -> tuple[int, int]:
        """``(2, 2n)``."""
        return 2, self.net.shape[2] - 1

    def _homogeneous(self, seg, s, t, ds=0, dt=0):
        m = self.net.shape[2] - 1
        bs = bernstein_derivative(2, s, ds)         # (..., 3)
        bt = bernstein_derivative(m, t, dt)         # (..., 2n+1)
        return np.einsum("...l,...k,...lkc->...c", bs, bt, self.net[seg])

    def evaluate(self, seg, s, t, derivatives=False):
        """Points (and first partials) of the swept surface.

        Parameters
        ----------
        seg : (...) int array_like
            Patch (motion segment) index.
        s : (...) array_like
            Circle parameter; ``[0, 1]`` is the half circle from the CC point.
        t : (...) array_like
            Local motion parameter in ``[0, 1]`` (global ``x = knots[seg] + t dx``).
        derivatives : bool
            Also return ``dS/ds`` and ``dS/dt`` (per unit local ``t``), by the quotient
            rule on the homogeneous hodographs: ``x_* = (N_* - W_* x) / W``.

        Returns
        -------
        point : (..., 3) ndarray
        ds, dt : (..., 3) ndarray, only when ``derivatives``
        """
        seg = np.asarray(seg)
        s = np.asarray(s, dtype=float)
        t = np.asarray(t, dtype=float)
        seg, s, t = np.broadcast_arrays(seg, s, t)
        m = self.net.shape[2] - 1
        net = self.net[seg]                                            # (..., 3, 2n+1, 4)
        # the t contraction first (of the basis and, for derivatives, its derivative)
        along = np.einsum("...k,...lkc->...lc", bernstein(m, t), net)   # (..., 3, 4)
        bs = bernstein(2, s)
        n = np.einsum("...l,...lc->...c", bs, along)
        w = n[..., 3:]
        x = n[..., :3] / w
        if not derivatives:
            return x
        ns = np.einsum("...l,...lc->...c", bernstein_derivative(2, s, 1), along)
        nt = np.einsum("...l,...lc->...c", bs,
                       np.einsum("...k,...lkc->...lc", bernstein_derivative(m, t, 1), net))
        xs = (ns[..., :3] - ns[..., 3:] * x) / w
        xt = (nt[..., :3] - nt[..., 3:] * x) / w
        return x, xs, xt

    def weight(self, seg, s, t):
        """Weight ``W(s, t) = ((1-s)^2 + s^2) |q(t)|^2 > 0`` of the patch."""
        return self._homogeneous(np.asarray(seg), np.asarray(s, float), np.asarray(t, float))[..., 3]

    def cc_curve_controls(self):
        """Homogeneous controls ``(L, 2n + 1, 4)`` of the CC-point curve ``P(0, t)`` (Eq. 13)."""
        return self.net[:, 0]

