"""Tensor-product Bezier / B-spline / NURBS surfaces: the :class:`Surface` type and its
evaluation (points and partial derivatives).

Conventions
-----------
- ``control_points[i, j]`` is the control point ``P_ij``; the **first index runs along u**
  (FORMATS.md section 3). Lengths are in ``Surface.units`` (default mm).
- Every surface is held as a clamped NURBS: a Bezier patch of degree ``(p, q)`` has the
  knot vectors ``[0]*(p+1) + [1]*(p+1)`` and ``[0]*(q+1) + [1]*(q+1)``.
- Rational surfaces are evaluated exactly from the homogeneous net ``(w x, w y, w z, w)``;
  their derivatives follow by the quotient rule (NURBS Book Eq. 4.20).

The rest of the geometry of a surface lives in sibling modules, each also reachable as a
method of :class:`Surface`:

- :mod:`camkit.geometry.basis`: B-spline and Bernstein basis functions (A2.1, A2.3);
- :mod:`camkit.geometry.evaluation`: the evaluation kernels behind :meth:`Surface.evaluate`,
  :meth:`Surface.derivatives` and :meth:`Surface.evaluate_grid`;
- :mod:`camkit.geometry.differential`: normals (limit normals at poles), fundamental
  forms, normal and principal curvatures (:meth:`Surface.normal` ...);
- :mod:`camkit.geometry.tessellate`: triangle mesh with a chordal error bound
  (:meth:`Surface.tessellate`);
- :mod:`camkit.geometry.project`: closest-point projection (:meth:`Surface.project`).

The result types and constants of those modules are importable from here as well.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from camkit.geometry import differential, evaluation
from camkit.geometry import project as projection
from camkit.geometry import tessellate as tessellation
from camkit.geometry.differential import (
    DEGENERATE_OFFSETS,
    DEGENERATE_REL_TOL,
    FundamentalForms,
    PrincipalCurvatures,
)

# GRID_BLOCK_ROWS, PROJ_* and TESS_* (public constants of this module before the package
# was split) stay importable from here; their home is the module named.
from camkit.geometry.evaluation import GRID_BLOCK_ROWS  # noqa: F401
from camkit.geometry.project import (  # noqa: F401
    PROJ_CONVERGED_STEP,
    PROJ_F_NOISE,
    PROJ_LINE_SEARCH_HALVINGS,
    PROJ_MAX_ITER,
    PROJ_MIN_SEEDS,
    PROJ_SEEDS_PER_SPAN,
    PROJ_STEP_TOL,
    Projection,
)
from camkit.geometry.tessellate import (  # noqa: F401
    TESS_DEGENERATE_AREA_REL,
    TESS_MAX_ROUNDS,
    TESS_MAX_VERTICES,
    TESS_SAFETY,
    TESS_SAMPLES_PER_SPAN,
    Tessellation,
)

__all__ = [
    "Surface", "SurfaceDerivatives", "FundamentalForms", "PrincipalCurvatures",
    "Tessellation", "Projection",
    "DEGENERATE_REL_TOL", "DEGENERATE_OFFSETS",
]

#: Scattered evaluation works on blocks of this many points (cache-sized temporaries).
SCATTER_CHUNK = 2048

_FIELDS = tuple(evaluation.DERIVATIVE_ORDERS)    # point, su, sv, suu, suv, svv


@dataclass(frozen=True, eq=False)
class SurfaceDerivatives:
    """Point and partial derivatives, each of shape ``(S..., 3)``.

    ``su = dS/du`` etc. in length / parameter^k. ``suu``, ``suv``, ``svv`` are ``None``
    unless second derivatives were requested (``su``, ``sv`` are None for order 0).
    """

    point: np.ndarray
    su: np.ndarray | None
    sv: np.ndarray | None
    suu: np.ndarray | None = None
    suv: np.ndarray | None = None
    svv: np.ndarray | None = None

    def as_dict(self) -> dict[str, np.ndarray | None]:
        """``{"point": ..., "su": ..., ..., "svv": ...}`` (the arrays themselves, not copies)."""
        return {k: getattr(self, k) for k in _FIELDS}


# ----------------------------------------------------------------------------------------
# Surface
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Surface:
    """A clamped tensor-product NURBS surface ``S(u, v)``.

    ``S(u, v) = sum_ij N_i,p(u) N_j,q(v) w_ij P_ij / sum_ij N_i,p(u) N_j,q(v) w_ij``.

    Parameters
    ----------
    name : str
    degree : (int, int)
        ``(p, q)``.
    control_points : ndarray (nu, nv, 3)
        Control net, first index along u, in ``units``.
    weights : ndarray (nu, nv)
        Positive weights.
    knots_u, knots_v : ndarray
        Full clamped knot vectors of lengths ``nu + p + 1`` and ``nv + q + 1``.
    kind : {'bezier', 'bspline', 'nurbs'}
        The type as loaded (weights are honoured for every kind; see ``is_rational``).
    units : {'mm', 'inch', 'm'}

    Notes
    -----
    Validation of user input lives in :func:`camkit.io.surface_file.surface_from_dict`;
    the constructor only normalises dtypes and shapes. Parameters passed to the
    evaluation methods are clamped to :attr:`domain` (``u = u1`` evaluates the last span).
    """

    name: str
    degree: tuple[int, int]
    control_points: np.ndarray
    weights: np.ndarray
    knots_u: np.ndarray
    knots_v: np.ndarray
    kind: str = "bspline"
    units: str = "mm"

    def __post_init__(self):
        p, q = (int(d) for d in self.degree)
        cp = np.array(self.control_points, dtype=np.float64)
        w = np.array(self.weights, dtype=np.float64)
        ku = np.array(self.knots_u, dtype=np.float64)
        kv = np.array(self.knots_v, dtype=np.float64)
        if cp.ndim != 3 or cp.shape[2] != 3:
            raise ValueError(f"control_points must have shape (nu, nv, 3), got {cp.shape}")
        nu, nv = cp.shape[:2]
        if w.shape != (nu, nv):
            raise ValueError(f"weights must have shape {(nu, nv)}, got {w.shape}")
        if ku.shape != (nu + p + 1,) or kv.shape != (nv + q + 1,):
            raise ValueError("knot vectors must have lengths nu+p+1 and nv+q+1")
        for arr in (cp, w, ku, kv):
            arr.setflags(write=False)
        object.__setattr__(self, "degree", (p, q))
        object.__setattr__(self, "control_points", cp)
        object.__setattr__(self, "weights", w)
        object.__setattr__(self, "knots_u", ku)
        object.__setattr__(self, "knots_v", kv)

    # --- basic properties ---------------------------------------------------------------
    @property
    def domain(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((u0, u1), (v0, v1))`` = ``knots_u[p], knots_u[-p-1]`` etc."""
        p, q = self.degree
        return ((float(self.knots_u[p]), float(self.knots_u[-p - 1])),
                (float(self.knots_v[q]), float(self.knots_v[-q - 1])))

    @property
    def is_rational(self) -> bool:
        """True if any weight differs from 1."""
        return bool(np.any(self.weights != 1.0))

    @cached_property
    def _homogeneous(self) -> np.ndarray:
        """Homogeneous net ``(w x, w y, w z, w)``, shape (nu, nv, 4)."""
        w = self.weights[..., None]
        return np.concatenate([self.control_points * w, w], axis=-1)

    @cached_property
    def _scale(self) -> float:
        """Diagonal of the control-net bounding box (length units; > 0)."""
        cp = self.control_points.reshape(-1, 3)
        d = float(np.linalg.norm(cp.max(axis=0) - cp.min(axis=0)))
        return d if d > 0 else 1.0

    @cached_property
    def _coord_scale(self) -> float:
        """Largest absolute control-point coordinate (the size of rounding in S)."""
        return float(np.abs(self.control_points).max())

    def _clamp(self, u, v):
        """``u``, ``v`` clipped to the domain."""
        (u0, u1), (v0, v1) = self.domain
        return np.clip(u, u0, u1), np.clip(v, v0, v1)

    def _spans(self, which: str) -> np.ndarray:
        """Distinct knot values of the domain (span breakpoints) along 'u' or 'v'."""
        p = self.degree[0] if which == "u" else self.degree[1]
        k = self.knots_u if which == "u" else self.knots_v
        return np.unique(k[p:len(k) - p])

    # --- evaluation kernels -------------------------------------------------------------
    @cached_property
    def _bezier_nets(self):
        """Fast-path data for a single-span (Bezier) patch, or ``None``.

        The differenced control nets of :func:`camkit.geometry.evaluation.differenced_nets`
        of the homogeneous (rational, ``C = 4``) or Cartesian (polynomial, ``C = 3``) net.
        """
        p, q = self.degree
        nu, nv = self.weights.shape
        ku, kv = self.knots_u, self.knots_v
        if not (nu == p + 1 and nv == q + 1 and np.all(ku[:p + 1] == ku[0])
                and np.all(ku[p + 1:] == ku[-1]) and np.all(kv[:q + 1] == kv[0])
                and np.all(kv[q + 1:] == kv[-1])):
            return None
        H = self._homogeneous if self.is_rational else self.control_points
        return evaluation.differenced_nets(H, self.degree, self.domain)

    @cached_property
    def _local_nets(self) -> np.ndarray:
        """Generic path: the net as (nu*nv, C) for the gather (C = 4 homogeneous if
        rational, else 3 Cartesian)."""
        nu, nv = self.weights.shape
        H = self._homogeneous if self.is_rational else self.control_points
        return np.ascontiguousarray(H.reshape(nu * nv, H.shape[2]))

    def _scattered(self, u: np.ndarray, v: np.ndarray, order: int) -> SurfaceDerivatives:
        """Flat (m,) parameters -> derivatives (m, 3) up to ``order`` (0, 1 or 2).

        The fields are views of one :meth:`_scattered_array` buffer.
        """
        out = dict(zip(evaluation.fields_up_to(order), self._scattered_array(u, v, order),
                       strict=True))
        return SurfaceDerivatives(**{k: out.get(k) for k in _FIELDS})

    def _scattered_array(self, u: np.ndarray, v: np.ndarray, order: int) -> np.ndarray:
        """Flat (m,) parameters -> the fields of
        :func:`~camkit.geometry.evaluation.fields_up_to` ``(order)`` stacked, ``(k, m, 3)``
        (``k`` = 1, 3 or 6: point, su, sv, suu, suv, svv).

        Single-span (Bezier) patches: Bernstein bases of the differenced nets (one GEMM
        per u-derivative order, then a per-point v contraction); otherwise local basis
        (A2.3) + one gather of the local control points. Processed in blocks of
        :data:`SCATTER_CHUNK` points so that the temporaries stay in cache (a loop over
        blocks, not over points); results are written straight into the output. One
        stacked array (rather than one per field) lets a caller such as the projection
        select points of all fields with a single take.
        """
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        m = u.shape[0]
        names = evaluation.fields_up_to(order)
        buf = np.empty((len(names), m, 3))
        block = self._bezier_block if self._bezier_nets is not None else \
            self._scattered_block
        if m <= SCATTER_CHUNK:
            block(u, v, order, dict(zip(names, buf, strict=True)))
        else:
            for s in range(0, m, SCATTER_CHUNK):
                sl = slice(s, s + SCATTER_CHUNK)
                block(u[sl], v[sl], order, {k: buf[i, sl] for i, k in enumerate(names)})
        return buf

    def _bezier_block(self, u, v, order, out):
        """Single-span block (:func:`camkit.geometry.evaluation.bezier_block`)."""
        evaluation.bezier_block(self._bezier_nets, self.degree, u, v, order, out)

    def _scattered_block(self, u, v, order, out):
        """Generic (multi-span) block (:func:`camkit.geometry.evaluation.bspline_block`)."""
        u, v = self._clamp(u, v)
        evaluation.bspline_block(self._local_nets, self.degree, self.knots_u, self.knots_v,
                                 self.weights.shape, u, v, order, out)

    def _scattered_shaped(self, u, v, order: int) -> SurfaceDerivatives:
        """:meth:`_scattered` at broadcast parameters of any shape ``S``: ``(S..., 3)``."""
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        u, v = np.broadcast_arrays(u, v)
        shape = u.shape
        d = self._scattered(u.ravel(), v.ravel(), order)
        return SurfaceDerivatives(**{k: None if x is None else x.reshape(shape + (3,))
                                     for k, x in d.as_dict().items()})

    # --- evaluation ---------------------------------------------------------------------
    def evaluate(self, u, v) -> np.ndarray:
        """Surface points ``S(u, v)``.

        Parameters
        ----------
        u, v : array_like, broadcastable to a common shape ``S`` (scalars allowed)

        Returns
        -------
        ndarray (S..., 3)
            Points in ``units``; exact rational evaluation (homogeneous net).
        """
        return self._scattered_shaped(u, v, 0).point

    def derivatives(self, u, v, order: int = 1) -> SurfaceDerivatives:
        """Point and partial derivatives at scattered parameters.

        Parameters
        ----------
        u, v : array_like, common shape ``S``
        order : {1, 2}
            2 also fills ``suu``, ``suv``, ``svv``.

        Returns
        -------
        SurfaceDerivatives
            Arrays of shape ``(S..., 3)``; derivatives in length / parameter^k.
            Rational derivatives by the quotient rule (NURBS Book Eq. 4.20).
        """
        if order not in (1, 2):
            raise ValueError("order must be 1 or 2")
        return self._scattered_shaped(u, v, order)

    def evaluate_grid(self, u, v, order: int = 1) -> SurfaceDerivatives:
        """Points and partials on the product grid ``u x v`` (the fast path).

        Parameters
        ----------
        u : ndarray (m,)
        v : ndarray (n,)
        order : {0, 1, 2}
            0 fills only ``point`` (``su``, ``sv`` are None).

        Returns
        -------
        SurfaceDerivatives
            Arrays of shape ``(m, n, 3)``.

        Notes
        -----
        Dense basis matrices ``Bu^(a)`` (m, nu), ``Bv^(b)`` (n, nv) from A2.3, then for
        each homogeneous coordinate ``c`` the product ``Bu^(a) P_c Bv^(b)^T`` (BLAS); see
        :func:`camkit.geometry.evaluation.grid`.
        """
        if order not in (0, 1, 2):
            raise ValueError("order must be 0, 1 or 2")
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        v = np.atleast_1d(np.asarray(v, dtype=np.float64))
        u, v = self._clamp(u, v)
        out = evaluation.grid(self._homogeneous, self.degree, self.knots_u, self.knots_v,
                              u, v, order)
        return SurfaceDerivatives(**{k: out.get(k) for k in _FIELDS})

    # --- differential geometry (camkit.geometry.differential) ---------------------------
    def normal(self, u, v) -> np.ndarray:
        """Unit (limit) normal ``(Su x Sv)/|Su x Sv|``, ``(S..., 3)``, never NaN; see
        :func:`camkit.geometry.differential.normal`."""
        return differential.normal(self, u, v)

    def fundamental_forms(self, u, v) -> FundamentalForms:
        """``E, F, G, L, M, N``, each ``(S...)``; see
        :func:`camkit.geometry.differential.fundamental_forms`."""
        return differential.fundamental_forms(self, u, v)

    def normal_curvature(self, u, v, du, dv) -> np.ndarray:
        """``II(d, d) / I(d, d)`` of ``d = du Su + dv Sv`` (1/length, ``(S...)``); see
        :func:`camkit.geometry.differential.normal_curvature`."""
        return differential.normal_curvature(self, u, v, du, dv)

    def principal_curvatures(self, u, v) -> PrincipalCurvatures:
        """``k1 >= k2`` and directions ``d1``, ``d2``; see
        :func:`camkit.geometry.differential.principal_curvatures`."""
        return differential.principal_curvatures(self, u, v)

    # --- tessellation and projection ----------------------------------------------------
    def tessellate(self, chordal_tolerance: float, region=None) -> Tessellation:
        """Triangle mesh within ``chordal_tolerance`` (length units) of the surface, or of
        the parameter rectangle ``region = ((u0, u1), (v0, v1))`` inside the domain; see
        :func:`camkit.geometry.tessellate.tessellate`."""
        return tessellation.tessellate(self, chordal_tolerance, region)

    def project(self, points, uv_seed=None, normals: bool = False,
                converged_step: float = PROJ_CONVERGED_STEP) -> Projection:
        """Closest points on the surface ``(n, 3)`` -> :class:`Projection` (with the unit
        normals there if ``normals``); see :func:`camkit.geometry.project.project`."""
        return projection.project(self, points, uv_seed, normals, converged_step)
