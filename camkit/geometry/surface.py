"""Tensor-product Bezier / B-spline / NURBS surfaces: evaluation, differential geometry,
tessellation with a chordal error bound, and closest-point projection.

Conventions
-----------
- ``control_points[i, j]`` is the control point ``P_ij``; the **first index runs along u**
  (FORMATS.md section 3). Lengths are in ``Surface.units`` (default mm).
- Every surface is held as a clamped NURBS: a Bezier patch of degree ``(p, q)`` has the
  knot vectors ``[0]*(p+1) + [1]*(p+1)`` and ``[0]*(q+1) + [1]*(q+1)``.
- The surface normal is ``n = (Su x Sv) / |Su x Sv|``. At degenerate points (a collapsed
  edge, a pole, where ``Su x Sv = 0``) the **limit normal** is used: the normal at a point
  moved a small distance into the domain (see :data:`DEGENERATE_OFFSETS`).
- Curvature sign: ``L = Suu . n``, ``M = Suv . n``, ``N = Svv . n``. Normal and principal
  curvatures are **positive where the surface bends toward n** (e.g. a sphere whose
  ``Su x Sv`` points outward has ``k1 = k2 = -1/R``; inward, ``+1/R``).

Algorithms: NURBS Book (Piegl & Tiller, 2nd ed.) A2.1 (span), A2.3 (basis functions and
derivatives), A4.4 / Eq. 4.20 (rational derivatives by the quotient rule); fundamental
forms, Euler's formula and the shape operator after do Carmo, *Differential Geometry of
Curves and Surfaces*, section 3.3.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from math import comb, factorial

import numpy as np

__all__ = [
    "Surface", "SurfaceDerivatives", "FundamentalForms", "PrincipalCurvatures",
    "Tessellation", "Projection",
    "DEGENERATE_REL_TOL", "DEGENERATE_OFFSETS",
]

#: A point is degenerate when ``|Su x Sv| <= DEGENERATE_REL_TOL * (|Su|^2 + |Sv|^2)``
#: (plus a tiny absolute floor from the size of the control net).
DEGENERATE_REL_TOL = 1e-9
#: Inward parameter offsets (fractions of the domain width) tried, in order, to obtain
#: the limit normal at a degenerate point.
DEGENERATE_OFFSETS = (1e-7, 1e-5, 1e-3, 1e-2)

# --- tessellation constants -------------------------------------------------------------
#: Sampled second-derivative maxima are multiplied by this before use in the bound.
TESS_SAFETY = 1.25
#: Samples per knot span and direction for the initial second-derivative estimate.
TESS_SAMPLES_PER_SPAN = 9
#: At most this many refinement rounds.
TESS_MAX_ROUNDS = 12
#: Never more than this many vertices (refinement stops; chordal_error stays honest).
TESS_MAX_VERTICES = 4_000_000
#: A triangle whose area is below this fraction of its longest edge squared is dropped.
TESS_DEGENERATE_AREA_REL = 1e-10

#: Scattered evaluation works on blocks of this many points (cache-sized temporaries).
SCATTER_CHUNK = 2048
#: evaluate_grid works on blocks of this many u rows.
GRID_BLOCK_ROWS = 32

#: Binomial coefficients ``_BINOM[n][i]`` for the Bernstein bases.
_BINOM = [np.array([float(comb(n, i)) for i in range(n + 1)]) for n in range(64)]

# --- projection constants ---------------------------------------------------------------
#: Seed grid samples per knot span and direction (at least PROJ_MIN_SEEDS overall).
PROJ_SEEDS_PER_SPAN = 8
PROJ_MIN_SEEDS = 33
PROJ_MAX_ITER = 50
#: Newton stops when the parameter step is below this fraction of the domain width.
PROJ_STEP_TOL = 1e-15
PROJ_LINE_SEARCH_HALVINGS = 8
#: A Newton step below this fraction of the domain width is taken without a line
#: search and ends the iteration for that point (Newton converges quadratically, so the
#: next step would be far below the rounding level of f; the line search would only
#: compare rounding noise).
PROJ_CONVERGED_STEP = 1e-12
#: Rounding level of f = |S - P|^2 / 2 in units of ``eps |S - P| (|coords| + |P|)``;
#: a Newton step whose predicted decrease of f is below it is judged by the gradient.
PROJ_F_NOISE = 1e3 * np.finfo(float).eps


# ----------------------------------------------------------------------------------------
# Result values
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class SurfaceDerivatives:
    """Point and partial derivatives, each of shape ``(S..., 3)``.

    ``suu``, ``suv``, ``svv`` are ``None`` unless second derivatives were requested.
    """

    point: np.ndarray
    su: np.ndarray
    sv: np.ndarray
    suu: np.ndarray | None = None
    suv: np.ndarray | None = None
    svv: np.ndarray | None = None


@dataclass(frozen=True, eq=False)
class FundamentalForms:
    """First (E, F, G) and second (L, M, N) fundamental form coefficients, each ``(S...)``.

    ``L = Suu . n`` etc. with ``n`` the unit (limit) normal of ``Su x Sv``.
    """

    E: np.ndarray
    F: np.ndarray
    G: np.ndarray
    L: np.ndarray
    M: np.ndarray
    N: np.ndarray


@dataclass(frozen=True, eq=False)
class PrincipalCurvatures:
    """Principal curvatures ``k1 >= k2`` (1/length, shape ``(S...)``) and unit 3-D
    principal directions ``d1``, ``d2`` (``(S..., 3)``), with ``d2 = n x d1`` so that
    ``(d1, d2, n)`` is right-handed. At umbilics ``d1`` is ``Su`` normalised."""

    k1: np.ndarray
    k2: np.ndarray
    d1: np.ndarray
    d2: np.ndarray


@dataclass(frozen=True, eq=False)
class Tessellation:
    """A triangle mesh of a surface.

    Attributes
    ----------
    mesh : trimesh.Trimesh
        Vertices on the surface (not merged: collapsed edges keep one vertex per grid
        node), faces ordered so that face normals agree with ``Su x Sv``. Zero-area
        triangles (at poles) are excluded.
    uv : ndarray (n_vertices, 2)
        Parameters of each vertex.
    chordal_error : float
        Upper bound (length units) of the distance of the mesh from the surface: the
        larger of the second-derivative bound ``(1/8)(Muu hu^2 + 2 Muv hu hv + Mvv hv^2)``
        per cell (maxima sampled on the cell, times :data:`TESS_SAFETY`) and the measured
        deviation at every edge midpoint and triangle centroid.
    """

    mesh: object
    uv: np.ndarray
    chordal_error: float


@dataclass(frozen=True, eq=False)
class Projection:
    """Closest points: ``uv`` (n, 2), ``point`` (n, 3), ``distance`` (n,) >= 0."""

    uv: np.ndarray
    point: np.ndarray
    distance: np.ndarray


# ----------------------------------------------------------------------------------------
# B-spline basis (NURBS Book A2.1, A2.3), vectorised over points
# ----------------------------------------------------------------------------------------
# scipy has no public routine returning only the p+1 non-zero basis functions *and their
# derivatives* per point in one vectorised call (BSpline.design_matrix gives values only,
# as a sparse matrix; derivatives need one BSpline per basis function). A2.3 written over
# numpy arrays costs O(p^2) array operations independent of the number of points.
def _find_span(knots: np.ndarray, p: int, n_ctrl: int, t: np.ndarray) -> np.ndarray:
    """Knot span index ``i`` with ``knots[i] <= t < knots[i+1]`` (A2.1), vectorised.

    ``t`` must already be clamped to the domain; ``t = knots[n_ctrl]`` (the domain end)
    gives the last non-empty span ``n_ctrl - 1``.
    """
    span = np.searchsorted(knots, t, side="right") - 1
    return np.clip(span, p, n_ctrl - 1)


def _basis_ders(knots: np.ndarray, p: int, span: np.ndarray, t: np.ndarray,
                nd: int) -> np.ndarray:
    """Non-zero basis functions and derivatives (NURBS Book A2.3), vectorised.

    Parameters
    ----------
    knots : ndarray (n_ctrl + p + 1,)
    p : int
        Degree.
    span : ndarray (m,) of int
        Spans from :func:`_find_span`.
    t : ndarray (m,)
        Parameters (inside the domain).
    nd : int
        Highest derivative order.

    Returns
    -------
    ndarray (nd + 1, p + 1, m)
        ``ders[k, r]`` is the k-th derivative of ``N_{span-p+r, p}`` at ``t``.
    """
    m = t.shape[0]
    # ndu[j][r]: upper triangle (r <= j) basis functions of degree j, lower triangle
    # (r > j... stored as ndu[j][r] with r < j) knot differences, as in A2.3.
    ndu = [[None] * (p + 1) for _ in range(p + 1)]
    ndu[0][0] = np.ones(m)
    left = [None] * (p + 1)
    right = [None] * (p + 1)
    for j in range(1, p + 1):
        left[j] = t - knots[span + 1 - j]
        right[j] = knots[span + j] - t
        saved = 0.0
        for r in range(j):
            ndu[j][r] = right[r + 1] + left[j - r]          # knot differences
            temp = ndu[r][j - 1] / ndu[j][r]
            ndu[r][j] = saved + right[r + 1] * temp
            saved = left[j - r] * temp
        ndu[j][j] = saved
    ders = np.zeros((nd + 1, p + 1, m))
    for r in range(p + 1):
        ders[0, r] = ndu[r][p]
    kmax = min(nd, p)
    # reciprocals of the knot differences are shared by every r: compute once
    inv = {}

    def rec(i, j):
        key = (i, j)
        if key not in inv:
            inv[key] = 1.0 / ndu[i][j]
        return inv[key]

    for r in range(p + 1):
        a_prev = {0: 1.0}                 # a[s1][j], scalars or arrays
        for k in range(1, kmax + 1):
            a_new = {}
            d = 0.0
            rk, pk = r - k, p - k
            if r >= k:
                a_new[0] = a_prev[0] * rec(pk + 1, rk)
                d = a_new[0] * ndu[rk][pk]
            j1 = 1 if rk >= -1 else -rk
            j2 = k - 1 if r - 1 <= pk else p - r
            for j in range(j1, j2 + 1):
                a_new[j] = (a_prev.get(j, 0.0) - a_prev.get(j - 1, 0.0)) * rec(pk + 1, rk + j)
                d = d + a_new[j] * ndu[rk + j][pk]
            if r <= pk:
                a_new[k] = -a_prev.get(k - 1, 0.0) * rec(pk + 1, r)
                d = d + a_new[k] * ndu[r][pk]
            ders[k, r] = d
            a_prev = a_new
    for k in range(1, kmax + 1):
        ders[k] *= factorial(p) / factorial(p - k)
    return ders


def _dense_basis(knots, p, n_ctrl, t, nd):
    """Dense basis matrices ``(nd+1, m, n_ctrl)`` for a 1-D parameter array ``t``."""
    span = _find_span(knots, p, n_ctrl, t)
    ders = _basis_ders(knots, p, span, t, nd)              # (nd+1, p+1, m)
    m = t.shape[0]
    out = np.zeros((nd + 1, m, n_ctrl))
    cols = span[:, None] - p + np.arange(p + 1)[None, :]   # (m, p+1)
    rows = np.arange(m)[:, None]
    for k in range(nd + 1):
        out[k, rows, cols] = ders[k].T
    return out


def _rational(A: dict, order: int):
    """Quotient rule (NURBS Book Eq. 4.20) from homogeneous derivatives.

    ``A[(a, b)]`` is ``d^(a+b) / du^a dv^b`` of the homogeneous point ``(wx, wy, wz, w)``
    with the homogeneous coordinate **last** on axis -1.
    """
    w = A[(0, 0)][..., 3:4]
    S = A[(0, 0)][..., :3] / w
    wu, wv = A[(1, 0)][..., 3:4], A[(0, 1)][..., 3:4]
    Su = (A[(1, 0)][..., :3] - wu * S) / w
    Sv = (A[(0, 1)][..., :3] - wv * S) / w
    if order < 2:
        return SurfaceDerivatives(S, Su, Sv)
    wuu, wuv, wvv = A[(2, 0)][..., 3:4], A[(1, 1)][..., 3:4], A[(0, 2)][..., 3:4]
    Suu = (A[(2, 0)][..., :3] - 2.0 * wu * Su - wuu * S) / w
    Suv = (A[(1, 1)][..., :3] - wu * Sv - wv * Su - wuv * S) / w
    Svv = (A[(0, 2)][..., :3] - 2.0 * wv * Sv - wvv * S) / w
    return SurfaceDerivatives(S, Su, Sv, Suu, Suv, Svv)


def _rational_grid(A: dict, order: int, out: dict) -> None:
    """Quotient rule on per-component 2-D arrays ``A[(a, b)][c]``; writes into the
    ``(rows, n, 3)`` arrays of ``out`` (keys point, su, sv[, suu, suv, svv])."""
    inv_w = 1.0 / A[(0, 0)][3]
    S = [np.multiply(A[(0, 0)][c], inv_w, out=out["point"][..., c]) for c in range(3)]
    if order >= 1:
        ru = A[(1, 0)][3] * inv_w            # wu / w
        rv = A[(0, 1)][3] * inv_w
        Su, Sv = [], []
        for c in range(3):
            x = A[(1, 0)][c]
            x *= inv_w
            Su.append(np.subtract(x, ru * S[c], out=out["su"][..., c]))
            y = A[(0, 1)][c]
            y *= inv_w
            Sv.append(np.subtract(y, rv * S[c], out=out["sv"][..., c]))
    if order >= 2:
        ruu = A[(2, 0)][3] * inv_w
        ruv = A[(1, 1)][3] * inv_w
        rvv = A[(0, 2)][3] * inv_w
        for c in range(3):
            out["suu"][..., c] = A[(2, 0)][c] * inv_w - 2.0 * ru * Su[c] - ruu * S[c]
            out["suv"][..., c] = (A[(1, 1)][c] * inv_w - ru * Sv[c] - rv * Su[c]
                                  - ruv * S[c])
            out["svv"][..., c] = A[(0, 2)][c] * inv_w - 2.0 * rv * Sv[c] - rvv * S[c]


def _unit(x: np.ndarray) -> np.ndarray:
    n = np.linalg.norm(x, axis=-1, keepdims=True)
    return x / np.where(n > 0, n, 1.0)


def _dot(a, b):
    return np.einsum("...i,...i->...", a, b)


# ----------------------------------------------------------------------------------------
# Surface
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Surface:
    """A clamped tensor-product NURBS surface ``S(u, v)``.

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
    degree: tuple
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
    def domain(self):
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
        (u0, u1), (v0, v1) = self.domain
        return np.clip(u, u0, u1), np.clip(v, v0, v1)

    def _spans(self, which: str) -> np.ndarray:
        """Distinct knot values of the domain (span breakpoints) along 'u' or 'v'."""
        p = self.degree[0] if which == "u" else self.degree[1]
        k = self.knots_u if which == "u" else self.knots_v
        return np.unique(k[p:len(k) - p])

    # --- evaluation ---------------------------------------------------------------------
    @cached_property
    def _bezier_nets(self):
        """Fast-path data for a single-span (Bezier) patch, or ``None``.

        For every derivative combination ``(a, b)`` (``a + b <= 2``) the control net of
        ``d^(a+b) S_h / du^a dv^b`` as a Bezier patch of degree ``(p-a, q-b)``: forward
        differences of the homogeneous (rational) or Cartesian (polynomial) net times
        ``p!/(p-a)! q!/(q-b)!`` and the chain-rule factor of the domain widths. Stored
        per ``a`` as one matrix ``sum_b (q+1-b) C`` x ``(p+1-a)`` (component-major rows)
        so that the u contraction of all points is one GEMM per ``a``.
        """
        p, q = self.degree
        nu, nv = self.weights.shape
        ku, kv = self.knots_u, self.knots_v
        if not (nu == p + 1 and nv == q + 1 and np.all(ku[:p + 1] == ku[0])
                and np.all(ku[p + 1:] == ku[-1]) and np.all(kv[:q + 1] == kv[0])
                and np.all(kv[q + 1:] == kv[-1])):
            return None
        H = self._homogeneous if self.is_rational else self.control_points
        C = H.shape[2]
        (u0, u1), (v0, v1) = self.domain
        mats = {}
        for a in range(min(p, 2) + 1):
            Da = H.copy()
            for r in range(a):
                Da = (p - r) * np.diff(Da, axis=0)
            Da = Da / (u1 - u0) ** a
            rows, blocks = [], {}
            for b in range(min(q, 2 - a) + 1):
                Dab = Da
                for r in range(b):
                    Dab = (q - r) * np.diff(Dab, axis=1)
                Dab = Dab / (v1 - v0) ** b
                # (p+1-a, q+1-b, C) -> rows (j, c), columns i
                blocks[b] = (sum(len(x) for x in rows), q + 1 - b)
                rows.append(Dab.transpose(1, 2, 0).reshape((q + 1 - b) * C, p + 1 - a))
            mats[a] = (np.ascontiguousarray(np.concatenate(rows, axis=0)), blocks)
        return mats, C, (u0, u1 - u0), (v0, v1 - v0)

    @cached_property
    def _local_nets(self):
        """Generic path: the net as (nu*nv, C) for the gather (C = 4 homogeneous if
        rational, else 3 Cartesian)."""
        nu, nv = self.weights.shape
        H = self._homogeneous if self.is_rational else self.control_points
        return np.ascontiguousarray(H.reshape(nu * nv, H.shape[2]))

    def _scattered(self, u: np.ndarray, v: np.ndarray, order: int) -> SurfaceDerivatives:
        """Flat (m,) parameters -> derivatives (m, 3).

        Single-span (Bezier) patches: Bernstein bases of the differenced nets (one GEMM
        per u-derivative order, then a per-point v contraction); otherwise local basis
        (A2.3) + one gather of the local control points. Processed in blocks of
        :data:`SCATTER_CHUNK` points so that the temporaries stay in cache (a loop over
        blocks, not over points); results are written straight into the outputs.
        """
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        m = u.shape[0]
        names = ("point", "su", "sv", "suu", "suv", "svv")[:1 if order == 0 else
                                                            (3 if order == 1 else 6)]
        out = {k: np.empty((m, 3)) for k in names}
        block = self._bezier_block if self._bezier_nets is not None else \
            self._scattered_block
        if m <= SCATTER_CHUNK:
            block(u, v, order, out)
        else:
            for s in range(0, m, SCATTER_CHUNK):
                sl = slice(s, s + SCATTER_CHUNK)
                block(u[sl], v[sl], order, {k: x[sl] for k, x in out.items()})
        return SurfaceDerivatives(**{k: out.get(k) for k in
                                     ("point", "su", "sv", "suu", "suv", "svv")})

    @staticmethod
    def _bernstein(t, n, kmax):
        """Bernstein bases ``B^(n-k)`` (rows ``i = 0..n-k``, (n-k+1, m)) for k <= kmax."""
        m = t.shape[0]
        tp = np.empty((n + 1, m))
        sp = np.empty((n + 1, m))
        tp[0] = 1.0
        sp[0] = 1.0
        if n >= 1:
            tp[1] = t
            np.subtract(1.0, t, out=sp[1])
        for k in range(2, n + 1):
            np.multiply(tp[k - 1], t, out=tp[k])
            np.multiply(sp[k - 1], sp[1], out=sp[k])
        out = []
        for k in range(min(kmax, n) + 1):
            d = n - k
            c = (_BINOM[d] if d < len(_BINOM) else
                 np.array([float(comb(d, i)) for i in range(d + 1)]))[:, None]
            b = tp[:d + 1] * sp[d::-1]
            b *= c
            out.append(b)
        return out

    def _bezier_block(self, u, v, order, out):
        mats, C, (u0, wu), (v0, wv) = self._bezier_nets
        p, q = self.degree
        m = u.shape[0]
        tu = np.clip((u - u0) / wu, 0.0, 1.0)
        tv = np.clip((v - v0) / wv, 0.0, 1.0)
        Bu = self._bernstein(tu, p, order)
        Bv = self._bernstein(tv, q, order)
        A = {}
        for a in range(order + 1):
            if a not in mats:
                continue
            M, blocks = mats[a]
            T = M @ Bu[a]                                       # (rows, m)
            for b, (r0, nj) in blocks.items():
                if a + b > order:
                    continue
                Tb = T[r0:r0 + nj * C].reshape(nj, C, m)
                A[(a, b)] = np.einsum("jcm,jm->cm", Tb, Bv[b])
        zero = None
        for a in range(order + 1):
            for b in range(order + 1 - a):
                if (a, b) not in A:
                    if zero is None:
                        zero = np.zeros((C, m))
                    A[(a, b)] = zero
        self._finish(A, order, C, out)

    def _finish(self, A, order, C, out):
        """Component-major ``A[(a, b)]`` (C, m) -> the (m, 3) outputs (quotient rule
        when rational)."""
        if C == 3:
            keys = {(0, 0): "point", (1, 0): "su", (0, 1): "sv", (2, 0): "suu",
                    (1, 1): "suv", (0, 2): "svv"}
            for key, name in keys.items():
                if name in out:
                    out[name][...] = A[key].T
            return
        if order == 0:
            np.divide(A[(0, 0)][:3].T, A[(0, 0)][3][:, None], out=out["point"])
            return
        _rational_grid(A, order, out)

    def _scattered_block(self, u, v, order, out):
        """Generic (multi-span) block: A2.3 bases, one gather of the (p+1)(q+1) local
        control points, contraction with einsum."""
        p, q = self.degree
        nu, nv = self.weights.shape
        u, v = self._clamp(u, v)
        su = _find_span(self.knots_u, p, nu, u)
        sv = _find_span(self.knots_v, q, nv, v)
        Nu = _basis_ders(self.knots_u, p, su, u, order)       # (o+1, p+1, m)
        Nv = _basis_ders(self.knots_v, q, sv, v, order)       # (o+1, q+1, m)
        Hf = self._local_nets
        C = Hf.shape[1]
        base = (su - p) * nv + (sv - q)                       # flat index of P_{su-p, sv-q}
        off = (np.arange(p + 1)[:, None] * nv + np.arange(q + 1)[None, :]).ravel()
        G = Hf[off[:, None] + base[None, :]]                  # ((p+1)(q+1), m, C)
        G = G.reshape(p + 1, q + 1, -1, C)
        A = {}
        for a in range(order + 1):
            T = np.einsum("im,ijmc->jcm", Nu[a], G)            # (q+1, C, m)
            for b in range(order + 1 - a):
                A[(a, b)] = np.einsum("jcm,jm->cm", T, Nv[b])
        self._finish(A, order, C, out)

    def _scattered_shaped(self, u, v, order):
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        u, v = np.broadcast_arrays(u, v)
        shape = u.shape
        d = self._scattered(u.ravel(), v.ravel(), order)
        r = lambda x: None if x is None else x.reshape(shape + (3,))  # noqa: E731
        return SurfaceDerivatives(r(d.point), r(d.su), r(d.sv), r(d.suu), r(d.suv),
                                  r(d.svv))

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
        each homogeneous coordinate ``c`` the product ``Bu^(a) P_c Bv^(b)^T`` (BLAS).
        """
        if order not in (0, 1, 2):
            raise ValueError("order must be 0, 1 or 2")
        p, q = self.degree
        nu, nv = self.weights.shape
        u = np.atleast_1d(np.asarray(u, dtype=np.float64))
        v = np.atleast_1d(np.asarray(v, dtype=np.float64))
        u, v = self._clamp(u, v)
        Bu = _dense_basis(self.knots_u, p, nu, u, order)      # (o+1, m, nu)
        Bv = _dense_basis(self.knots_v, q, nv, v, order)      # (o+1, n, nv)
        H = self._homogeneous                                 # (nu, nv, 4)
        m, n = u.shape[0], v.shape[0]
        combos = [(a, b) for a in range(order + 1) for b in range(order + 1 - a)]
        names = ("point", "su", "sv", "suu", "suv", "svv")[:len(combos)]
        out = {k: np.empty((m, n, 3)) for k in names}
        # T[a][c] = Bu^(a) P_c: (m, nv), one GEMM per component
        T = [[Bu[a] @ np.ascontiguousarray(H[:, :, c]) for c in range(4)]
             for a in range(order + 1)]
        BvT = [np.ascontiguousarray(Bv[b].T) for b in range(order + 1)]
        # rows in blocks of GRID_BLOCK_ROWS so that the quotient-rule temporaries stay
        # in cache (a loop over blocks, not over points)
        for r0 in range(0, m, GRID_BLOCK_ROWS):
            r1 = min(m, r0 + GRID_BLOCK_ROWS)
            A = {(a, b): [T[a][c][r0:r1] @ BvT[b] for c in range(4)] for (a, b) in combos}
            _rational_grid(A, order, {k: out[k][r0:r1] for k in names})
        return SurfaceDerivatives(**{k: out.get(k) for k in
                                     ("point", "su", "sv", "suu", "suv", "svv")})

    # --- normals ------------------------------------------------------------------------
    def _degenerate(self, su, sv, cross):
        ref = _dot(su, su) + _dot(sv, sv) + (1e-6 * self._scale) ** 2
        return np.linalg.norm(cross, axis=-1) <= DEGENERATE_REL_TOL * ref

    def _regular_params(self, u, v, order):
        """Derivatives at (u, v), with degenerate points moved slightly into the domain.

        Returns flat parameter arrays and the derivatives there (order >= 1).
        """
        u = np.asarray(u, dtype=np.float64)
        v = np.asarray(v, dtype=np.float64)
        u, v = np.broadcast_arrays(u, v)
        shape = u.shape
        u, v = self._clamp(u.ravel().copy(), v.ravel().copy())
        d = self._scattered(u, v, order)
        fields = {k: getattr(d, k) for k in ("point", "su", "sv", "suu", "suv", "svv")}
        fields = {k: (None if x is None else x.copy()) for k, x in fields.items()}
        bad = self._degenerate(fields["su"], fields["sv"],
                               np.cross(fields["su"], fields["sv"]))
        (u0, u1), (v0, v1) = self.domain
        uc, vc = 0.5 * (u0 + u1), 0.5 * (v0 + v1)
        for frac in DEGENERATE_OFFSETS:
            idx = np.nonzero(bad)[0]
            if idx.size == 0:
                break
            # move toward the domain centre along both parameters
            uu = u[idx] + np.sign(uc - u[idx]) * frac * (u1 - u0)
            vv = v[idx] + np.sign(vc - v[idx]) * frac * (v1 - v0)
            dd = self._scattered(uu, vv, order)
            cr = np.cross(dd.su, dd.sv)
            ok = ~self._degenerate(dd.su, dd.sv, cr)
            for k in ("su", "sv", "suu", "suv", "svv"):
                if fields[k] is not None:
                    fields[k][idx[ok]] = getattr(dd, k)[ok]
            bad[idx[ok]] = False
        return shape, fields, bad

    def _normals_from(self, su, sv, bad):
        n = np.cross(su, sv)
        n = _unit(n)
        if np.any(bad):   # still degenerate everywhere nearby: a defined, finite fallback
            n[bad] = _unit(np.where(np.linalg.norm(su[bad], axis=-1, keepdims=True) > 0,
                                    np.cross(su[bad], [0.0, 0.0, 1.0]) + [0, 0, 1e-300],
                                    [[0.0, 0.0, 1.0]]))
            n[bad & (np.linalg.norm(n, axis=-1) == 0)] = [0.0, 0.0, 1.0]
        return n

    def normal(self, u, v) -> np.ndarray:
        """Unit normal ``(Su x Sv)/|Su x Sv|``, shape ``(S..., 3)``.

        At degenerate points (collapsed edge, pole) the limit normal is returned: the
        normal at the nearest point moved inward by the first of
        :data:`DEGENERATE_OFFSETS` (fractions of the domain) that is regular. Never NaN.
        """
        shape, f, bad = self._regular_params(u, v, 1)
        return self._normals_from(f["su"], f["sv"], bad).reshape(shape + (3,))

    # --- curvature ----------------------------------------------------------------------
    def _forms_flat(self, u, v):
        shape, f, bad = self._regular_params(u, v, 2)
        n = self._normals_from(f["su"], f["sv"], bad)
        E, F, G = _dot(f["su"], f["su"]), _dot(f["su"], f["sv"]), _dot(f["sv"], f["sv"])
        L, M, N = _dot(f["suu"], n), _dot(f["suv"], n), _dot(f["svv"], n)
        return shape, f, n, (E, F, G, L, M, N)

    def fundamental_forms(self, u, v) -> FundamentalForms:
        """First and second fundamental forms (do Carmo 2.5, 3.3), each ``(S...)``.

        ``E = Su.Su``, ``F = Su.Sv``, ``G = Sv.Sv``, ``L = Suu.n``, ``M = Suv.n``,
        ``N = Svv.n``. At degenerate points the values at the regularised parameters
        (see :meth:`normal`) are returned.
        """
        shape, _, _, forms = self._forms_flat(u, v)
        return FundamentalForms(*(x.reshape(shape) for x in forms))

    def normal_curvature(self, u, v, du, dv) -> np.ndarray:
        """Normal curvature ``II(d, d) / I(d, d)`` of the tangent ``d = du Su + dv Sv``.

        Positive where the surface bends toward ``n = Su x Sv`` (1/length), ``(S...)``.
        """
        shape, _, _, (E, F, G, L, M, N) = self._forms_flat(u, v)
        du = np.broadcast_to(np.asarray(du, dtype=np.float64), shape).ravel()
        dv = np.broadcast_to(np.asarray(dv, dtype=np.float64), shape).ravel()
        two = L * du * du + 2 * M * du * dv + N * dv * dv
        one = E * du * du + 2 * F * du * dv + G * dv * dv
        return (two / one).reshape(shape)

    def principal_curvatures(self, u, v) -> PrincipalCurvatures:
        """Principal curvatures and directions (do Carmo 3.3: roots of
        ``det(II - k I) = 0``; Euler's formula holds between them).

        Returns
        -------
        PrincipalCurvatures
            ``k1 >= k2`` (S...), ``d1``, ``d2`` (S..., 3) unit 3-D tangents, ``d2 = n x d1``.
        """
        shape, f, n, (E, F, G, L, M, N) = self._forms_flat(u, v)
        det1 = E * G - F * F
        det1 = np.where(det1 > 0, det1, np.finfo(float).tiny)
        H = (E * N + G * L - 2 * F * M) / (2 * det1)
        K = (L * N - M * M) / det1
        disc = np.sqrt(np.maximum(H * H - K, 0.0))
        k1, k2 = H + disc, H - disc
        # eigenvector of (II - k1 I): pick the better-conditioned row
        a, b, c = L - k1 * E, M - k1 * F, N - k1 * G
        r1 = np.stack([-b, a], axis=-1)        # from row (a, b)
        r2 = np.stack([c, -b], axis=-1)        # from row (b, c)
        use2 = (b * b + c * c) > (a * a + b * b)
        duv = np.where(use2[:, None], r2, r1)
        d1 = duv[:, :1] * f["su"] + duv[:, 1:] * f["sv"]
        scale = (np.abs(L) + np.abs(M) + np.abs(N) + np.abs(k1) * (E + np.abs(F) + G))
        umb = (np.linalg.norm(d1, axis=-1) <= 1e-12 * scale * np.sqrt(E + G)) | (scale == 0)
        d1 = np.where(umb[:, None], f["su"], d1)
        # keep d1 tangent: remove any normal component, then normalise
        d1 = d1 - _dot(d1, n)[:, None] * n
        d1 = _unit(d1)
        d2 = np.cross(n, d1)
        return PrincipalCurvatures(k1.reshape(shape), k2.reshape(shape),
                                   d1.reshape(shape + (3,)), d2.reshape(shape + (3,)))

    # --- tessellation -------------------------------------------------------------------
    def _grid_params(self, counts_u, counts_v):
        bu, bv = self._spans("u"), self._spans("v")
        u = np.concatenate([np.linspace(bu[i], bu[i + 1], c + 1)[:-1]
                            for i, c in enumerate(counts_u)] + [bu[-1:]])
        v = np.concatenate([np.linspace(bv[i], bv[i + 1], c + 1)[:-1]
                            for i, c in enumerate(counts_v)] + [bv[-1:]])
        span_u = np.repeat(np.arange(len(counts_u)), counts_u)   # cell -> span
        span_v = np.repeat(np.arange(len(counts_v)), counts_v)
        return u, v, span_u, span_v

    def _second_maxima_cells(self, u, v):
        """Per-cell maxima of |Suu|, |Suv|, |Svv| over a 3x3 sample of each cell."""
        uh = np.empty(2 * len(u) - 1)
        uh[0::2], uh[1::2] = u, 0.5 * (u[:-1] + u[1:])
        vh = np.empty(2 * len(v) - 1)
        vh[0::2], vh[1::2] = v, 0.5 * (v[:-1] + v[1:])
        d = self.evaluate_grid(uh, vh, order=2)
        out = []
        for x in (d.suu, d.suv, d.svv):
            mag = np.linalg.norm(x, axis=-1)
            cm = np.zeros((len(u) - 1, len(v) - 1))
            for a in range(3):
                for b in range(3):
                    sl = mag[a:a + 2 * (len(u) - 1):2, b:b + 2 * (len(v) - 1):2]
                    cm = np.maximum(cm, sl)
            out.append(cm * TESS_SAFETY)
        return out, d.point[0::2, 0::2], d, uh, vh

    def _initial_counts(self, tol):
        bu, bv = self._spans("u"), self._spans("v")
        k = TESS_SAMPLES_PER_SPAN
        su = np.concatenate([np.linspace(bu[i], bu[i + 1], k) for i in range(len(bu) - 1)])
        sv = np.concatenate([np.linspace(bv[i], bv[i + 1], k) for i in range(len(bv) - 1)])
        d = self.evaluate_grid(su, sv, order=2)
        nsu, nsv = len(bu) - 1, len(bv) - 1
        mags = [np.linalg.norm(x, axis=-1).reshape(nsu, k, nsv, k).max(axis=(1, 3))
                * TESS_SAFETY for x in (d.suu, d.suv, d.svv)]
        Muu, Muv, Mvv = mags
        budget = 8.0 * tol / 3.0
        tiny = 1e-300
        du = np.diff(bu)[:, None]
        dv = np.diff(bv)[None, :]
        # cap the steps at the span widths first, so that a straight direction (zero
        # second derivative) gives a finite cross term
        hu = np.minimum(np.sqrt(budget / np.maximum(Muu, tiny)), du)
        hv = np.minimum(np.sqrt(budget / np.maximum(Mvv, tiny)), dv)
        cross = 2.0 * Muv * hu * hv
        s = np.sqrt(np.minimum(1.0, budget / np.maximum(cross, tiny)))
        hu, hv = hu * s, hv * s
        cu = np.ceil(du / np.minimum(hu, du)).astype(int)
        cv = np.ceil(dv / np.minimum(hv, dv)).astype(int)
        return np.maximum(cu.max(axis=1), 1), np.maximum(cv.max(axis=0), 1)

    def tessellate(self, chordal_tolerance: float) -> Tessellation:
        """Triangle mesh within ``chordal_tolerance`` (length units) of the surface.

        Algorithm
        ---------
        1. Per knot span, sample ``|Suu|, |Suv|, |Svv|`` on a
           ``TESS_SAMPLES_PER_SPAN``-squared grid (times :data:`TESS_SAFETY`) and choose
           cell sizes with ``(1/8)(Muu hu^2 + 2 Muv hu hv + Mvv hv^2) <= tol`` (the error
           of linear interpolation on a triangle of the cell; the cross term follows
           from ``2|du dv| <= du^2 hv/hu + dv^2 hu/hv``). Counts per u-span are the
           maximum over the v-spans (and vice versa), so the grid is a conforming
           tensor grid.
        2. Per cell, re-sample the second derivatives on a 3x3 sub-grid and evaluate
           the bound; measure the true deviation ``|mesh(x) - S(x)|`` at every edge
           midpoint and triangle centroid. Spans whose cells exceed ``tol`` are
           subdivided (in the dominant direction) and the round repeats.
        3. Each quad ``(i,j),(i+1,j),(i+1,j+1),(i,j+1)`` gives two triangles whose
           vertex order is counter-clockwise in (u, v), so face normals follow
           ``Su x Sv``. Zero-area triangles (collapsed edges) are dropped.

        Returns
        -------
        Tessellation
        """
        import trimesh

        tol = float(chordal_tolerance)
        if not (tol > 0 and np.isfinite(tol)):
            raise ValueError("chordal_tolerance must be a positive finite number")
        cu, cv = self._initial_counts(tol)
        for _round in range(TESS_MAX_ROUNDS):
            u, v, span_u, span_v = self._grid_params(cu, cv)
            (Muu, Muv, Mvv), P, d3, uh, vh = self._second_maxima_cells(u, v)
            hu = np.diff(u)[:, None]
            hv = np.diff(v)[None, :]
            tu = Muu * hu * hu + Muv * hu * hv
            tv = Mvv * hv * hv + Muv * hu * hv
            bound = (tu + tv) / 8.0
            dev = self._measured_deviation(u, v, P, d3.point)
            cell_err = np.maximum(bound, dev)
            fail = cell_err > tol
            too_big = (len(u) * len(v) * 4 > TESS_MAX_VERTICES)
            if not fail.any() or too_big:
                break
            ref_u = fail & (tu >= 0.5 * np.maximum(tu, tv))
            ref_v = fail & (tv >= 0.5 * np.maximum(tu, tv))
            grow_u = np.zeros(len(cu), bool)
            grow_v = np.zeros(len(cv), bool)
            grow_u[np.unique(span_u[np.nonzero(ref_u)[0]])] = True
            grow_v[np.unique(span_v[np.nonzero(ref_v)[1]])] = True
            # grow by the factor the bound asks for (at least 2x, h^2 scaling)
            factor = np.sqrt(cell_err.max() / tol)
            f = int(np.clip(np.ceil(factor * 1.05), 2, 8))
            cu = np.where(grow_u, cu * f, cu)
            cv = np.where(grow_v, cv * f, cv)
        chordal_error = float(cell_err.max())

        m, n = len(u), len(v)
        verts = P.reshape(-1, 3)
        uu, vv = np.meshgrid(u, v, indexing="ij")
        uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
        idx = np.arange(m * n).reshape(m, n)
        a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
        c, dd = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        faces = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, dd], 1)])
        tri = verts[faces]
        e = np.stack([tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], 1)
        area2 = np.linalg.norm(np.cross(e[:, 0], -e[:, 2]), axis=-1)
        lmax2 = (np.linalg.norm(e, axis=-1) ** 2).max(axis=1)
        keep = area2 > 2.0 * TESS_DEGENERATE_AREA_REL * np.maximum(lmax2, np.finfo(float).tiny)
        mesh = trimesh.Trimesh(vertices=verts, faces=faces[keep], process=False,
                               validate=False)
        return Tessellation(mesh=mesh, uv=uv, chordal_error=chordal_error)

    def _measured_deviation(self, u, v, P, Ph):
        """Per-cell max of |mesh - S| at edge midpoints, the diagonal midpoint and the
        two triangle centroids. ``P`` (m, n, 3) grid points, ``Ph`` the half-grid."""
        mid_u_edge = np.linalg.norm(0.5 * (P[:-1] + P[1:]) - Ph[1::2, 0::2], axis=-1)
        mid_v_edge = np.linalg.norm(0.5 * (P[:, :-1] + P[:, 1:]) - Ph[0::2, 1::2], axis=-1)
        diag = np.linalg.norm(0.5 * (P[:-1, :-1] + P[1:, 1:]) - Ph[1::2, 1::2], axis=-1)
        dev = np.maximum.reduce([mid_u_edge[:, :-1], mid_u_edge[:, 1:],
                                 mid_v_edge[:-1, :], mid_v_edge[1:, :], diag])
        hu, hv = np.diff(u), np.diff(v)
        # triangle (00, 10, 11): centroid (2/3, 1/3); triangle (00, 11, 01): (1/3, 2/3)
        c1 = self.evaluate_grid(u[:-1] + hu * (2 / 3), v[:-1] + hv / 3, order=0).point
        c2 = self.evaluate_grid(u[:-1] + hu / 3, v[:-1] + hv * (2 / 3), order=0).point
        m1 = (P[:-1, :-1] + P[1:, :-1] + P[1:, 1:]) / 3.0
        m2 = (P[:-1, :-1] + P[1:, 1:] + P[:-1, 1:]) / 3.0
        dev = np.maximum(dev, np.linalg.norm(m1 - c1, axis=-1))
        return np.maximum(dev, np.linalg.norm(m2 - c2, axis=-1))

    # --- projection ---------------------------------------------------------------------
    def project(self, points, uv_seed=None) -> Projection:
        """Closest points on the surface (within the parameter domain).

        Parameters
        ----------
        points : array_like (n, 3)
        uv_seed : array_like (n, 2), optional
            Starting parameters; default: the nearest sample of a seed grid
            (``PROJ_SEEDS_PER_SPAN`` per knot span, ``scipy.spatial.cKDTree``).

        Returns
        -------
        Projection

        Notes
        -----
        Vectorised Newton on ``f = |S - P|^2 / 2`` with exact Hessian
        (``Su.Su + (S-P).Suu`` ...), falling back to damped Gauss-Newton where it is not
        positive definite, backtracking on ``f``, and an active-set clamp to the domain:
        a parameter at its bound whose gradient points outward is frozen and Newton runs
        in the other one, which yields the closest point on a boundary edge or corner.
        """
        from scipy.spatial import cKDTree

        P = np.atleast_2d(np.asarray(points, dtype=np.float64))
        npts = P.shape[0]
        (u0, u1), (v0, v1) = self.domain
        if uv_seed is None:
            bu, bv = self._spans("u"), self._spans("v")
            mu = max(PROJ_SEEDS_PER_SPAN * (len(bu) - 1), PROJ_MIN_SEEDS)
            mv = max(PROJ_SEEDS_PER_SPAN * (len(bv) - 1), PROJ_MIN_SEEDS)
            su = np.unique(np.concatenate([np.linspace(u0, u1, mu), bu]))
            sv = np.unique(np.concatenate([np.linspace(v0, v1, mv), bv]))
            G = self.evaluate_grid(su, sv, order=0).point.reshape(-1, 3)
            _, k = cKDTree(G).query(P)
            uv = np.stack([su[k // len(sv)], sv[k % len(sv)]], axis=1)
        else:
            uv = np.array(uv_seed, dtype=np.float64).reshape(npts, 2)
        lo = np.array([u0, v0])
        hi = np.array([u1, v1])
        width = hi - lo
        uv = np.clip(uv, lo, hi)

        def fval(uvx, Q):
            s = self._scattered(uvx[:, 0], uvx[:, 1], 0).point - Q
            return 0.5 * _dot(s, s)

        names = ("point", "su", "sv", "suu", "suv", "svv")
        lim = 0.25 * width
        # Active points: indices ``idx``, parameters ``x`` and the order-2 derivatives
        # there (``d``). The order-2 evaluation at the full Newton step is also the
        # line-search test; it is reused as the next iteration's derivatives for every
        # point that accepts the full step, so an iteration costs one order-2 evaluation
        # plus order-0 evaluations for the (few) points that backtrack.
        idx = np.arange(npts)
        x = uv.copy()
        d = self._scattered(x[:, 0], x[:, 1], 2)
        d = {k: getattr(d, k) for k in names}
        for _ in range(PROJ_MAX_ITER):
            if idx.size == 0:
                break
            Q = P[idx]
            r = d["point"] - Q
            su, sv = d["su"], d["sv"]
            g0, g1 = _dot(r, su), _dot(r, sv)
            gn_uu, gn_uv, gn_vv = _dot(su, su), _dot(su, sv), _dot(sv, sv)
            huu = gn_uu + _dot(r, d["suu"])
            huv = gn_uv + _dot(r, d["suv"])
            hvv = gn_vv + _dot(r, d["svv"])
            det = huu * hvv - huv * huv
            notpd = (huu <= 0) | (det <= 1e-12 * (huu * hvv + huv * huv))
            if notpd.any():
                # damped Gauss-Newton where the Hessian is not positive definite
                lam = 1e-9 * (gn_uu + gn_vv) + 1e-300
                huu = np.where(notpd, gn_uu + lam, huu)
                huv = np.where(notpd, gn_uv, huv)
                hvv = np.where(notpd, gn_vv + lam, hvv)
                det = huu * hvv - huv * huv
            det = np.where(det > 0, det, 1e-300)
            step = np.empty_like(x)
            step[:, 0] = -(hvv * g0 - huv * g1) / det
            step[:, 1] = -(huu * g1 - huv * g0) / det
            # active set: frozen coordinates sit on a bound with the gradient pushing out
            xu, xv = x[:, 0], x[:, 1]
            fz_u = ((xu <= lo[0]) & (g0 > 0)) | ((xu >= hi[0]) & (g0 < 0))
            fz_v = ((xv <= lo[1]) & (g1 > 0)) | ((xv >= hi[1]) & (g1 < 0))
            if fz_u.any() or fz_v.any():
                only_v = fz_u & ~fz_v
                only_u = fz_v & ~fz_u
                step[only_v, 0] = 0.0
                step[only_v, 1] = -g1[only_v] / np.maximum(hvv[only_v], 1e-300)
                step[only_u, 0] = -g0[only_u] / np.maximum(huu[only_u], 1e-300)
                step[only_u, 1] = 0.0
                step[fz_u & fz_v] = 0.0
            # limit the step to a quarter of the domain
            np.clip(step, -lim, lim, out=step)
            new = np.clip(x + step, lo, hi)
            # converged: the (Newton) step is at the rounding level -> take it and stop
            # (the line search would only compare rounding noise of f)
            tiny = (np.abs(new - x) / width).max(axis=1) <= PROJ_CONVERGED_STEP
            if tiny.any():
                uv[idx[tiny]] = new[tiny]
                go = ~tiny
                idx, x, new, step, r, Q = idx[go], x[go], new[go], step[go], r[go], Q[go]
                if idx.size == 0:
                    break
            f0 = 0.5 * _dot(r, r)
            dn = self._scattered(new[:, 0], new[:, 1], 2)
            dn = {k: getattr(dn, k) for k in names}
            rn = dn["point"] - Q
            f1 = 0.5 * _dot(rn, rn)
            worse = f1 > f0
            if worse.any():
                # Near the minimum the decrease of f predicted by the quadratic model,
                # -g.step/2 (Newton or reduced Newton), is below the rounding level of f
                # (~ |r| eps |S|): f cannot tell better from worse there. Accept such a
                # full Newton step if the free gradient at least halves (measured with
                # the order-2 evaluation at the new point that is there anyway);
                # otherwise backtrack on f as before.
                w = np.nonzero(worse)[0]
                pred = -0.5 * (g0[w] * step[w, 0] + g1[w] * step[w, 1])
                rw = np.sqrt(2.0 * f0[w])
                noise = PROJ_F_NOISE * rw * (self._coord_scale + np.abs(Q[w]).max(axis=1))
                mu, mv = ~fz_u[w], ~fz_v[w]
                go_old = np.hypot(g0[w] * mu, g1[w] * mv)
                rnw = rn[w]
                go_new = np.hypot(_dot(rnw, dn["su"][w]) * mu, _dot(rnw, dn["sv"][w]) * mv)
                ok = ~notpd[w] & (pred <= noise) & (go_new <= 0.5 * go_old)
                worse[w[ok]] = False
                f1[w[ok]] = f0[w[ok]]           # accepted: not "worse" below either
            worse = f1 > f0 * (1 + 1e-15) + 1e-300
            back = None
            if worse.any():
                # backtracking (order-0 evaluations) for the points that got worse
                back = np.nonzero(worse)[0]
                xb, sb, f0b, Qb = x[back], step[back], f0[back], Q[back]
                newb, f1b = new[back], f1[back]
                t = np.ones(back.size)
                for _h in range(PROJ_LINE_SEARCH_HALVINGS):
                    wb = f1b > f0b * (1 + 1e-15) + 1e-300
                    if not wb.any():
                        break
                    t[wb] *= 0.5
                    cand = np.clip(xb[wb] + t[wb, None] * sb[wb], lo, hi)
                    newb[wb] = cand
                    f1b[wb] = fval(cand, Qb[wb])
                new[back] = newb
                f1[back] = f1b
            worse = f1 > f0
            new[worse] = x[worse]
            moved = (np.abs(new - x) / width).max(axis=1)
            uv[idx] = new
            keep = ~((moved <= PROJ_STEP_TOL) | worse)
            idx, x = idx[keep], new[keep]
            d = {k: v[keep] for k, v in dn.items()}
            if back is not None:
                # accepted after backtracking: derivatives at the accepted point
                redo = np.zeros(worse.size, bool)
                redo[back] = True
                redo = np.nonzero(redo[keep])[0]
                if redo.size:
                    dr = self._scattered(x[redo, 0], x[redo, 1], 2)
                    for k in names:
                        d[k][redo] = getattr(dr, k)
        pt = self._scattered(uv[:, 0], uv[:, 1], 0).point
        dist = np.linalg.norm(pt - P, axis=-1)
        return Projection(uv=uv, point=pt, distance=dist)
