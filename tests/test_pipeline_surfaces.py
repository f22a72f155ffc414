"""The pipeline on analytic and awkward surfaces, each checked by the independent route."""
import json

import independent as ind
import numpy as np
import pytest
import surfaces

import camkit
from camkit.errors import InfeasibleError
from camkit.toolpath.frames import tool_side_sign

R, L = 0.3, 3.0


def pipeline(tmp_path, surface, at, **operation):
    path = tmp_path / "surface.json"
    path.write_text(json.dumps(surface))
    op = {"direction": "v", "passes": [at]}
    op.update(operation)
    return {"name": surface["name"], "surface": str(path), "cutter": {"radius": R, "length": L},
            "operation": op, "output": {"dir": str(tmp_path / "out")}}


def independent_check(result, surface_dict, gouge_tol=0.001, tol=0.01):
    """Overcut (anywhere on the surface) and material left along the pass, independently."""
    out = result.out_dir
    s = camkit.load_surface(surface_dict)
    side = tool_side_sign(s)
    pts, nrm = ind.design_samples(s, side, n=260)
    (tips, axes), = ind.poses_from_motion(out / "motion.json", per_segment=50)
    over = ind.overcut(pts, nrm, tips, axes, R, L)
    op = result.config.operation
    w = np.linspace(0, 1, 401)
    at = np.full_like(w, op.passes[0])
    u, v = (at, w) if op.direction == "v" else (w, at)
    d = s.derivatives(u, v)
    nc = side * np.cross(d.su, d.sv)
    nc /= np.linalg.norm(nc, axis=1, keepdims=True)
    f, knots = ind.motion_pose_function(out / "motion.json")
    left = ind.material_left_continuous(d.point, nc, f, knots[0], knots[-1], R)
    left = left[np.isfinite(left)]
    assert over.max() <= gouge_tol
    assert left.max() <= tol
    return over.max(), left.max()


@pytest.mark.slow
def test_concave_cylinder_needs_sin_lead_at_least_r_over_R(tmp_path):
    Rc = 2.0
    res = camkit.run(pipeline(tmp_path, surfaces.concave_cylinder(R=Rc), 0.5))
    r = res.passes[0].result
    exact = np.degrees(np.arcsin(R / Rc))                      # 8.63 deg
    # every CL whose bottom lies on the surface (all but the first, which hangs over the
    # start edge) leans at least the exact lead, and the search stops at the first step
    assert np.all(np.sin(np.radians(r.cls.lead[1:])) >= R / Rc)
    assert r.cls.lead[1:].max() <= exact + 1.0 + 1e-9
    # with the default lead of 5 deg the CLs gouge
    assert r.initial_default_gouge.max() > 0.001
    independent_check(res, surfaces.concave_cylinder(R=Rc))


@pytest.mark.slow
def test_concave_cylinder_curvature_mode_starts_at_the_local_minimum(tmp_path):
    Rc = 2.0
    res = camkit.run(pipeline(tmp_path, surfaces.concave_cylinder(R=Rc), 0.5, orientation="curvature"))
    lead = res.passes[0].result.cls.lead[1:]
    exact = np.degrees(np.arcsin(R / Rc))
    assert np.all(lead >= exact) and np.all(lead <= exact + 1.0)
    independent_check(res, surfaces.concave_cylinder(R=Rc))


@pytest.mark.slow
def test_saddle(tmp_path):
    res = camkit.run(pipeline(tmp_path, surfaces.saddle(), 0.5))
    # cross-feed curvature 2 * 0.25 = 0.5 (concave) wants sin(lead) >= r * 0.5 to second
    # order; the feed is convex, so the exact check admits a lead a little below that
    r = res.passes[0].result
    assert r.initial_default_gouge.max() > 0.0005       # 5 deg gouges
    assert np.all(r.cls.lead[1:] >= np.degrees(np.arcsin(0.5 * R)) - 1.0)
    independent_check(res, surfaces.saddle())


@pytest.mark.slow
@pytest.mark.parametrize("direction", ["v", "u"])
def test_multi_span_non_uniform_bspline(tmp_path, direction):
    res = camkit.run(pipeline(tmp_path, surfaces.wavy_bspline(), 0.4, direction=direction))
    assert res.summary["passes"][0]["direction"] == direction
    independent_check(res, surfaces.wavy_bspline())


@pytest.mark.slow
def test_steep_wall_shank_collides_and_is_corrected(tmp_path):
    wall = surfaces.floor_with_wall()
    res = camkit.run(pipeline(tmp_path, wall, 0.2, max_lead=20))
    r = res.passes[0].result
    # the default posture collides with its shank, its bottom does not gouge
    assert r.initial_default_collision.max() > 0.05
    assert r.initial_default_gouge.max() < 1e-6
    assert np.any(np.abs(r.cls.tilt) > 0)                          # leaned away with the tilt
    assert res.summary["passes"][0]["collisions"] == 0
    independent_check(res, wall)


@pytest.mark.slow
def test_steep_wall_too_close_is_reported_not_gouged(tmp_path):
    cfg = pipeline(tmp_path, surfaces.floor_with_wall(), 0.25, max_lead=20)
    with pytest.raises(InfeasibleError,
                       match=r"no gouge-free, collision-free posture at CC \(u, v\)=\(0.25, .*collides"):
        camkit.run(cfg)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_smoothed_postures_are_uniform_and_safe(tmp_path):
    from pathlib import Path
    surface = str(Path(__file__).resolve().parents[1] / "data" / "paper_example.json")
    cfg = {"name": "smooth", "surface": surface,
           "cutter": {"radius": R, "length": L},
           "operation": {"direction": "v", "passes": [0.3], "smooth_postures": True},
           "output": {"dir": str(tmp_path / "out")}}
    plain = camkit.run(dict(cfg, operation={"direction": "v", "passes": [0.3], "smooth_postures": False}),
                       write=False)
    smooth = camkit.run(cfg)
    lp, ls = plain.passes[0].result.cls.lead, smooth.passes[0].result.cls.lead
    assert np.ptp(ls) < np.ptp(lp)                               # calmer postures
    assert smooth.summary["passes"][0]["max_gouge"] <= 0.001


@pytest.mark.slow
def test_skip_mode_lists_what_it_skipped(tmp_path):
    cfg = pipeline(tmp_path, surfaces.floor_with_wall(), 0.25, max_lead=20, on_infeasible="skip")
    cfg["operation"]["passes"] = [0.1, 0.25]
    res = camkit.run(cfg)
    assert [p["at"] for p in res.summary["passes"]] == [0.1]
    assert res.summary["skipped"][0]["at"] == 0.25
    assert "collides" in res.summary["skipped"][0]["reason"]


@pytest.mark.slow
def test_several_passes_and_their_links(tmp_path):
    """Two passes mirror-symmetric on the paper surface give mirror results; the approach,
    retract and the rapid between them are checked and written."""
    from pathlib import Path
    cfg = {"name": "two", "surface": str(Path(__file__).resolve().parents[1] / "data" / "paper_example.json"),
           "cutter": {"radius": R, "length": L}, "operation": {"direction": "v", "passes": [0.2, 0.8]},
           "output": {"dir": str(tmp_path / "out")}}
    res = camkit.run(cfg)
    a, b = res.summary["passes"]
    assert a["n_cl"] == b["n_cl"] and abs(a["max_gouge"] - b["max_gouge"]) < 1e-9
    assert res.summary["links"]["moves"] == 5 and res.summary["links"]["max_intrusion"] == 0.0
    text = (tmp_path / "out" / "toolpath.apt").read_text()
    assert text.count("RAPID") == 4 and text.count("FEDRAT") == 2


@pytest.mark.slow
def test_passes_as_parallel_tasks_give_the_same_result(tmp_path):
    from concurrent.futures import ProcessPoolExecutor
    cfg = pipeline(tmp_path, surfaces.saddle(), 0.3)
    cfg["operation"]["passes"] = [0.3, 0.6]
    serial = camkit.run(cfg, write=False)
    with ProcessPoolExecutor(2) as ex:
        parallel = camkit.run(cfg, write=False, executor=ex)
    for a, b in zip(serial.passes, parallel.passes, strict=False):
        assert np.array_equal(a.result.motion.control, b.result.motion.control)
        assert np.array_equal(a.tips, b.tips)


def test_a_rib_narrower_than_the_sample_circles_is_found(tmp_path):
    """FCL flags the swept segments over the rib; the sampled exact checks miss it; the
    scene's surface points inside the cutter decide, and the run refuses the pass."""
    rib = surfaces.floor_with_rib()
    cfg = pipeline(tmp_path, rib, 0.0, max_iterations=2)
    with pytest.raises(InfeasibleError, match=r"gouge 0\.00[2-4]\d* .* near \(u, v\)=\(0\.12\d*, "):
        camkit.run(cfg)
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_far_rib_that_only_the_tilted_shank_reaches_is_found(tmp_path):
    """Review case: the last-resort point test must see the whole surface, not only the
    pass band, since the shank reaches L from the tip."""
    cfg = pipeline(tmp_path, surfaces.floor_with_far_rib(), 0.5, lead=60, tilt=89, max_tilt=89,
                   max_iterations=2)
    with pytest.raises(InfeasibleError, match=r"collision .* near \(u, v\)=\(0\.1"):
        camkit.run(cfg)


@pytest.mark.slow
def test_a_rib_in_a_crowded_parametrisation_is_found(tmp_path):
    """Review case: the pass band is built from points spaced by length, not parameter."""
    with pytest.raises(InfeasibleError, match=r"gouge .* near \(u, v\)=\(0\.5"):
        camkit.run(pipeline(tmp_path, surfaces.crowded_floor_with_rib(), 0.5))
