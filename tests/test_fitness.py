"""Fitness along the pass: the exact swept-surface route against the sampled one."""
import numpy as np

import camkit
from camkit.motion.interpolate import interpolate_poses, pose_knots
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames
from camkit.verify.fitness import sampled_deviation, swept_deviation


def test_straight_translation_leaves_nothing_and_a_lift_leaves_the_lift():
    s = camkit.load_surface({"type": "bezier", "degree": [1, 1], "control_points": [
        [[0, 0, 0.0], [0, 4, 0.0]], [[2, 0, 0.0], [2, 4, 0.0]]]})
    curve = PassCurve(s, "v", 0.5, 1.0)
    w = np.linspace(0, 1, 6)
    o, R = local_frames(curve, w)
    wf = np.linspace(0, 1, 101)
    pts = curve.points(wf)
    n = np.tile([0, 0, 1.0], (101, 1))
    for lift in (0.0, 0.002):
        poses = cutter_poses(o + [0, 0, lift], R, 10.0, 0.0, 0.3)
        m = interpolate_poses(poses, pose_knots(poses, 0.3))
        h, _ = swept_deviation(m, 0.3, pts, n, np.interp(wf, w, m.knots))
        np.testing.assert_allclose(h, lift, atol=1e-12)


def test_exact_and_sampled_routes_agree_on_the_paper_surface():
    s = camkit.load_surface("data/paper_example.json")
    curve = PassCurve(s, "v", 0.3, -1.0)
    w = np.linspace(0, 1, 12)
    o, R = local_frames(curve, w)
    poses = cutter_poses(o, R, 25.0, 0.0, 0.3)
    m = interpolate_poses(poses, pose_knots(poses, 0.3))
    wf = np.linspace(0.05, 0.95, 57)
    pts, _, _, n = curve.derivatives(wf, order=1)
    h, _ = swept_deviation(m, 0.3, pts, n, np.interp(wf, w, m.knots))
    x = np.linspace(*m.domain, 3001)
    hs = sampled_deviation(m.tip_axis, x, 0.3, pts, n)
    ok = np.isfinite(h)
    assert ok.mean() > 0.9
    np.testing.assert_allclose(h[ok], hs[ok], atol=1e-7)
