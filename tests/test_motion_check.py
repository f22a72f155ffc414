"""camkit.verify.motion_check through the Verifier, on a plane where every figure is
known in closed form: a flat-end cutter square to the plane with its bottom at height
``z`` gouges by ``-z`` and leaves ``z``."""
import numpy as np
import pytest

from camkit.cutter import FlatEndCutter
from camkit.io.surface_file import surface_from_dict
from camkit.motion.interpolate import interpolate_poses, pose_knots
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames
from camkit.verify.verifier import Limits, build_verifier

R, L = 0.3, 3.0
LIMITS = Limits(deviation=0.01, gouge=0.001)


@pytest.fixture(scope="module")
def verifier():
    cp = [[[x, y, 0.0] for y in (0.0, 2.0)] for x in (0.0, 2.0)]
    s = surface_from_dict({"type": "bezier", "degree": [1, 1], "control_points": cp})
    return build_verifier(s, FlatEndCutter(R, L), LIMITS, "+normal")


LEAD = 5.0


def straight_motion(verifier, z, lead_deg=LEAD):
    """The pass ``x = 1`` along ``y`` (``S(0.5, w)``): the CLs of Eq. 10 at five CC
    points lifted by ``z``, so the lowest rim point runs at height ``z``."""
    curve = PassCurve(verifier.surface, "v", 0.5, verifier.side)
    w = np.linspace(0.0, 1.0, 6)
    origin, rot = local_frames(curve, w)
    poses = cutter_poses(origin + [0.0, 0.0, z], rot, lead_deg, 0.0, R)
    return interpolate_poses(poses, pose_knots(poses, R)), curve, w


@pytest.mark.parametrize("z", [-0.0004, -0.003, 0.0, 0.002])
def test_verify_motion_measures_the_height_of_the_bottom(verifier, z):
    motion, curve, w = straight_motion(verifier, z)
    check = verifier.for_pass(curve).verify_motion(motion, curve, w, 8)
    assert check.max_gouge == pytest.approx(max(0.0, -z), abs=1e-12)
    assert check.max_deviation == pytest.approx(max(0.0, z), abs=1e-12)
    assert check.ok == (-z <= LIMITS.gouge and z <= LIMITS.deviation)
    assert check.collisions == 0


def test_a_cutter_lowered_by_its_lean_gouges_by_its_lowest_rim_point(verifier):
    """Lowered so that the bottom centre is on the plane, the rim dips by r sin(lead)."""
    motion, curve, w = straight_motion(verifier, -R * np.sin(np.deg2rad(LEAD)))
    check = verifier.verify_motion(motion, curve, w, 8)
    assert check.max_gouge == pytest.approx(R * np.sin(np.deg2rad(LEAD)), rel=1e-9)
    assert check.pose_fails.all() and not check.ok


def test_polyline_and_motion_agree_on_a_straight_path(verifier):
    motion, curve, w = straight_motion(verifier, -0.0005)
    tips, axes = motion.tip_axis(motion.knots)
    poly = verifier.verify_polyline(tips, axes, curve, 4, 64)
    exact = verifier.verify_motion(motion, curve, w, 8)
    assert poly.max_gouge == pytest.approx(exact.max_gouge, abs=1e-12)
    assert poly.ok and exact.ok


def test_the_between_samples_stage_reuses_the_samples_and_finds_the_same(verifier):
    """The samples-only check, passed on as ``known``, gives the full check's figures; a
    motion whose samples fail is not looked at between them (no FCL flags)."""
    from camkit.verify.motion_check import sample_parameters

    motion, curve, w = straight_motion(verifier, -0.0012)
    band = verifier.for_pass(curve)
    x = sample_parameters(motion.knots, 8)
    x0, first, flags0 = band.check_poses(motion.matrices, x, between=False)
    x1, full, flags1 = band.check_poses(motion.matrices, x)
    x2, reused, flags2 = band.check_poses(motion.matrices, x, known=first)
    np.testing.assert_array_equal(x0, x)
    assert flags0 == 0 and flags1 == flags2 > 0  # below the gouge mesh: FCL flags
    np.testing.assert_array_equal(x1, x2)
    for f in ("gouge", "collision", "obstacle"):
        np.testing.assert_array_equal(getattr(full, f), getattr(reused, f))
    failing = band.verify_motion(motion, curve, w, 8)
    assert not failing.ok and failing.hull_flags == 0
    np.testing.assert_array_equal(failing.x, x)


def test_limits_override_and_refinement_bookkeeping(verifier):
    motion, curve, w = straight_motion(verifier, -0.0005)
    strict = Limits(deviation=0.01, gouge=0.0001)
    check = verifier.verify_motion(motion, curve, w, 8, limits=strict)
    assert not check.ok and check.limits == strict
    # samples are sorted and include every uniform sample of every segment
    assert np.all(np.diff(check.x) >= 0) and len(check.x) >= 8 * motion.n_segments + 1


def test_clear_of_part_proves_only_poses_in_air(verifier):
    """A cutter high above the plane is proven clear; one touching it, one just above it
    (within the clearance mesh's margin) and one below it (in the material) are not."""
    from camkit.motion.linear import pose_matrices

    z = np.array([2.0, 0.0, 0.01, -1.0])
    tips = np.stack([np.ones(4), np.ones(4), z], 1)
    clear = verifier.clear_of_part(pose_matrices(tips, np.tile([0.0, 0.0, 1.0], (4, 1))))
    np.testing.assert_array_equal(clear, [True, False, False, False])


def test_proving_clear_changes_no_figure_of_a_link(verifier):
    """The exact figures of a move from the surface up are the same with and without the
    FCL proof (the proven poses measure 0 either way)."""
    from camkit.motion.linear import interpolate_tip_axis, pose_matrices

    a, b = np.array([1.0, 1.0, -0.0002]), np.array([1.0, 1.3, 1.5])
    up = np.array([0.0, 0.1, 1.0])

    def pose_at(s):
        return pose_matrices(*interpolate_tip_axis(a, up, b, up, s))

    s = np.linspace(0, 1, 40)
    x1, c1, _ = verifier.check_poses(pose_at, s)
    x2, c2, _ = verifier.check_poses(pose_at, s, prove_clear=True)
    np.testing.assert_array_equal(x1, x2)
    np.testing.assert_allclose(c1.gouge, c2.gouge, atol=0)
    np.testing.assert_allclose(c1.collision, c2.collision, atol=0)
    assert c1.gouge.max() > 0          # the start is in the material, and that is seen


def test_the_goto_samples_join_the_check_between_samples(verifier):
    """With ``goto_tolerance`` the poses at the GOTO parameters and their midpoints join
    the check between samples: every uniform sample, GOTO and midpoint is checked (each
    with the same figures as alone), the sweeps run between consecutive ones of the
    union, and the material left is lowered where the whole face passes lower; on a plane
    with the rim at height z both measure z."""
    from camkit.motion.linear import machine_samples
    from camkit.verify.fitness import sampled_deviation
    from camkit.verify.motion_check import sample_parameters

    z = 0.002
    for lead in (LEAD, np.linspace(2.0, 14.0, 6)):  # straight: GOTOs at the knots; turning
        motion, curve, w = straight_motion(verifier, z, lead)
        plain = verifier.verify_motion(motion, curve, w, 8)
        both = verifier.verify_motion(motion, curve, w, 8, goto_tolerance=1e-8)
        gotos = machine_samples(motion, R, 1e-8)
        for xs in (gotos, 0.5 * (gotos[1:] + gotos[:-1]), sample_parameters(motion.knots, 8)):
            assert np.isin(xs, both.x).all()
        assert np.all(np.diff(both.x) >= 0)
        _, alone, _ = verifier.check_poses(motion.matrices, gotos, between=False)
        at = np.searchsorted(both.x, gotos)
        np.testing.assert_array_equal(both.checks.gouge[at], alone.gouge)
        np.testing.assert_array_equal(both.checks.collision[at], alone.collision)
        assert np.all(both.fit_h <= plain.fit_h + 1e-15)
        # the face measured at the GOTOs and their midpoints, as the machine samples them
        written = np.sort(np.concatenate([gotos, 0.5 * (gotos[1:] + gotos[:-1])]))
        pts, _, _, normals = curve.derivatives(plain.fit_w, order=1)
        face = sampled_deviation(motion.tip_axis, written, R, pts, normals)
        np.testing.assert_array_equal(
            both.fit_h, np.where(np.isfinite(face) & ~(plain.fit_h <= face), face, plain.fit_h))
    # the turning motion's GOTOs are denser than its samples
    assert len(np.setdiff1d(gotos, sample_parameters(motion.knots, 8))) > len(gotos) // 2
    motion, curve, w = straight_motion(verifier, z)
    both = verifier.verify_motion(motion, curve, w, 8, goto_tolerance=1e-5)
    assert both.ok and both.max_gouge == 0.0
    assert both.max_deviation == pytest.approx(z, abs=1e-9)
    # a lowered motion fails the same way with the GOTOs as without
    low, curve, w = straight_motion(verifier, -0.003)
    assert not verifier.verify_motion(low, curve, w, 8, goto_tolerance=1e-5).ok


def test_the_goto_checks_of_a_passing_motion_are_its_samples_only_checks_there(verifier):
    """A motion whose samples pass carries its GOTOs (as ``machine_samples`` gives them)
    to ``ahead`` and, with its samples-only checks there, in its result; the GOTO path's
    check given those for its blocks finds every figure it finds measuring them again."""
    from camkit.motion.linear import machine_samples

    motion, curve, w = straight_motion(verifier, -0.0006, np.linspace(2.0, 14.0, 6))
    seen = []
    band = verifier.for_pass(curve)
    check = band.verify_motion(motion, curve, w, 8, goto_tolerance=1e-5,
                               ahead=lambda m, c: seen.append(c.goto_x))
    gotos = machine_samples(motion, R, 1e-5)
    np.testing.assert_array_equal(check.goto_x, gotos)
    np.testing.assert_array_equal(seen[0], gotos)
    _, alone, _ = band.check_poses(motion.matrices, gotos, between=False)
    for f in ("gouge", "collision", "obstacle"):
        np.testing.assert_array_equal(getattr(check.goto_checks, f), getattr(alone, f))
    assert check.goto_checks.gouge.max() > 0  # the rim dips below the plane
    tips, axes = motion.tip_axis(gotos)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    spins = motion.matrices(gotos)[:, :3, 0]
    again = band.begin_polyline(tips, axes, curve, 2, 64, spins=spins).result()
    reused = band.begin_polyline(tips, axes, curve, 2, 64, spins=spins).result(check.goto_checks)
    np.testing.assert_array_equal(reused.x, again.x)
    assert reused.hull_flags == again.hull_flags
    for f in ("gouge", "collision", "obstacle"):
        np.testing.assert_allclose(getattr(reused.checks, f), getattr(again.checks, f),
                                   rtol=0, atol=1e-15)
    # a motion whose samples fail carries none; nor does one checked without GOTOs
    low, curve, w = straight_motion(verifier, -0.003)
    assert band.verify_motion(low, curve, w, 8, goto_tolerance=1e-5).goto_checks is None
    assert band.verify_motion(motion, curve, w, 8).goto_x is None
