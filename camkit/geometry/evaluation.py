"""Evaluation kernels of tensor-product NURBS surfaces: points and partial derivatives up
to order 2, vectorised over points.

Three routes, all writing into preallocated ``(..., 3)`` output arrays:

- :func:`bezier_block`: a single-span (Bezier) patch, from the Bernstein bases of the
  differenced control nets of :func:`differenced_nets` (one GEMM per u-derivative order);
- :func:`bspline_block`: any clamped B-spline / NURBS, from the local A2.3 bases and one
  gather of the ``(p+1)(q+1)`` local control points per point;
- :func:`grid`: a product grid ``u x v``, from dense basis matrices (BLAS products).

Rational surfaces are evaluated on the homogeneous net ``S_h = (w x, w y, w z, w)``; the
Cartesian derivatives follow by the quotient rule (NURBS Book Eq. 4.20,
:func:`quotient_rule`). Intermediate arrays are **component-major**: ``A[(a, b)][c]`` is
component ``c`` of ``d^(a+b) S_h / du^a dv^b``.
"""
from __future__ import annotations

import numpy as np

from camkit.geometry.basis import basis_derivatives, bernstein, dense_basis, find_span

__all__ = [
    "DERIVATIVE_ORDERS", "GRID_BLOCK_ROWS", "fields_up_to", "quotient_rule",
    "to_cartesian", "differenced_nets", "bezier_block", "bspline_block", "grid",
]

#: :func:`grid` works on blocks of this many u rows (cache-sized temporaries).
GRID_BLOCK_ROWS = 32

#: The output fields and the derivative orders ``(a, b)`` of ``d^(a+b) S / du^a dv^b``
#: they hold.
DERIVATIVE_ORDERS = {"point": (0, 0), "su": (1, 0), "sv": (0, 1), "suu": (2, 0),
                     "suv": (1, 1), "svv": (0, 2)}
_FIELDS = tuple(DERIVATIVE_ORDERS)


def fields_up_to(order: int) -> tuple[str, ...]:
    """Fields filled by an evaluation of ``order`` (0, 1, 2): 1, 3 or 6 of them."""
    return _FIELDS[:(order + 1) * (order + 2) // 2]


def quotient_rule(A: dict, order: int, out: dict) -> None:
    """Rational derivatives from homogeneous ones by the quotient rule (Eq. 4.20).

    With ``S_h = (w S, w)``: ``S = A / w``, ``Su = (Au - wu S) / w``,
    ``Suu = (Auu - 2 wu Su - wuu S) / w``, ``Suv = (Auv - wu Sv - wv Su - wuv S) / w``.

    Parameters
    ----------
    A : dict of (a, b) -> sequence of 4 ndarray (...)
        Component-major homogeneous derivatives ``A[(a, b)][c]``, ``c = 3`` the weight.
        The first-order entries are scaled in place.
    order : {0, 1, 2}
    out : dict of str -> ndarray (..., 3)
        Written in place (keys ``point, su, sv[, suu, suv, svv]``).
    """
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


def to_cartesian(A: dict, order: int, C: int, out: dict) -> None:
    """Component-major ``A[(a, b)]`` ``(C, m)`` -> the ``(m, 3)`` arrays of ``out``.

    ``C = 3``: Cartesian (polynomial) derivatives, copied; ``C = 4``: homogeneous, by
    :func:`quotient_rule`.
    """
    if C == 3:
        for name, key in DERIVATIVE_ORDERS.items():
            if name in out:
                out[name][...] = A[key].T
        return
    if order == 0:
        np.divide(A[(0, 0)][:3].T, A[(0, 0)][3][:, None], out=out["point"])
        return
    quotient_rule(A, order, out)


def differenced_nets(H: np.ndarray, degree: tuple[int, int], domain):
    """Control nets of the derivatives of a Bezier patch, laid out for :func:`bezier_block`.

    For every derivative combination ``(a, b)`` (``a + b <= 2``) the control net of
    ``d^(a+b) S_h / du^a dv^b`` as a Bezier patch of degree ``(p-a, q-b)``: forward
    differences of the net times ``p!/(p-a)! q!/(q-b)!`` and the chain-rule factor
    ``1 / ((u1 - u0)^a (v1 - v0)^b)`` of the domain widths. Stored per ``a`` as one matrix
    ``sum_b (q+1-b) C`` x ``(p+1-a)`` (component-major rows) so that the u contraction of
    all points is one GEMM per ``a``.

    Parameters
    ----------
    H : ndarray (p + 1, q + 1, C)
        Homogeneous (``C = 4``, rational) or Cartesian (``C = 3``) control net.
    degree : (int, int)
    domain : ((u0, u1), (v0, v1))

    Returns
    -------
    (mats, C, (u0, u_width), (v0, v_width))
        ``mats[a] = (matrix, {b: (first row, q + 1 - b)})``.
    """
    p, q = degree
    C = H.shape[2]
    (u0, u1), (v0, v1) = domain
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


def bezier_block(nets, degree: tuple[int, int], u: np.ndarray, v: np.ndarray, order: int,
                 out: dict) -> None:
    """Single-span patch at ``(u, v)`` ``(m,)`` from :func:`differenced_nets` ``nets``.

    Parameters are mapped to ``[0, 1]`` and clamped; derivatives of an order above the
    degree are zero. ``out`` holds the ``(m, 3)`` arrays of :func:`fields_up_to`.
    """
    mats, C, (u0, wu), (v0, wv) = nets
    p, q = degree
    m = u.shape[0]
    tu = np.clip((u - u0) / wu, 0.0, 1.0)
    tv = np.clip((v - v0) / wv, 0.0, 1.0)
    Bu = bernstein(tu, p, order)
    Bv = bernstein(tv, q, order)
    A = {}
    for a in range(order + 1):
        if a not in mats:                # a > p: the derivative is zero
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
    to_cartesian(A, order, C, out)


def bspline_block(local_net: np.ndarray, degree: tuple[int, int], knots_u: np.ndarray,
                  knots_v: np.ndarray, n_ctrl: tuple[int, int], u: np.ndarray,
                  v: np.ndarray, order: int, out: dict) -> None:
    """Any clamped B-spline / NURBS at ``(u, v)`` ``(m,)``, already clamped to the domain.

    A2.3 bases, one gather of the ``(p+1)(q+1)`` local control points of
    ``local_net`` ``(nu nv, C)`` (the net flattened row-major), contraction with einsum.
    ``out`` holds the ``(m, 3)`` arrays of :func:`fields_up_to`.
    """
    p, q = degree
    nu, nv = n_ctrl
    su = find_span(knots_u, p, nu, u)
    sv = find_span(knots_v, q, nv, v)
    Nu = basis_derivatives(knots_u, p, su, u, order)      # (o+1, p+1, m)
    Nv = basis_derivatives(knots_v, q, sv, v, order)      # (o+1, q+1, m)
    C = local_net.shape[1]
    base = (su - p) * nv + (sv - q)                       # flat index of P_{su-p, sv-q}
    off = (np.arange(p + 1)[:, None] * nv + np.arange(q + 1)[None, :]).ravel()
    G = local_net[off[:, None] + base[None, :]]           # ((p+1)(q+1), m, C)
    G = G.reshape(p + 1, q + 1, -1, C)
    A = {}
    for a in range(order + 1):
        T = np.einsum("im,ijmc->jcm", Nu[a], G)            # (q+1, C, m)
        for b in range(order + 1 - a):
            A[(a, b)] = np.einsum("jcm,jm->cm", T, Nv[b])
    to_cartesian(A, order, C, out)


def grid(H: np.ndarray, degree: tuple[int, int], knots_u: np.ndarray, knots_v: np.ndarray,
         u: np.ndarray, v: np.ndarray, order: int) -> dict[str, np.ndarray]:
    """Points and partials on the product grid ``u x v``.

    Dense basis matrices ``Bu^(a)`` (m, nu), ``Bv^(b)`` (n, nv) from A2.3, then for each
    homogeneous coordinate ``c`` the product ``Bu^(a) H_c Bv^(b)^T`` (BLAS), and the
    quotient rule in blocks of :data:`GRID_BLOCK_ROWS` rows.

    Parameters
    ----------
    H : ndarray (nu, nv, 4)
        Homogeneous control net.
    degree : (int, int)
    knots_u, knots_v : ndarray
    u : ndarray (m,)
    v : ndarray (n,)
        Parameters, clamped to the domain.
    order : {0, 1, 2}

    Returns
    -------
    dict of str -> ndarray (m, n, 3)
        The fields of :func:`fields_up_to`.
    """
    p, q = degree
    nu, nv = H.shape[:2]
    Bu = dense_basis(knots_u, p, nu, u, order)            # (o+1, m, nu)
    Bv = dense_basis(knots_v, q, nv, v, order)            # (o+1, n, nv)
    m, n = u.shape[0], v.shape[0]
    combos = [(a, b) for a in range(order + 1) for b in range(order + 1 - a)]
    names = fields_up_to(order)
    out = {k: np.empty((m, n, 3)) for k in names}
    # T[a][c] = Bu^(a) H_c: (m, nv), one GEMM per component
    T = [[Bu[a] @ np.ascontiguousarray(H[:, :, c]) for c in range(4)]
         for a in range(order + 1)]
    BvT = [np.ascontiguousarray(Bv[b].T) for b in range(order + 1)]
    # rows in blocks of GRID_BLOCK_ROWS so that the quotient-rule temporaries stay in
    # cache (a loop over blocks, not over points)
    for r0 in range(0, m, GRID_BLOCK_ROWS):
        r1 = min(m, r0 + GRID_BLOCK_ROWS)
        A = {(a, b): [T[a][c][r0:r1] @ BvT[b] for c in range(4)] for (a, b) in combos}
        quotient_rule(A, order, {k: out[k][r0:r1] for k in names})
    return out
