"""Benchmark of Surface.project and the scattered evaluation (run by hand).

    python bench/surface_projection.py                                  # current code only
    python bench/surface_projection.py --baseline /tmp/project_orig.py  # and an older one

Workloads: ``data/paper_example.json`` (Bezier, degree (5, 4)) and one patch of
``data/utah_teapot.json`` (``--patch``, bicubic); points are surface points at random
parameters offset along the normal by U(-0.3, 0.3); seeds are the parameters of the
nearest sample of a 96 x 96 grid (scipy cKDTree), as in ``camkit.verify.distance``.
Prints points/s for projecting 1e3, 1e4 and 1e5 points, for projecting 1e5 points with
their normals (``normals=True``) against projecting and then calling
``Surface.normal``, and for the scattered evaluation with second derivatives of 1e5
points (best of several repeats). With ``--baseline PATH`` a copy of an older
``camkit/geometry/project.py`` is loaded as a separate module, measured in the same run
on the same inputs and surfaces, and the results are compared.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from camkit.geometry import project as current_mod  # noqa: E402
from camkit.geometry.nearest import point_tree  # noqa: E402
from camkit.io.surface_file import load_model, load_surface  # noqa: E402


def load_module(path):
    spec = importlib.util.spec_from_file_location("project_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # dataclasses look the module up
    spec.loader.exec_module(mod)
    return mod


def workload(s, n, rng):
    (u0, u1), (v0, v1) = s.domain
    u, v = rng.uniform(u0, u1, n), rng.uniform(v0, v1, n)
    P = s.evaluate(u, v) + rng.uniform(-0.3, 0.3, (n, 1)) * s.normal(u, v)
    gu, gv = np.linspace(u0, u1, 96), np.linspace(v0, v1, 96)
    G = s.evaluate_grid(gu, gv, order=0).point.reshape(-1, 3)
    _, k = point_tree(G).query(P)
    seed = np.stack([gu[k // 96], gv[k % 96]], axis=1)
    return P, seed


def best_time(fn, repeats, budget=3.0):
    best = np.inf
    t_start = time.perf_counter()
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
        if time.perf_counter() - t_start > budget and i >= 1:
            break
    return best


def rate(n, t):
    return f"{n / t:12,.0f} pts/s ({1e6 * t / n:6.2f} us/pt)"


def bench_surface(s, impls, rng, repeats):
    print(f"surface: {s.name}, degree {s.degree}, net {s.weights.shape}")
    for n in (1_000, 10_000, 100_000):
        P, seed = workload(s, n, rng)
        row, res = [], {}
        for name, mod in impls:
            t = best_time(lambda mod=mod, P=P, seed=seed: mod.project(s, P, seed), repeats)
            res[name] = mod.project(s, P, seed)
            row.append((name, n / t, f"{name}: {rate(n, t)}"))
        print(f"  project  n={n:>7,}  " + "  |  ".join(r[2] for r in row))
        if len(impls) > 1:
            a, b = res["baseline"], res["current"]
            print(f"           max |d uv| = {np.abs(a.uv - b.uv).max():.2e}, "
                  f"max |d point| = {np.abs(a.point - b.point).max():.2e}, "
                  f"max |d dist| = {np.abs(a.distance - b.distance).max():.2e}, "
                  f"points changed {np.any(a.uv != b.uv, axis=1).sum()}, "
                  f"speed-up x{row[-1][1] / row[0][1]:.2f}")
    # projection followed by the normals at the foot points
    n = 100_000
    P, seed = workload(s, n, rng)

    def separate():
        pr = current_mod.project(s, P, seed)
        return s.normal(pr.uv[:, 0], pr.uv[:, 1])

    t_sep = best_time(separate, repeats)
    t_joint = best_time(lambda: current_mod.project(s, P, seed, normals=True).normal, repeats)
    joint = current_mod.project(s, P, seed, normals=True)
    err = np.abs(joint.normal - s.normal(joint.uv[:, 0], joint.uv[:, 1])).max()
    print(f"  project + normal  n={n:,}  then Surface.normal: {rate(n, t_sep)}  |  "
          f"normals=True: {rate(n, t_joint)}  (max |d normal| {err:.1e})")
    u, v = rng.random(n), rng.random(n)
    t = best_time(lambda: s.derivatives(u, v, order=2), repeats)
    print(f"  scatter  n={n:>7,}  order 2: {n / t:12,.0f} pts/s ({1e9 * t / n:6.1f} ns/pt)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="path of an older project.py to compare with")
    ap.add_argument("--patch", default="spout_0", help="teapot patch (default spout_0)")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)

    impls = [("current", current_mod)]
    if args.baseline:
        impls.insert(0, ("baseline", load_module(args.baseline)))
    paper = load_surface(ROOT / "data" / "paper_example.json")
    patch = {p.name: p for p in load_model(ROOT / "data" / "utah_teapot.json")}[args.patch]
    for s in (paper, patch):
        bench_surface(s, impls, np.random.default_rng(2024), args.repeats)


if __name__ == "__main__":
    main()
