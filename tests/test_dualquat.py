"""Dual-quaternion algebra against independent routes (scipy rotations, 4x4 matrices)."""
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from camkit.geometry import dualquat as dq

RNG = np.random.default_rng(7)


def random_rigid(n, rng=RNG):
    rot = Rotation.random(n, random_state=rng)
    d = rng.normal(size=(n, 3)) * 3
    m = np.tile(np.eye(4), (n, 1, 1))
    m[:, :3, :3] = rot.as_matrix()
    m[:, :3, 3] = d
    return rot, d, m


def test_kinematic_map_equals_rotation_plus_translation():
    rot, d, m = random_rigid(50)
    Q = dq.dq_from_rotation_translation(rot.as_quat(), d)
    x = RNG.normal(size=(50, 3))
    expect = np.einsum("nij,nj->ni", rot.as_matrix(), x) + d
    np.testing.assert_allclose(dq.dq_transform_points(Q, x), expect, atol=1e-12)
    np.testing.assert_allclose(dq.dq_to_matrix(Q), m, atol=1e-12)


def test_non_unit_non_study_dual_quaternions_are_rigid_and_match_eq5():
    """Eq. (5) written with explicit quaternion products, for arbitrary (q, q0)."""
    Q = RNG.normal(size=(40, 8)) * 2
    x = RNG.normal(size=(40, 3))
    q, q0 = Q[:, :4], Q[:, 4:]
    P = np.concatenate([x, np.zeros((40, 1))], axis=1)
    num = dq.qmul(dq.qmul(q, P), dq.qconj(q)) + (dq.qmul(q0, dq.qconj(q)) - dq.qmul(q, dq.qconj(q0)))
    w = np.sum(q * q, axis=1, keepdims=True)
    np.testing.assert_allclose(dq.dq_transform_points(Q, x), num[:, :3] / w, atol=1e-12)
    R = dq.dq_rotation(Q)
    np.testing.assert_allclose(np.einsum("nji,njk->nik", R, R), np.tile(np.eye(3), (40, 1, 1)), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    # H applied to homogeneous points equals the same map
    H = dq.h_matrix(Q)
    hp = np.einsum("nij,nj->ni", H, np.concatenate([x, np.ones((40, 1))], axis=1))
    np.testing.assert_allclose(hp[:, :3] / hp[:, 3:], num[:, :3] / w, atol=1e-12)


def test_eq4_matrix_form_matches_left_product():
    """Eq. (4) as printed (a 4x4 matrix in d) equals 1/2 d q."""
    rot, d, _ = random_rigid(20)
    q = rot.as_quat()
    dx, dy, dz = d.T
    z = np.zeros_like(dx)
    M = np.array([[z, -dz, dy, dx], [dz, z, -dx, dy], [-dy, dx, z, dz], [-dx, -dy, -dz, z]])
    q0 = 0.5 * np.einsum("ijn,nj->ni", M, q)
    np.testing.assert_allclose(dq.dq_from_rotation_translation(q, d)[:, 4:], q0, atol=1e-14)


def test_matrix_round_trip_and_composition():
    _, _, ma = random_rigid(30)
    _, _, mb = random_rigid(30)
    A, B = dq.dq_from_matrix(ma), dq.dq_from_matrix(mb)
    np.testing.assert_allclose(dq.dq_to_matrix(A), ma, atol=1e-12)
    np.testing.assert_allclose(dq.dq_to_matrix(dq.dq_mul(A, B)), ma @ mb, atol=1e-12)
    np.testing.assert_allclose(dq.h_matrix(dq.dq_mul(A, B)), dq.h_matrix(A) @ dq.h_matrix(B), atol=1e-12)
    # conjugate of a unit dual quaternion is the inverse
    np.testing.assert_allclose(dq.dq_to_matrix(dq.dq_conj(A)), np.linalg.inv(ma), atol=1e-12)


def test_h_invariances_and_polar_form():
    Q = RNG.normal(size=(10, 8))
    lam = RNG.normal(size=(10, 1))
    shifted = np.concatenate([Q[:, :4], Q[:, 4:] + lam * Q[:, :4]], axis=1)
    np.testing.assert_allclose(dq.h_matrix(shifted), dq.h_matrix(Q), atol=1e-12)
    np.testing.assert_allclose(dq.h_matrix(3 * Q), 9 * dq.h_matrix(Q), atol=1e-12)
    np.testing.assert_allclose(dq.h_polar(Q, Q), dq.h_matrix(Q), atol=1e-12)
    A, B = Q[:5], Q[5:]
    np.testing.assert_allclose(dq.h_polar(A, B), dq.h_polar(B, A), atol=1e-14)
    # bilinear in its first argument
    np.testing.assert_allclose(dq.h_polar(2 * A + B, B), 2 * dq.h_polar(A, B) + dq.h_matrix(B), atol=1e-12)


def test_normalize_keeps_pose_and_study_condition():
    Q = RNG.normal(size=(25, 8))
    N = dq.dq_normalize(Q)
    np.testing.assert_allclose(np.linalg.norm(N[:, :4], axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(np.sum(N[:, :4] * N[:, 4:], axis=1), 0.0, atol=1e-14)
    np.testing.assert_allclose(dq.dq_to_matrix(N), dq.dq_to_matrix(Q), atol=1e-12)


def test_align_signs():
    Q = dq.dq_normalize(RNG.normal(size=(12, 8)))
    A = dq.align_signs(Q)
    assert np.all(np.sum(A[1:, :4] * A[:-1, :4], axis=1) >= 0)
    np.testing.assert_allclose(dq.dq_to_matrix(A), dq.dq_to_matrix(Q), atol=1e-12)


def test_axis_angle_matches_scipy():
    axis = RNG.normal(size=(10, 3))
    ang = RNG.uniform(-3, 3, size=10)
    q = dq.quat_from_axis_angle(axis, ang)
    rv = axis / np.linalg.norm(axis, axis=1, keepdims=True) * ang[:, None]
    np.testing.assert_allclose(dq.quat_to_matrix(q), Rotation.from_rotvec(rv).as_matrix(), atol=1e-12)


finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
dq8 = arrays(np.float64, (8,), elements=finite).filter(lambda a: np.linalg.norm(a[:4]) > 1e-2)


@settings(max_examples=200, deadline=None)
@given(dq8, dq8, dq8)
def test_property_product_is_associative_and_homomorphic(a, b, c):
    ab_c = dq.dq_mul(dq.dq_mul(a, b), c)
    a_bc = dq.dq_mul(a, dq.dq_mul(b, c))
    scale = 1 + np.abs(ab_c).max()
    np.testing.assert_allclose(ab_c, a_bc, atol=1e-10 * scale ** 1)
    np.testing.assert_allclose(dq.dq_to_matrix(dq.dq_mul(a, b)),
                               dq.dq_to_matrix(a) @ dq.dq_to_matrix(b),
                               atol=1e-8 * (1 + np.abs(a).max() * np.abs(b).max()))


@settings(max_examples=200, deadline=None)
@given(dq8, arrays(np.float64, (3,), elements=finite))
def test_property_transform_preserves_distances(a, x):
    y = dq.dq_transform_points(a, x)
    o = dq.dq_transform_points(a, np.zeros(3))
    assert abs(np.linalg.norm(y - o) - np.linalg.norm(x)) < 1e-8 * (1 + np.linalg.norm(x) + np.linalg.norm(o))


@settings(max_examples=200, deadline=None)
@given(dq8, st.floats(0.1, 10))
def test_property_scaling_does_not_change_the_pose(a, c):
    np.testing.assert_allclose(dq.dq_to_matrix(c * a), dq.dq_to_matrix(a),
                               atol=1e-8 * (1 + np.abs(a).max() / np.linalg.norm(a[:4])) ** 2)
