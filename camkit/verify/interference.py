"""Gouge, fitness and collision of cutter poses: the exact narrow phase (paper 4.1.2, 4.3.1).

For each pose the cutter is stood for by circles (paper Figs. 5a, 6a): the bottom face
as the rim plus concentric rings, the cylindrical side as circles up the shank. Each
sample point's signed distance to the designed NURBS surface gives

* ``gouge``: the deepest point of the bottom face below the surface (types I and II of
  the swept bottom: the face and its boundary circle), ``max(0, -min sd)``;
* ``collision``: the deepest point of the cylindrical side (and of the holder, when the
  cutter has one) inside the material, or of the surface's boundary curves inside the
  tool (where the side passes an open edge).

Distances are measured along the surface normal; a point beyond the patch edge does not
count (it cannot cut the designed surface).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.cutter import FlatEndCutter
from camkit.verify.distance import SurfaceDistance

__all__ = ["PoseChecks", "InterferenceChecker", "RIM_POINTS", "RINGS", "SIDE_AROUND", "SIDE_LEVELS"]

#: Cutter points projected onto the surface at once (memory: about 1 kB a point; blocks
#: of 2**16 set case C's peak 28 MB higher at the same speed).
CHECK_BLOCK_POINTS = 2**15
#: Sample points on the rim of the bottom face.
RIM_POINTS = 48
#: Upper bound of the rim samples for tight gouge limits.
MAX_RIM_POINTS = 1024
#: Circles standing for the bottom face, the rim included.
RINGS = 3
#: Points around each circle of the cylindrical side, and circles up the side.
SIDE_AROUND = 24
SIDE_LEVELS = 8


_FIELDS = ("gouge", "gouge_uv", "collision", "collision_uv", "obstacle")


@dataclass(frozen=True, eq=False)
class PoseChecks:
    """What the exact checks measured at ``n`` poses (lengths in model units).

    Attributes
    ----------
    gouge : (n,) ndarray
        Depth of the deepest bottom-face point below the design surface (>= 0).
    gouge_uv : (n, 2) ndarray
        Surface parameters at the deepest bottom-face point.
    collision : (n,) ndarray
        Depth of the deepest side (or holder) point inside the material (>= 0).
    collision_uv : (n, 2) ndarray
    obstacle : (n,) ndarray
        How deep the tool reaches into an obstacle: a fixture, or another patch's mesh
        (:mod:`camkit.verify.obstacles`; any contact > 0 fails). Default: none, zeros.
    """

    gouge: np.ndarray
    gouge_uv: np.ndarray
    collision: np.ndarray
    collision_uv: np.ndarray
    obstacle: np.ndarray | None = None

    def __post_init__(self):
        if self.obstacle is None:
            object.__setattr__(self, "obstacle", np.zeros(len(self.gouge)))

    @staticmethod
    def concatenate(parts):
        return PoseChecks(*(np.concatenate([getattr(p, f) for p in parts]) for f in _FIELDS))

    def take(self, index):
        return PoseChecks(*(getattr(self, f)[index] for f in _FIELDS))

    @staticmethod
    def zeros(n):
        """``n`` poses clear of the part: no depth, no deepest point (NaN parameters)."""
        return PoseChecks(np.zeros(n), np.full((n, 2), np.nan), np.zeros(n), np.full((n, 2), np.nan))

    def put(self, index, other: PoseChecks) -> PoseChecks:
        """A copy with the poses at ``index`` (mask or indices) replaced by ``other``'s."""
        out = PoseChecks(*(getattr(self, f).copy() for f in _FIELDS))
        for f in _FIELDS:
            getattr(out, f)[index] = getattr(other, f)
        return out

    def with_obstacle(self, depth) -> PoseChecks:
        """The same checks with the obstacle depths ``depth (n,)``."""
        return PoseChecks(self.gouge, self.gouge_uv, self.collision, self.collision_uv,
                          np.asarray(depth, float))


@dataclass(frozen=True, eq=False)
class InterferenceChecker:
    """Exact per-pose checks of a flat-end cutter against one surface.

    Attributes
    ----------
    distance : SurfaceDistance
        Signed distance to the design surface.
    cutter : FlatEndCutter
    rim_points : int
        Samples on the rim of the bottom face (:meth:`rim_points_for`).
    """

    distance: SurfaceDistance
    cutter: FlatEndCutter
    rim_points: int = RIM_POINTS

    @staticmethod
    def rim_points_for(radius, gouge_limit):
        """Rim samples whose chord sag ``r (1 - cos(pi / n))`` stays within the gouge limit
        (at least ``RIM_POINTS``, at most ``MAX_RIM_POINTS``)."""
        n = int(np.ceil(np.pi * np.sqrt(radius / (2.0 * gouge_limit))))
        return int(min(max(RIM_POINTS, n), MAX_RIM_POINTS))

    @property
    def side_z_min(self) -> float:
        """Height of the lowest side circle; the rim below it is a bottom point."""
        return self.cutter.length / SIDE_LEVELS ** 2

    def check(self, matrices, side_mask=None):
        """Run the checks at poses given as cutter-to-workpiece matrices ``(n, 4, 4)``.

        Parameters
        ----------
        matrices : (n, 4, 4) array_like
        side_mask : (n,) bool array_like, optional
            Poses whose side is measured; elsewhere ``collision`` is 0 because the caller
            has proved the side clear (FCL broad phase). Default: all.
        """
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        n = len(m)
        c = self.cutter
        bottom = c.bottom_points(self.rim_points, RINGS)
        sd_b, gouge_uv = self._lowest(m, bottom)
        gouge = np.maximum(0.0, -sd_b)
        collision = np.zeros(n)
        collision_uv = np.full((n, 2), np.nan)
        mask = np.ones(n, bool) if side_mask is None else np.asarray(side_mask, bool)
        if mask.any():
            side = np.concatenate([c.side_points(SIDE_AROUND, SIDE_LEVELS), c.holder_points()])
            sd_s, uv_s = self._lowest(m[mask], side)
            collision[mask] = np.maximum(0.0, -sd_s)
            collision_uv[mask] = uv_s
            edge = self._edge_intrusion(m[mask])
            collision[mask] = np.maximum(collision[mask], edge)
        return PoseChecks(gouge, gouge_uv, collision, collision_uv)

    def _edge_intrusion(self, matrices):
        """Depth of the surface's boundary curves inside the tool solid (cutter and
        holder, :meth:`FlatEndCutter.depth_inside`), per pose ``(n,)``.

        A boundary point inside the cylinder is at ``min(r - rho, z, L - z)`` from its
        surface; at an open edge the signed distance of cutter points cannot see it.
        """
        c = self.cutter
        b = self.distance.boundary
        out = np.zeros(len(matrices))
        for k in range(len(matrices)):  # per pose: (n_boundary, 3) at a time keeps memory flat
            local = (b - matrices[k, :3, 3]) @ matrices[k, :3, :3]
            out[k] = max(0.0, float(c.depth_inside(local).max()))
        return out

    def _lowest(self, matrices, local):
        """Per pose, the lowest signed distance of the cutter points ``local (k, 3)``
        ``(n,)`` and the foot parameters of that point ``(n, 2)`` (the first such point
        where several tie). Projected ``CHECK_BLOCK_POINTS`` at a time, so that neither
        the projection's temporaries nor the per-point results (only the lowest of each
        pose is kept) grow with the number of poses."""
        n, k = len(matrices), len(local)
        sd, uv = np.empty(n), np.empty((n, 2))
        step = max(1, CHECK_BLOCK_POINTS // k)
        for i in range(0, n, step):  # blocks of whole poses
            m = matrices[i:i + step]
            world = local @ m[:, :3, :3].transpose(0, 2, 1) + m[:, None, :3, 3]  # R p + t
            d, w = self.distance(world.reshape(-1, 3))
            d, w = d.reshape(len(m), k), w.reshape(len(m), k, 2)
            j = np.argmin(d, axis=1)
            rows = np.arange(len(m))
            sd[i:i + step], uv[i:i + step] = d[rows, j], w[rows, j]
        return sd, uv
