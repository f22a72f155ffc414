"""Holder and fixtures: the whole tool (cutter and holder) kept off the part, and off
fixtures, at the CLs and along the motion, with the same correction (lean further) or an
infeasible report naming the place.

Checked against closed forms on a plane (a tilted holder's lowest point) and against the
independent ray route of ``tests/independent.py`` (design points inside the holder at
poses sampled from ``motion.json`` and ``toolpath.apt``), and for fixtures against an
analytic box.
"""
import json

import independent as ind
import numpy as np
import pytest
import surfaces
import trimesh
from test_links import non_cutting_poses

import camkit
from camkit.cutter import FlatEndCutter, Holder
from camkit.errors import InfeasibleError, InputError
from camkit.geometry import dualquat as dqm
from camkit.motion.rational_motion import RationalMotion
from camkit.toolpath.frames import tool_side_sign
from camkit.verify.certificate import certify_motion
from camkit.verify.distance import SurfaceDistance
from camkit.verify.interference import InterferenceChecker
from camkit.verify.motion_check import Limits
from camkit.verify.obstacles import load_fixtures
from camkit.verify.verifier import build_verifier

R = 0.3


def plane():
    return camkit.load_surface({"name": "plane", "type": "bezier", "degree": [1, 1],
                                "control_points": [[[-3, -3, 0], [-3, 3, 0]], [[3, -3, 0], [3, 3, 0]]]})


def tilted_motion(height, alpha_deg):
    """A cutter tilted by ``alpha`` about ``y``, its tip at ``z = height`` moving along x."""
    q = dqm.quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), np.deg2rad(alpha_deg))
    ctrl = np.stack([dqm.dq_from_rotation_translation(q, np.array([x, 0.1, height]))
                     for x in np.linspace(-1.0, 1.0, 4)])
    return RationalMotion(np.array([0.0, 1.0]), ctrl[None])


# --------------------------------------------------------------------------- the tool
def test_depth_inside_the_tool_counts_the_holder():
    tool = FlatEndCutter(R, 0.5, Holder(0.6, 1.0, 0.4))
    pts = np.array([[0.0, 0.0, 0.25],      # in the cutter: 0.25 from bottom and top
                    [0.5, 0.0, 0.6],       # in the holder only (0.58 wide there), 0.08 in
                    [0.45, 0.0, 1.5],      # at the top the frustum is 0.4 wide: outside
                    [0.0, 0.0, 1.6]])      # above the holder
    d = tool.depth_inside(pts)
    assert d[0] == pytest.approx(0.25) and d[1] == pytest.approx(0.08)
    assert d[2] < 0 and d[3] < 0
    assert tool.top == pytest.approx(1.5) and tool.max_radius == pytest.approx(0.6)
    # the holder's sample circles lie on its boundary
    p = tool.holder_points()
    assert np.all(np.abs(tool.depth_inside(p)) < 1e-12)


def test_a_holder_narrower_than_the_cutter_is_refused():
    with pytest.raises(ValueError, match="narrower than the cutter radius"):
        FlatEndCutter(R, 1.0, Holder(0.2, 1.0, 0.2))


@pytest.mark.parametrize("alpha", [20.0, 30.0, 40.0])
def test_a_tilted_holder_on_a_plane_collides_by_the_closed_form(alpha):
    """Stick-out L = 0.3, holder radius 1: tilted by alpha, the holder's bottom rim dips
    to ``h + L cos(alpha) - R_h sin(alpha)``; sampled, certified and closed form agree."""
    L, Rh, h = 0.3, 1.0, 0.2
    a = np.deg2rad(alpha)
    exact = max(0.0, -(h + L * np.cos(a) - Rh * np.sin(a)))
    tool = FlatEndCutter(R, L, Holder(Rh, 1.0, Rh))
    m = tilted_motion(h, alpha)
    c = certify_motion(m, plane(), tool, 1.0, 1e-3, resolution=1e-6)
    assert c.gouge_bound == 0.0                       # the bottom is 0.2 - r sin(a) > 0 up
    assert c.collision_bound >= exact
    assert c.certified == (exact == 0.0)
    if exact > 0.0:  # not certified: refined until within twice the witness found
        assert exact - 1e-6 <= c.collision_found <= exact + 1e-12
        assert c.collision_bound <= 2.0 * exact + 1e-6
    checker = InterferenceChecker(SurfaceDistance(plane(), 1.0), tool)
    got = checker.check(m.matrices(np.linspace(0, 1, 5))).collision
    sag = Rh * (1 - np.cos(np.pi / np.ceil(24 * Rh / R)))
    assert np.all(got <= exact + 1e-12) and np.all(got >= exact - sag)


# ---------------------------------------------------------------- floor beside a wall
def _wall_config(tmp_path, holder, region_u=0.15, scallop=0.01):
    wall = surfaces.floor_with_wall()
    path = tmp_path / "wall.json"
    path.write_text(json.dumps(wall))
    cfg = {"name": "wall", "surface": str(path), "cutter": {"radius": R, "length": 0.8},
           "operation": {"direction": "v", "stepover": {"scallop": scallop},
                         "region": {"u": [0.0, region_u]}, "max_lead": 30, "max_tilt": 60},
           "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 2.0}}
    if holder is not None:
        cfg["holder"] = holder
    return cfg, wall


def holder_overcut(out_dir, wall, L, Rh, H):
    """Deepest design point inside the holder at every pose of ``motion.json`` (sampled
    densely) and of ``toolpath.apt`` (cutting and non-cutting moves): independent rays."""
    s = camkit.load_surface(wall)
    pts, nrm = ind.design_samples(s, tool_side_sign(s), n=250)
    worst = 0.0
    with open(out_dir / "motion.json") as f:
        n_pass = len(json.load(f)["passes"])
    poses = ind.poses_from_motion(out_dir / "motion.json", per_segment=60)
    poses += ind.poses_from_apt(out_dir / "toolpath.apt", per_move=8)
    poses.append(non_cutting_poses(out_dir / "toolpath.apt"))
    for tips, axes in poses:
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        worst = max(worst, float(ind.overcut(pts, nrm, tips + L * axes, axes, Rh, H).max()))
    return worst, n_pass


@pytest.mark.slow
def test_the_floor_beside_the_wall_is_finished_with_a_holder(tmp_path):
    """A 0.8 stick-out and a holder 0.45 wide: upright, the holder runs into the wall's
    overhang on the passes near it, so those lean away; the finish is complete, and no
    design point is inside the holder at any pose (independent rays). The passes planned
    without the holder would put it into the wall: the check can fail."""
    holder = {"type": "cylinder", "radius": 0.45, "length": 3.0}
    cfg, wall = _wall_config(tmp_path, holder)
    res = camkit.run(cfg)
    fin = res.summary["surface_finish"]
    assert fin["covered_fraction"] == 1.0 and fin["max_scallop"] <= 0.01
    lim = res.summary["tolerances"]["gouge_tolerance"]
    assert all(p["max_collision_depth"] <= lim and p["max_gouge"] <= lim
               for p in res.summary["passes"])
    leaned = [p for p in res.summary["passes"] if p["lead_deg"][1] > 5.0 or p["tilt_deg"][1] != 0]
    assert leaned, "no pass leans: the holder was not in the way"
    assert res.summary["tool"]["holder"]["radius"] == 0.45
    over, _ = holder_overcut(res.out_dir, wall, 0.8, 0.45, 3.0)
    assert over <= 1e-9
    # the same finish without the holder: upright passes whose (unchecked) holder hits
    (tmp_path / "bare").mkdir()
    cfg2, _ = _wall_config(tmp_path / "bare", None)
    bare = camkit.run(cfg2)
    over2, _ = holder_overcut(bare.out_dir, wall, 0.8, 0.45, 3.0)
    assert over2 > 0.05


def test_a_holder_that_cannot_clear_is_reported_where(tmp_path):
    holder = {"type": "cylinder", "radius": 0.6, "length": 4.0}
    cfg, _ = _wall_config(tmp_path, holder, region_u=0.2)
    cfg["operation"] = {"direction": "v", "passes": [0.2], "max_lead": 30, "max_tilt": 60,
                        "workers": 1}
    with pytest.raises(InfeasibleError, match=r"pass v=0.2: no gouge-free, collision-free "
                                              r"posture at CC \(u, v\)=\(0.2, "):
        camkit.run(cfg, write=False)


# ---------------------------------------------------------------------------- fixtures
def clamp(tmp_path, lo, hi, name="clamp.stl"):
    box = trimesh.creation.box(bounds=[lo, hi])
    path = tmp_path / name
    box.export(path)
    return path


def box_intrusion(tips, axes, r, L, lo, hi, n=4000):
    """Deepest point of the cutter solid's sampled boundary and axis inside the box
    ``[lo, hi]`` (analytic), over poses: independent of FCL."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    F = ind.frames(tips, axes)
    th = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    z = np.linspace(0, L, 60)
    rr = np.linspace(0, r, 8)
    side = np.stack(np.broadcast_arrays(r * np.cos(th)[:, None], r * np.sin(th)[:, None],
                                        z[None, :]), axis=-1).reshape(-1, 3)
    caps = np.stack(np.broadcast_arrays((rr[:, None] * np.cos(th)), (rr[:, None] * np.sin(th)),
                                        0.0 * th), axis=-1).reshape(-1, 3)
    local = np.concatenate([side, caps, caps + [0, 0, L]])
    world = np.einsum("kij,pj->kpi", F, local) + tips[:, None]
    depth = np.minimum(world - lo, hi - world).min(axis=2)
    return float(depth.max())


def test_fixture_contact_fails_and_is_measured_on_a_plane(tmp_path):
    """A clamp 0.1 from an upright cutter's side on a plane: clear; moved to overlap the
    shank by 0.05: the pose check reports the contact at FCL's depth (its exact
    cylinder), whatever the pose's turn about the axis."""
    s = plane()
    lim = Limits(0.01, 0.001)
    for gap, expect in ((0.1, 0.0), (-0.05, 0.05)):
        fx = load_fixtures([clamp(tmp_path, [R + gap, -1, 0.5], [R + gap + 0.5, 1, 1.5],
                                  f"c{gap}.stl")])
        v = build_verifier(s, FlatEndCutter(R, 2.0), lim, "+normal", fx)
        for turn in (0.0, 0.3, 1.0):
            m = np.eye(4)
            m[:2, :2] = [[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]]
            got = v.check_matrices(m[None]).obstacle[0]
            assert got == pytest.approx(expect, abs=1e-9)


@pytest.mark.slow
def test_a_clamp_beside_the_pass_makes_the_tool_lean_away(tmp_path):
    """A clamp over the plane beside a pass at x = 0, 0.2 above the floor, within the
    upright shank's reach: the pass leans (tilt) away from it, and the independent box
    test finds no pose (motion and APT) inside it; without the clamp the same pass is
    upright and would touch it."""
    surf = tmp_path / "plane.json"
    surf.write_text(json.dumps({"name": "plane", "type": "bezier", "degree": [1, 1],
                                "control_points": [[[-1, -1, 0], [-1, 1, 0]],
                                                   [[1, -1, 0], [1, 1, 0]]]}))
    lo, hi = [0.2, -2.0, 0.2], [1.5, 2.0, 0.8]
    path = clamp(tmp_path, lo, hi)
    base = {"name": "clamped", "surface": str(surf), "cutter": {"radius": R, "length": 2.0},
            "operation": {"direction": "v", "passes": [0.5], "max_tilt": 60, "workers": 1},
            "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 0.1}}
    cfg = dict(base, fixtures=[str(path)])
    res = camkit.run(cfg)
    p = res.summary["passes"][0]
    assert p["max_obstacle_contact"] == 0.0 and p["tilt_deg"][0] != 0.0
    assert res.summary["tool"]["fixtures"] == ["clamp.stl"]
    r = res.passes[0]
    assert box_intrusion(r.tips, r.axes, R, 2.0, lo, hi) <= 0.0
    for tips, axes in (ind.poses_from_apt(res.out_dir / "toolpath.apt", per_move=16)
                       + [non_cutting_poses(res.out_dir / "toolpath.apt")]):
        assert box_intrusion(tips, axes / np.linalg.norm(axes, axis=1, keepdims=True),
                             R, 2.0, lo, hi) <= 0.0
    bare = camkit.run(dict(base, output=dict(base["output"], dir=str(tmp_path / "bare"))))
    b = bare.passes[0]
    assert box_intrusion(b.tips, b.axes, R, 2.0, lo, hi) > 0.05


def test_a_clamp_on_the_pass_is_reported(tmp_path):
    surf = tmp_path / "plane.json"
    surf.write_text(json.dumps({"name": "plane", "type": "bezier", "degree": [1, 1],
                                "control_points": [[[-1, -1, 0], [-1, 1, 0]],
                                                   [[1, -1, 0], [1, 1, 0]]]}))
    path = clamp(tmp_path, [-0.1, -0.2, 0.0], [0.1, 0.2, 0.5])
    cfg = {"name": "clamped", "surface": str(surf), "cutter": {"radius": R, "length": 2.0},
           "fixtures": [str(path)],
           "operation": {"direction": "v", "passes": [0.5], "workers": 1},
           "output": {"dir": str(tmp_path / "out")}}
    with pytest.raises(InfeasibleError, match="touches an obstacle"):
        camkit.run(cfg, write=False)
    assert not (tmp_path / "out").exists()


def test_an_open_fixture_mesh_is_refused(tmp_path):
    box = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    open_mesh = trimesh.Trimesh(box.vertices, box.faces[:-2])
    p = tmp_path / "open.stl"
    open_mesh.export(p)
    with pytest.raises(InputError, match=r"key 'fixtures\[0\]'.*not a closed mesh"):
        load_fixtures([p], source="job.yaml")


def test_a_tool_inside_a_fixture_is_a_contact(tmp_path):
    """Review: a closed block around the whole tool crosses none of its triangles, so FCL
    alone sees no contact; the inside test does (depth at least the cutter radius)."""
    fx = load_fixtures([clamp(tmp_path, [-2, -2, -1], [2, 2, 4], "block.stl")])
    v = build_verifier(plane(), FlatEndCutter(R, 2.0), Limits(0.01, 0.001), "+normal", fx)
    got = v.check_matrices(np.eye(4)[None]).obstacle[0]
    assert got >= R


def test_a_link_through_a_plate_is_rerouted_or_refused(tmp_path):
    """Review: the links and rapids were checked against the part only. A plate over a
    plane, out of reach of the passes' short stick-out but in the way of the axial
    retract to the rapid clearance: the independent box test finds no non-cutting pose
    inside it, or the run says which route touches it."""
    surf = tmp_path / "plane.json"
    surf.write_text(json.dumps({"name": "plane", "type": "bezier", "degree": [1, 1],
                                "control_points": [[[-1, -1, 0], [-1, 1, 0]],
                                                   [[1, -1, 0], [1, 1, 0]]]}))
    lo, hi = [-2.0, 0.6, 1.0], [2.0, 2.0, 1.05]
    path = clamp(tmp_path, lo, hi)
    cfg = {"name": "plate", "surface": str(surf), "cutter": {"radius": R, "length": 0.3},
           "fixtures": [str(path)],
           "operation": {"direction": "v", "passes": [0.3, 0.7], "workers": 1},
           "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 2.0}}
    try:
        res = camkit.run(cfg)
    except InfeasibleError as e:
        assert "touches an obstacle" in str(e)
        return
    tips, axes = non_cutting_poses(res.out_dir / "toolpath.apt")
    assert box_intrusion(tips, axes / np.linalg.norm(axes, axis=1, keepdims=True),
                         R, 0.3, lo, hi) <= 0.0


def test_a_pass_blocked_by_a_clamp_is_cut_on_either_side_of_it(tmp_path):
    """With ``on_infeasible: skip`` the same clamp on the pass no longer costs the whole
    pass: the runs of CC points that have a posture become two pieces, one either side,
    each within the tolerances; the independent box test finds no pose of either (motion
    and APT, cutting and not) inside the clamp; the blocked part is listed with the
    obstacle named, and what is cut reaches to within a few cutter radii of the clamp
    (the CC point is the bottom's front rim point: behind the clamp the whole cutter
    trails it, and must lean up over it)."""
    surf = tmp_path / "plane.json"
    surf.write_text(json.dumps({"name": "plane", "type": "bezier", "degree": [1, 1],
                                "control_points": [[[-1, -2, 0], [-1, 2, 0]],
                                                   [[1, -2, 0], [1, 2, 0]]]}))
    lo, hi = [-0.1, -0.2, 0.0], [0.1, 0.2, 0.5]
    path = clamp(tmp_path, lo, hi)
    cfg = {"name": "clamped", "surface": str(surf), "cutter": {"radius": R, "length": 2.0},
           "fixtures": [str(path)],
           "operation": {"direction": "v", "passes": [0.5], "workers": 1, "on_infeasible": "skip"},
           "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 0.7}}
    res = camkit.run(cfg)
    s = res.summary
    assert len(s["passes"]) == 2
    spans = sorted(tuple(p["across"]["span"]) for p in s["passes"])
    assert spans[0][0] == 0.0 and spans[1][1] == 1.0 and spans[0][1] < 0.5 < spans[1][0]
    y = [[4 * v - 2 for v in sp] for sp in spans]          # the plane's y = 4 v - 2
    # the near piece ends (its CC point the cutter's front) within 3 radii before the
    # clamp's face y = -0.2; the far one starts within 4 radii after its face y = 0.2
    # (the trailing cutter leans up over the clamp there)
    assert -0.2 - 3 * R < y[0][1] <= -0.2
    assert 0.2 < y[1][0] < 0.2 + 4 * R
    assert all(p["max_obstacle_contact"] == 0.0 and p["max_gouge"] <= 0.001 for p in s["passes"])
    assert s["skipped"] and all("clamp.stl" in k["reason"] for k in s["skipped"])
    for r in res.passes:
        assert box_intrusion(r.tips, r.axes, R, 2.0, lo, hi) <= 0.0
    for tips, axes in (ind.poses_from_apt(res.out_dir / "toolpath.apt", per_move=16)
                       + [non_cutting_poses(res.out_dir / "toolpath.apt")]):
        assert box_intrusion(tips, axes / np.linalg.norm(axes, axis=1, keepdims=True),
                             R, 2.0, lo, hi) <= 0.0


def test_the_goto_path_measures_its_blocks_obstacles_at_its_own_margin(tmp_path):
    """Given the blocks' checks made with a motion's obstacle margin (the tool grown by
    0.02, a clamp 0.01 beside the shank: touched), the GOTO path's check measures their
    obstacle depth again at its own margin (0: clear), as it does checking them itself."""
    from camkit.motion.linear import machine_samples
    from camkit.toolpath.frames import PassCurve

    s = plane()
    fx = load_fixtures([clamp(tmp_path, [-2.0, 0.1 + R + 0.01, 0.5], [2.0, 1.0, 1.5])])
    v = build_verifier(s, FlatEndCutter(R, 2.0), Limits(0.01, 0.001, obstacle_margin=0.02),
                       "+normal", fx)
    motion = tilted_motion(0.0, 0.0)
    x = machine_samples(motion, R, 1e-5)
    _, at_blocks, _ = v.check_poses(motion.matrices, x, between=False)
    assert at_blocks.obstacle.max() == pytest.approx(0.01, abs=1e-6)
    tips, axes = motion.tip_axis(x)
    axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    curve = PassCurve(s, "v", 0.5, v.side)
    path_limits = Limits(0.01, 0.001)
    again = v.begin_polyline(tips, axes, curve, 2, 32, path_limits).result()
    reused = v.begin_polyline(tips, axes, curve, 2, 32, path_limits).result(at_blocks)
    assert again.max_obstacle == 0.0 and reused.max_obstacle == 0.0
    np.testing.assert_allclose(reused.checks.gouge, again.checks.gouge, rtol=0, atol=1e-15)
