"""The paper's example: run time per stage, and the CL economy of the rational motion.

Run by hand: ``python bench/paper_example.py``. For tolerances 0.01, 0.001 and 0.0001
(gouge tolerance a tenth of each) it plans the pass twice with the same CC-point and
orientation logic and the same checker: once as camkit's rational motion, once as a
conventional path (linear interpolation between CLs, CLs added where the checks fail),
and prints how many CLs each needs, with the paper's posture rule and with smoothed
postures (both paths alike). A negative count means the linear path did not converge.
"""
import time
from pathlib import Path

import numpy as np
import yaml

import camkit
from camkit.cutter import FlatEndCutter
from camkit.geometry import dualquat as dq
from camkit.toolpath.cc_points import cc_parameters
from camkit.toolpath.frames import PassCurve, tool_side_sign
from camkit.toolpath.orientation import OrientationRules, check_postures, orient
from camkit.toolpath.plan import _smooth
from camkit.verify.distance import SurfaceDistance
from camkit.verify.interference import InterferenceChecker
from camkit.verify.motion_check import Limits, verify_polyline
from camkit.verify.scene import CollisionScene

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"
MAX_ROUNDS = 40


def config(tol, smooth):
    cfg = yaml.safe_load(PIPELINE.read_text())
    cfg["surface"] = str(ROOT / "data" / "paper_example.json")
    cfg["operation"].update(tolerance=tol, gouge_tolerance=tol / 10, smooth_postures=smooth)
    return cfg


def linear_path(tol, rules, smooth):
    """CL count of a conventional path: GOTOs at the CLs, refined until the checks pass."""
    s = camkit.load_surface(ROOT / "data" / "paper_example.json")
    side = tool_side_sign(s)
    curve = PassCurve(s, "v", 0.3, side)
    cutter = FlatEndCutter(0.3, 3.0)
    limits = Limits(deviation=tol, gouge=tol / 10)
    scene = CollisionScene.build(s, side, limits.gouge, cutter.radius)
    scene = scene.near(curve.points(np.linspace(0, 1, 400)), 2.5 * cutter.radius)
    checker = InterferenceChecker(SurfaceDistance(s, side), cutter,
                                  InterferenceChecker.rim_points_for(cutter.radius, limits.gouge))
    accept = 0.1 * limits.gouge
    w = cc_parameters(curve, 0.05)
    ori = orient(curve, w, cutter, checker, scene, accept, rules)
    lead, tilt, poses = ori.lead, ori.tilt, ori.poses
    smoothing = (lambda *a: _smooth(curve, *a, cutter, checker, scene, accept)) if smooth else None
    if smoothing:
        lead, tilt, poses = smoothing(w, lead, tilt, poses)
    for _ in range(MAX_ROUNDS):
        m = dq.dq_to_matrix(poses)
        check = verify_polyline(m[:, :3, 3], m[:, :3, 2], curve, checker, scene, cutter, limits,
                                8, 40 * len(w))
        bad = set(np.floor(check.x[check.pose_fails]).astype(int).clip(0, len(w) - 2))
        bad |= set(np.clip(np.searchsorted(w, check.fit_w[check.fit_fails]) - 1, 0, len(w) - 2))
        if not bad:
            return len(w)
        new = np.array([0.5 * (w[k] + w[k + 1]) for k in sorted(bad)])
        nl, nt = np.interp(new, w, lead), np.interp(new, w, tilt)
        p, g, c = check_postures(curve, new, nl, nt, cutter, checker, scene)
        redo = ~((g <= accept) & (c <= accept))
        if redo.any():
            o = orient(curve, new[redo], cutter, checker, scene, accept, rules)
            nl[redo], nt[redo], p[redo] = o.lead, o.tilt, o.poses
        order = np.argsort(np.concatenate([w, new]))
        w = np.concatenate([w, new])[order]
        lead = np.concatenate([lead, nl])[order]
        tilt = np.concatenate([tilt, nt])[order]
        poses = np.concatenate([poses, p])[order]
        if smoothing:
            lead, tilt, poses = smoothing(w, lead, tilt, poses)
    return -len(w)  # did not converge


def main():
    t = time.perf_counter()
    res = camkit.run(PIPELINE, write=False)
    total = time.perf_counter() - t
    p = res.summary["passes"][0]
    print(f"paper example: {total:.2f} s in all; stages "
          + ", ".join(f"{k} {v:.2f} s" for k, v in res.summary["timings_s"].items()))
    print(f"  {p['n_cl']} CLs after {p['n_modifications']} modifications, max gouge "
          f"{p['max_gouge']:.2e}, max deviation {p['max_deviation']:.2e}, {p['collisions']} collisions; "
          f"APT {p['apt']['n_goto']} GOTOs, max gouge {p['apt']['max_gouge']:.2e}")
    rules = OrientationRules.defaults()
    for smooth in (True, False):
        print(f"postures: {'smoothed (operation.smooth_postures, the default)' if smooth else 'first feasible per CL (the paper)'}")
        print("tolerance  gouge_tol  rational_CLs  linear_CLs  ratio  time_rational  time_linear")
        for tol in (0.01, 0.001, 0.0001):
            t = time.perf_counter()
            r = camkit.run(config(tol, smooth), write=False).summary["passes"][0]["n_cl"]
            tr = time.perf_counter() - t
            t = time.perf_counter()
            lin = linear_path(tol, rules, smooth)
            tl = time.perf_counter() - t
            print(f"{tol:9.4f}  {tol / 10:9.5f}  {r:12d}  {lin:10d}  {abs(lin) / r:5.1f}  "
                  f"{tr:11.1f} s  {tl:9.1f} s")


if __name__ == "__main__":
    main()
