"""Quaternions and dual quaternions, batched over leading axes.

Conventions (FORMATS.md section 2, the paper's Eqs. 1-5):

* a quaternion ``q = q1 i + q2 j + q3 k + q4`` is stored ``[q1, q2, q3, q4]``, scalar
  **last** (the same order as ``scipy.spatial.transform.Rotation.as_quat``);
* a dual quaternion ``Q = q + eps q0`` is stored as 8 numbers ``[q, q0]``;
* a displacement with unit rotation ``q`` and translation ``d`` has ``q0 = 1/2 d q``
  (Eq. 4, ``d`` a pure quaternion multiplied on the left);
* ``Q`` maps cutter-frame homogeneous points ``P = (x, p4)`` by Eq. (5):
  ``P~ = q P q* + p4 (q0 q* - q q0*)``, weight ``p4 |q|^2``. This holds for **any**
  ``q != 0``: neither unit norm nor the Study condition ``q . q0 = 0`` is needed, which
  is what makes a Bezier curve of dual quaternions a rational motion.

Every function takes arrays with arbitrary leading shape ``(...)``; quaternions are
``(..., 4)``, dual quaternions ``(..., 8)``, points and vectors ``(..., 3)``, matrices
``(..., 4, 4)``. Nothing loops over poses in Python.
"""
from __future__ import annotations

import numpy as np

__all__ = [
    "qmul", "qconj", "quat_from_axis_angle", "quat_to_matrix", "quat_from_matrix",
    "dq_from_rotation_translation", "dq_from_matrix", "dq_to_matrix", "dq_mul",
    "dq_conj", "dq_normalize", "dq_rotation", "dq_translation", "dq_transform_points",
    "h_matrix", "h_polar", "align_signs", "dq_identity",
]


def qmul(a, b):
    """Hamilton product ``a b`` of quaternions (scalar last).

    Parameters
    ----------
    a, b : (..., 4) array_like
        Broadcast against each other.

    Returns
    -------
    (..., 4) ndarray
        ``(a4 b_v + b4 a_v + a_v x b_v, a4 b4 - a_v . b_v)``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    vec = aw * bv + bw * av + np.cross(av, bv)
    w = aw * bw - np.sum(av * bv, axis=-1, keepdims=True)
    return np.concatenate([vec, w], axis=-1)


def qconj(q):
    """Quaternion conjugate ``q* = -q_v + q4``; ``(..., 4) -> (..., 4)``."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def quat_from_axis_angle(axis, angle):
    """Unit quaternion of a rotation by ``angle`` about ``axis`` (Eq. 3).

    Parameters
    ----------
    axis : (..., 3) array_like
        Rotation axis (normalised here).
    angle : (...) array_like
        Angle in radians, right-handed about ``axis``.

    Returns
    -------
    (..., 4) ndarray
        ``(s sin(theta/2), cos(theta/2))``.
    """
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=-1)


def quat_to_matrix(q):
    """Rotation matrix of a quaternion of any non-zero norm.

    ``R = H[0:3, 0:3] / |q|^2`` with the quadratic form of MOTION_MATH.md section 1.

    Parameters
    ----------
    q : (..., 4) array_like

    Returns
    -------
    (..., 3, 3) ndarray
    """
    q = np.asarray(q, dtype=float)
    x, y, z, w = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    n = x * x + y * y + z * z + w * w
    r = np.empty(q.shape[:-1] + (3, 3))
    r[..., 0, 0] = w * w + x * x - y * y - z * z
    r[..., 0, 1] = 2 * (x * y - z * w)
    r[..., 0, 2] = 2 * (x * z + y * w)
    r[..., 1, 0] = 2 * (x * y + z * w)
    r[..., 1, 1] = w * w - x * x + y * y - z * z
    r[..., 1, 2] = 2 * (y * z - x * w)
    r[..., 2, 0] = 2 * (x * z - y * w)
    r[..., 2, 1] = 2 * (y * z + x * w)
    r[..., 2, 2] = w * w - x * x - y * y + z * z
    return r / n[..., None, None]


def quat_from_matrix(r):
    """Unit quaternion (scalar last, ``q4 >= 0``) of rotation matrices ``(..., 3, 3)``.

    Uses scipy's robust (Shepperd-type) conversion.
    """
    from scipy.spatial.transform import Rotation

    r = np.asarray(r, dtype=float)
    flat = r.reshape(-1, 3, 3)
    q = Rotation.from_matrix(flat).as_quat()
    q = np.where(q[:, 3:] < 0, -q, q)
    return q.reshape(r.shape[:-2] + (4,))


def dq_identity(shape=()):
    """Identity dual quaternions of leading shape ``shape`` (a tuple), ``(*shape, 8)``."""
    out = np.zeros(tuple(shape) + (8,))
    out[..., 3] = 1.0
    return out


def dq_from_rotation_translation(q, d):
    """Dual quaternion of the displacement ``x -> R(q) x + d`` (Eqs. 3-4).

    Parameters
    ----------
    q : (..., 4) array_like
        Rotation quaternion (normalised here).
    d : (..., 3) array_like
        Translation in the fixed frame.

    Returns
    -------
    (..., 8) ndarray
        ``[q, 1/2 d q]`` (left product, Eq. 4).
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    d = np.asarray(d, dtype=float)
    dq = np.concatenate([d, np.zeros(d.shape[:-1] + (1,))], axis=-1)
    q, dq = np.broadcast_arrays(q, dq)
    return np.concatenate([q, 0.5 * qmul(dq, q)], axis=-1)


def dq_from_matrix(m):
    """Dual quaternion of rigid 4x4 matrices ``(..., 4, 4)``, normalised, ``q4 >= 0``."""
    m = np.asarray(m, dtype=float)
    return dq_from_rotation_translation(quat_from_matrix(m[..., :3, :3]), m[..., :3, 3])


def dq_rotation(dq):
    """Rotation matrices ``(..., 3, 3)`` of dual quaternions ``(..., 8)`` (any norm)."""
    return quat_to_matrix(np.asarray(dq, dtype=float)[..., :4])


def dq_translation(dq):
    """Translations ``d = 2 vec(q0 q*) / |q|^2``, ``(..., 8) -> (..., 3)``.

    Valid for any ``q != 0`` and any dual part (no Study condition needed).
    """
    dq = np.asarray(dq, dtype=float)
    q, q0 = dq[..., :4], dq[..., 4:]
    n = np.sum(q * q, axis=-1, keepdims=True)
    return 2.0 * qmul(q0, qconj(q))[..., :3] / n


def dq_to_matrix(dq):
    """Homogeneous 4x4 rigid matrices ``(..., 4, 4)`` of dual quaternions ``(..., 8)``."""
    dq = np.asarray(dq, dtype=float)
    out = np.zeros(dq.shape[:-1] + (4, 4))
    out[..., :3, :3] = dq_rotation(dq)
    out[..., :3, 3] = dq_translation(dq)
    out[..., 3, 3] = 1.0
    return out


def dq_mul(a, b):
    """Product ``A B = a b + eps (a b0 + a0 b)``: the displacement B, then A.

    ``H(A B) = H(A) H(B)``; ``(..., 8) x (..., 8) -> (..., 8)``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    real = qmul(a[..., :4], b[..., :4])
    dual = qmul(a[..., :4], b[..., 4:]) + qmul(a[..., 4:], b[..., :4])
    return np.concatenate([real, dual], axis=-1)


def dq_conj(dq):
    """Quaternion conjugate of both parts, ``q* + eps q0*``.

    For a unit dual quaternion this is the inverse displacement.
    """
    dq = np.asarray(dq, dtype=float)
    return np.concatenate([qconj(dq[..., :4]), qconj(dq[..., 4:])], axis=-1)


def dq_normalize(dq):
    """Unit, Study-conform representative of the same displacement.

    Divides by ``|q|`` and removes the component of ``q0`` along ``q``
    (``q0 - (q . q0) q``), which leaves ``H`` unchanged (MOTION_MATH.md 1, 3b).
    """
    dq = np.asarray(dq, dtype=float)
    q, q0 = dq[..., :4], dq[..., 4:]
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    q = q / n
    q0 = q0 / n
    q0 = q0 - np.sum(q * q0, axis=-1, keepdims=True) * q
    return np.concatenate([q, q0], axis=-1)


def h_matrix(dq):
    """The 4x4 matrix [H] of Eq. (5), quadratic in the 8 components.

    ``[H] (x, p4) = (q P q* + p4 (q0 q* - q q0*), p4 |q|^2)``; the first three columns
    are ``|q|^2 R`` and the fourth is ``(2 vec(q0 q*), |q|^2)``.

    Parameters
    ----------
    dq : (..., 8) array_like

    Returns
    -------
    (..., 4, 4) ndarray
    """
    dq = np.asarray(dq, dtype=float)
    q1, q2, q3, q4, p1, p2, p3, p4 = np.moveaxis(dq, -1, 0)
    h = np.zeros(dq.shape[:-1] + (4, 4))
    h[..., 0, 0] = q4 * q4 + q1 * q1 - q2 * q2 - q3 * q3
    h[..., 0, 1] = 2 * (q1 * q2 - q3 * q4)
    h[..., 0, 2] = 2 * (q1 * q3 + q2 * q4)
    h[..., 1, 0] = 2 * (q1 * q2 + q3 * q4)
    h[..., 1, 1] = q4 * q4 - q1 * q1 + q2 * q2 - q3 * q3
    h[..., 1, 2] = 2 * (q2 * q3 - q1 * q4)
    h[..., 2, 0] = 2 * (q1 * q3 - q2 * q4)
    h[..., 2, 1] = 2 * (q2 * q3 + q1 * q4)
    h[..., 2, 2] = q4 * q4 - q1 * q1 - q2 * q2 + q3 * q3
    h[..., 0, 3] = 2 * (q4 * p1 - q1 * p4 + q2 * p3 - q3 * p2)
    h[..., 1, 3] = 2 * (q4 * p2 - q2 * p4 + q3 * p1 - q1 * p3)
    h[..., 2, 3] = 2 * (q4 * p3 - q3 * p4 + q1 * p2 - q2 * p1)
    h[..., 3, 3] = q1 * q1 + q2 * q2 + q3 * q3 + q4 * q4
    return h


def h_polar(a, b):
    """Polarised (symmetric bilinear) form ``Hsym(A, B) = 1/2 [H(A+B) - H(A) - H(B)]``.

    ``Hsym(A, A) = H(A)``; it is what the product of Bezier curves in dual-quaternion
    space needs (MOTION_MATH.md section 2). ``(..., 8) x (..., 8) -> (..., 4, 4)``.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    return 0.5 * (h_matrix(a + b) - h_matrix(a) - h_matrix(b))


def dq_transform_points(dq, x):
    """Cutter-frame points ``x`` to the fixed frame, ``R x + d`` (Eq. 5 divided by its weight).

    Parameters
    ----------
    dq : (..., 8) array_like
    x : (..., 3) array_like
        Broadcast against ``dq``'s leading shape.

    Returns
    -------
    (..., 3) ndarray
    """
    dq = np.asarray(dq, dtype=float)
    x = np.asarray(x, dtype=float)
    return np.einsum("...ij,...j->...i", dq_rotation(dq), x) + dq_translation(dq)


def align_signs(dq):
    """Flip whole dual quaternions so that ``q_i . q_(i-1) >= 0`` along axis 0.

    ``Q`` and ``-Q`` are the same displacement, but a spline through them is not;
    flipping ``q`` alone would change the pose (MOTION_MATH.md section 3).

    Parameters
    ----------
    dq : (n, 8) array_like

    Returns
    -------
    (n, 8) ndarray
    """
    dq = np.array(dq, dtype=float)
    if len(dq) < 2:
        return dq
    dots = np.sum(dq[1:, :4] * dq[:-1, :4], axis=-1)
    flips = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return dq * flips[:, None]
