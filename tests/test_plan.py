"""The planning loop (camkit.toolpath.plan) against a stub verifier and a stub
interpolation, and the CL value type: what the loop does, independent of the geometry
checks."""
from dataclasses import dataclass

import numpy as np
import pytest

from camkit.cutter import FlatEndCutter
from camkit.errors import InfeasibleError
from camkit.io.surface_file import surface_from_dict
from camkit.toolpath.cls import PassCLs
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames
from camkit.toolpath.orientation import OrientationRules
from camkit.toolpath.plan import CL_GOUGE_FRACTION, PassSettings, plan_pass
from camkit.verify.interference import PoseChecks
from camkit.verify.motion_check import Limits, MotionCheck

R = 0.3
LIMITS = Limits(deviation=0.01, gouge=0.001)


def plane():
    cp = [[[x, y, 0.0] for y in (0.0, 2.0)] for x in (0.0, 2.0)]
    return surface_from_dict({"type": "bezier", "degree": [1, 1], "control_points": cp})


@dataclass
class StubVerifier:
    """Postures with lead below ``needed_lead`` gouge by 1 (or always, if None)."""

    needed_lead: float | None = 8.0
    cutter: FlatEndCutter = FlatEndCutter(R, 3.0)
    limits: Limits = LIMITS
    calls: int = 0

    def check_postures(self, curve, w, lead, tilt):
        self.calls += 1
        w = np.atleast_1d(np.asarray(w, float))
        lead = np.broadcast_to(np.asarray(lead, float), w.shape)
        origin, rot = local_frames(curve, w)
        poses = cutter_poses(origin, rot, lead, tilt, R)
        bad = (np.ones(w.shape, bool) if self.needed_lead is None
               else lead < self.needed_lead - 1e-9)
        depth = np.where(bad, 1.0, 0.0)
        return poses, depth, np.zeros(w.shape)


@dataclass
class StubInterpolation:
    """The path is the CLs; fitness fails in every CL interval wider than ``max_gap``
    (the worst sample at 40 % of the interval), with a round counter."""

    max_gap: float = 0.1
    builds: int = 0

    def build(self, cls, radius):
        self.builds += 1
        return cls

    def verify(self, path, curve, cls, verifier, samples_per_segment, ahead=None):
        w = cls.w
        fit_w = w[:-1] + 0.4 * np.diff(w)
        fit_h = np.where(np.diff(w) > self.max_gap, 2 * verifier.limits.deviation, 0.0)
        n = len(w)
        checks = PoseChecks(np.zeros(n), np.zeros((n, 2)), np.zeros(n), np.zeros((n, 2)))
        return MotionCheck(w.copy(), checks, fit_w, fit_h, np.full(len(fit_w), np.nan), 0,
                           verifier.limits)

    def contacts(self, path, x, cls, radius):
        raise AssertionError("no pose sample fails in these tests")


def curve():
    return PassCurve(plane(), "v", 0.5, 1.0)


def settings(**kw):
    return PassSettings(cc_tolerance=0.05, rules=OrientationRules.defaults(), **kw)


def test_postures_are_corrected_to_the_first_feasible_lead():
    v = StubVerifier(needed_lead=8.0)
    res = plan_pass(curve(), v, settings(), StubInterpolation(max_gap=10.0))
    assert np.all(res.cls.lead == 8.0) and np.all(res.cls.tilt == 0.0)
    assert res.n_modifications == 0
    # the default posture gouged everywhere, and the result says so
    assert np.all(res.initial_default_gouge == 1.0)


def test_the_loop_inserts_cls_until_the_path_passes():
    interp = StubInterpolation(max_gap=0.1)
    c = curve()
    res = plan_pass(c, StubVerifier(), settings(), interp)
    w = res.cls.w
    assert np.all(np.diff(w) > 0) and np.all(np.diff(w) <= 0.1 + 1e-12)
    assert res.check.ok and res.n_modifications >= 1
    assert interp.builds == len(res.rounds)
    assert [r.n_cl for r in res.rounds] == sorted(r.n_cl for r in res.rounds)
    # every CL stays consistent: CC point on the curve, its pose at its posture
    np.testing.assert_allclose(res.cls.cc, c.points(w), atol=1e-12)
    np.testing.assert_allclose(res.cls.uv, c.uv(w), atol=1e-15)
    assert np.all(res.cls.lead == 8.0)          # supplementary CLs took the neighbours'
    # the first failing fitness point (40 % into its interval) becomes the new CC point
    first = res.history[0][2]
    assert np.isin(first, w).all()


def test_the_loop_reports_where_it_did_not_converge():
    with pytest.raises(InfeasibleError, match=r"did not converge in max_iterations=1.*surface "
                                              r"error .* at \(u, v\)=\(0\.5, "):
        plan_pass(curve(), StubVerifier(), settings(max_iterations=1),
                  StubInterpolation(max_gap=1e-3))


def test_an_infeasible_cc_point_is_named():
    with pytest.raises(InfeasibleError, match=r"no gouge-free, collision-free posture at CC "
                                              r"\(u, v\)=\(0\.5, 0\).*gouges by 1"):
        plan_pass(curve(), StubVerifier(needed_lead=None), settings(), StubInterpolation())


def test_without_correction_the_default_posture_is_kept_and_not_modified():
    res = plan_pass(curve(), StubVerifier(), settings(correct=False), StubInterpolation())
    assert np.all(res.cls.lead == 5.0) and res.n_modifications == 0


def test_accepted_depth_is_the_cl_share_of_the_gouge_limit():
    """A posture gouging by just over CL_GOUGE_FRACTION * limit is not accepted."""

    class Shallow(StubVerifier):
        def check_postures(self, curve, w, lead, tilt):
            poses, g, c = super().check_postures(curve, w, lead, tilt)
            return poses, np.where(g > 0, 1.01 * CL_GOUGE_FRACTION * LIMITS.gouge,
                                   0.99 * CL_GOUGE_FRACTION * LIMITS.gouge), c

    res = plan_pass(curve(), Shallow(), settings(), StubInterpolation(max_gap=10.0))
    assert np.all(res.cls.lead == 8.0)


def test_pass_cls_insert_keeps_order_and_rows_together():
    c = curve()
    w = np.array([0.0, 0.5, 1.0])
    o, rot = local_frames(c, w)
    a = PassCLs.at(c, w, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0], cutter_poses(o, rot, 1.0, 0.0, R))
    wn = np.array([0.75, 0.25])
    o2, rot2 = local_frames(c, wn)
    b = PassCLs.at(c, wn, [9.0, 8.0], [1.0, 1.0], cutter_poses(o2, rot2, 2.0, 0.0, R))
    m = a.insert(b)
    np.testing.assert_array_equal(m.w, [0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_array_equal(m.lead, [1.0, 8.0, 2.0, 9.0, 3.0])
    np.testing.assert_allclose(m.cc, c.points(m.w), atol=1e-15)
    m2 = m.with_postures([1], [4.0], [2.0], m.poses[[0]])
    assert m2.lead[1] == 4.0 and m.lead[1] == 8.0          # a value: the original is kept
    np.testing.assert_array_equal(m2.poses[1], m.poses[0])


def test_work_begun_on_a_motion_is_withdrawn_when_it_fails():
    """``ahead`` is called for each motion whose samples pass; what it returns is
    cancelled if that motion then fails, and left alone for the one that passes."""

    class Handle:
        def __init__(self):
            self.cancelled = False

        def cancel(self):
            self.cancelled = True

    class Ahead(StubInterpolation):
        def verify(self, path, curve, cls, verifier, samples_per_segment, ahead=None):
            ahead(path, None)  # as if the samples passed; the fitness decides below
            return super().verify(path, curve, cls, verifier, samples_per_segment)

    handles = []
    res = plan_pass(curve(), StubVerifier(), settings(), Ahead(max_gap=0.2),
                    ahead=lambda p, c: handles.append(Handle()) or handles[-1])
    assert len(handles) == len(res.rounds) >= 2
    assert all(h.cancelled for h in handles[:-1]) and not handles[-1].cancelled
