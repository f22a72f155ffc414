"""Machine programs: blocks written and how far the controller's interpolation leaves the
planned motion, with and without camkit's subdivision.

Run by hand::

    python bench/machine.py

For the paper's pass and a saddle pass, on table-table machines with LinuxCNC's
kinematics (non-zero rot_point and offsets) and each G-code dialect's interpolation:
the APT path's GOTOs, the blocks of ``toolpath.ngc``, the interpolation deviation
``|d tip| + r angle`` at the GOTOs (no subdivision) and after subdivision, the machine
path's own verified gouge and surface error, and the machining time of the feed moves.
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import camkit  # noqa: E402

SADDLE = {"name": "saddle", "type": "bezier", "degree": [2, 2],
          "control_points": [[[c, d, 0.25 * (b - e)] for d, e in ((-1.0, 1.0), (0.0, -1.0), (1.0, 1.0))]
                             for c, b in ((-1.0, 1.0), (0.0, -1.0), (1.0, 1.0))]}
MACHINES = {
    "xyzac-trt": {"kinematics": "xyzac-trt", "rot_point": [1.0, -2.0, 0.5], "offset": [0.0, 20.0, 10.0],
                  "limits": {"a": [-5, 95]}},
    "xyzbc-trt": {"kinematics": "xyzbc-trt", "rot_point": [-3.0, 1.0, 2.0], "offset": [15.0, 0.0, 10.0],
                  "limits": {"b": [-95, 5]}},
}
CASES = [("paper", "xyzac-trt", "linuxcnc"), ("paper", "xyzac-trt", "linuxcnc-tcp"),
         ("paper", "xyzbc-trt", "linuxcnc"), ("saddle", "xyzac-trt", "linuxcnc"),
         ("saddle", "xyzac-trt", "linuxcnc-tcp")]


def config(surface, machine, dialect, tmp):
    if surface == "paper":
        path, at = ROOT / "data" / "paper_example.json", 0.3
        op = {"cc_tolerance": 0.05, "smooth_postures": False}
    else:
        path, at, op = Path(tmp) / "saddle.json", 0.5, {}
        path.write_text(json.dumps(SADDLE))
    return {"name": f"{surface}-{machine}-{dialect}", "surface": str(path),
            "cutter": {"radius": 0.3, "length": 3.0},
            "operation": {"direction": "v", "passes": [at], "tolerance": 0.01,
                          "gouge_tolerance": 0.001, **op},
            "machine": MACHINES[machine], "output": {"dir": str(Path(tmp) / "out"), "gcode": dialect,
                                                       "spindle_speed": 12000}}


def main():
    print("| surface | machine | gcode | GOTOs | blocks | deviation at GOTOs | after subdivision | "
          "machine path gouge | machine path deviation | feed-move time s | run s |")
    print("|" + " --- |" * 11)
    with tempfile.TemporaryDirectory() as tmp:
        for surface, machine, dialect in CASES:
            t = time.perf_counter()
            res = camkit.run(config(surface, machine, dialect, tmp), write=False)
            dt = time.perf_counter() - t
            m = res.summary["machine"]
            p = m["passes"][0]
            print(f"| {surface} | {machine} | {dialect} | {res.summary['passes'][0]['apt']['n_goto']} | "
                  f"{p['blocks']} | {p['interpolation_deviation_unsubdivided']:.2e} | "
                  f"{p['interpolation_deviation']:.2e} | {p['max_gouge']:.2e} | {p['max_deviation']:.2e} | "
                  f"{m['machining_time_s']:.2f} | {dt:.1f} |")


if __name__ == "__main__":
    main()
