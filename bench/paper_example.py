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

import yaml

import camkit
from camkit.cutter import FlatEndCutter
from camkit.errors import InfeasibleError
from camkit.toolpath.frames import PassCurve
from camkit.toolpath.interpolation import LinearInterpolation
from camkit.toolpath.orientation import OrientationRules
from camkit.toolpath.plan import PassSettings, plan_pass
from camkit.verify.verifier import Limits, build_verifier

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"
MAX_ROUNDS = 40


def config(tol, smooth):
    cfg = yaml.safe_load(PIPELINE.read_text())
    cfg["surface"] = str(ROOT / "data" / "paper_example.json")
    cfg["operation"].update(tolerance=tol, gouge_tolerance=tol / 10, smooth_postures=smooth)
    return cfg


def linear_path(tol, rules, smooth):
    """CL count of a conventional path: GOTOs at the CLs, the same planning loop
    (:func:`plan_pass` with :class:`LinearInterpolation`); negative if it did not
    converge in ``MAX_ROUNDS`` rounds."""
    s = camkit.load_surface(ROOT / "data" / "paper_example.json")
    verifier = build_verifier(s, FlatEndCutter(0.3, 3.0), Limits(deviation=tol, gouge=tol / 10))
    curve = PassCurve(s, "v", 0.3, verifier.side)
    settings = PassSettings(0.05, rules, max_iterations=MAX_ROUNDS, smooth=smooth)
    rounds = []
    try:
        res = plan_pass(curve, verifier.for_pass(curve), settings, LinearInterpolation(),
                        progress=rounds.append)
    except InfeasibleError as e:
        if not rounds or "did not converge" not in str(e):
            raise
        return -int(rounds[-1].split(": ")[1].split()[0])  # "... round k: N CLs, ..."
    return len(res.cls)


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
        which = ("smoothed (operation.smooth_postures, the default)" if smooth
                 else "first feasible per CL (the paper)")
        print(f"postures: {which}")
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
