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
from camkit.toolpath.stepover import effective_radius, strip_width

R = 0.3
PLANE = {"name": "plane", "type": "bezier", "degree": [1, 1],
         "control_points": [[[0, 0, 0], [0, 4, 0]], [[4, 0, 0], [4, 4, 0]]]}


def test_effective_radius_cases():
    assert effective_radius(R, 5.0, 0.0) == pytest.approx(R / np.sin(np.radians(5.0)))
    assert effective_radius(R, 90.0, 0.0) == pytest.approx(R)      # upright disc: the rim itself
    assert np.isinf(effective_radius(R, 0.0, 0.0))                 # flat bottom
    # tilt turns the profile: the ellipse of the rim projected across the feed
    lam, om = np.radians(10.0), np.radians(20.0)
    expect = R * np.sin(lam) ** 2 / (np.sin(om) ** 2 + np.sin(lam) ** 2 * np.cos(om) ** 2) ** 1.5
    assert effective_radius(R, 10.0, 20.0) == pytest.approx(expect)


def test_strip_width_on_a_circle_profile_is_the_chord_formula():
    """Two circles of radius R_e on a line, w apart: the cusp is R_e - sqrt(R_e^2 - w^2/4),
    and the formula h = w^2 / (8 R_e) agrees to second order."""
    re_ = effective_radius(R, 5.0, 0.0)
    for h in (1e-3, 1e-4, 1e-5):
        w = strip_width(h, R, 5.0, 0.0, 0.0)
        exact = re_ - np.sqrt(re_ ** 2 - w ** 2 / 4)
        assert exact == pytest.approx(h, rel=2 * h / re_ + 1e-12)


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
    one formula strip apart is h to second order (the rim is an ellipse, not a circle)."""
    s = surface_from_dict(PLANE)
    ps = initial_passes(s, "v", ((0.0, 1.0), (0.0, 1.0)), h, R, 5.0, 0.0, 1.0)
    w = strip_width(h, R, 5.0, 0.0, 0.0)
    assert np.allclose(np.diff(ps)[:-1] * 4.0, FIRST_GUESS_FRACTION * w)
    pair = (0.3, 0.3 + w / 4.0)                      # one formula strip apart
    res = _planned(tmp_path, PLANE, pair)
    assert all(np.allclose(o.result.cls.lead, 5.0) for o in res.passes)
    st = strip_scallop(s, "v", 1.0, R, *pair, [o.result for o in res.passes])
    sc = st.scallop
    assert st.reached == st.points
    assert sc == pytest.approx(h, rel=8 * h / R)


@pytest.mark.parametrize("sign, lead", [(1.0, 5.0), (-1.0, 12.0)], ids=["convex", "concave"])
def test_cylinder_measured_scallop_is_the_formula(tmp_path, sign, lead):
    """A cylinder of radius 2 across the feed (straight along it), machined from outside
    (convex) or inside (concave): the measured cusp between passes one formula strip
    apart matches h to second order. Inside, the lead is 12 deg (the rim's profile,
    R / sin(lead) = 1.44, must be tighter than the trough's 2, or the rim gouges)."""
    cyl = surfaces.concave_cylinder(R=2.0, length=3.0, half_angle_deg=30.0)
    if sign > 0:  # the same trough turned over: the tool above its outside
        cyl = {**cyl, "control_points": [[[x, y, -z] for x, y, z in row] for row in cyl["control_points"]]}
    s = surface_from_dict(cyl)
    from camkit.toolpath.frames import tool_side_sign
    side = tool_side_sign(s)
    errors = []
    for h in (1e-3, 2.5e-4):
        ps = initial_passes(s, "v", ((0.3, 0.7), (0.0, 1.0)), h, R, lead, 0.0, side)
        pair = (ps[1], ps[1] + (ps[2] - ps[1]) / FIRST_GUESS_FRACTION)   # one formula strip
        res = _planned(tmp_path, cyl, pair, lead=lead)
        assert all(np.allclose(o.result.cls.lead, lead) for o in res.passes)
        st = strip_scallop(s, "v", side, R, *pair, [o.result for o in res.passes])
        sc = st.scallop
        assert st.reached == st.points
        errors.append(abs(sc - h) / h)
    # exact to second order: the relative error falls with h (as w^2, so about 4x here)
    assert errors[1] < 0.05 and errors[1] < errors[0] / 2.5, errors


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
    assert max(p["max_gouge"] for p in res.summary["passes"]) <= 0.001
    # independent: the material left at design points between the passes, along the
    # normal, by the bottom disc of each continuous motion read from motion.json (dense
    # samples, then the best parameter refined), inside the region away from the pass
    # ends (the lead-in/out's)
    s = res.surface
    o = res.passes[0]
    uv = o.result.cls.uv[0]
    d = s.derivatives(np.array([uv[0]]), np.array([uv[1]]), order=1)
    side = float(np.sign(np.dot(o.axes[0], np.cross(d.su, d.sv)[0])))
    pts, nrm = ind.design_samples(s, side, n=70, u_range=(0.02, 0.98), v_range=(0.1, 0.9))
    from scipy.spatial import cKDTree
    tree = cKDTree(pts)
    left = np.full(len(pts), np.inf)
    for i, o in enumerate(res.passes):
        near = np.unique(np.concatenate(tree.query_ball_point(o.tips, 1.2 * R))).astype(int)
        f, knots = ind.motion_pose_function(tmp_path / "out" / "motion.json", i)
        h = ind.material_left_continuous(pts[near], nrm[near], f, knots[0], knots[-1], R, samples=600)
        left[near] = np.minimum(left[near], h)
    assert np.isfinite(left).all()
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
    cuts = [[a.result, b.result] for a, b in zip(res.passes[:-1], res.passes[1:], strict=True)]
    shapes = {k[0]: k[0] for k in keys}
    here = _measure_strips(ctx, None, pairs, cuts, shapes)
    with ProcessPoolExecutor(2) as ex:
        there = _measure_strips(ctx, ex, pairs, cuts, shapes)
    assert len(here) == 2 and all(0 < s.scallop < 0.05 for s in here)
    for a, b in zip(here, there, strict=True):
        assert a.scallop == b.scallop and np.array_equal(a.left, b.left)
