"""The certificate against the sampled verification it sits beside, per pass.

Run by hand::

    python bench/certificate.py [--repeat 3]

For each case the pass is planned as ``camkit run`` plans it; then, on its final motion
and its pass verifier (the band's FCL mesh already built), the sampled verification
(``RationalInterpolation.verify``: the pose samples and the fitness samples, then FCL
between them with the GOTO parameters and their midpoints joined in) and the certificate
(``Verifier.certify``) are each timed, median of ``--repeat`` runs, alternately. Printed:
the sampled maximum gouge, the certificate's bounds and the deepest point it measured,
the pairs of pieces examined, and both times with their ratio.
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

import surfaces  # noqa: E402

from camkit.io.pipeline_config import pipeline_from_dict  # noqa: E402
from camkit.pipeline import run_context  # noqa: E402
from camkit.toolpath.frames import PassCurve  # noqa: E402
from camkit.toolpath.plan import plan_pass  # noqa: E402


def cases(tmp: Path):
    paper = str(ROOT / "data" / "paper_example.json")
    out = [("paper example", paper, 0.3, {"smooth_postures": False}),
           ("paper, tol 0.003 / gouge 0.0003", paper, 0.3,
            {"tolerance": 0.003, "gouge_tolerance": 0.0003}),
           ("paper, tol 0.001 / gouge 0.0001", paper, 0.3,
            {"tolerance": 0.001, "gouge_tolerance": 0.0001, "smooth_postures": False})]
    for name, surf, at in (("saddle", surfaces.saddle(), 0.3),
                           ("concave cylinder", surfaces.concave_cylinder(), 0.5),
                           ("wavy B-spline", surfaces.wavy_bspline(), 0.5)):
        path = tmp / f"{surf['name']}.json"
        path.write_text(json.dumps(surf))
        out.append((name, str(path), at, {}))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    print("| case | CLs | sampled max gouge | gouge bound | deepest found | collision bound | "
          "limit | pairs | sampled verification s | certificate s | ratio |")
    print("|" + " --- |" * 11)
    with tempfile.TemporaryDirectory() as tmp:
        for name, surface, at, extra in cases(Path(tmp)):
            op = {"direction": "v", "passes": [at], "cc_tolerance": 0.05, **extra}
            cfg = pipeline_from_dict({"name": "bench", "surface": surface,
                                      "cutter": {"radius": 0.3, "length": 3.0},
                                      "operation": op, "output": {"dir": str(Path(tmp) / "o")}},
                                     base_dir=Path(tmp))
            ctx = run_context(cfg)
            curve = PassCurve(ctx.surface, "v", at, ctx.verifier.side)
            band = ctx.verifier.for_pass(curve)
            res = plan_pass(curve, band, ctx.settings, ctx.interpolation)
            ts, tc = [], []
            for _ in range(args.repeat):
                t = time.perf_counter()
                check = ctx.interpolation.verify(res.motion, curve, res.cls, band,
                                                 ctx.settings.samples_per_segment)
                ts.append(time.perf_counter() - t)
                t = time.perf_counter()
                cert = band.certify(res.motion)
                tc.append(time.perf_counter() - t)
            s, c = statistics.median(ts), statistics.median(tc)
            print(f"| {name} | {len(res.cls)} | {check.max_gouge:.3e} | {cert.gouge_bound:.3e} | "
                  f"{cert.gouge_found:.3e} | {cert.collision_bound:.2e} | {cert.limit:.2e} | "
                  f"{cert.pieces} | {s:.2f} | {c:.2f} | {c / s:.2f} |", flush=True)


if __name__ == "__main__":
    main()
