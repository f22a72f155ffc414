"""Speed of verification: the three cases of the speed issue, optionally against an older camkit.

Run by hand::

    python bench/speed.py [--repeats N] [--baseline DIR] [--cases A,B,C]

Cases (the paper's surface and pass, ``pipelines/paper_example.yaml``):

- ``A``: the paper example as it is;
- ``B``: tolerance 0.003 / gouge tolerance 0.0003, smoothed postures;
- ``C``: tolerance 0.001 / gouge tolerance 0.0001, the paper's posture rule.

Each run is a fresh process doing what ``camkit run`` does (``write=False``): its wall
time (interpreter start and imports included), the time inside ``camkit.run``, its peak
RSS (its own plus its largest helper process's: a one-pass run computes its certificate in
one) and the CLs of the result. ``--baseline DIR`` is a checkout of an older camkit
installed in its own environment (``DIR/.venv/bin/python``, or give ``--baseline-python``);
then every case runs alternately in both, ``--repeats`` times each, and the table shows
the median of each and their ratio.

Both trees' ``camkit`` packages are byte-compiled first (``python -m compileall``), as
``pip install`` does: a run reading source it must compile (an editable install under
``PYTHONDONTWRITEBYTECODE``) pays 0.3-0.5 s that no installed camkit pays.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
PIPELINE = ROOT / "pipelines" / "paper_example.yaml"

CASES = {
    "A": ("paper example", {}),
    "B": ("tol 0.003 / gouge 0.0003, smoothed", {"tolerance": 0.003, "gouge_tolerance": 0.0003,
                                                  "smooth_postures": True}),
    "C": ("tol 0.001 / gouge 0.0001, paper rule", {"tolerance": 0.001, "gouge_tolerance": 0.0001,
                                                   "smooth_postures": False}),
}

RUNNER = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import camkit
cfg = json.loads(sys.stdin.read())
t1 = time.perf_counter()
res = camkit.run(cfg, write=False)
t2 = time.perf_counter()
p = res.summary["passes"]
print(json.dumps({"run_s": t2 - t1, "import_s": t1 - t0, "n_cl": sum(q["n_cl"] for q in p),
                  "max_gouge": max(q["max_gouge"] for q in p),
                  "max_deviation": max(q["max_deviation"] for q in p),
                  "apt_max_gouge": max(q["apt"]["max_gouge"] for q in p),
                  "apt_max_deviation": max(q["apt"]["max_deviation"] for q in p),
                  "collisions": sum(q["collisions"] for q in p),
                  "self_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "helper_rss_mb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024}))
"""


def case_config(name, surface):
    cfg = yaml.safe_load(PIPELINE.read_text())
    cfg["surface"] = str(surface)
    cfg["operation"].update(CASES[name][1])
    cfg["output"] = {"dir": "/tmp/camkit-speed-unused"}
    return cfg


def run_measured(python, cfg, cwd):
    """One fresh process: ``(result dict, wall seconds, its own peak RSS in MB)``."""
    t = time.perf_counter()
    proc = subprocess.Popen([python, "-c", RUNNER], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd)
    proc.stdin.write(json.dumps(cfg))
    proc.stdin.close()
    _, status, _ = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    out, err = proc.stdout.read(), proc.stderr.read()
    proc.stdout.close()
    proc.stderr.close()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode:
        raise SystemExit(f"{python}: run failed: {err.strip().splitlines()[-1]}")
    res = json.loads(out)
    # the process's own peak plus its largest helper's (a one-pass run certifies in one)
    return res, wall, res["self_rss_mb"] + res["helper_rss_mb"]


def byte_compile(python, root):
    """Compile ``root/camkit`` for ``python`` (where it imports from the tree; harmless else)."""
    if (root / "camkit").is_dir():
        subprocess.run([python, "-m", "compileall", "-q", str(root / "camkit")], check=True)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--baseline", type=Path, help="checkout of an older camkit with its own .venv")
    ap.add_argument("--baseline-python", help="python of the baseline environment")
    ap.add_argument("--cases", default="A,B,C")
    ap.add_argument("--json", type=Path, help="write the raw measurements here")
    args = ap.parse_args(argv)
    envs = [("current", sys.executable, ROOT)]
    if args.baseline or args.baseline_python:
        base = args.baseline.resolve() if args.baseline else ROOT
        py = args.baseline_python or str(base / ".venv" / "bin" / "python")
        envs.append(("baseline", py, base))
    for _, py, root in envs:
        byte_compile(py, root)
    raw = {}
    for name in args.cases.split(","):
        for rep in range(args.repeats):
            for env, py, root in envs:  # alternately, so both see the same machine load
                cfg = case_config(name, root / "data" / "paper_example.json")
                res, wall, rss = run_measured(py, cfg, root)
                raw.setdefault(name, {}).setdefault(env, []).append(dict(res, wall_s=wall, rss_mb=rss))
                print(f"  {name} {env:8s} run {rep + 1}: {wall:6.2f} s wall, {res['run_s']:6.2f} s in "
                      f"camkit.run, {rss:6.0f} MB, {res['n_cl']} CLs", file=sys.stderr, flush=True)
    print(f"\nmachine: {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; median of {args.repeats}")
    head = "| case | env | CLs | wall s | camkit.run s | peak RSS MB | max gouge | max deviation |"
    if len(envs) > 1:
        head += " speed-up (wall) | speed-up (run) |"
    print(head)
    print("|" + " --- |" * (head.count("|") - 1))
    for name, by_env in raw.items():
        med = {e: {k: statistics.median(r[k] for r in rows) for k in ("wall_s", "run_s", "rss_mb")}
               for e, rows in by_env.items()}
        for env, rows in by_env.items():
            m = med[env]
            line = (f"| {name}: {CASES[name][0]} | {env} | {rows[0]['n_cl']} | {m['wall_s']:.2f} | "
                    f"{m['run_s']:.2f} | {m['rss_mb']:.0f} | {max(r['max_gouge'] for r in rows):.2e} | "
                    f"{max(r['max_deviation'] for r in rows):.2e} |")
            if len(envs) > 1:
                if env == "current":
                    b = med["baseline"]
                    line += f" {b['wall_s'] / m['wall_s']:.1f}x | {b['run_s'] / m['run_s']:.1f}x |"
                else:
                    line += " | |"
            print(line)
    if args.json:
        args.json.write_text(json.dumps(raw, indent=1))


if __name__ == "__main__":
    main()
