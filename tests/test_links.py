"""Pass order (oneway / zigzag) and the non-cutting routes between passes, each checked
by the independent ray-casting checker on the written toolpath.apt."""
import json
import re
from pathlib import Path

import independent as ind
import numpy as np
import pytest
import surfaces

import camkit
from camkit.errors import InfeasibleError
from camkit.toolpath.frames import PassCurve, local_frames, tool_side_sign
from camkit.toolpath.links import plan_links
from camkit.verify.motion_check import Limits

ROOT = Path(__file__).resolve().parents[1]
PAPER = str(ROOT / "data" / "paper_example.json")
R = 0.3


def _apt_moves(path):
    """Every GOTO of an APT file as ``(tip, axis, rapid, first_feed)``: ``first_feed`` marks
    the plunge (the first feed GOTO after rapids)."""
    out, rapid_next, prev_rapid = [], False, True
    for line in open(path):
        line = line.strip().upper()
        if line.startswith("RAPID"):
            rapid_next = True
            continue
        m = re.match(r"GOTO/(.*)", line)
        if m:
            v = np.array([float(x) for x in m.group(1).split(",")])
            out.append((v[:3], v[3:] / np.linalg.norm(v[3:]), rapid_next, prev_rapid and not rapid_next))
            prev_rapid, rapid_next = rapid_next, False
    return out


def non_cutting_poses(path, spacing=0.02):
    """Tips and axes densely along every non-cutting move of an APT file (rapids and
    plunges), interpolated as the machine does (tip on the line, axis slerped)."""
    moves = _apt_moves(path)
    tips, axes = [], []
    for (ta, aa, _, _), (tb, ab, rapid, plunge) in zip(moves[:-1], moves[1:], strict=True):
        if not (rapid or plunge):
            continue
        n = max(2, int(np.ceil(np.linalg.norm(tb - ta) / spacing)) + 1)
        s = np.linspace(0.0, 1.0, n)[:, None]
        ang = np.arccos(np.clip(aa @ ab, -1.0, 1.0))
        if ang > 1e-9:
            ax = (np.sin((1 - s) * ang) * aa + np.sin(s * ang) * ab) / np.sin(ang)
        else:
            ax = np.tile(aa, (n, 1))
        tips.append(ta + s * (tb - ta))
        axes.append(ax)
    return np.vstack(tips), np.vstack(axes)


def independent_link_overcut(out_dir, surface_dict, length, n=300):
    s = camkit.load_surface(surface_dict)
    pts, nrm = ind.design_samples(s, tool_side_sign(s), n=n)
    tips, axes = non_cutting_poses(out_dir / "toolpath.apt")
    return float(ind.overcut(pts, nrm, tips, axes, R, length).max())


# ----------------------------------------------------------------------------- the order
def test_reversed_pass_curve_runs_the_other_way():
    s = camkit.load_surface(PAPER)
    fwd = PassCurve(s, "v", 0.3, -1.0)
    rev = PassCurve(s, "v", 0.3, -1.0, reverse=True)
    w = np.linspace(0.0, 1.0, 7)
    np.testing.assert_allclose(rev.uv(w), fwd.uv(1.0 - w))
    pf, df, ddf, nf = fwd.derivatives(1.0 - w)
    pr, dr, ddr, nr = rev.derivatives(w)
    np.testing.assert_allclose(pr, pf)
    np.testing.assert_allclose(dr, -df)          # the feed turns
    np.testing.assert_allclose(ddr, ddf)         # the curvature does not
    np.testing.assert_allclose(nr, nf)
    np.testing.assert_allclose(rev.feed_curvature(w), fwd.feed_curvature(1.0 - w))
    _, Rf = local_frames(fwd, 1.0 - w)
    _, Rr = local_frames(rev, w)
    np.testing.assert_allclose(Rr[..., 0], -Rf[..., 0], atol=1e-12)   # X_L along the new feed
    np.testing.assert_allclose(Rr[..., 2], Rf[..., 2], atol=1e-12)    # same tool side


@pytest.mark.slow
def test_zigzag_cuts_every_second_pass_back_with_the_lead_in_its_feed(tmp_path):
    cfg = {"name": "zz", "surface": PAPER, "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "passes": [0.2, 0.5], "order": "zigzag"},
           "output": {"dir": str(tmp_path / "zz"), "rapid_clearance": 1.0}}
    zz = camkit.run(cfg)
    assert [p["reverse"] for p in zz.summary["passes"]] == [False, True]
    back = zz.passes[1]
    uv = back.result.cls.uv
    assert uv[0, 1] == pytest.approx(1.0) and uv[-1, 1] == pytest.approx(0.0)
    # the tool leans into the feed on the way back as on the way there: at each CL the
    # axis has the lead's component along the tangent of the cutting direction
    for o in zz.passes:
        d = np.gradient(o.result.cls.cc, axis=0)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        _, axes = o.result.motion.tip_axis(o.result.motion.knots)
        assert np.all(np.sum(axes * d, axis=1) > 0.0)
        assert np.all(o.result.cls.lead > 0.0)
    for p in zz.summary["passes"]:
        assert p["max_gouge"] <= 0.001 and p["collisions"] == 0
    # the link is the short one: from the end of a pass to its neighbour's end (one way,
    # it would cross the surface to the neighbour's other end)
    first, second = zz.passes
    assert (np.linalg.norm(second.tips[0] - first.tips[-1])
            < 0.5 * np.linalg.norm(second.tips[-1] - first.tips[-1]))
    assert zz.summary["links"]["routes"][0]["to_next"] == "direct"
    # independently, on toolpath.apt: no overcut by the cuts or by the moves between them
    s = camkit.load_surface(PAPER)
    pts, nrm = ind.design_samples(s, tool_side_sign(s), n=160)
    cut = ind.poses_from_apt(zz.out_dir / "toolpath.apt")
    assert len(cut) == 2
    for tips, axes in cut:
        assert ind.overcut(pts, nrm, tips, axes, R, 3.0).max() <= 0.001
    assert independent_link_overcut(zz.out_dir, json.loads(Path(PAPER).read_text()), 3.0,
                                    n=160) <= 0.001


@pytest.mark.slow
def test_zigzag_whole_surface_at_a_scallop_height(tmp_path):
    cfg = {"name": "zzf", "surface": PAPER, "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "stepover": {"scallop": 0.05}, "order": "zigzag",
                         "region": {"u": [0.3, 0.6]}},
           "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 1.0}}
    res = camkit.run(cfg)
    fin = res.summary["surface_finish"]
    rev = [p["reverse"] for p in res.summary["passes"]]
    assert rev == [i % 2 == 1 for i in range(len(rev))] and len(rev) >= 3
    assert fin["max_scallop"] <= 0.05 and fin["order"] == "zigzag"
    ats = [p["at"] for p in res.summary["passes"]]
    assert ats == sorted(ats)


def test_a_finish_leads_in_and_out_at_feed_in_the_tangent_plane(tmp_path):
    """A whole-surface finish enters and leaves each pass along the tangent plane of its
    end CC point (the disc trails the CC point: at the exit only a lead-out cuts the
    edge): in toolpath.apt the plunge comes 2 r along the pass and the GOTO after the
    last CL is at feed; in toolpath.ngc that move is a G1 block under G93; the summary's
    strips are measured to the edge and its path counts the leads."""
    cfg = {"name": "leads", "surface": PAPER, "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "stepover": {"scallop": 0.05},
                         "region": {"u": [0.3, 0.5]}},
           "machine": {"kinematics": "xyzac-trt", "rot_point": [1.0, -2.0, 0.5],
                       "offset": [0.0, 20.0, 10.0], "limits": {"a": [-5, 95]}},
           "output": {"dir": str(tmp_path / "out"), "gcode": "linuxcnc", "spindle_speed": 8000}}
    res = camkit.run(cfg)
    assert all(r == {"approach": "tangent", "retract": "tangent", "to_next": r["to_next"]}
               for r in res.summary["links"]["routes"])
    fin = res.summary["surface_finish"]
    assert fin["pass_ends_not_measured"] == 0.0 and fin["max_scallop"] <= 0.05
    moves = _apt_moves(res.out_dir / "toolpath.apt")
    k = 0
    goto_len = 0.0
    for o in res.passes:
        uv = o.result.cls.uv[[0, -1]]
        nrm = res.surface.normal(uv[:, 0], uv[:, 1])
        while not moves[k][3]:
            k += 1
        plunge_from, first = moves[k - 1], moves[k]
        assert plunge_from[2] and np.allclose(first[0], o.tips[0], atol=1e-5)
        last = k + len(o.tips) - 1
        assert np.allclose(moves[last][0], o.tips[-1], atol=1e-5)
        out = moves[last + 1]
        assert not out[2]                                 # the lead-out: at feed
        assert moves[last + 2][2]                         # then up at rapid
        for a, b, n in ((plunge_from[0], first[0], nrm[0]), (moves[last][0], out[0], nrm[1])):
            assert abs(np.linalg.norm(b - a) - 2 * R) < 1e-5
            assert abs(np.dot(b - a, n)) < 1e-5           # in the tangent plane
        goto_len += np.linalg.norm(np.diff(o.tips, axis=0), axis=1).sum() + 4 * R
        k = last + 2
    assert fin["path_length"] == pytest.approx(goto_len, abs=1e-4)
    # G-code: the block after the last cutting block of a pass is still G1 (then G94, G0)
    lines = (res.out_dir / "toolpath.ngc").read_text().splitlines()
    ends = [i for i, ln in enumerate(lines) if ln == "G94"]
    assert len(ends) == len(res.passes)
    for i in ends:
        assert lines[i - 1].startswith("G1 ") and lines[i + 1].startswith("G0 ")
    for p, o in zip(res.program, res.passes, strict=True):
        assert len(p.blocks) == len(o.machine.joints) + 1


# ----------------------------------------------------------------------------- routes
@pytest.mark.slow
def test_a_cutter_under_an_overhang_leaves_sideways(tmp_path):
    """A short cutter on the floor under the wall's overhang: lifting along the tool axis
    (what toolpath.apt wrote before) runs into the overhang, the tangent lead-in/out
    comes out sideways beyond the floor's edge; the independent checker agrees."""
    wall = surfaces.floor_with_wall()
    path = tmp_path / "wall.json"
    path.write_text(json.dumps(wall))
    cfg = {"name": "wall", "surface": str(path), "cutter": {"radius": R, "length": 0.8},
           "operation": {"direction": "v", "passes": [0.25], "max_lead": 20},
           "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 2.0}}
    res = camkit.run(cfg)
    routes = res.summary["links"]["routes"][0]
    assert routes["approach"] == "tangent" and routes["retract"] == "tangent"
    assert res.summary["links"]["max_intrusion"] <= 0.001
    assert independent_link_overcut(res.out_dir, wall, 0.8) <= 0.001
    # the axial routes the writer falls back to without routes do cut into the overhang
    from camkit.post.apt import write_apt
    o = res.passes[0]
    axial = tmp_path / "axial"
    axial.mkdir()
    write_apt(axial / "toolpath.apt", "wall", "mm", 2 * R, [(o.tips, o.axes)], 100.0, 2.0)
    assert independent_link_overcut(axial, wall, 0.8) > 0.05


@pytest.mark.slow
def test_a_link_across_a_rib_goes_over_it(tmp_path):
    """Two one-way passes either side of a rib 0.009 high, with a rapid clearance of
    0.002: the straight link from the end of one to the start of the next would cut
    through the rib, so it goes via the safe plane; the independent checker agrees."""
    rib = surfaces.floor_with_rib()
    path = tmp_path / "rib.json"
    path.write_text(json.dumps(rib))
    cfg = {"name": "rib", "surface": str(path), "cutter": {"radius": R, "length": 3.0},
           "operation": {"direction": "v", "passes": [-0.25, 0.4]},
           "output": {"dir": str(tmp_path / "out"), "rapid_clearance": 0.002}}
    res = camkit.run(cfg)
    assert res.summary["links"]["routes"][0]["to_next"] == "safe"
    assert res.summary["links"]["max_intrusion"] <= 0.001
    assert independent_link_overcut(res.out_dir, rib, 3.0, n=200) <= 0.001
    # the straight link would have cut the rib, as the independent checker sees it
    from camkit.post.apt import write_apt
    straight = tmp_path / "straight"
    straight.mkdir()
    write_apt(straight / "toolpath.apt", "rib", "mm", 2 * R,
              [(o.tips, o.axes) for o in res.passes], 100.0, 0.002)
    assert independent_link_overcut(straight, rib, 3.0, n=200) > 0.003


class _Blocked:
    """A verifier stand-in under which every move cuts in by 0.2."""

    obstacles = None

    class cutter:
        radius = R

    class surface:
        control_points = np.zeros((2, 2, 3))

    def move_intrusion(self, pose_at, s, tips, reach, limits=None):
        return len(s), 0.2, 0.5


def test_no_clear_route_names_every_route_tried():
    tips = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    axes = np.tile([0.0, 0.0, 1.0], (2, 1))
    normals = np.tile([0.0, 0.0, 1.0], (2, 1))
    with pytest.raises(InfeasibleError, match=r"the approach of pass 0 in toolpath.apt: no route "
                       r"is clear of the part \(axial cuts in by 0.2 .*; normal cuts in by 0.2 "
                       r".*; tangent not tried \(its lead point lies on the part: the rapid would end "
                       r"on it\)\)"):
        plan_links([(tips, axes, normals)], _Blocked(), 1.0, Limits(0.01, 0.001), 0.75)
