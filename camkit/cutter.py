"""The flat-end cutter and the sample points that stand for it in the exact checks.

Cutter frame (FORMATS.md section 1): origin at the CL point (centre of the flat
bottom), ``+Z`` the tool axis, the solid is ``0 <= z <= L, x^2 + y^2 <= r^2`` and the CC
point is the rim point ``(r, 0, 0)``.

The paper (section 4.1.2) reduces the bottom face and the cylindrical side to "a limited
number of circles" and checks each against the design surface; :meth:`FlatEndCutter.bottom_points`
and :meth:`FlatEndCutter.side_points` are those circles, sampled.

A :class:`Holder` sits on top of the cutter (``cutter.length`` is then the stick-out):
a cylinder or a cone frustum from ``z = L`` to ``z = L + H``, never to touch the part;
:meth:`FlatEndCutter.holder_points` are its circles and :meth:`FlatEndCutter.depth_inside`
the depth of points inside the whole tool (cutter and holder).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FlatEndCutter", "Holder", "HOLDER_AROUND", "HOLDER_LEVELS", "HOLDER_RINGS"]

#: Sample circles of a holder: points around per cutter-radius of circumference (times
#: ``2 pi``), circles up its side, and rings across its bottom annulus and top face.
HOLDER_AROUND = 24
HOLDER_LEVELS = 8
HOLDER_RINGS = 3


@dataclass(frozen=True)
class Holder:
    """A tool holder: a cylinder or cone frustum on top of the cutter (model units).

    Attributes
    ----------
    radius : float
        ``R``: radius at its bottom face (where the cutter leaves it).
    length : float
        ``H``: its height along the tool axis.
    top_radius : float
        ``R_top``: radius at its top (``== radius``: a cylinder).
    """

    radius: float
    length: float
    top_radius: float

    def __post_init__(self):
        if not (self.radius > 0 and self.length > 0 and self.top_radius > 0):
            raise ValueError("holder radius, top radius and length must be positive")

    @property
    def max_radius(self) -> float:
        return max(self.radius, self.top_radius)

    @property
    def is_cylinder(self) -> bool:
        return self.top_radius == self.radius



@dataclass(frozen=True)
class FlatEndCutter:
    """A flat-end mill.

    Attributes
    ----------
    radius : float
        ``r``, model units.
    length : float
        ``L``: flute plus shank length of the solid cylinder that may touch the part only
        with its bottom (with a holder: the stick-out below it).
    holder : Holder or None
        The holder above the cutter (``L <= z <= L + H``), at least as wide as the cutter.
    """

    radius: float
    length: float
    holder: Holder | None = None

    def __post_init__(self):
        if not (self.radius > 0 and self.length > 0):
            raise ValueError("cutter radius and length must be positive")
        if self.holder is not None and min(self.holder.radius, self.holder.top_radius) < self.radius:
            raise ValueError(f"holder radius {min(self.holder.radius, self.holder.top_radius):g} "
                             f"is narrower than the cutter radius {self.radius:g}")

    @property
    def top(self) -> float:
        """Height of the top of the tool (cutter and holder) above the CL point."""
        return self.length + (self.holder.length if self.holder else 0.0)

    @property
    def max_radius(self) -> float:
        """Largest radius of the tool (cutter and holder)."""
        return max(self.radius, self.holder.max_radius) if self.holder else self.radius

    def holder_points(self):
        """The holder as circles in the cutter frame: rings across its bottom annulus
        (``z = L``, radii from ``r`` to ``R``), ``HOLDER_LEVELS`` circles up its side and
        rings across its top face; ``(m, 3)`` (empty without a holder). Each circle of
        radius ``rho`` has ``ceil(HOLDER_AROUND rho / r)`` points, the cutter side's
        spacing."""
        h = self.holder
        if h is None:
            return np.zeros((0, 3))
        base, top = self.length, self.length + h.length
        f = np.arange(1, HOLDER_RINGS + 1) / HOLDER_RINGS
        circles = [(self.radius + (h.radius - self.radius) * f, np.full(HOLDER_RINGS, base))]
        s = np.arange(1, HOLDER_LEVELS + 1) / HOLDER_LEVELS
        circles.append((h.radius + (h.top_radius - h.radius) * s, base + h.length * s))
        circles.append((h.top_radius * (1.0 - f[:-1]), np.full(HOLDER_RINGS - 1, top)))
        pts = []
        for rho, z in zip(np.concatenate([c[0] for c in circles]),
                          np.concatenate([c[1] for c in circles]), strict=True):
            n = max(8, int(np.ceil(HOLDER_AROUND * rho / self.radius)))
            th = 2 * np.pi * np.arange(n) / n
            pts.append(np.stack([rho * np.cos(th), rho * np.sin(th), np.full(n, z)], axis=1))
        pts.append(np.array([[0.0, 0.0, top]]))
        return np.concatenate(pts)

    def depth_inside(self, local):
        """How deep points ``local (..., 3)`` (cutter frame) lie inside the tool solid:
        ``(...,)``, positive inside the cutter or the holder, the distance to the nearest
        face of the part they are in (for the frustum's slanted side measured across the
        axis: at least the true distance to it; the sign is exact)."""
        local = np.asarray(local, dtype=float)
        rho = np.hypot(local[..., 0], local[..., 1])
        z = local[..., 2]
        depth = np.minimum.reduce([self.radius - rho, z, self.length - z])
        h = self.holder
        if h is not None:
            s = np.clip((z - self.length) / h.length, 0.0, 1.0)
            rz = h.radius + (h.top_radius - h.radius) * s
            in_h = np.minimum.reduce([rz - rho, z - self.length, self.length + h.length - z])
            depth = np.maximum(depth, in_h)
        return depth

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
