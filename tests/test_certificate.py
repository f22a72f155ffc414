"""Certified motions: the bound over the whole continuous motion (camkit.verify.certificate).

Soundness is checked against the densest sampled gouge (camkit's exact narrow phase at
many poses and rim points) and against the independent ray-casting route of
``tests/independent.py``; tightness against both; the plane against its closed form.
"""
import json
import subprocess
import sys
from math import comb

import independent as ind
import numpy as np
import pytest
import surfaces
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import camkit
from camkit.cutter import FlatEndCutter
from camkit.geometry import dualquat as dqm
from camkit.geometry.bezier_patches import bezier_patches, normal_net
from camkit.motion.rational_motion import RationalMotion
from camkit.toolpath.frames import tool_side_sign
from camkit.verify.certificate import CERT_RESOLUTION_FRACTION, certify_motion
from camkit.verify.distance import SurfaceDistance
from camkit.verify.interference import InterferenceChecker

R, L = 0.3, 3.0
GOUGE_TOL = 0.001
ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]
PAPER = ROOT / "pipelines" / "paper_example.yaml"


def dense_depths(motion, surface, side, per_segment=96, rim=720):
    """The densest sampled depths: bottom (rim and rings) and side points of the cutter,
    through camkit's exact narrow phase, at ``per_segment`` poses per motion segment."""
    cutter = FlatEndCutter(R, L)
    checker = InterferenceChecker(SurfaceDistance(surface, side), cutter, rim)
    t = np.linspace(0.0, 1.0, per_segment + 1)
    k = motion.knots
    x = np.unique((k[:-1, None] + t[None, :] * np.diff(k)[:, None]).ravel())
    m = motion.matrices(x)
    sd_b, _ = checker._lowest(m, cutter.bottom_points(rim, 6))
    sd_s, _ = checker._lowest(m, cutter.side_points(48, 16))
    depth = lambda sd: float(np.max(np.where(np.isfinite(sd), np.maximum(-sd, 0.0), 0.0)))  # noqa: E731
    return depth(sd_b), depth(sd_s)


def lowered(motion, dz):
    """The motion moved by ``-dz`` along the workpiece ``Z``."""
    tr = dqm.dq_from_rotation_translation(np.array([0.0, 0.0, 0.0, 1.0]), np.array([0.0, 0.0, -dz]))
    return RationalMotion(motion.knots, dqm.dq_mul(tr, motion.control))


@pytest.fixture(scope="module")
def paper_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    res = camkit.run(str(PAPER), out_dir=str(out))
    return res, out


def planned(tmp_path, surface_dict, at):
    path = tmp_path / f"{surface_dict['name']}.json"
    path.write_text(json.dumps(surface_dict))
    cfg = {"name": surface_dict["name"], "surface": str(path), "cutter": {"radius": R, "length": L},
           "operation": {"direction": "v", "passes": [at]}, "output": {"dir": str(tmp_path / "out")}}
    return camkit.run(cfg)


# ------------------------------------------------------------------------ building blocks
@pytest.mark.parametrize("make", [surfaces.wavy_bspline, surfaces.concave_cylinder,
                                  surfaces.saddle, surfaces.floor_with_rib])
def test_bezier_patches_and_normal_nets_reproduce_the_surface(make):
    s = camkit.load_surface(make())
    bp = bezier_patches(s)
    nn = normal_net(bp.nets)
    rng = np.random.default_rng(1)
    for k in range(len(bp.nets)):
        a, b = rng.random(2)
        p, q = bp.nets.shape[1] - 1, bp.nets.shape[2] - 1
        bu = np.array([comb(p, i) * a ** i * (1 - a) ** (p - i) for i in range(p + 1)])
        bv = np.array([comb(q, j) * b ** j * (1 - b) ** (q - j) for j in range(q + 1)])
        h = np.einsum("i,j,ijc->c", bu, bv, bp.nets[k])
        u0, u1, v0, v1 = bp.boxes[k]
        u, v = u0 + a * (u1 - u0), v0 + b * (v1 - v0)
        assert np.allclose(h[:3] / h[3], s.evaluate(u, v), atol=1e-12)
        m, n = nn.shape[1] - 1, nn.shape[2] - 1
        cu = np.array([comb(m, i) * a ** i * (1 - a) ** (m - i) for i in range(m + 1)])
        cv = np.array([comb(n, j) * b ** j * (1 - b) ** (n - j) for j in range(n + 1)])
        normal = np.einsum("i,j,ijc->c", cu, cv, nn[k])
        if np.linalg.norm(normal) > 1e-9:
            assert np.allclose(normal / np.linalg.norm(normal), s.normal(u, v), atol=1e-9)


def plane():
    return camkit.load_surface({"name": "plane", "type": "bezier", "degree": [1, 1],
                                "control_points": [[[-3, -3, 0], [-3, 3, 0]], [[3, -3, 0], [3, 3, 0]]]})


def tilted_translation(heights, alpha_deg=10.0):
    """A cutter tilted by ``alpha`` about ``y`` whose tip moves on a cubic: its lowest
    point is ``tip_z - r sin(alpha)`` below... the tip, so the gouge is known exactly."""
    q = dqm.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.deg2rad(alpha_deg))
    xs = np.linspace(-1.0, 1.0, len(heights))
    ctrl = np.stack([dqm.dq_from_rotation_translation(q, np.array([x, 0.1, z]))
                     for x, z in zip(xs, heights, strict=True)])
    return RationalMotion(np.array([0.0, 1.0]), ctrl[None])


def test_on_a_plane_the_bound_is_the_closed_form_gouge_within_1e_6():
    heights = [0.02, -0.03, 0.01, 0.005]
    m = tilted_translation(heights)
    t = np.linspace(0.0, 1.0, 200_001)
    tip_z = sum(comb(3, i) * t ** i * (1 - t) ** (3 - i) * heights[i] for i in range(4))
    exact = -(tip_z - R * np.sin(np.deg2rad(10.0))).min()          # 0.0923, at an inner t
    c = certify_motion(m, plane(), FlatEndCutter(R, L), 1.0, 0.2, resolution=1e-7)
    assert c.certified and c.decided
    assert exact <= c.gouge_bound <= exact + 1e-6
    # and the witness search found the deepest point itself
    assert exact - 1e-6 <= c.gouge_found <= exact + 1e-12


@pytest.mark.parametrize("levels, resolution", [(6, 1e-7), (64, 1e-9), (64, 0.0)])
def test_out_of_levels_the_bound_is_undecided_not_a_crash(monkeypatch, levels, resolution):
    """Review: with the levels used up the bookkeeping once mixed the split children's
    groups with their parents' bounds and crashed."""
    import camkit.verify.certificate as cert

    monkeypatch.setattr(cert, "CERT_MAX_LEVELS", levels)
    heights = [0.02, -0.03, 0.01, 0.005]
    t = np.linspace(0.0, 1.0, 200_001)
    tip_z = sum(comb(3, i) * t ** i * (1 - t) ** (3 - i) * heights[i] for i in range(4))
    exact = -(tip_z - R * np.sin(np.deg2rad(10.0))).min()
    c = cert.certify_motion(tilted_translation(heights), plane(), FlatEndCutter(R, L), 1.0, 0.2,
                            resolution=resolution)
    # undecided (the resolution not reached), but what it bounds is still a bound
    assert not c.decided
    assert c.gouge_bound >= exact and c.collision_bound >= 0.0
    assert c.certified == (max(c.gouge_bound, c.collision_bound) <= 0.2)


def test_on_a_plane_a_motion_clear_of_it_has_a_zero_bound():
    m = tilted_translation([0.2, 0.25, 0.3, 0.2])                      # 0.15 above at least
    c = certify_motion(m, plane(), FlatEndCutter(R, L), 1.0, GOUGE_TOL)
    assert c.certified and c.gouge_bound == 0.0 and c.collision_bound == 0.0


# ----------------------------------------------------------------------- the paper example
@pytest.mark.slow
def test_the_paper_pass_is_certified_and_the_bound_is_tight(paper_run):
    res, out = paper_run
    cert = res.summary["passes"][0]["certificate"]
    assert cert["certified"] and cert["decided"] and cert["witness"] is None
    motion = res.passes[0].result.motion
    side = tool_side_sign(res.surface)
    gouge, side_depth = dense_depths(motion, res.surface, side, per_segment=48, rim=480)
    assert gouge <= cert["gouge_bound"] <= gouge + 0.25 * GOUGE_TOL
    assert side_depth <= cert["collision_bound"]
    # the independent route: rays along the normal against dense poses of motion.json
    pts, nrm = ind.design_samples(res.surface, side, n=120, u_range=(0.2, 0.4))
    (tips, axes), = ind.poses_from_motion(out / "motion.json", per_segment=30)
    over = ind.overcut(pts, nrm, tips, axes, R, L).max()
    assert over <= max(cert["gouge_bound"], cert["collision_bound"])


@pytest.mark.parametrize("dz", [0.002, 0.05])
def test_a_paper_pass_lowered_into_the_surface_is_never_certified(paper_run, dz):
    res, _ = paper_run
    side = tool_side_sign(res.surface)
    m = lowered(res.passes[0].result.motion, dz)
    c = certify_motion(m, res.surface, FlatEndCutter(R, L), side, GOUGE_TOL)
    assert not c.certified and c.witness is not None
    # the witness is a real point of the motion that deep: recompute it from its pose
    w = c.witness
    p = m.transform(np.array([w.x]), np.array([w.cutter_point]))[0]
    assert np.allclose(p, w.point, atol=1e-12)
    sd, _ = SurfaceDistance(res.surface, side)(p[None])
    assert -sd[0] == pytest.approx(w.depth, abs=1e-12) and w.depth > GOUGE_TOL
    deepest = dense_depths(m, res.surface, side, per_segment=24, rim=240)[0]
    assert c.gouge_bound >= deepest
    # review: the refinement used to stop at the first witness, leaving the hulls of the
    # first levels (a bound near the cutter length, 3.3); it now goes on to twice the
    # witness's depth plus the resolution
    assert c.gouge_bound <= 2.0 * c.gouge_found + CERT_RESOLUTION_FRACTION * GOUGE_TOL + 1e-9


def test_chunks_give_the_bound_of_one_chunk(paper_run, monkeypatch):
    """The motion certified a few segments at a time bounds it as a whole does."""
    import camkit.verify.certificate as cert

    res, _ = paper_run
    side = tool_side_sign(res.surface)
    m = lowered(res.passes[0].result.motion, 0.0003)
    out = {}
    for n in (1000, 5):
        monkeypatch.setattr(cert, "CERT_CHUNK_SEGMENTS", n)
        out[n] = cert.certify_motion(m, res.surface, FlatEndCutter(R, L), side, GOUGE_TOL)
    deepest = dense_depths(m, res.surface, side, per_segment=24, rim=240)[0]
    for c in out.values():
        assert c.gouge_bound >= deepest and c.decided
        assert c.gouge_bound <= deepest + CERT_RESOLUTION_FRACTION * GOUGE_TOL + 1e-9
    assert out[5].certified == out[1000].certified


def test_the_surface_pieces_kept_between_chunks_change_no_figure(paper_run, monkeypatch):
    """The surface pieces split for one chunk, kept for the next (however many), give
    the certificate of pieces split again from the roots for every chunk, bit for bit."""
    import camkit.verify.certificate as cert

    res, _ = paper_run
    side = tool_side_sign(res.surface)
    m = lowered(res.passes[0].result.motion, 0.0003)
    monkeypatch.setattr(cert, "CERT_CHUNK_SEGMENTS", 5)
    out, sizes = {}, {}
    bound_parts = cert._bound_parts
    for cap in (0, 2**62):
        seen = sizes[cap] = []
        monkeypatch.setattr(cert, "SURFACE_POOL_MAX_BYTES", cap)
        monkeypatch.setattr(cert, "_bound_parts", lambda *a, seen=seen, **k: (
            seen.append(a[4].n), bound_parts(*a, **k))[1])
        c = cert.certify_motion(m, res.surface, FlatEndCutter(R, L), side, GOUGE_TOL)
        out[cap] = {k: v for k, v in c.as_dict().items() if k != "seconds"}
    assert out[0] == out[2**62]
    assert sizes[2**62] == sorted(sizes[2**62]) and sizes[2**62][-1] > max(sizes[0])


# ------------------------------------------------------------------------ other surfaces
@pytest.mark.slow
@pytest.mark.parametrize("make, at", [(surfaces.saddle, 0.3), (surfaces.concave_cylinder, 0.5),
                                      (surfaces.wavy_bspline, 0.5)])
def test_planned_passes_are_certified_tightly(tmp_path, make, at):
    res = planned(tmp_path, make(), at)
    cert = res.summary["passes"][0]["certificate"]
    gouge, side_depth = dense_depths(res.passes[0].result.motion, res.surface,
                                     tool_side_sign(res.surface))
    assert cert["certified"]
    assert gouge <= cert["gouge_bound"] <= gouge + 0.25 * GOUGE_TOL
    assert side_depth <= cert["collision_bound"]


def rib_motion(z0, lead_deg=5.0):
    """A straight pass across the rib of ``surfaces.floor_with_rib`` (along ``x``) with
    the tip at height ``z0``, leaning ``lead`` back from the feed."""
    q = dqm.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), -np.deg2rad(lead_deg))
    xs = np.linspace(-0.3, 0.5, 4)
    ctrl = np.stack([dqm.dq_from_rotation_translation(q, np.array([x, 0.0, z0])) for x in xs])
    return RationalMotion(np.array([0.0, 1.0]), ctrl[None])


def test_the_narrow_rib_is_never_certified_and_the_bound_covers_it():
    """Review case of the first issue: a rib narrower than the sample circles."""
    s = camkit.load_surface(surfaces.floor_with_rib())
    side = tool_side_sign(s)
    m = rib_motion(R * np.sin(np.deg2rad(5.0)))          # the rim just touches the floor
    c = certify_motion(m, s, FlatEndCutter(R, L), side, GOUGE_TOL, max_pairs=300_000)
    assert not c.certified
    g, _ = dense_depths(m, s, side, per_segment=200, rim=720)
    assert c.gouge_bound >= g > GOUGE_TOL
    if c.witness is not None:                            # a real point that deep
        assert abs(c.witness.uv[0] - 0.128) < 0.01 and c.witness.depth > GOUGE_TOL


def test_a_cutter_over_the_patch_edge_is_bounded_where_it_is_over_the_patch():
    """Review case: the disc straddles an open edge; only the part over the patch counts."""
    s = plane()
    q = dqm.quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.deg2rad(4.0))
    ys = np.linspace(-1.0, 1.0, 4)
    depth = 0.0004
    z = R * np.sin(np.deg2rad(4.0)) - depth             # lowest rim point `depth` below
    ctrl = np.stack([dqm.dq_from_rotation_translation(q, np.array([3.0, y, z])) for y in ys])
    m = RationalMotion(np.array([0.0, 1.0]), ctrl[None])  # tip on the edge x = 3
    c = certify_motion(m, s, FlatEndCutter(R, L), 1.0, GOUGE_TOL)
    g, _ = dense_depths(m, s, 1.0, per_segment=64, rim=720)
    assert c.certified
    assert g <= c.gouge_bound <= g + 0.25 * GOUGE_TOL
    assert g == pytest.approx(depth, abs=1e-6)


# ------------------------------------------------------------------------------ soundness
def _perturbed(motion, seed, angle_deg, dz):
    """Each control dual quaternion turned about its own tip by up to ``angle_deg`` about
    a random axis, then moved ``-dz`` along Z: a rational motion near the surface."""
    rng = np.random.default_rng(seed)
    ctrl = motion.control.copy()
    for idx in np.ndindex(ctrl.shape[:2]):
        d = ctrl[idx]
        tip = dqm.dq_translation(dqm.dq_normalize(d))
        axis = rng.normal(size=3)
        q = dqm.quat_from_axis_angle(axis / np.linalg.norm(axis),
                                     np.deg2rad(angle_deg * rng.uniform(-1, 1)))
        turn = dqm.dq_mul(dqm.dq_from_rotation_translation(np.array([0, 0, 0, 1.0]), tip - [0, 0, dz]),
                          dqm.dq_mul(dqm.dq_from_rotation_translation(q, np.zeros(3)),
                                     dqm.dq_from_rotation_translation(np.array([0, 0, 0, 1.0]), -tip)))
        ctrl[idx] = dqm.dq_mul(turn, d)
    return RationalMotion(motion.knots, ctrl)


@pytest.fixture(scope="module")
def saddle_pass(tmp_path_factory):
    res = planned(tmp_path_factory.mktemp("saddle"), surfaces.saddle(), 0.3)
    return res.passes[0].result.motion, res.surface


@pytest.mark.slow
@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 2 ** 31), angle=st.floats(0.0, 0.4), dz=st.floats(-0.001, 0.003))
def test_the_bound_is_never_below_the_densest_sampled_gouge(saddle_pass, seed, angle, dz):
    motion, surface = saddle_pass
    side = tool_side_sign(surface)
    m = _perturbed(motion, seed, angle, dz)
    c = certify_motion(m, surface, FlatEndCutter(R, L), side, GOUGE_TOL)
    g, s = dense_depths(m, surface, side, per_segment=48, rim=360)
    assert c.gouge_bound >= g
    assert c.collision_bound >= s
    assert c.gouge_found <= g + 1e-12 or c.witness is not None
    if c.certified:
        assert g <= GOUGE_TOL


# ------------------------------------------------------------------------ the pipeline key
def _saddle_config(tmp_path, verification):
    path = tmp_path / "saddle.json"
    path.write_text(json.dumps(surfaces.saddle()))
    return {"name": "cert", "surface": str(path), "cutter": {"radius": R, "length": L},
            "operation": {"direction": "v", "passes": [0.3], "verification": verification},
            "output": {"dir": str(tmp_path / "out")}}


def _with_one_and_two_workers(tmp_path, before=None):
    """The saddle pass run with one worker and with two (``before(workers)`` first):
    ``[(passes, result, seconds)]``, the passes as summary.json records them less their
    certificate's ``seconds``."""
    out = []
    for workers in (1, 2):
        if before is not None:
            before(workers)
        cfg = _saddle_config(tmp_path, "sampled")
        cfg["operation"]["workers"] = workers
        res = camkit.run(cfg, write=False)
        passes = json.loads(json.dumps(res.summary["passes"]))
        out.append((passes, res, passes[0]["certificate"].pop("seconds")))
    return out


def test_a_helper_process_computes_the_same_certificate(tmp_path):
    """With a second worker a one-pass run computes the certificate in a helper process
    (begun before the checks between samples) while it checks the machine's path, and half of the
    larger batches of exact checks before that: the same certificate, figures and outputs
    as in this process."""
    out = []
    for passes, res, seconds in _with_one_and_two_workers(tmp_path):
        assert seconds > 0
        out.append((passes, res.passes[0].tips))
    assert out[0][0] == out[1][0] and out[0][0][0]["certificate"]["certified"]
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_the_goto_path_checked_by_the_helper_gives_the_same_run(tmp_path, monkeypatch):
    """The GOTO path's fitness, offered to the helper once the motion's samples pass and
    taken by it when the certificate is done (here always: the result waits for that),
    gives the same figures and outputs as in this process."""
    import time

    from camkit.verify import helper as hmod

    taken = []
    real = hmod.Offer.result

    def result(self):
        deadline = time.monotonic() + 60
        while self._future is None and time.monotonic() < deadline:
            time.sleep(0.01)
        taken.append(self._future is not None)
        return real(self)

    def before(workers):
        if workers == 2:
            monkeypatch.setattr(hmod.Offer, "result", result)

    out = [passes for passes, _, _ in _with_one_and_two_workers(tmp_path, before)]
    assert taken == [True] and out[0] == out[1]  # its fitness


def test_the_pass_ends_checked_by_the_helper_give_the_same_run(tmp_path, monkeypatch):
    """Once the certificate is done, the pass's approach and retract go to the helper
    (a copy of the run's verifier, its scene and obstacles pickled without their FCL
    objects): forced here by waiting for the certificate first, the worker takes them
    and the run's figures, ends and outputs are those of this process."""
    from camkit import pipeline as pmod
    from camkit.verify import helper as hmod

    real_begin = pmod._begin_pass_ends
    taken = []

    def begin(ctx, band, result, tips, axes):
        if isinstance(result.certificate, pmod.Future):
            result.certificate.result()  # the certificate done: the ends are offered
        out = real_begin(ctx, band, result, tips, axes)
        taken.append(isinstance(out, hmod.Offer))
        return out

    monkeypatch.setattr(pmod, "_begin_pass_ends", begin)
    out = [(passes, np.concatenate([res.passes[0].ends.approach.tips,
                                    res.passes[0].ends.retract.tips]))
           for passes, res, _ in _with_one_and_two_workers(tmp_path)]
    assert taken == [False, True]
    assert out[0][0] == out[1][0]
    np.testing.assert_array_equal(out[0][1], out[1][1])


def test_a_motion_that_fails_between_its_samples_withdraws_its_goto_offer(tmp_path, monkeypatch):
    """The first motion whose samples pass fails between them (forced): the GOTO fitness
    offered for it is withdrawn (the worker never takes it, or its result is ignored),
    and the run ends as in this process."""
    from dataclasses import replace

    from camkit.verify import fitness as fmod
    from camkit.verify import helper as hmod
    from camkit.verify import motion_check as mc

    real_check = mc.check_poses
    state = {"failed": 0}

    def check_poses(verifier, pose_at, x, limits, prove_clear=False, between=True, known=None):
        x, checks, flags = real_check(verifier, pose_at, x, limits, prove_clear, between, known)
        if known is not None and state["failed"] == 0:  # once, between samples: a gouge
            state["failed"] = 1
            g = checks.gouge.copy()
            g[len(g) // 2] = 1.0
            checks = replace(checks, gouge=g)
        return x, checks, flags

    monkeypatch.setattr(mc, "check_poses", check_poses)
    offers, helpers = [], []
    real_offer, real_init = hmod.Helper.offer, hmod.Helper.__init__

    listed = []  # at each new GOTO offer: the earlier ones still on offer

    def offer(self, fn, *args):
        if fn is fmod.sampled_deviation:
            listed.append([o for o in offers if o in self._offers])
        o = real_offer(self, fn, *args)
        if fn is fmod.sampled_deviation:
            offers.append(o)
        return o

    def init(self, *a, **k):
        real_init(self, *a, **k)
        helpers.append(self)

    monkeypatch.setattr(hmod.Helper, "offer", offer)
    monkeypatch.setattr(hmod.Helper, "__init__", init)
    out = [passes for passes, _, _ in
           _with_one_and_two_workers(tmp_path, lambda workers: state.update(failed=0))]
    assert out[0] == out[1] and out[0][0]["n_modifications"] >= 1
    # one per motion whose samples pass; the failed one's withdrawn as it failed, none left
    assert len(offers) >= 2 and not any(listed) and not helpers[0]._offers


def test_a_failing_one_pass_run_stops_its_helper(tmp_path, monkeypatch):
    """A pass whose loop does not converge raises; the helper's worker is killed (abandon,
    once) instead of waited for with the certificates it began, and no offer is left."""
    from camkit.errors import InfeasibleError
    from camkit.verify import helper as hmod

    helpers = []
    real = hmod.Helper.abandon

    def abandon(self):
        helpers.append(self)
        real(self)

    monkeypatch.setattr(hmod.Helper, "abandon", abandon)
    path = tmp_path / "rib.json"
    path.write_text(json.dumps(surfaces.floor_with_rib()))
    cfg = {"name": "rib", "surface": str(path), "cutter": {"radius": R, "length": L},
           "operation": {"direction": "v", "passes": [0.0], "max_iterations": 2, "workers": 2},
           "output": {"dir": str(tmp_path / "out")}}
    with pytest.raises(InfeasibleError, match="did not converge"):
        camkit.run(cfg, write=False)
    # stopped when the pass failed with its certificate running, and by the run
    assert helpers and all(h is helpers[0] for h in helpers)
    assert helpers[0].broken and helpers[0].pid is None and not helpers[0]._offers


@pytest.mark.parametrize("verification", ["sampled", "certified"])
def test_verification_key_decides_the_loop(tmp_path, monkeypatch, verification):
    """A certificate that fails where the samples pass: ``certified`` refines there (a
    supplementary CC point at the witness) until it is certified; ``sampled`` keeps the
    motion and reports the certificate."""
    from camkit.verify import verifier as vmod

    real = vmod.Verifier.certify
    calls = []

    def certify(self, motion, resolution=None):
        c = real(self, motion, resolution)
        calls.append(len(motion.knots))
        if len(calls) == 1:  # the first motion the samples pass: pretend a witness mid-way
            from dataclasses import replace

            from camkit.verify.certificate import Witness
            x = float(np.mean(motion.domain))
            return replace(c, certified=False, gouge_bound=1.0, witness=Witness(
                x, (R, 0.0, 0.0), (0.0, 0.0, 0.0), 1.0, (0.3, 0.5)), worst_x=x)
        return c

    monkeypatch.setattr(vmod.Verifier, "certify", certify)
    cfg = _saddle_config(tmp_path, verification)
    cfg["operation"]["workers"] = 1  # in this process, where the calls are counted
    res = camkit.run(cfg, write=False)
    cert = res.summary["passes"][0]["certificate"]
    if verification == "certified":
        assert len(calls) == 2 and calls[1] > calls[0]           # more CLs, then certified
        assert cert["certified"] and cert["gouge_bound"] <= cert["limit"]
    else:
        assert len(calls) == 1 and not cert["certified"] and cert["witness"]["depth"] == 1.0


def test_verification_key_is_checked(tmp_path):
    cfg = _saddle_config(tmp_path, "proven")
    from camkit.errors import InputError
    with pytest.raises(InputError, match=r"operation.verification.*sampled.*certified"):
        camkit.run(cfg, write=False)


# --------------------------------------------------------------------------- command line
def _cli(*args):
    return subprocess.run([sys.executable, "-m", "camkit", *args], capture_output=True, text=True)


def test_certify_command_exit_status_and_json(paper_run, tmp_path):
    _, out = paper_run
    surface = ROOT / "data" / "paper_example.json"
    base = ["certify", "--surface", str(surface), "--motion", str(out / "motion.json"),
            "--radius", str(R), "--length", str(L)]
    ok = _cli(*base, "--json")
    assert ok.returncode == 0, ok.stderr
    doc = json.loads(ok.stdout)
    assert doc["certified"] and doc["passes"][0]["certified"]
    assert set(doc["passes"][0]) >= {"certified", "gouge_bound", "collision_bound", "pieces",
                                     "seconds", "witness"}
    strict = _cli(*base, "--gouge-tolerance", "0.0003")
    assert strict.returncode == 3 and "NOT certified" in strict.stdout and "witness" in strict.stdout


@pytest.mark.parametrize("change, message", [
    ({"--radius": "-1"}, "radius must be a positive number"),
    ({"--motion": "nope.json"}, "nope.json: motion file not found"),
    ({"--gouge-tolerance": "zero"}, "invalid float value"),
])
def test_certify_command_bad_input(paper_run, change, message):
    _, out = paper_run
    args = {"--surface": str(ROOT / "data" / "paper_example.json"),
            "--motion": str(out / "motion.json"), "--radius": str(R), "--length": str(L)}
    args.update(change)
    r = _cli("certify", *[x for kv in args.items() for x in kv])
    assert r.returncode == 2 and message in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert r.stdout == ""


def test_certify_command_refuses_other_units(paper_run, tmp_path):
    _, out = paper_run
    doc = json.loads((ROOT / "data" / "paper_example.json").read_text())
    doc["units"] = "inch"
    s = tmp_path / "inch.json"
    s.write_text(json.dumps(doc))
    r = _cli("certify", "--surface", str(s), "--motion", str(out / "motion.json"),
             "--radius", str(R), "--length", str(L))
    assert r.returncode == 2 and "units" in r.stderr and "differ" in r.stderr


def test_a_point_below_a_concave_crease_is_bounded_by_its_distance_to_the_crease():
    """Review case: in a V-groove ``z = |x|`` (a C0 crease of one bilinear B-spline) the
    nearest surface point of a point straight below the crease is the crease itself,
    with the offset in the fan between the two faces' normals, along neither. The rim's
    lowest point of a cutter tilted 45 deg runs 0.01 below it: the depth is 0.01 (the
    one-sided normal distance would say 0.01 / sqrt(2))."""
    s = camkit.load_surface({"name": "vgroove", "type": "bspline", "degree": [1, 1],
                             "control_points": [[[x, y, abs(x)] for y in (-1.0, 1.0)]
                                                for x in (-1.0, 0.0, 1.0)],
                             "knots_u": [0, 0, 0.5, 1, 1], "knots_v": [0, 0, 1, 1]})
    a = np.deg2rad(45.0)
    q = dqm.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), a)
    tip = np.array([0.0, 0.0, -0.01]) - R * np.array([np.cos(a), 0.0, -np.sin(a)])
    ctrl = np.stack([dqm.dq_from_rotation_translation(q, tip + [0.0, y, 0.0])
                     for y in np.linspace(-0.4, 0.4, 4)])
    m = RationalMotion(np.array([0.0, 1.0]), ctrl[None])
    strict = certify_motion(m, s, FlatEndCutter(R, L), 1.0, 0.008)
    assert not strict.certified and strict.gouge_bound >= 0.01
    loose = certify_motion(m, s, FlatEndCutter(R, L), 1.0, 0.012, resolution=1e-7)
    assert loose.certified and 0.01 <= loose.gouge_bound <= 0.01 + 1e-6
