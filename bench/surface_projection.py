"""Benchmark of Surface.project and the scattered evaluation (run by hand).

    python bench/surface_projection.py                       # current code only
    python bench/surface_projection.py --baseline /tmp/surface_orig.py

Workload: ``data/paper_example.json`` (Bezier, degree (5, 4)); points are surface
points at random parameters offset along the normal by U(-0.3, 0.3); seeds are the
parameters of the nearest sample of a 96 x 96 grid (scipy cKDTree). Prints points/s
for projecting 1e3, 1e4 and 1e5 points and for the scattered evaluation with second
derivatives of 1e5 points (best of several repeats). With ``--baseline PATH`` a copy of
an older ``camkit/geometry/surface.py`` is loaded as a separate module and measured in
the same run, on the same inputs, and the results are compared.
"""
from __future__ import annotations

import argparse
import importlib.util
import sys
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from camkit.geometry import surface as current_mod  # noqa: E402
from camkit.io.surface_file import load_surface  # noqa: E402


def load_module(path):
    spec = importlib.util.spec_from_file_location("surface_baseline", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod          # dataclasses look the module up
    spec.loader.exec_module(mod)
    return mod


def rebuild(s, mod):
    """The same surface as an instance of ``mod.Surface``."""
    return mod.Surface(s.name, s.degree, s.control_points, s.weights, s.knots_u,
                       s.knots_v, s.kind, s.units)


def workload(s, n, rng):
    uv = rng.random((n, 2))
    P = s.evaluate(uv[:, 0], uv[:, 1]) + rng.uniform(-0.3, 0.3, (n, 1)) * \
        s.normal(uv[:, 0], uv[:, 1])
    g = np.linspace(0.0, 1.0, 96)
    G = s.evaluate_grid(g, g, order=0).point.reshape(-1, 3)
    _, k = cKDTree(G).query(P)
    seed = np.stack([g[k // 96], g[k % 96]], axis=1)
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


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--baseline", help="path of an older surface.py to compare with")
    ap.add_argument("--repeats", type=int, default=7)
    args = ap.parse_args(argv)

    s = load_surface(ROOT / "data" / "paper_example.json")
    impls = [("current", rebuild(s, current_mod))]
    if args.baseline:
        impls.insert(0, ("baseline", rebuild(s, load_module(args.baseline))))
    rng = np.random.default_rng(2024)
    results = {}
    print(f"surface: {s.name}, degree {s.degree}, net {s.weights.shape}")
    for n in (1_000, 10_000, 100_000):
        P, seed = workload(s, n, rng)
        row = []
        for name, surf in impls:
            t = best_time(lambda surf=surf, P=P, seed=seed: surf.project(P, uv_seed=seed), args.repeats)
            results[(name, n)] = surf.project(P, uv_seed=seed)
            row.append(f"{name}: {n / t:12,.0f} pts/s ({1e6 * t / n:6.2f} us/pt)")
        print(f"project  n={n:>7,}  " + "  |  ".join(row))
        if args.baseline:
            a, b = results[("baseline", n)], results[("current", n)]
            print(f"         max |d uv| = {np.abs(a.uv - b.uv).max():.2e}, "
                  f"max |d dist| = {np.abs(a.distance - b.distance).max():.2e}, "
                  f"speed-up x{results_speed(row):.1f}")
    n = 100_000
    u, v = rng.random(n), rng.random(n)
    row, ders = [], []
    for name, surf in impls:
        t = best_time(lambda surf=surf, u=u, v=v: surf._scattered(u, v, 2), args.repeats)
        ders.append(surf._scattered(u, v, 2))
        row.append(f"{name}: {n / t:12,.0f} pts/s ({1e9 * t / n:6.1f} ns/pt)")
    print(f"scatter  n={n:>7,}  order 2  " + "  |  ".join(row))
    if args.baseline:
        err = max(np.abs(getattr(ders[0], k) - getattr(ders[1], k)).max()
                  for k in ("point", "su", "sv", "suu", "suv", "svv"))
        print(f"         max |difference| of point and derivatives = {err:.2e}, "
              f"speed-up x{results_speed(row):.1f}")


def results_speed(row):
    rates = [float(r.split(":")[1].split("pts/s")[0].replace(",", "")) for r in row]
    return rates[-1] / rates[0]


if __name__ == "__main__":
    main()
