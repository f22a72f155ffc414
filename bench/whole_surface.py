"""Whole-surface finishing of the paper's surface at a scallop height, against 3-axis.

Run by hand::

    python bench/whole_surface.py [--scallops 0.01,0.002] [--no-camkit] [--no-ocl]
                                  [--surface paper|gentle] [--direction v|u]

For each scallop height ``h``:

- **camkit**, 5-axis flat-end (radius 0.3), iso-parametric and iso-scallop
  (``--strategies``), tolerance ``min(0.01, h)``
  (a pass may leave its tolerance along itself): passes of the first guess and
  after measuring, CLs, GOTOs, the largest measured scallop, the share reached, path
  length, cutting time at the feed, the largest gouge, the wall time of ``camkit.run``;
- **OpenCAMLib**, 3-axis ball-end of the same radius: drop-cutter (``PathDropCutter``)
  on the surface's tessellation (chordal error a quarter of the gouge tolerance), parallel
  passes along y at the step-over that leaves ``h`` on a plane,
  ``s = 2 sqrt(2 R h - h^2)``, sampled every ``R / 10``; CLs (the ball's lowest points),
  path length and the wall time of the drop-cutter;

then both programs' ``toolpath.apt`` through ``camkit verify`` (material-removal
simulation, offset stock; ``--cutter ball`` for OpenCAMLib's; tolerance ``min(0.01, h)``):
the largest gouge, the largest material left and the share of the surface left above
the tolerance.

``--surface gentle`` runs the same on a gently curved bicubic patch of the paper surface's
extent (heights within 0.4 over 4 x 5, written to a temporary file), where the flat
bottom needs no large lead and its wide effective radius shows; ``--direction u`` cuts
the passes along u.
"""
from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import camkit  # noqa: E402

SURFACE = ROOT / "data" / "paper_example.json"
R, L = 0.3, 3.0
TOL, GOUGE = 0.01, 0.001


#: The gentle surface's heights at its 4 x 4 control points (x across -2..2, y along 0..5).
GENTLE_Z = [[0.0, 0.1, 0.15, 0.05], [0.1, 0.3, 0.35, 0.15], [0.05, 0.25, 0.4, 0.2],
            [0.0, 0.1, 0.2, 0.1]]


def gentle_surface(path) -> Path:
    """Write the gentle bicubic patch (module docstring) to ``path``."""
    xs, ys = np.linspace(-2, 2, 4), np.linspace(0, 5, 4)
    cp = [[[float(x), float(y), GENTLE_Z[i][j]] for j, y in enumerate(ys)]
          for i, x in enumerate(xs)]
    Path(path).write_text(json.dumps({"name": "gentle", "type": "bezier", "degree": [3, 3],
                                      "control_points": cp}))
    return Path(path)


def config(h, out, strategy="isoparametric", surface=SURFACE, direction="v"):
    return {"name": f"paper-finish-{h:g}", "surface": str(surface),
            "cutter": {"radius": R, "length": L},
            "operation": {"direction": direction, "stepover": {"scallop": h}, "cc_tolerance": 0.05,
                          "strategy": strategy,
                          "tolerance": min(TOL, h), "gouge_tolerance": min(GOUGE, h)},
            "output": {"dir": str(out), "report": False}}


def verify(apt, shape, out, tol, surface=SURFACE):
    """``camkit verify`` on an APT file: its ``verify.json``."""
    cmd = [sys.executable, "-m", "camkit", "verify", "--surface", str(surface), "--apt", str(apt),
           "--radius", str(R), "--length", str(L), "--cutter", shape, "--tolerance", str(tol),
           "--gouge-tolerance", str(GOUGE), "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=False)
    return json.loads((Path(out) / "verify.json").read_text())


def ocl_finish(h, out, surface=SURFACE):
    """3-axis ball-end parallel finishing by OpenCAMLib: ``(toolpath.apt, record)``."""
    from opencamlib import ocl

    from camkit.post.apt import write_apt

    s = camkit.load_surface(surface)
    tess = s.tessellate(0.25 * GOUGE)
    stl = ocl.STLSurf()
    v = tess.vertices
    for a, b, c in tess.faces:
        stl.addTriangle(ocl.Triangle(ocl.Point(*v[a]), ocl.Point(*v[b]), ocl.Point(*v[c])))
    step = 2.0 * math.sqrt(2.0 * R * h - h * h)
    lo, hi = v.min(axis=0), v.max(axis=0)
    xs = np.arange(lo[0], hi[0] + 0.5 * step, step)
    t = time.perf_counter()
    passes = []
    for i, x in enumerate(xs):
        y0, y1 = (lo[1], hi[1]) if i % 2 == 0 else (hi[1], lo[1])
        path = ocl.Path()
        path.append(ocl.Line(ocl.Point(x, y0, 0), ocl.Point(x, y1, 0)))
        pdc = ocl.PathDropCutter()
        pdc.setSTL(stl)
        pdc.setCutter(ocl.BallCutter(2 * R, L))
        pdc.setSampling(R / 10)
        pdc.setZ(lo[2] - 2 * R)
        pdc.setPath(path)
        pdc.run()
        pts = np.array([[p.x, p.y, p.z] for p in pdc.getCLPoints()])
        passes.append((pts, np.tile([0.0, 0.0, 1.0], (len(pts), 1))))
    dt = time.perf_counter() - t
    apt = Path(out) / "toolpath.apt"
    write_apt(apt, f"ocl-ball-{h:g}", "mm", 2 * R, passes, 1000.0, 2 * R)
    length = sum(float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) for p, _ in passes)
    return apt, {"passes": len(passes), "cls": sum(len(p) for p, _ in passes), "step": step,
                 "path_length": length, "seconds": dt, "triangles": len(tess.faces)}


def _row(name, h, passes, cls, length, seconds, ver, extra=""):
    st = ver.get("stats", {})
    n = max(1, st.get("n_points", 1))
    left = st.get("excess_points", 0) + st.get("n_excess_beyond_band", 0)
    un = st.get("n_unmachined", 0) + st.get("n_not_covered", 0)
    print(f"| {name} | {h:g} | {passes} | {cls} | {length:.1f} | {seconds:.1f} | "
          f"{ver['max_gouge']:.2e} | {ver['max_excess']:.3g} | {100 * left / n:.1f} % | "
          f"{100 * un / n:.1f} % |{extra}", flush=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scallops", default="0.01,0.002")
    ap.add_argument("--no-camkit", action="store_true")
    ap.add_argument("--no-ocl", action="store_true")
    ap.add_argument("--strategies", default="isoparametric,isoscallop")
    ap.add_argument("--surface", choices=("paper", "gentle"), default="paper")
    ap.add_argument("--direction", choices=("u", "v"), default="v")
    args = ap.parse_args(argv)
    print("| program | h | passes | CLs | path length | s | verify: max gouge | max left | "
          "left > tol | not machined | notes |")
    print("|" + " --- |" * 11)
    for h in (float(x) for x in args.scallops.split(",")):
        with tempfile.TemporaryDirectory() as tmp:
            tmp = Path(tmp)
            surface = SURFACE if args.surface == "paper" else gentle_surface(tmp / "gentle.json")
            for strategy in ([] if args.no_camkit else args.strategies.split(",")):
                t = time.perf_counter()
                res = camkit.run(config(h, tmp / strategy, strategy, surface, args.direction))
                dt = time.perf_counter() - t
                f = res.summary["surface_finish"]
                p = res.summary["passes"]
                ver = verify(tmp / strategy / "toolpath.apt", "flat_end", tmp / f"v-{strategy}",
                             min(TOL, h), surface)
                _row(f"camkit 5-axis flat-end, {strategy}", h, f["passes"], sum(q["n_cl"] for q in p),
                     f["path_length"], dt, ver,
                     f" first guess {f['first_guess_passes']}, measured scallop "
                     f"{f['max_scallop']:.4g}, reached {100 * f['covered_fraction']:.0f} % |")
            if not args.no_ocl:
                (tmp / "ocl").mkdir()
                apt, rec = ocl_finish(h, tmp / "ocl", surface)
                ver = verify(apt, "ball", tmp / "v2", min(TOL, h), surface)
                _row("OpenCAMLib 3-axis ball", h, rec["passes"], rec["cls"], rec["path_length"],
                     rec["seconds"], ver, f" step-over {rec['step']:.4g}, "
                     f"{rec['triangles']} triangles |")


if __name__ == "__main__":
    main()
