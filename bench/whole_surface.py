"""Whole-surface finishing of the paper's surface at a scallop height (iso-parametric).

Run by hand::

    python bench/whole_surface.py [--scallops 0.01,0.002]

For each scallop height ``h``: passes of the first guess and after measuring, CLs, GOTOs,
the largest measured scallop, the share reached, path length, cutting time at the feed,
the largest gouge of the motions, and the wall time of ``camkit.run`` (no files).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import camkit  # noqa: E402


def config(h):
    return {"name": f"paper-finish-{h:g}", "surface": str(ROOT / "data" / "paper_example.json"),
            "cutter": {"radius": 0.3, "length": 3.0},
            "operation": {"direction": "v", "stepover": {"scallop": h}, "cc_tolerance": 0.05,
                          "tolerance": 0.01, "gouge_tolerance": 0.001},
            "output": {"dir": "/tmp/camkit-whole-surface-unused"}}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scallops", default="0.01,0.002")
    args = ap.parse_args(argv)
    print("| h | passes (first guess) | passes | CLs | GOTOs | max scallop | reached | path length | "
          "cutting time s | max gouge | run s |")
    print("|" + " --- |" * 11)
    for h in (float(x) for x in args.scallops.split(",")):
        t = time.perf_counter()
        res = camkit.run(config(h), write=False)
        dt = time.perf_counter() - t
        f = res.summary["surface_finish"]
        p = res.summary["passes"]
        print(f"| {h:g} | {f['first_guess_passes']} | {f['passes']} | {sum(q['n_cl'] for q in p)} | "
              f"{sum(q['apt']['n_goto'] for q in p)} | {f['max_scallop']:.4g} | "
              f"{100 * f['covered_fraction']:.0f} % | {f['path_length']:.1f} | {f['cutting_time_s']:.1f} | "
              f"{max(q['max_gouge'] for q in p):.2e} | {dt:.0f} |", flush=True)


if __name__ == "__main__":
    main()
