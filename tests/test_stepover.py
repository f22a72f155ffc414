"""Pass spacing for a scallop height: the formula on analytic cases, measured on the exact
swept surfaces of planned passes, and the whole-surface loop."""
from __future__ import annotations

import json

import numpy as np
import pytest
import surfaces

import camkit
from camkit.io.surface_file import surface_from_dict
from camkit.toolpath.finish import FIRST_GUESS_FRACTION, initial_passes, strip_scallop
from camkit.toolpath.stepover import effective_radius, profile_height, strip_width

R = 0.3
PLANE = {"name": "plane", "type": "bezier", "degree": [1, 1],
         "control_points": [[[0, 0, 0], [0, 4, 0]], [[4, 0, 0], [4, 4, 0]]]}


def _rim_width(h, lead, tilt, kappa, samples=400_001):
    """Independent route to the strip width: the cutter placed on the local frame by
    Eq. (10) (``cutter_poses``), its rim sampled and projected along the feed, the lower
    chain of the projection's convex hull as the swept profile; the surface the circle of
    curvature ``kappa`` across the feed. Returns the arc length of the set of surface
    points around the CC point whose point ``h`` up the normal is on or above the
    profile (found on a fine grid of arc lengths)."""
    from scipy.spatial import ConvexHull

    from camkit.geometry import dualquat as dqm
    from camkit.toolpath.frames import cutter_poses
    pose = cutter_poses(np.zeros(3), np.eye(3), lead, tilt, R)
    t = np.linspace(0.0, 2.0 * np.pi, samples)
    rim = dqm.dq_transform_points(pose, np.stack([R * np.cos(t), R * np.sin(t), 0 * t], 1))
    assert rim[:, 2].min() > -1e-12                          # the CC point is the lowest
    yz = rim[:, 1:]
    hull = yz[ConvexHull(yz).vertices]
    lo_i, hi_i = np.argmin(hull[:, 0]), np.argmax(hull[:, 0])
    chain = np.roll(hull, -lo_i, axis=0)                     # counter-clockwise from the left
    chain = chain[:(hi_i - lo_i) % len(hull) + 1]            # ... to the right: the lower chain
    s = np.linspace(-2 * R, 2 * R, 400_001)
    if kappa == 0.0:
        sy, sz, ny, nz = s, 0 * s, 0 * s, 1 + 0 * s
    else:
        sy, sz = np.sin(kappa * s) / kappa, (np.cos(kappa * s) - 1) / kappa
        ny, nz = np.sin(kappa * s), np.cos(kappa * s)
    py, pz = sy + h * ny, sz + h * nz
    inside = (py >= chain[0, 0]) & (py <= chain[-1, 0]) & \
        (pz >= np.interp(py, chain[:, 0], chain[:, 1]))
    i0 = np.argmin(np.abs(s))
    assert inside[i0]
    right = i0 + np.argmax(~inside[i0:]) if (~inside[i0:]).any() else len(s) - 1
    left = i0 - np.argmax(~inside[:i0 + 1][::-1]) if (~inside[:i0 + 1]).any() else 0
    return s[right] - s[left]


def test_effective_radius_cases():
    assert effective_radius(R, 5.0, 0.0) == pytest.approx(R / np.sin(np.radians(5.0)))
    assert effective_radius(R, 90.0, 0.0) == pytest.approx(R)      # upright disc: the rim itself
    assert np.isinf(effective_radius(R, 0.0, 0.0))                 # flat bottom
    # the tilt (about the normal) foreshortens the profile: the profile's own curvature
    # at the CC point, by finite differences
    for lead, tilt in ((10.0, 20.0), (30.0, -40.0), (60.0, 10.0)):
        e = 1e-4
        z = profile_height(np.array([-e, 0.0, e]), R, lead, tilt)
        assert abs(z[1]) < 1e-15 and abs(z[2] - z[0]) < 1e-7
        assert e * e / (z[0] - 2 * z[1] + z[2]) == pytest.approx(effective_radius(R, lead, tilt),
                                                                 rel=1e-6)


@pytest.mark.parametrize("h, lead, tilt, kappa", [
    (0.01, 5.0, 0.0, 0.0), (1e-3, 5.0, 0.0, 0.0), (4e-3, 30.0, 40.0, 0.7),
    (2e-3, 12.0, -15.0, -0.4), (1e-3, 60.0, 10.0, 1.5), (5e-3, 8.0, 25.0, 0.0),
    (0.029, 66.0, 10.5, 2.69 / R), (0.01, 20.0, 0.0, -1.0), (3e-3, 45.0, -30.0, 3.0)])
def test_strip_width_is_the_rim_chord_of_the_placed_cutter(h, lead, tilt, kappa):
    """The arc length of the surface points left within ``h``, against the rim of the
    cutter placed by Eq. (10) over the exact circle of curvature ``kappa`` (a cylinder
    along the feed; the worst convex case of a review, where the second-order surface
    model was 13 % too wide, among them)."""
    got = strip_width(h, R, lead, tilt, kappa)
    assert got == pytest.approx(_rim_width(h, lead, tilt, kappa), abs=4e-5, rel=2e-4)


def test_strip_width_lead_only_closed_form_and_second_order():
    """Lead only, on a plane: the profile is the ellipse of semi-axes ``R`` and
    ``b = R sin(lead)``, so ``w = 2 R sqrt(1 - (1 - h / b)^2)``; for small ``h`` the
    osculating-circle formula ``sqrt(8 h R_e)``, which overestimates the width."""
    b = R * np.sin(np.radians(5.0))
    for h in (1e-2, 1e-3, 1e-5):
        w = strip_width(h, R, 5.0, 0.0, 0.0)
        assert w == pytest.approx(2 * R * np.sqrt(1 - (1 - h / b) ** 2), rel=1e-9)
        osc = np.sqrt(8 * h * effective_radius(R, 5.0, 0.0))
        assert w < osc and osc / w - 1 == pytest.approx(h / (4 * b), rel=0.25)
    assert strip_width(0.01, R, 0.0, 0.0, 0.0) == pytest.approx(2 * R)   # flat bottom: the disc
    assert np.isnan(strip_width(0.01, R, 5.0, 0.0, np.nan))              # a pole


def test_curvature_narrows_convex_and_widens_concave():
    flat = strip_width(1e-3, R, 5.0, 0.0, 0.0)
    assert strip_width(1e-3, R, 5.0, 0.0, 0.5) < flat < strip_width(1e-3, R, 5.0, 0.0, -0.1)


def _planned(tmp_path, surface_dict, passes, **op):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(surface_dict))
    cfg = {"surface": str(path), "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "passes": [float(p) for p in passes], "tolerance": 0.01,
                         "gouge_tolerance": 0.001, "workers": 1, "smooth_postures": False, **op},
           "output": {"dir": str(tmp_path / "out")}}
    return camkit.run(cfg, write=False)


@pytest.mark.parametrize("h", [2e-3, 5e-4])
def test_plane_measured_scallop_is_the_formula(tmp_path, h):
    """On a plane the lead stays at its default and the measured cusp between two passes
    one strip apart is h: the profile (the rim's ellipse) is exact there."""
    s = surface_from_dict(PLANE)
    ps = initial_passes(s, "v", ((0.0, 1.0), (0.0, 1.0)), h, R, 5.0, 0.0, 1.0, 60.0, True)
    w = strip_width(h, R, 5.0, 0.0, 0.0)
    assert np.allclose(np.diff(ps)[:-1] * 4.0, FIRST_GUESS_FRACTION * w)
    pair = (0.3, 0.3 + w / 4.0)                      # one formula strip apart
    res = _planned(tmp_path, PLANE, pair)
    assert all(np.allclose(o.result.cls.lead, 5.0) for o in res.passes)
    st = strip_scallop(s, "v", 1.0, R, *pair, [o.result for o in res.passes])
    sc = st.scallop
    assert st.reached == st.points
    assert sc == pytest.approx(h, rel=1e-3)


@pytest.mark.parametrize("sign, lead", [(1.0, 5.0), (-1.0, 12.0)], ids=["convex", "concave"])
def test_cylinder_measured_scallop_is_the_formula(tmp_path, sign, lead):
    """A cylinder of radius 2 across the feed (straight along it), machined from outside
    (convex) or inside (concave): the measured cusp between passes one strip width apart
    (along the surface) is h: the width is exact on a cylinder along the feed. Inside,
    the lead is 12 deg (the rim's profile, R / sin(lead) = 1.44, must be tighter than
    the trough's 2, or the rim gouges)."""
    cyl = surfaces.concave_cylinder(R=2.0, length=3.0, half_angle_deg=30.0)
    if sign > 0:  # the same trough turned over: the tool above its outside
        cyl = {**cyl, "control_points": [[[x, y, -z] for x, y, z in row] for row in cyl["control_points"]]}
    s = surface_from_dict(cyl)
    from camkit.toolpath.frames import tool_side_sign
    side = tool_side_sign(s)
    errors = []
    # arc length across the trough (along u, at any v): dense cumulative, to place the
    # second pass exactly one strip width along the surface from the first
    uu = np.linspace(0.0, 1.0, 200_001)
    pts = s.evaluate(uu, np.zeros_like(uu))
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    for h in (1e-3, 2.5e-4):
        ps = initial_passes(s, "v", ((0.3, 0.7), (0.0, 1.0)), h, R, lead, 0.0, side, 60.0, True)
        w = float(strip_width(h, R, lead, 0.0, sign * 0.5))         # curvature 1/2, signed
        pair = (ps[1], float(np.interp(np.interp(ps[1], uu, arc) + w, arc, uu)))
        res = _planned(tmp_path, cyl, pair, lead=lead)
        assert all(np.allclose(o.result.cls.lead, lead) for o in res.passes)
        st = strip_scallop(s, "v", side, R, *pair, [o.result for o in res.passes])
        sc = st.scallop
        assert st.reached == st.points
        errors.append((sc - h) / h)
    # exact on a cylinder along the feed (the profile and the circle are the surface's):
    # the measured cusp is h, from below by the peak search's resolution (it takes the
    # largest of sampled points), never above
    assert all(-3e-3 < e <= 1e-9 for e in errors), errors


@pytest.mark.slow
def test_paper_surface_finished_at_scallop(tmp_path):
    """The paper's surface at h = 0.01: every strip's measured scallop within h, the whole
    region reached, gouge within tolerance; checked again independently by ray casting."""
    import independent as ind
    cfg = {"surface": str(tmp_path / "p.json"), "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "stepover": {"scallop": 0.01}, "cc_tolerance": 0.05,
                         "tolerance": 0.01, "gouge_tolerance": 0.001},
           "output": {"dir": str(tmp_path / "out")}}
    from pathlib import Path
    (tmp_path / "p.json").write_text((Path(__file__).resolve().parents[1] / "data" /
                                      "paper_example.json").read_text())
    res = camkit.run(cfg)
    fin = res.summary["surface_finish"]
    assert fin["max_scallop"] <= 0.01 and fin["covered_fraction"] == 1.0
    assert fin["passes"] == len(res.passes) >= fin["first_guess_passes"]
    # the first guess takes the leads the planner will take (the local gouge condition's,
    # the pass's largest with smoothed postures): few strips, if any, need a pass inserted
    assert fin["passes"] <= 1.1 * fin["first_guess_passes"], fin
    assert max(p["max_gouge"] for p in res.summary["passes"]) <= 0.001
    assert fin["pass_ends_not_measured"] == 0.0      # led in and out: measured to the edge
    # independent: the material left at design points over the whole region, its edges
    # included, along the normal, by the bottom disc of each continuous motion read from
    # motion.json (dense samples, then the best parameter refined) and of the straight
    # feed moves of toolpath.apt that are not GOTOs of a pass (the lead-ins and -outs)
    s = res.surface
    o = res.passes[0]
    uv = o.result.cls.uv[0]
    d = s.derivatives(np.array([uv[0]]), np.array([uv[1]]), order=1)
    side = float(np.sign(np.dot(o.axes[0], np.cross(d.su, d.sv)[0])))
    pts, nrm = ind.design_samples(s, side, n=71)
    from scipy.spatial import cKDTree
    tree = cKDTree(pts)
    left = np.full(len(pts), np.inf)
    for i, o in enumerate(res.passes):
        near = np.unique(np.concatenate(tree.query_ball_point(o.tips, 1.2 * R))).astype(int)
        f, knots = ind.motion_pose_function(tmp_path / "out" / "motion.json", i)
        h = ind.material_left_continuous(pts[near], nrm[near], f, knots[0], knots[-1], R, samples=600)
        left[near] = np.minimum(left[near], h)
    gotos = np.vstack([o.tips for o in res.passes])
    leads = [m for m in ind.feed_moves_from_apt(tmp_path / "out" / "toolpath.apt")
             if np.min(np.linalg.norm(gotos - m[6:9], axis=1)) > 1e-5      # ends off a GOTO
             or np.min(np.linalg.norm(gotos - m[:3], axis=1)) > 1e-5]      # or starts off one
    assert len(leads) == 2 * len(res.passes)
    for m in leads:
        ends = np.stack([m[:3], m[6:9]])
        near = np.unique(np.concatenate(tree.query_ball_point(ends, 2.2 * R))).astype(int)
        f = ind.polyline_pose_function(ends, np.stack([m[3:6], m[9:]]))
        h = ind.material_left_continuous(pts[near], nrm[near], f, 0.0, 1.0, R, samples=200)
        left[near] = np.minimum(left[near], h)
    assert np.isfinite(left).all()
    edge = np.zeros((71, 71), bool)
    edge[:, [0, 1, -2, -1]] = True      # the grid's v = 0 and v = 1 rows: the pass ends
    assert left[edge.ravel()].max() <= 0.01 * (1 + 0.05), left[edge.ravel()].max()
    assert left.max() <= 0.01 * (1 + 0.05), left.max()


def test_stepover_with_passes_is_an_error(tmp_path):
    from camkit.errors import InputError
    (tmp_path / "s.json").write_text(json.dumps(PLANE))
    base = {"surface": str(tmp_path / "s.json"), "cutter": {"radius": R, "length": 3.0}}
    cases = [({"passes": [0.3], "stepover": {"scallop": 0.01}}, "operation.passes", "not both"),
             ({"stepover": {"scallop": 0.0}}, "operation.stepover.scallop", "out of range"),
             ({"stepover": {"scallop": 0.3}}, "operation.stepover.scallop", "not below the cutter radius"),
             ({"stepover": {"scalop": 0.01}}, "operation.stepover.scalop", "did you mean 'scallop'"),
             ({"stepover": {"scallop": 0.01}, "region": {"u": [0.5, 0.5]}}, "operation.region.u", "empty"),
             ({"stepover": {"scallop": 0.01}, "region": {"v": [0.2, float("inf")]}}, "operation.region.v",
              "expected finite numbers"),
             ({"stepover": {"scallop": 0.01}, "region": {"u": [float("nan"), 0.8]}}, "operation.region.u",
              "expected finite numbers"),
             ({}, "operation.passes", "required")]
    for op, key, what in cases:
        with pytest.raises(InputError) as e:
            camkit.run({**base, "operation": op}, write=False)
        assert f"'{key}'" in str(e.value) and what in str(e.value), str(e.value)
    with pytest.raises(InputError, match=r"operation\.region\.u.*outside the surface's u domain"):
        camkit.run({**base, "operation": {"stepover": {"scallop": 0.01}, "region": {"u": [0.5, 1.5]}}},
                   write=False)


def test_strips_measured_as_tasks_of_a_pool_are_those_measured_here(tmp_path):
    """A finish measures its strips in the workers that plan its passes (in this process
    the workers would wait meanwhile): the same numbers either way."""
    from concurrent.futures import ProcessPoolExecutor

    from camkit.pipeline import _measure_strips, run_context
    res = _planned(tmp_path, PLANE, (0.3, 0.4, 0.5))
    ctx = run_context(res.config)
    keys = [(float(o.result.at), False) for o in res.passes]
    pairs = list(zip(keys[:-1], keys[1:], strict=True))
    cuts = [[a, b] for a, b in zip(res.passes[:-1], res.passes[1:], strict=True)]
    shapes = {k[0]: k[0] for k in keys}
    here = _measure_strips(ctx, None, pairs, cuts, shapes)
    with ProcessPoolExecutor(2) as ex:
        there = _measure_strips(ctx, ex, pairs, cuts, shapes)
    assert len(here) == 2 and all(0 < s.scallop < 0.05 for s in here)
    for a, b in zip(here, there, strict=True):
        assert a.scallop == b.scallop and np.array_equal(a.left, b.left)


def test_a_scallop_below_the_tolerance_and_the_gouge_limit_finishes(tmp_path):
    """A scallop below ``tolerance`` (each pass then keeps ``h / 4`` along itself) and below
    the default gouge tolerance (which then defaults to ``h / 2``, so that the pass keeps
    more than the machine's interpolation share): a small plane finishes within ``h``,
    every pass within ``pass_tolerance``. (With the pass tolerance below the interpolation
    share every pass was infeasible.)"""
    (tmp_path / "s.json").write_text(json.dumps({**PLANE, "control_points": [
        [[0, 0, 0], [0, 1, 0]], [[0.5, 0, 0], [0.5, 1, 0]]]}))
    cfg = {"surface": str(tmp_path / "s.json"), "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "stepover": {"scallop": 0.001}, "tolerance": 0.001,
                         "workers": 1},
           "output": {"dir": str(tmp_path / "out")}}
    res = camkit.run(cfg, write=False)
    tol = res.summary["tolerances"]
    assert tol["pass_tolerance"] == pytest.approx(2.5e-4) and tol["gouge_tolerance"] == 5e-4
    assert all(p["max_deviation"] <= tol["pass_tolerance"] for p in res.summary["passes"])
    fin = res.summary["surface_finish"]
    assert fin["max_scallop"] <= 0.001 and fin["covered_fraction"] == 1.0


def test_a_region_narrower_along_the_feed_is_finished_to_its_edges(tmp_path):
    """``region`` limits the passes along the feed too: each pass runs on
    ``REGION_OVERRUN`` radii beyond the region's edges inside the surface (a pass stopped
    on the edge leaves it cut by CC points alone: the disc trails them), and the strips
    are measured over the region, to its edges."""
    from pathlib import Path

    from camkit.pipeline import REGION_OVERRUN
    (tmp_path / "p.json").write_text((Path(__file__).resolve().parents[1] / "data" /
                                      "paper_example.json").read_text())
    h = 0.05
    res = camkit.run({"surface": str(tmp_path / "p.json"), "cutter": {"radius": R, "length": 3.0},
                      "operation": {"direction": "v", "stepover": {"scallop": h},
                                    "region": {"u": [0.3, 0.6], "v": [0.2, 0.8]}},
                      "output": {"dir": str(tmp_path / "out")}})
    fin = res.summary["surface_finish"]
    assert fin["max_scallop"] <= h and fin["covered_fraction"] == 1.0
    assert fin["pass_ends_not_measured"] == 0.0
    for o in res.passes:
        uv = o.result.cls.uv
        assert 0.3 - 1e-9 <= uv[:, 0].min() and uv[:, 0].max() <= 0.6 + 1e-9
        # run on beyond v = 0.2 and 0.8 by REGION_OVERRUN radii along the surface
        pts = res.surface.evaluate(uv[:, 0], uv[:, 1])
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        for edge, end in ((0.2, 0), (0.8, -1)):
            at_edge = float(np.interp(edge, uv[:, 1], arc))
            assert abs(abs(at_edge - arc[end]) - REGION_OVERRUN * R) < 0.05 * R


def test_a_pass_end_inside_the_surface_is_not_entered_at_rapid_on_it(tmp_path):
    """A region from the surface's edge ``v = 0`` to ``v = 0.5`` on a plane: each pass is
    led in and out by the tangent route at the edge (its lead point off the part) and
    not at its end inside the surface (the run-on cuts that edge; a tangent lead there
    would have its rapid end on the plane): every rapid in toolpath.apt ends at least the
    clearance above the plane or with the whole disc beyond its edge, and the strips are
    measured to both edges (the trim decided per end)."""
    (tmp_path / "plane.json").write_text(json.dumps(PLANE))
    h, clearance = 0.05, 0.5
    res = camkit.run({"surface": str(tmp_path / "plane.json"),
                      "cutter": {"radius": R, "length": 3.0},
                      "operation": {"direction": "v", "stepover": {"scallop": h},
                                    "region": {"u": [0.3, 0.6], "v": [0.0, 0.5]}},
                      "output": {"dir": str(tmp_path / "out"), "rapid_clearance": clearance}})
    fin = res.summary["surface_finish"]
    assert fin["max_scallop"] <= h and fin["covered_fraction"] == 1.0
    assert fin["pass_ends_not_measured"] == 0.0
    for o in res.passes:
        ws = o.result.cls.uv[:, 1]
        low_first = ws[0] <= ws[-1]
        edge_kind, inner_kind = ((o.ends.approach.kind, o.ends.retract.kind) if low_first
                                 else (o.ends.retract.kind, o.ends.approach.kind))
        assert edge_kind == "tangent" and inner_kind != "tangent"
        assert max(ws) > 0.5 + 1.5 * R / 4.0    # the run-on: 2 r of a plane 4 long
    # every RAPID target in the APT (the plane is z = 0, the tool tip on it while cutting)
    lines = (res.out_dir / "toolpath.apt").read_text().splitlines()
    rapid_targets = [lines[i + 1] for i, line in enumerate(lines) if line.strip() == "RAPID"]
    assert rapid_targets
    xyz = np.array([[float(c) for c in t.split("/")[1].split(",")[:3]] for t in rapid_targets])
    low = xyz[:, 2] < clearance * (1.0 - 1e-9)
    assert low.any() and (xyz[low, 1] <= -R).all()    # the tip: the disc's centre
