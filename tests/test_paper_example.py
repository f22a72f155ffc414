"""The paper's application example end to end, checked by an independent route.

tests/independent.py re-reads motion.json and toolpath.apt as plain text and measures
overcut and material left by ray casting against the cutter cylinder; it shares no code
with camkit.verify or camkit.motion.
"""
import json
import re
import subprocess
import sys
from pathlib import Path

import independent as ind
import numpy as np
import pytest

import camkit
from camkit.cutter import FlatEndCutter
from camkit.geometry.dualquat import dq_to_matrix
from camkit.toolpath.cc_points import cc_parameters
from camkit.toolpath.frames import PassCurve, tool_side_sign
from camkit.toolpath.orientation import OrientationRules, orient
from camkit.verify.verifier import Limits, build_verifier

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"
R, L, GOUGE_TOL, TOL = 0.3, 3.0, 0.001, 0.01


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    proc = subprocess.run([sys.executable, "-m", "camkit", "run", str(PIPELINE), "--out", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    return out, json.loads((out / "summary.json").read_text())


@pytest.fixture(scope="module")
def design():
    s = camkit.load_surface(ROOT / "data" / "paper_example.json")
    side = tool_side_sign(s)
    # independent side rule: the mean normal of a grid turned toward +Z
    g = s.evaluate_grid(np.linspace(0, 1, 30), np.linspace(0, 1, 30), order=1)
    assert np.sign(np.cross(g.su, g.sv)[..., 2].mean()) == side
    # the band the cutter can touch around the pass u = 0.3 (y = 1.5 +- r)
    band = s.evaluate_grid(np.linspace(0.22, 0.38, 120), np.linspace(0, 1, 800), order=1)
    n = np.cross(band.su, band.sv)
    n = side * n / np.linalg.norm(n, axis=-1, keepdims=True)
    w = np.linspace(0, 1, 801)
    d = s.derivatives(np.full_like(w, 0.3), w)
    nc = side * np.cross(d.su, d.sv)
    nc /= np.linalg.norm(nc, axis=1, keepdims=True)
    whole = s.evaluate_grid(np.linspace(0, 1, 60), np.linspace(0, 1, 60), order=1)
    nw = side * np.cross(whole.su, whole.sv)
    nw /= np.linalg.norm(nw, axis=-1, keepdims=True)
    return dict(band=(band.point.reshape(-1, 3), n.reshape(-1, 3)), curve=(d.point, nc),
                whole=(whole.point.reshape(-1, 3), nw.reshape(-1, 3)), surface=s, side=side)


def test_outputs_follow_the_formats(run):
    out, summary = run
    for name in ("motion.json", "toolpath.apt", "summary.json", "cl.csv"):
        assert (out / name).is_file()
    motion = json.loads((out / "motion.json").read_text())
    assert motion["format"] == "camkit.motion/1"
    p = motion["passes"][0]
    assert p["direction"] == "v" and p["at"] == 0.3
    assert len(p["cl"]) == len(p["knots"]) == len(p["segments"]) + 1
    assert all(len(s["control_dual_quaternions"]) == 4 for s in p["segments"])
    assert summary["format"] == "camkit.summary/1"
    sp = summary["passes"][0]
    assert sp["n_cl"] == len(p["cl"]) and sp["collisions"] == 0
    assert sp["max_gouge"] <= GOUGE_TOL and sp["max_deviation"] <= TOL
    apt = (out / "toolpath.apt").read_text().splitlines()
    assert apt[:4] == ["PARTNO/paper_example", "UNITS/MM", "MULTAX/ON", "CUTTER/0.6"]
    assert apt[-1] == "FINI"


@pytest.mark.slow
def test_motion_json_is_gouge_free_and_within_tolerance(run, design):
    out, summary = run
    sp = summary["passes"][0]
    (tips, axes), = ind.poses_from_motion(out / "motion.json", per_segment=60)
    over = ind.overcut(*design["band"], tips, axes, R, L, reach=1.05 * R)
    assert over.max() <= GOUGE_TOL
    # the program's own figure agrees with the independent one
    assert abs(over.max() - sp["max_gouge"]) <= 0.15 * GOUGE_TOL
    # no part of the cutter (shank included) inside the part anywhere on the surface
    whole = ind.overcut(*design["whole"], tips, axes, R, L)
    assert whole.max() <= GOUGE_TOL
    f, knots = ind.motion_pose_function(out / "motion.json")
    left = ind.material_left_continuous(*design["curve"], f, knots[0], knots[-1], R)
    left = left[np.isfinite(left)]
    assert left.max() <= TOL
    assert abs(left.max() - sp["max_deviation"]) <= 0.02 * TOL


@pytest.mark.slow
def test_toolpath_apt_is_gouge_free_and_within_tolerance(run, design):
    out, summary = run
    sp = summary["passes"][0]
    (tips, axes), = ind.poses_from_apt(out / "toolpath.apt", per_move=8)
    over = ind.overcut(*design["band"], tips, axes, R, L, reach=1.05 * R)
    assert over.max() <= GOUGE_TOL
    assert abs(over.max() - sp["apt"]["max_gouge"]) <= 0.15 * GOUGE_TOL
    pts = np.array([[float(v) for v in line[5:].split(",")] for line in
                    (out / "toolpath.apt").read_text().splitlines() if line.startswith("GOTO/")])
    f = ind.polyline_pose_function(pts[1:-1, :3], pts[1:-1, 3:])
    left = ind.material_left_continuous(*design["curve"], f, 0, len(pts) - 3, R)
    left = left[np.isfinite(left)]
    assert left.max() <= TOL
    assert abs(left.max() - sp["apt"]["max_deviation"]) <= 0.02 * TOL
    # the approach and retract rapids stay clear of the part
    rapid = ind.overcut(*design["whole"], pts[[0, -1], :3], pts[[0, -1], 3:], R, L)
    assert rapid.max() == 0.0


def test_paper_fig8a_fixed_lead_gouges_and_the_correction_removes_it(run, design):
    """With lambda = 5 deg held fixed the CLs gouge (Fig. 8a); the corrected ones do not."""
    s, side = design["surface"], design["side"]
    curve = PassCurve(s, "v", 0.3, side)
    verifier = build_verifier(s, FlatEndCutter(R, L), Limits(deviation=TOL, gouge=0.00075))
    assert verifier.side == side
    w = cc_parameters(curve, 0.05)
    fixed = orient(curve, w, verifier, 1e-4, OrientationRules.defaults(), correct=False)
    corrected = orient(curve, w, verifier, 1e-4, OrientationRules.defaults())
    assert np.count_nonzero(fixed.gouge > GOUGE_TOL) >= 3
    assert corrected.feasible.all() and corrected.gouge.max() <= 1e-4
    # the same by the independent route, on the CL poses themselves
    for ori, gouges in ((fixed, True), (corrected, False)):
        m = dq_to_matrix(ori.poses)
        over = ind.overcut(*design["band"], m[:, :3, 3], m[:, :3, 2], R, L, reach=1.05 * R)
        assert (over.max() > GOUGE_TOL) == gouges
    # and the summary of the real run says the default posture gouged
    assert run[1]["passes"][0]["initial"]["default_posture_gouging_cl"] >= 3


PINNED = ROOT / "tests" / "data" / "pinned" / "paper_example"


#: Numbers of the pinned outputs may differ by this much between machines: numpy's SIMD
#: kernels differ by CPU (seen: 4e-15 in cl.csv between two 2-core machines); on one
#: machine the outputs are byte for byte the same (test_library_api_runs_the_same_job).
PINNED_ATOL = 1e-10
_NUMBER = re.compile(r"-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?")


def test_outputs_are_the_pinned_ones(run):
    """motion.json, toolpath.apt and cl.csv as pinned: the same text, every number within
    PINNED_ATOL: a refactor changes no result. A change that moves a figure on purpose
    updates the pinned copies (with ``camkit run pipelines/paper_example.yaml --out
    tests/data/pinned/paper_example``, then deleting summary.json there) and says why in
    its commit."""
    for name in ("motion.json", "toolpath.apt", "cl.csv"):
        got, want = (run[0] / name).read_text(), (PINNED / name).read_text()
        assert _NUMBER.sub("#", got) == _NUMBER.sub("#", want), name
        a = np.array([float(x) for x in _NUMBER.findall(got)])
        b = np.array([float(x) for x in _NUMBER.findall(want)])
        np.testing.assert_allclose(a, b, rtol=0, atol=PINNED_ATOL, err_msg=name)


@pytest.mark.slow
def test_library_api_runs_the_same_job(tmp_path, run):
    result = camkit.run(PIPELINE, out_dir=tmp_path)
    assert result.summary["passes"][0]["n_cl"] == run[1]["passes"][0]["n_cl"]
    motion = result.motions[0]
    tip, axis = motion.tip_axis(motion.knots)
    np.testing.assert_allclose(np.linalg.norm(axis, axis=1), 1.0, atol=1e-12)
    # same input, same output: byte-identical files
    for name in ("motion.json", "toolpath.apt", "cl.csv"):
        assert (tmp_path / name).read_bytes() == (run[0] / name).read_bytes()
