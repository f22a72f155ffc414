"""CC points (Eqs. 11-12) on analytic pass curves."""
import numpy as np
from surfaces import concave_cylinder

import camkit
from camkit.toolpath.cc_points import cc_parameters, chord_deviation
from camkit.toolpath.frames import PassCurve, tool_side_sign


def test_circle_steps_have_sagitta_tau():
    """Across the trough (a circle of radius R) Eq. (11) is the exact chord
    2 sqrt(tau (2R - tau)) of sagitta tau; Eq. (12) turns it into a parameter step only
    approximately (the rational arc's speed varies), so the chord check trims a few
    per cent: every full step has a deviation within [0.9 tau, tau]."""
    R, tau = 2.0, 0.01
    s = camkit.load_surface(concave_cylinder(R=R))
    curve = PassCurve(s, "u", 0.5, tool_side_sign(s))
    assert np.allclose(curve.feed_curvature(np.linspace(0, 1, 7)), 1 / R)
    w = cc_parameters(curve, tau)
    dev = np.array([chord_deviation(curve, a, b, 400) for a, b in zip(w[:-1], w[1:], strict=False)])
    assert np.all(dev <= tau * (1 + 1e-6))
    assert np.all(dev[:-1] >= 0.9 * tau)
    chords = np.linalg.norm(np.diff(curve.points(w), axis=0), axis=1)
    np.testing.assert_allclose(chords[:-1], 2 * np.sqrt(tau * (2 * R - tau)), rtol=0.05)
    assert w[0] == 0.0 and w[-1] == 1.0


def test_straight_pass_uses_the_capped_step():
    s = camkit.load_surface(concave_cylinder())
    curve = PassCurve(s, "v", 0.5, 1.0)       # the straight bottom line
    w = cc_parameters(curve, 0.05)
    assert len(w) == 3 and w[0] == 0 and w[-1] == 1


def test_paper_pass_adapts_to_curvature():
    s = camkit.load_surface("data/paper_example.json")
    curve = PassCurve(s, "v", 0.3, -1.0)
    w = cc_parameters(curve, 0.05)
    dev = [chord_deviation(curve, a, b, 200) for a, b in zip(w[:-1], w[1:], strict=False)]
    assert max(dev) <= 0.05 * (1 + 1e-6)
    # adaptive, not timid: the typical step uses at least half the tolerance
    assert np.median(dev) >= 0.5 * 0.05
