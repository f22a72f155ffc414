"""Multi-patch parts: ``operation.patches`` (default all), the part's other patches in the
collision world, passes blocked by another patch reported (where and why), one report
per patch.

The Utah teapot's upper body is four bicubic patches; its spout and handle run into the
body, so near them no tool can reach the body: the finish must say so, not gouge them.
Checked by the independent ray route of ``tests/independent.py`` against design points of
every teapot patch within reach, and of the obstacle meshes against the patches they
stand for.
"""
import json
import re
from pathlib import Path

import independent as ind
import numpy as np
import pytest

import camkit
from camkit.errors import InputError
from camkit.io.pipeline_config import pipeline_from_dict
from camkit.io.surface_file import load_model
from camkit.pipeline import machined_patches
from camkit.verify.obstacles import PATCH_MESH_FRACTION, patch_obstacles

ROOT = Path(__file__).resolve().parents[1]
TEAPOT = ROOT / "data" / "utah_teapot.json"
R, L = 0.15, 1.5


def teapot_config(out, patches, scallop=0.02, **op):
    return {"name": "teapot", "units": "inch", "surface": str(TEAPOT),
            "cutter": {"radius": R, "length": L},
            "operation": {"direction": "u", "stepover": {"scallop": scallop},
                          "patches": patches, "tool_side": "-normal", "tolerance": 0.02,
                          "gouge_tolerance": 0.002, "order": "zigzag", "on_infeasible": "skip",
                          **op},
            "output": {"dir": str(out), "rapid_clearance": 0.2, "report": True}}


def test_patch_names_are_checked_against_the_file(tmp_path):
    cfg = pipeline_from_dict(teapot_config(tmp_path / "o", ["body_upper_0", "body_uper_1"]))
    with pytest.raises(InputError, match=r"key 'operation.patches\[1\]': no patch named "
                                         r"'body_uper_1' in utah_teapot.json \(did you mean "
                                         r"'body_upper_1'\?\)"):
        machined_patches(cfg)
    all_ = pipeline_from_dict(teapot_config(tmp_path / "o", ["rim_0"]))
    assert machined_patches(all_) == ["rim_0"]
    d = teapot_config(tmp_path / "o", ["rim_0"])
    del d["operation"]["patches"]
    assert len(machined_patches(pipeline_from_dict(d))) == 32       # default: all of them
    d["surface"] = str(TEAPOT) + "#rim_0"
    assert machined_patches(pipeline_from_dict(d)) == ["rim_0"]
    d["operation"]["patches"] = ["rim_1"]
    with pytest.raises(InputError, match="either surface: file#rim_0 .* or operation.patches"):
        pipeline_from_dict(d)
    d = teapot_config(tmp_path / "o", ["rim_0", "rim_0"])
    with pytest.raises(InputError, match=r"patches\[1\]': patch 'rim_0' is listed twice"):
        pipeline_from_dict(d)


def test_other_patches_mesh_lies_within_the_gouge_limit_below_them():
    """Near the machined patch the obstacle mesh of a neighbour lies between half the
    gouge limit and the limit below it (measured along the normal from the neighbour's
    own projection), farther away it encloses it (above, within its chordal error)."""
    model = {s.name: s for s in load_model(TEAPOT)}
    machined = model["body_upper_0"]
    g = 0.001
    nb = model["body_upper_1"]
    coarse = 0.05 * R
    obs = patch_obstacles([nb], [-1.0], g, machined.tessellate(coarse).vertices, 2.5 * R,
                          np.hypot(L, R), coarse)
    v = obs.vertices[np.unique(obs.faces)]
    proj = nb.project(v, normals=True)
    sd = np.sum((v - proj.point) * (-proj.normal), axis=1)            # + on the tool side
    fine = sd < 0
    eps = PATCH_MESH_FRACTION * g
    assert fine.any() and (~fine).any()
    assert np.all(sd[fine] >= -g - 1e-12) and np.all(sd[fine] <= -(g - 2 * eps) + 1e-12)
    assert np.all(sd[~fine] <= 2 * coarse)
    # within a cutter radius of the machined patch (where its bottom can be) all is fine
    gap = np.linalg.norm(v - machined.evaluate(*machined.project(v).uv.T), axis=1)
    assert (gap < R).any() and np.all(fine[gap < R])


@pytest.mark.slow
def test_the_teapot_upper_body_is_finished_where_it_can_be(tmp_path):
    """Two patches of the upper body, on the handle's side, finished at h = 0.02, each on
    its own (``join_patches: false``): every
    pass within the tolerances, no obstacle touched, the strips beside the handle's root
    reported as not reached with the handle named, all else covered within h; the
    independent rays find no design point of any teapot patch cut deeper than the gouge
    tolerance; one report per patch and an index."""
    res = camkit.run(teapot_config(tmp_path / "out", ["body_upper_1", "body_upper_2"],
                                   join_patches=False))
    s = res.summary
    fin = s["surface_finish"]
    assert [p["patch"] for p in fin["patches"]] == ["body_upper_1", "body_upper_2"]
    assert {p["patch"] for p in s["passes"]} == {"body_upper_1", "body_upper_2"}
    assert all(p["max_gouge"] <= 0.002 and p["max_collision_depth"] <= 0.002
               and p["max_obstacle_contact"] == 0.0 for p in s["passes"])
    for p in fin["patches"]:
        assert 0.8 < p["covered_fraction"] < 1.0
        # why: the handle (or, for a piece beside it, a neighbour the retract meets)
        because = p["unreached"]["because"] if p["unreached"] else []
        assert any("handle" in b for b in because)
        assert all(re.search(r"\(patch (handle|body_upper)_\d\)", b) for b in because), because
    # what is reached between passes is within h (the edge strips beside the handle are
    # partly reached: their scallop is what it is, and is reported)
    assert fin["covered_fraction"] < 1.0 and fin["unreached"]
    # independent: every pose of motion.json against design points of every patch near
    model = load_model(TEAPOT)
    poses = ind.poses_from_motion(res.out_dir / "motion.json", per_segment=12)
    tips = np.vstack([t for t, _ in poses])
    lo, hi = tips.min(axis=0) - L, tips.max(axis=0) + L
    worst = 0.0
    for surf in model:
        cp = np.asarray(surf.control_points).reshape(-1, 3)
        if np.any(cp.max(axis=0) < lo) or np.any(cp.min(axis=0) > hi):
            continue
        pts, nrm = ind.design_samples(surf, -1.0, n=100)
        for t, a in poses:
            worst = max(worst, float(ind.overcut(pts, nrm, t, a, R, L).max()))
    assert worst <= 0.002 + 1e-6
    # the report: an index naming each patch's verdict, a report per patch
    page = (res.out_dir / "report.html").read_text()
    assert "patches/body_upper_1/report.html" in page and "handle" in page
    for name in ("body_upper_1", "body_upper_2"):
        sub = (res.out_dir / "patches" / name / "report.html").read_text()
        assert "analytic scallop" in sub and "reached by no pass" in sub
    verify = json.loads((res.out_dir / "verify.json").read_text())
    assert [p["patch"] for p in verify["patches"]] == ["body_upper_1", "body_upper_2"]
