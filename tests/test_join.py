"""camkit.geometry.join: patches that meet smoothly joined into one B-spline surface.

Independent routes: a Bezier patch split in two by de Casteljau and joined again is the
original over the doubled parameter; the teapot's joined body evaluates like each of its
patches over that patch's unit square; two planes meeting at an angle (a crease) or
parametrised differently along their edge are not joined.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from camkit.geometry.join import JOIN_ANGLE_DEG, join, joins, member_at, patch_blocks
from camkit.geometry.surface import Surface
from camkit.io.pipeline_config import pipeline_from_dict
from camkit.io.surface_file import load_model
from camkit.pipeline import machined_blocks

DATA = Path(__file__).resolve().parents[1] / "data"
TEAPOT = DATA / "utah_teapot.json"


def bezier(cp, w=None, name="b"):
    cp = np.asarray(cp, float)
    p, q = cp.shape[0] - 1, cp.shape[1] - 1
    w = np.ones(cp.shape[:2]) if w is None else np.asarray(w, float)
    return Surface(name, (p, q), cp, w, np.r_[np.zeros(p + 1), np.ones(p + 1)],
                   np.r_[np.zeros(q + 1), np.ones(q + 1)], "bezier")


def split_u(cp, w, t=0.5):
    """De Casteljau on the homogeneous net along u: the two halves' nets and weights."""
    h = np.concatenate([cp * w[..., None], w[..., None]], axis=-1)
    left, right, rows = [], [], h.copy()
    n = rows.shape[0]
    for _ in range(n):
        left.append(rows[0])
        right.append(rows[-1])
        rows = (1 - t) * rows[:-1] + t * rows[1:]
    left, right = np.array(left), np.array(right[::-1])
    return [(x[..., :3] / x[..., 3:], x[..., 3]) for x in (left, right)]


def wavy_rational():
    rng = np.random.default_rng(3)
    u, v = np.meshgrid(np.linspace(0, 3, 4), np.linspace(0, 2, 4), indexing="ij")
    cp = np.stack([u, v, 0.3 * np.sin(u + 2 * v) + 0.05 * rng.standard_normal(u.shape)], -1)
    w = 1.0 + 0.3 * rng.random(u.shape)
    return cp, w


def test_a_split_patch_joined_again_is_the_original_over_the_doubled_parameter():
    cp, w = wavy_rational()
    whole = bezier(cp, w, "whole")
    (cl, wl), (cr, wr) = split_u(cp, w)
    a, b = bezier(cl, wl, "a"), bezier(cr, wr, "b")
    assert joins(a, b, "u") and not joins(b, a, "u") and not joins(a, b, "v")
    s = join([[a], [b]])
    assert s.name == "a+b" and s.domain == ((0.0, 2.0), (0.0, 1.0)) and s.is_rational
    assert list(s.knots_u) == [0, 0, 0, 0, 1, 1, 1, 2, 2, 2, 2]
    uv = np.random.default_rng(0).random((2000, 2))
    assert np.abs(s.evaluate(2 * uv[:, 0], uv[:, 1]) - whole.evaluate(uv[:, 0], uv[:, 1])).max() < 1e-13
    # the normals of both sides agree at the seam (the join is smooth), Su scaled by 2
    t = np.linspace(0, 1, 11)
    assert np.abs(s.normal(np.ones(11), t) - whole.normal(np.full(11, 0.5), t)).max() < 1e-12
    assert member_at([["a"], ["b"]], [[0.2, 0.5], [1.7, 0.1], [0.9, 0.9]]) == ["a", "b"]


def test_a_crease_or_another_parametrisation_is_not_joined():
    x = np.linspace(0, 1, 3)
    flat = np.stack([*np.meshgrid(x, x, indexing="ij"), np.zeros((3, 3))], -1)
    a = bezier(flat, name="a")
    kink = np.radians(5 * JOIN_ANGLE_DEG)            # the next face turned by 5x the angle
    nxt = flat.copy()
    nxt[..., 0] = 1 + x[:, None] * np.cos(kink)
    nxt[..., 2] = x[:, None] * np.sin(kink)
    assert not joins(a, bezier(nxt, name="b"), "u")
    smooth = flat.copy()
    smooth[..., 0] += 1
    b = bezier(smooth, name="b")
    assert joins(a, b, "u")
    moved = smooth.copy()
    moved[0, 1, 1] = 0.4                           # the same edge, parametrised otherwise
    assert not joins(a, bezier(moved, name="c"), "u")


def test_the_teapot_body_is_one_closed_surface_and_its_patches_are_unchanged():
    model = {s.name: s for s in load_model(TEAPOT)}
    blocks = patch_blocks(list(model.values()), "v")
    body = blocks[0]
    assert body == [[f"{k}_{i}" for i in range(4)] for k in ("rim", "body_upper", "body_lower")]
    # the bottom's ring has a pole on one edge and is reversed against the body: apart
    assert [[f"bottom_{i}" for i in range(4)]] in blocks
    assert len(blocks) == 5
    s = join([[model[n] for n in row] for row in body])
    assert s.domain == ((0.0, 3.0), (0.0, 4.0))
    assert np.abs(s.evaluate([1.3], [0.0]) - s.evaluate([1.3], [4.0])).max() < 1e-12   # closed
    uv = np.random.default_rng(1).random((500, 2))
    for i, row in enumerate(body):
        for j, n in enumerate(row):
            ref = model[n].evaluate(uv[:, 0], uv[:, 1])
            assert np.abs(s.evaluate(uv[:, 0] + i, uv[:, 1] + j) - ref).max() < 1e-12
    # passes running along u: the same body, chains along u stacked around
    assert patch_blocks([model[n] for r in body for n in r], "u") == [body]


def _cfg(tmp_path, **op):
    o = {"direction": "v", "patches": ["body_upper_1", "body_upper_2", "body_lower_2"],
         "stepover": {"scallop": 0.02}, "tolerance": 0.02, "gouge_tolerance": 0.002, **op}
    o = {k: x for k, x in o.items() if x is not None}
    return pipeline_from_dict({"name": "t", "units": "inch", "surface": str(TEAPOT),
                               "cutter": {"radius": 0.15, "length": 1.5}, "operation": o,
                               "output": {"dir": str(tmp_path / "o")}})


def test_a_whole_surface_finish_plans_joined_blocks_and_listed_passes_plan_patches(tmp_path):
    assert machined_blocks(_cfg(tmp_path)) == [(("body_upper_1", "body_upper_2"),),
                                               "body_lower_2"]
    assert machined_blocks(_cfg(tmp_path, direction="u")) == [
        "body_upper_1", (("body_upper_2",), ("body_lower_2",))]
    names = ["body_upper_1", "body_upper_2", "body_lower_2"]
    assert machined_blocks(_cfg(tmp_path, join_patches=False)) == names
    assert machined_blocks(_cfg(tmp_path, region={"u": [0, 0.5]})) == names
    listed = _cfg(tmp_path, passes=[0.5], stepover=None)     # patch parameters: per patch
    assert machined_blocks(listed) == names


def split_part(tmp_path, t=0.4):
    """A bicubic patch cut in two along v at ``t`` (de Casteljau): the two-patch file."""
    x, y = np.meshgrid(np.linspace(0, 2, 4), np.linspace(0, 3, 4), indexing="ij")
    z = np.array([[0, .2, .1, 0], [.1, .35, .3, .1], [0, .25, .35, .15], [0, .1, .2, 0]])
    cp, w = np.stack([x, y, z], -1), np.ones((4, 4))
    halves = split_u(cp.transpose(1, 0, 2), w.T, t)
    patches = [{"name": n, "type": "bezier", "degree": [3, 3],
                "control_points": c.transpose(1, 0, 2).tolist(), "weights": wt.T.tolist()}
               for n, (c, wt) in zip("ab", halves, strict=True)]
    path = tmp_path / "split.json"
    path.write_text(json.dumps({"name": "split", "patches": patches}))
    return path


@pytest.mark.slow
def test_passes_run_on_across_the_shared_edge_of_a_split_patch(tmp_path):
    """A patch cut in two along the passes: joined (the default), every pass runs from one
    half into the other without a lift, the finish within h everywhere and 100 % reached;
    planned apart (``join_patches: false``), every pass stops at the edge. Independent:
    no design point of either half is cut deeper than the gouge tolerance by any pose of
    ``motion.json`` (the knot at the shared edge included)."""
    import independent as ind

    import camkit
    path = split_part(tmp_path)
    h, gouge = 0.02, 0.001

    def cfg(out, **op):
        return {"name": "split", "surface": str(path), "cutter": {"radius": 0.3, "length": 3.0},
                "operation": {"direction": "v", "stepover": {"scallop": h}, "tolerance": 0.02,
                              "gouge_tolerance": gouge, "order": "zigzag", **op},
                "output": {"dir": str(tmp_path / out)}}

    res = camkit.run(cfg("joined"))
    fin = res.summary["surface_finish"]
    assert fin["patch"] == "a+b" and fin["covered_fraction"] == 1.0 and fin["max_scallop"] <= h
    passes = res.summary["passes"]
    assert all(sorted(p["patches"]) == ["a", "b"] and p["patch"] == "a+b" for p in passes)
    assert [p["patches"][0] for p in passes[:2]] == ["a", "b"]     # zigzag: back from b
    assert max(p["max_gouge"] for p in passes) <= gouge
    apart = camkit.run(cfg("apart", join_patches=False), write=False).summary
    assert all(len(p["patches"]) == 1 for p in apart["passes"])
    assert {p["patch"] for p in apart["passes"]} == {"a", "b"}
    model = load_model(path)
    poses = ind.poses_from_motion(res.out_dir / "motion.json", per_segment=24)
    worst = 0.0
    for s in model:
        pts, nrm = ind.design_samples(s, 1.0 if s.normal([0.5], [0.5])[0, 2] > 0 else -1.0, n=80)
        for t, a in poses:
            worst = max(worst, float(ind.overcut(pts, nrm, t, a, 0.3, 3.0).max()))
    assert worst <= gouge + 1e-6, worst


def _plane_bspline(x0, spans, name, lift=None):
    """A flat clamped bicubic B-spline over ``[x0, x0 + 1] x [0, 1]`` with ``spans`` knot
    spans along v; ``lift``: ``(i, j, dz)`` raises one control point."""
    nu, nv = 4, spans + 3
    x, y = np.meshgrid(np.linspace(x0, x0 + 1, nu), np.linspace(0, 1, nv), indexing="ij")
    cp = np.stack([x, y, np.zeros_like(x)], -1)
    if lift is not None:
        cp[lift[0], lift[1], 2] += lift[2]
    kv = np.r_[np.zeros(4), np.arange(1, spans) / spans, np.ones(4)]
    return Surface(name, (3, 3), cp, np.ones((nu, nv)), np.r_[np.zeros(4), np.ones(4)], kv)


def test_a_crease_within_one_knot_span_of_a_long_edge_stops_the_join():
    """The normals are compared in every knot span of the shared edge: a bump next to
    the edge over 4 of 100 spans (v in [0.07, 0.11], between the points 1/16 apart that
    a uniform sampling would see) tilts the normal there by more than the angle."""
    a = _plane_bspline(0.0, 100, "a")
    assert joins(a, _plane_bspline(1.0, 100, "b"), "u")
    b = _plane_bspline(1.0, 100, "b", lift=(1, 10, 0.01))

    def angle(t):   # independent: the angle between the two sides' normals on the edge
        na, nb = a.normal(np.ones_like(t), t), b.normal(np.zeros_like(t), t)
        return np.degrees(np.arccos(np.clip(np.sum(na * nb, 1), -1, 1)))

    assert angle(np.linspace(0, 1, 4001)).max() > 2 * JOIN_ANGLE_DEG
    assert angle(np.linspace(0, 1, 17)).max() < 1e-6
    assert not joins(a, b, "u")


def test_rational_neighbours_with_scaled_weights_or_other_units_are_not_joined():
    """Scaling a patch's weights keeps its shape, so only equal edge weights may share a
    joined net (it keeps each member's weights); a patch in other units is another part."""
    cp, w = wavy_rational()
    (cl, wl), (cr, wr) = split_u(cp, w)
    a, b = bezier(cl, wl, "a"), bezier(cr, wr, "b")
    b2 = Surface("b", b.degree, b.control_points, 2.0 * b.weights, b.knots_u, b.knots_v, "nurbs")
    uv = np.random.default_rng(2).random((200, 2))
    assert np.abs(b2.evaluate(*uv.T) - b.evaluate(*uv.T)).max() < 1e-13    # the same shape
    assert joins(a, b, "u") and not joins(a, b2, "u")
    inch = Surface("b", b.degree, b.control_points, b.weights, b.knots_u, b.knots_v, "nurbs",
                   units="inch")
    assert not joins(a, inch, "u")


def test_a_long_joined_name_stays_short():
    x = np.linspace(0, 1, 2)
    patches = [bezier(np.stack([*np.meshgrid(x + k, x, indexing="ij"), np.zeros((2, 2))], -1),
                      name=f"patch_with_a_long_name_{k:02d}") for k in range(12)]
    blocks = patch_blocks(patches, "u")
    assert len(blocks) == 1 and len(blocks[0]) == 12
    s = join([[p] for p in patches])
    assert s.name == "patch_with_a_long_name_00+10 more+patch_with_a_long_name_11"
    long = [bezier(np.stack([*np.meshgrid(x + k, x, indexing="ij"), np.zeros((2, 2))], -1),
                   name=("n" * 69) + str(k)) for k in range(2)]
    name = join([[p] for p in long]).name
    assert name.startswith("2 joined patches ") and len(name.encode()) <= 120


def test_a_joined_name_a_patch_or_another_block_has_is_made_unique(tmp_path):
    from camkit.pipeline import _machined_surface
    path = split_part(tmp_path)
    doc = json.loads(path.read_text())
    far = json.loads(json.dumps(doc["patches"][0]))          # a copy far away, named a+b
    far["name"] = "a+b"
    far["control_points"] = [[[x + 10, y, z] for x, y, z in row] for row in far["control_points"]]
    doc["patches"].append(far)
    path.write_text(json.dumps(doc))
    cfg = pipeline_from_dict({"name": "t", "surface": str(path),
                              "cutter": {"radius": 0.3, "length": 3.0},
                              "operation": {"stepover": {"scallop": 0.02}},
                              "output": {"dir": str(tmp_path / "o")}})
    blocks = machined_blocks(cfg)
    assert blocks == [(("a", "b"),), "a+b"]
    surface, members = _machined_surface(cfg, blocks[0])
    assert surface.name == "a+b (joined 0)" and members == {"a", "b"}
