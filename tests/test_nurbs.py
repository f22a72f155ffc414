"""Exact NURBS trajectories (camkit.motion.nurbs) and their place in motion.json."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.interpolate import BSpline

from camkit.io.motion_file import AXIS_POINT_HEIGHT, read_motion
from camkit.motion.nurbs import trajectory_nurbs
from camkit.motion.rational_motion import RationalMotion

PINNED = Path(__file__).parent / "data" / "pinned" / "paper_example" / "motion.json"
#: Agreement of two evaluations of the same exact curve (model units of a ~10-unit part).
EXACT = 1e-12


def _de_boor_homogeneous(knots, degree, cp, w, x):
    """Independent evaluation: scipy's BSpline on (w P, w), then the quotient."""
    h = np.column_stack([cp * w[:, None], w])
    v = BSpline(np.asarray(knots), h, degree)(x)
    return v[:, :3] / v[:, 3:]


@pytest.fixture(scope="module")
def paper_motion():
    return read_motion(PINNED).passes[0].motion


@pytest.mark.parametrize("point", [(0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.3, 0.0, 0.0), (-0.2, 0.1, 2.5)])
def test_trajectory_is_the_motion(paper_motion, point):
    c = trajectory_nurbs(paper_motion, point)
    x = np.linspace(*paper_motion.domain, 4001)
    ref = paper_motion.transform(x, np.array(point))
    assert c.degree == 2 * paper_motion.degree
    assert np.all(c.weights > 0)
    assert len(c.knots) == len(c.weights) + c.degree + 1
    assert np.abs(c.evaluate(x) - ref).max() < EXACT
    # interior knots have multiplicity = degree (C0 Bezier pieces joined)
    inner = paper_motion.knots[1:-1]
    assert all(np.count_nonzero(c.knots == k) == c.degree for k in inner)


def test_negative_bernstein_weights_are_split_away():
    rng = np.random.default_rng(0)
    m = RationalMotion(np.array([0.0, 1.0]), rng.normal(size=(1, 4, 8)))
    p = np.array([0.2, 0.1, 0.3])
    assert (m.trajectory_controls(p)[0, :, 3] <= 0).any()   # the case under test
    c = trajectory_nurbs(m, p)
    assert np.all(c.weights > 0) and len(c.weights) > 7
    x = np.linspace(0.0, 1.0, 2001)
    assert np.abs(c.evaluate(x) - m.transform(x, p)).max() < EXACT


def test_motion_json_holds_the_tip_and_axis_curves(tmp_path):
    """The curves written in motion.json, read back with a plain JSON reader and an
    independent B-spline evaluator, pass through the CL tips and give the tool axis."""
    doc = json.loads(PINNED.read_text())
    mf = read_motion(PINNED)
    for p, rec in zip(doc["passes"], mf.passes, strict=True):
        n = p["nurbs"]
        assert n["axis_point_height"] == AXIS_POINT_HEIGHT
        tip_c, ax_c = n["tip"], n["axis_point"]
        x = rec.motion.knots
        tips = _de_boor_homogeneous(tip_c["knots"], tip_c["degree"], np.array(tip_c["control_points"]),
                                    np.array(tip_c["weights"]), x)
        top = _de_boor_homogeneous(ax_c["knots"], ax_c["degree"], np.array(ax_c["control_points"]),
                                   np.array(ax_c["weights"]), x)
        cl_tip = np.array([c.tip for c in rec.cl])
        cl_axis = np.array([c.axis for c in rec.cl])
        assert np.abs(tips - cl_tip).max() < 1e-9
        assert np.abs((top - tips) / AXIS_POINT_HEIGHT - cl_axis).max() < 1e-9
