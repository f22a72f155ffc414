"""Iso-scallop finishing (``strategy: isoscallop``): each next pass the curve at constant
scallop from the previous one, a B-spline in the parameter plane, trimmed where it runs
onto the far edge; checked on a cone, whose strip width changes along every pass."""
from __future__ import annotations

import json

import numpy as np
import pytest
import surfaces

import camkit
from camkit.io.surface_file import surface_from_dict
from camkit.toolpath.finish import FIRST_GUESS_FRACTION, _cross_feed, next_scallop_curve
from camkit.toolpath.frames import AcrossCurve, tool_side_sign
from camkit.toolpath.stepover import strip_width

R = 0.3
REGION = ((0.0, 1.0), (0.0, 1.0))


def test_next_curve_is_one_formula_strip_from_the_previous():
    """From the cone's first edge, with the default posture: the next curve's step across
    the feed is within the formula's strip everywhere (never wider) and close to it (the
    B-spline's least-squares fit, scaled down where it overshoots), and the step changes
    along the pass as the cone's radius does."""
    s = surface_from_dict(surfaces.convex_cone())
    side = tool_side_sign(s)
    h, lead = 0.005, 5.0
    nxt = next_scallop_curve(s, "v", REGION, h, R, side, 0.0, [], lead, 0.0)
    assert isinstance(nxt, AcrossCurve) and nxt.span is None
    w = np.linspace(0.0, 1.0, 41)
    kappa, speed = _cross_feed(s, "v", np.zeros_like(w), w, side)
    # the independent check of the curvature (Meusnier): across the rulings the cone
    # bends as its circles, 1 / r(x) (r = 0.5 .. 2 along v), times the cosine 0.8 of the
    # rulings' slope (1.5 over 2); convex: positive
    np.testing.assert_allclose(kappa, 0.8 / (0.5 + 1.5 * w), rtol=1e-9)
    want = FIRST_GUESS_FRACTION * strip_width(h, R, lead, 0.0, kappa) / speed
    got = nxt(w)
    assert np.all(got <= want * (1 + 1e-9))
    assert np.all(got >= 0.8 * want)
    assert got[0] > 2.0 * got[-1]          # wide strips in u at the narrow end


def _cone_finish(tmp_path, strategy, h):
    (tmp_path / "cone.json").write_text(json.dumps(surfaces.convex_cone()))
    cfg = {"surface": str(tmp_path / "cone.json"), "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "stepover": {"scallop": h}, "strategy": strategy,
                         "tolerance": h, "gouge_tolerance": 0.001, "order": "zigzag"},
           "output": {"dir": str(tmp_path / strategy), "report": False}}
    return camkit.run(cfg)


@pytest.mark.slow
def test_cone_isoscallop_is_shorter_and_keeps_the_scallop(tmp_path):
    """The cone at h = 0.005: iso-parametric passes are as dense everywhere as the
    narrowest strip needs; iso-scallop passes fan out with the strip and are trimmed at the
    far edge. Both leave at most h (measured), the whole cone reached; the iso-scallop path
    is at least 20 % shorter. Independently, the material left at design points by the
    continuous motions of motion.json (rays along the normal against every pose) is at
    most h."""
    import independent as ind
    h = 0.005
    runs = {k: _cone_finish(tmp_path, k, h) for k in ("isoparametric", "isoscallop")}
    fin = {k: r.summary["surface_finish"] for k, r in runs.items()}
    for f in fin.values():
        assert f["max_scallop"] <= h and f["covered_fraction"] == 1.0
    assert fin["isoscallop"]["path_length"] < 0.8 * fin["isoparametric"]["path_length"]
    res = runs["isoscallop"]
    passes = res.summary["passes"]
    assert any(p["across"] and p["across"]["span"] for p in passes)   # trimmed at the edge
    assert max(p["max_gouge"] for p in passes) <= 0.001
    s = res.surface
    pts, nrm = ind.design_samples(s, tool_side_sign(s), n=50, u_range=(0.0, 1.0), v_range=(0.2, 0.8))
    from scipy.spatial import cKDTree
    tree = cKDTree(pts)
    left = np.full(len(pts), np.inf)
    for i in range(len(res.passes)):
        f, knots = ind.motion_pose_function(tmp_path / "isoscallop" / "motion.json", i)
        tips, _ = f(np.linspace(knots[0], knots[-1], 200))  # GOTOs are sparse on a ruling
        near = np.unique(np.concatenate(tree.query_ball_point(tips, 1.2 * R))).astype(int)
        got = ind.material_left_continuous(pts[near], nrm[near], f, knots[0], knots[-1], R,
                                           samples=600)
        left[near] = np.minimum(left[near], got)
    assert np.isfinite(left).all()
    assert left.max() <= h * (1 + 0.05), left.max()
