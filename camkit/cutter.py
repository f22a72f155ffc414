"""The flat-end cutter and the sample points that stand for it in the exact checks.

Cutter frame (FORMATS.md section 1): origin at the CL point (centre of the flat
bottom), ``+Z`` the tool axis, the solid is ``0 <= z <= L, x^2 + y^2 <= r^2`` and the CC
point is the rim point ``(r, 0, 0)``.

The paper (section 4.1.2) reduces the bottom face and the cylindrical side to "a limited
number of circles" and checks each against the design surface; :meth:`FlatEndCutter.bottom_points`
and :meth:`FlatEndCutter.side_points` are those circles, sampled.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FlatEndCutter"]


@dataclass(frozen=True)
class FlatEndCutter:
    """A flat-end mill.

    Attributes
    ----------
    radius : float
        ``r``, model units.
    length : float
        ``L``: flute plus shank length of the solid cylinder that may touch the part only
        with its bottom.
    """

    radius: float
    length: float

    def __post_init__(self):
        if not (self.radius > 0 and self.length > 0):
            raise ValueError("cutter radius and length must be positive")

    @property
    def diameter(self) -> float:
        return 2.0 * self.radius

    def rim_points(self, n=64):
        """``n`` points of the bottom circle, angle 0 at the CC point: ``(n, 3)``."""
        th = 2 * np.pi * np.arange(n) / n
        return np.stack([self.radius * np.cos(th), self.radius * np.sin(th), np.zeros(n)], axis=1)

    def bottom_points(self, n_rim=64, n_rings=4):
        """The bottom face as concentric circles (paper Fig. 5a), rim first: ``(m, 3)``.

        Ring ``k`` of ``n_rings`` (radius ``r k / n_rings``) has ``ceil(n_rim k / n_rings)``
        points; the centre is included.
        """
        pts = [self.rim_points(n_rim)]
        for k in range(n_rings - 1, 0, -1):
            n = max(8, int(np.ceil(n_rim * k / n_rings)))
            th = 2 * np.pi * (np.arange(n) + 0.5 * (k % 2)) / n
            rho = self.radius * k / n_rings
            pts.append(np.stack([rho * np.cos(th), rho * np.sin(th), np.zeros(n)], axis=1))
        pts.append(np.zeros((1, 3)))
        return np.concatenate(pts)

    def side_points(self, n_around=24, n_levels=8):
        """The cylindrical side as circles (paper Fig. 6a): ``(n_levels * n_around, 3)``.

        Circle ``k = 1..n_levels`` is at ``z_k = L (k / n_levels)^2``: dense near the bottom,
        where the side meets the part first; the rim (``z = 0``) belongs to the bottom.
        """
        z = self.length * (np.arange(1, n_levels + 1) / n_levels) ** 2
        th = 2 * np.pi * np.arange(n_around) / n_around
        zz, tt = np.meshgrid(z, th, indexing="ij")
        return np.stack([self.radius * np.cos(tt).ravel(), self.radius * np.sin(tt).ravel(),
                         zz.ravel()], axis=1)
