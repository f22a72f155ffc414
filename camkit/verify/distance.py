"""Exact signed distance to the designed (NURBS) surface: the narrow phase of every check.

The sign is taken against the tool-side normal: positive on the tool side (air),
negative inside the material. A point whose foot point lies on the patch boundary and
that is off to the side of it (not along the normal) is beyond the designed surface and
cannot gouge it: its distance is reported as ``+inf``. What that rule cannot see, the
surface's own edge passing through the cutter, is checked on :attr:`SurfaceDistance.boundary`,
dense samples of the four boundary curves (see ``InterferenceChecker``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from camkit.geometry.nearest import point_tree
from camkit.geometry.surface import Surface

__all__ = ["SurfaceDistance", "SEED_GRID"]

#: Samples per direction of the seed grid of the projections (cKDTree over them).
SEED_GRID = 96
#: The tangent-plane step of a seed is left out where ``det(J^T J)`` is below this
#: fraction of ``|Su|^2 |Sv|^2`` (nearly parallel partials: the step would be wild).
SEED_STEP_CONDITION = 1e-6
#: A foot point counts as beyond the edge when the offset's tangential part exceeds
#: this fraction of its length (it is not along the normal).
EDGE_TANGENTIAL_FRACTION = 1e-3
#: Parameter slack (fraction of the domain) within which a foot point is on the boundary.
EDGE_PARAM_FRACTION = 1e-9
#: Samples along each of the four boundary curves (for cutters that straddle an edge).
EDGE_SAMPLES = 2000
#: The projections stop on a Newton step below this fraction of the domain (see
#: :func:`camkit.geometry.project.project`). After such a step the foot point is off by
#: ``O(1e-14)`` of the domain, and the signed distance along the normal is second order
#: in that error: on the paper example's 221k cutter points the distances agree with
#: those of the default 1e-12 to 3e-15, with 22 % fewer surface evaluations.
DISTANCE_CONVERGED_STEP = 1e-7


def _tangent_steps(su, sv):
    """Gauss-Newton step matrices ``(J^T J)^-1 J^T`` of ``J = [Su Sv]``: ``(n, 2, 3)``.

    ``uv + M (p - S(uv))`` is the parameter of the foot of ``p`` on the tangent plane at
    ``uv``. Where ``J^T J`` is singular (a pole, ``Su`` or ``Sv`` zero) the step is 0.
    """
    a, b, c = np.sum(su * su, 1), np.sum(su * sv, 1), np.sum(sv * sv, 1)
    det = a * c - b * b
    ok = det > SEED_STEP_CONDITION * np.maximum(a * c, np.finfo(float).tiny)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    # (J^T J)^-1 = [[c, -b], [-b, a]] / det
    row_u = (c[:, None] * su - b[:, None] * sv) * inv[:, None]
    row_v = (a[:, None] * sv - b[:, None] * su) * inv[:, None]
    return np.stack([row_u, row_v], axis=1)


@dataclass(frozen=True, eq=False)
class SurfaceDistance:
    """Signed distance of points to ``surface`` with cached projection seeds.

    Attributes
    ----------
    surface : Surface
    side : float
        ``+1`` / ``-1``: the tool side as a multiple of ``Su x Sv``.
    """

    surface: Surface
    side: float
    _tree: cKDTree = field(init=False, repr=False)
    _seed_uv: np.ndarray = field(init=False, repr=False)
    _seed_points: np.ndarray = field(init=False, repr=False)
    _seed_step: np.ndarray = field(init=False, repr=False)
    _seed_reach: float = field(init=False, repr=False)
    boundary: np.ndarray = field(init=False, repr=False)

    def __post_init__(self):
        (u0, u1), (v0, v1) = self.surface.domain
        su = np.linspace(u0, u1, SEED_GRID)
        sv = np.linspace(v0, v1, SEED_GRID)
        grid = self.surface.evaluate_grid(su, sv, order=1)
        pts = grid.point.reshape(-1, 3)
        uu, vv = np.meshgrid(su, sv, indexing="ij")
        object.__setattr__(self, "_tree", point_tree(pts))
        object.__setattr__(self, "_seed_uv", np.stack([uu.ravel(), vv.ravel()], axis=1))
        object.__setattr__(self, "_seed_points", pts)
        object.__setattr__(self, "_seed_step", _tangent_steps(grid.su.reshape(-1, 3),
                                                               grid.sv.reshape(-1, 3)))
        gap = max(np.linalg.norm(np.diff(grid.point, axis=ax), axis=-1).max() for ax in (0, 1))
        object.__setattr__(self, "_seed_reach", float(gap))
        t = np.linspace(0.0, 1.0, EDGE_SAMPLES)
        eu, ev = u0 + t * (u1 - u0), v0 + t * (v1 - v0)
        uv = np.concatenate([np.stack([eu, np.full_like(t, v0)], 1), np.stack([eu, np.full_like(t, v1)], 1),
                             np.stack([np.full_like(t, u0), ev], 1), np.stack([np.full_like(t, u1), ev], 1)])
        object.__setattr__(self, "boundary", self.surface.evaluate(uv[:, 0], uv[:, 1]))

    def __call__(self, points, uv_seed=None):
        """Signed distances and foot parameters.

        Parameters
        ----------
        points : (n, 3) array_like
            Workpiece coordinates.
        uv_seed : (n, 2) array_like, optional
            Where each projection starts (default: the nearest point of the seed grid).

        Returns
        -------
        sd : (n,) ndarray
            Signed distance along the tool-side normal of the foot point (``+inf`` beyond
            the patch edge).
        uv : (n, 2) ndarray
            Foot-point parameters.
        """
        p = np.asarray(points, dtype=float).reshape(-1, 3)
        if uv_seed is None:
            _, k = self._tree.query(p)  # one thread: an interrupt must not leave scipy worker threads running
            # a point within a grid spacing of its node (near the surface): the node's tangent
            # plane moves the seed to within O(spacing^2) of the foot; a farther one keeps the
            # node (a long step along the plane could leave the nearest sheet for another)
            off = p - self._seed_points[k]
            near = np.einsum("ij,ij->i", off, off) <= self._seed_reach ** 2
            step = np.einsum("nij,nj->ni", self._seed_step[k], off)
            uv_seed = self._seed_uv[k] + np.where(near[:, None], step, 0.0)
        proj = self.surface.project(p, uv_seed=np.asarray(uv_seed, dtype=float), normals=True,
                                    converged_step=DISTANCE_CONVERGED_STEP)
        uv = proj.uv
        normal = self.side * proj.normal
        offset = p - proj.point
        along = np.sum(offset * normal, axis=1)
        (u0, u1), (v0, v1) = self.surface.domain
        eu = EDGE_PARAM_FRACTION * (u1 - u0)
        ev = EDGE_PARAM_FRACTION * (v1 - v0)
        on_edge = ((uv[:, 0] <= u0 + eu) | (uv[:, 0] >= u1 - eu)
                   | (uv[:, 1] <= v0 + ev) | (uv[:, 1] >= v1 - ev))
        tangential = np.linalg.norm(offset - along[:, None] * normal, axis=1)
        beyond = on_edge & (tangential > EDGE_TANGENTIAL_FRACTION * np.linalg.norm(offset, axis=1))
        sd = np.where(beyond, np.inf, along)
        return sd, uv
