"""Rational Bezier motions, exact trajectories and the swept circle, each against an
independent route (direct transformation, scipy splines, finite differences)."""
import numpy as np
import pytest
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from camkit.errors import MotionError
from camkit.geometry import dualquat as dq
from camkit.motion.bezier import bernstein
from camkit.motion.interpolate import interpolate_poses, pose_knots
from camkit.motion.rational_motion import RationalMotion
from camkit.motion.swept import SweptCircle

RNG = np.random.default_rng(11)


def random_poses(m, rng=RNG, spread=0.4):
    rv = np.cumsum(rng.normal(scale=spread, size=(m, 3)), axis=0)
    d = np.cumsum(rng.normal(size=(m, 3)), axis=0)
    return dq.dq_from_rotation_translation(Rotation.from_rotvec(rv).as_quat(), d)


@pytest.mark.parametrize("n", [1, 2, 3, 4])
def test_trajectory_controls_reproduce_transformed_point(n):
    control = RNG.normal(size=(3, n + 1, 8))  # arbitrary, non-unit, non-Study
    motion = RationalMotion(np.array([0.0, 1.0, 2.5, 3.0]), control)
    point = RNG.normal(size=3)
    ctrl = motion.trajectory_controls(point)  # (L, 2n+1, 4)
    assert ctrl.shape == (3, 2 * n + 1, 4)
    x = RNG.uniform(0, 3, size=200)
    seg, t = motion.locate(x)
    hom = np.einsum("nk,nkc->nc", bernstein(2 * n, t), ctrl[seg])
    # independent route: Q(t) by a direct Bernstein sum, then Eq. (5) with quaternion products
    Q = np.einsum("ni,nic->nc", bernstein(n, t), control[seg])
    q, q0 = Q[:, :4], Q[:, 4:]
    P = np.append(point, 0.0)
    num = dq.qmul(dq.qmul(q, P), dq.qconj(q)) + dq.qmul(q0, dq.qconj(q)) - dq.qmul(q, dq.qconj(q0))
    direct = num[:, :3] / np.sum(q * q, axis=1, keepdims=True)
    np.testing.assert_allclose(hom[:, :3] / hom[:, 3:], direct, atol=1e-11)
    np.testing.assert_allclose(motion.transform(x, point), direct, atol=1e-11)


def test_interpolation_passes_through_poses_and_matches_scipy_natural():
    poses = random_poses(9)
    x = np.sort(RNG.uniform(0, 10, 9))
    mot = interpolate_poses(poses, x, end_condition="natural")
    np.testing.assert_allclose(dq.dq_to_matrix(mot.dual_quaternions(x)), dq.dq_to_matrix(poses), atol=1e-12)
    ref = CubicSpline(x, dq.align_signs(dq.dq_normalize(poses)), bc_type="natural")
    xs = np.linspace(x[0], x[-1], 333)
    np.testing.assert_allclose(mot.dual_quaternions(xs), ref(xs), atol=1e-12)


def test_bessel_end_condition_matches_clamped_scipy_spline():
    poses = dq.align_signs(dq.dq_normalize(random_poses(7)))
    x = np.sort(RNG.uniform(0, 5, 7))
    mot = interpolate_poses(poses, x)
    # Bessel end tangent = derivative of the parabola through the first/last three poses
    p0 = np.polynomial.polynomial.polyfit(x[:3], poses[:3], 2)
    p1 = np.polynomial.polynomial.polyfit(x[-3:], poses[-3:], 2)
    m0 = p0[1] + 2 * p0[2] * x[0]
    mL = p1[1] + 2 * p1[2] * x[-1]
    ref = CubicSpline(x, poses, bc_type=((1, m0), (1, mL)))
    xs = np.linspace(x[0], x[-1], 200)
    np.testing.assert_allclose(mot.dual_quaternions(xs), ref(xs), atol=1e-10)
    # C1 and C2 across knots, from the Bezier control points of neighbouring segments
    c, h = mot.control, np.diff(x)
    d1_end = 3 * (c[:-1, 3] - c[:-1, 2]) / h[:-1, None]
    d1_start = 3 * (c[1:, 1] - c[1:, 0]) / h[1:, None]
    d2_end = 6 * (c[:-1, 3] - 2 * c[:-1, 2] + c[:-1, 1]) / h[:-1, None] ** 2
    d2_start = 6 * (c[1:, 2] - 2 * c[1:, 1] + c[1:, 0]) / h[1:, None] ** 2
    np.testing.assert_allclose(d1_end, d1_start, atol=1e-10)
    np.testing.assert_allclose(d2_end, d2_start, atol=1e-8)


def test_motion_is_invariant_under_world_and_tool_frame_changes():
    poses = random_poses(8)
    x = pose_knots(poses, 0.5)
    world = random_poses(1)[0]
    tool = random_poses(1)[0]
    xs = np.linspace(x[0], x[-1], 150)
    base = dq.dq_to_matrix(interpolate_poses(poses, x).dual_quaternions(xs))
    W, T = dq.dq_to_matrix(world), dq.dq_to_matrix(tool)
    moved_world = interpolate_poses(dq.dq_mul(world, poses), x)
    np.testing.assert_allclose(dq.dq_to_matrix(moved_world.dual_quaternions(xs)), W @ base, atol=1e-10)
    moved_tool = interpolate_poses(dq.dq_mul(poses, tool), x)
    np.testing.assert_allclose(dq.dq_to_matrix(moved_tool.dual_quaternions(xs)), base @ T, atol=1e-10)
    # the knot parametrisation itself is world-frame invariant
    np.testing.assert_allclose(pose_knots(dq.dq_mul(world, poses), 0.5), x, atol=1e-10)


def test_sign_flipped_input_gives_the_same_motion():
    poses = random_poses(6)
    flipped = poses * np.array([1, -1, 1, -1, -1, 1])[:, None]
    x = np.arange(6.0)
    xs = np.linspace(0, 5, 50)
    np.testing.assert_allclose(dq.dq_to_matrix(interpolate_poses(flipped, x).dual_quaternions(xs)),
                               dq.dq_to_matrix(interpolate_poses(poses, x).dual_quaternions(xs)), atol=1e-12)


def test_tip_axis_and_matrices_agree():
    mot = interpolate_poses(random_poses(5), np.arange(5.0))
    xs = np.linspace(0, 4, 37)
    tip, axis = mot.tip_axis(xs)
    m = mot.matrices(xs)
    np.testing.assert_allclose(tip, m[:, :3, 3], atol=1e-12)
    np.testing.assert_allclose(axis, m[:, :3, 2], atol=1e-12)
    np.testing.assert_allclose(dq.dq_to_matrix(mot.poses(xs)), m, atol=1e-12)


def test_split_keeps_the_motion():
    mot = interpolate_poses(random_poses(5), np.arange(5.0))
    sp = mot.split(1.3).split(3.75)
    assert sp.n_segments == 6
    xs = np.linspace(0, 4, 91)
    np.testing.assert_allclose(sp.dual_quaternions(xs), mot.dual_quaternions(xs), atol=1e-12)


def test_swept_circle_lies_on_the_moving_circle_and_derivatives_match_fd():
    r = 0.7
    mot = interpolate_poses(random_poses(6), np.arange(6.0))
    for half in ("lower", "upper"):
        sw = SweptCircle.from_motion(mot, r, half)
        assert sw.degree == (2, 6)
        seg = RNG.integers(0, 5, 300)
        s = RNG.uniform(0, 1, 300)
        t = RNG.uniform(0, 1, 300)
        pts, ps, pt = sw.evaluate(seg, s, t, derivatives=True)
        tip, axis = mot.tip_axis(seg + t)
        rel = pts - tip
        np.testing.assert_allclose(np.linalg.norm(rel, axis=1), r, atol=1e-12)
        np.testing.assert_allclose(np.sum(rel * axis, axis=1), 0.0, atol=1e-12)
        # the half: the cutter-frame y has the right sign
        local_y = np.einsum("nij,nj->ni", np.linalg.inv(mot.matrices(seg + t))[:, :3, :3], rel)[:, 1]
        assert np.all(np.sign(local_y[np.abs(local_y) > 1e-9]) == (-1 if half == "lower" else 1))
        e = 1e-6
        fs = (sw.evaluate(seg, s + e, t) - sw.evaluate(seg, s - e, t)) / (2 * e)
        ft = (sw.evaluate(seg, s, t + e) - sw.evaluate(seg, s, t - e)) / (2 * e)
        np.testing.assert_allclose(ps, fs, atol=1e-7)
        np.testing.assert_allclose(pt, ft, atol=1e-7)
        assert np.all(sw.weight(seg, s, t) > 0)


def test_swept_circle_at_s0_is_the_cc_trajectory():
    r = 0.3
    mot = interpolate_poses(random_poses(4), np.arange(4.0))
    sw = SweptCircle.from_motion(mot, r)
    ctrl = mot.trajectory_controls([r, 0, 0])
    np.testing.assert_allclose(sw.cc_curve_controls(), ctrl, atol=1e-14)


def test_near_singular_motion_is_refused():
    a = dq.dq_identity()
    # a linear blend between q and -q (never aligned) passes through zero
    bad = RationalMotion(np.array([0.0, 1.0]), np.stack([a, -a])[None])
    with pytest.raises(MotionError, match="near-singular"):
        bad.check_weights()
    good = interpolate_poses(random_poses(5), np.arange(5.0))
    assert np.all(good.check_weights() > 0.3)
    # exact minimum: independent dense sampling agrees
    def weight(x):  # |q(x)|^2, the common weight of every trajectory
        q = good.dual_quaternions(np.asarray(x, float))[..., :4]
        return np.sum(q * q, axis=-1)

    xs = np.linspace(0, 4, 40001)
    w = weight(xs)
    seg, _ = good.locate(xs)
    dense = np.array([w[seg == k].min() / max(weight(k), weight(k + 1)) for k in range(4)])
    np.testing.assert_allclose(good.min_weight(), dense, atol=1e-6)


def test_translated_motion_is_the_straight_move_at_a_constant_axis():
    """A lead-in/out as an exact motion: every cutter point moves on the straight line by
    ``t d`` and the axis stays (the machine's linear move at one axis)."""
    from camkit.geometry.dualquat import dq_from_rotation_translation, dq_transform_points
    from camkit.motion.linear import translated_motion
    pose = dq_from_rotation_translation(np.array([0.3, -0.2, 0.1, 0.9]), np.array([1.0, 2.0, -0.5]))
    d = np.array([0.4, -0.1, 0.25])
    m = translated_motion(pose, d)
    t = np.linspace(0.0, 1.0, 11)
    x = np.array([[0.3, 0.0, 0.0], [0.0, -0.3, 0.7]])
    moved = m.transform(t[:, None], x[None])
    start = dq_transform_points(pose, x)
    assert np.allclose(moved, start[None] + t[:, None, None] * d, atol=1e-14)
    _, axes = m.tip_axis(t)
    assert np.allclose(axes, axes[0], atol=1e-15)
    assert np.allclose(np.linalg.norm(m.dual_quaternions(t)[:, :4], axis=1), 1.0, atol=1e-15)


def test_the_default_pose_frame_turns_continuously_with_the_axis():
    """``pose_matrices`` without spins: rigid frames whose x turns as little as the axis
    does along a path circling the vertical (where the least parallel world axis, the
    old rule, switches and its x jumped by 90 deg), pointing up or down (helper-26)."""
    from camkit.motion.linear import pose_matrices

    t = np.linspace(0.0, 2.0 * np.pi, 2001)
    for up in (1.0, -1.0):
        z = np.stack([0.1 * np.cos(t), 0.1 * np.sin(t), np.full_like(t, up)], axis=1)
        m = pose_matrices(np.zeros_like(z), z)
        r = m[:, :3, :3]
        np.testing.assert_allclose(np.einsum("kji,kjl->kil", r, r), np.broadcast_to(np.eye(3), r.shape),
                                   atol=1e-14)
        np.testing.assert_allclose(np.linalg.det(r), 1.0, atol=1e-14)
        x = r[:, :, 0]
        step = np.degrees(np.arccos(np.clip(np.sum(x[1:] * x[:-1], axis=1), -1.0, 1.0)))
        axis_step = np.degrees(np.arccos(np.clip(np.sum(r[1:, :, 2] * r[:-1, :, 2], axis=1), -1, 1)))
        assert step.max() <= 2.0 * axis_step.max() + 1e-9
