"""Material-removal benchmark: time and peak memory of ``camkit.removal.simulate.machine``
(+ the deviation map) for 1,000, 10,000 and 50,000 poses on the paper surface.

The poses are camkit's own exact motions for several passes of the paper surface
(u = 0.2 .. 0.8 along v, passes without an admissible posture skipped), resampled
uniformly in each motion's parameter to the total count. Each configuration runs in a
fresh process so that ``ru_maxrss`` is its own peak resident memory (manifold3d allocates
outside Python, which tracemalloc cannot see).

    python bench/removal.py                  # default sizes, coarsened hulls
    python bench/removal.py --raw 1000       # also: no coarsening, for the raw hull cost
"""
from __future__ import annotations

import argparse
import json
import pickle
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PASSES = [0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8]


def _motions(cache: Path):
    if cache.exists():
        return pickle.loads(cache.read_bytes())
    import yaml

    import camkit

    cfg = yaml.safe_load((ROOT / "pipelines" / "paper_example.yaml").read_text())
    cfg["surface"] = str(ROOT / "data" / "paper_example.json")
    cfg["operation"]["passes"] = PASSES
    cfg["operation"]["on_infeasible"] = "skip"
    cfg["output"]["dir"] = tempfile.mkdtemp()
    res = camkit.run(cfg, write=False, progress=False)
    import numpy as np

    dense = []
    for p in res.passes:
        m = p.result.motion
        t, a = m.tip_axis(np.linspace(*m.domain, 20001))
        dense.append((t, a, float(np.sum(np.linalg.norm(np.diff(t, axis=0), axis=1)))))
    cache.write_bytes(pickle.dumps(dense))
    return dense


def _child(n: int, coarsen: float | None, cache: Path):
    import numpy as np

    import camkit
    from camkit.removal.compare import deviation_map
    from camkit.removal.mesh import to_trimesh
    from camkit.removal.simulate import machine
    from camkit.removal.stock import offset_stock
    from camkit.toolpath.frames import tool_side_sign

    dense = _motions(cache)
    total_len = sum(d[2] for d in dense)
    tips, axes = [], []
    for t, a, ln in dense:
        k = max(2, int(round(n * ln / total_len)))
        idx = np.linspace(0, len(t) - 1, k).round().astype(int)
        tips.append(t[idx])
        axes.append(a[idx])
    s = camkit.load_surface(ROOT / "data" / "paper_example.json")
    side = tool_side_sign(s, "auto")
    stock = offset_stock(s, side, 0.05)
    t0 = time.perf_counter()
    sim = machine(stock, tips, axes, 0.3, 3.0, surface=s, band=0.1, coarsen_tol=coarsen)
    t1 = time.perf_counter()
    dm = deviation_map(sim.mesh, s, side, n=201, band=0.1, stock_mesh=to_trimesh(stock))
    t2 = time.perf_counter()
    return {"poses": sim.n_poses, "passes": len(tips), "coarsen_tol": sim.coarsen_tol,
            "hulls": sim.n_hulls, "machine_s": round(t1 - t0, 2),
            "compare_s": round(t2 - t1, 2), "timings_s": {k: round(v, 2) for k, v in sim.timings_s.items()},
            "max_gouge": dm.stats["max_gouge"], "machined_triangles": int(len(sim.faces)),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="*", default=[1000, 10000, 50000])
    ap.add_argument("--raw", type=int, nargs="*", default=[],
                    help="sizes to run also without coarsening")
    ap.add_argument("--child", type=int, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--coarsen", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--cache", default=str(Path(tempfile.gettempdir()) / "camkit_bench_motions.pkl"))
    args = ap.parse_args(argv)
    cache = Path(args.cache)
    if args.child is not None:
        print(json.dumps(_child(args.child, args.coarsen, cache)))
        return 0
    _motions(cache)
    rows = [(n, None) for n in args.sizes] + [(n, 0.0) for n in args.raw]
    print(f"{'poses':>7} {'coarsen':>8} {'hulls':>6} {'machine s':>10} {'compare s':>10} "
          f"{'peak MB':>8} {'max gouge':>10}")
    for n, c in rows:
        cmd = [sys.executable, __file__, "--child", str(n), "--cache", str(cache)]
        if c is not None:
            cmd += ["--coarsen", str(c)]
        out = subprocess.run(cmd, capture_output=True, text=True, check=True).stdout
        r = json.loads(out.strip().splitlines()[-1])
        print(f"{r['poses']:>7} {r['coarsen_tol']:>8.2g} {r['hulls']:>6} {r['machine_s']:>10.2f} "
              f"{r['compare_s']:>10.2f} {r['peak_rss_mb']:>8.1f} {r['max_gouge']:>10.2e}  "
              f"{json.dumps(r['timings_s'])}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
