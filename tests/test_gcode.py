"""G-code for real machines: toolpath.ngc read back independently, mapped through the
machine's kinematics, and verified against the design surface; LinuxCNC's own
interpreter (rs274) reads it when it is installed.

The independent route shares no code with camkit.machine or camkit.post: it parses the
G-code text itself, maps joints to the tool tip with its own transcription of LinuxCNC's
kinematics (trtfuncs.c, 5axiskins.c), interpolates between blocks as the controller
does, and measures overcut and material left by ray casting (tests/independent.py).
"""
from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import independent as ind
import numpy as np
import pytest
import surfaces
import yaml

import camkit

ROOT = Path(__file__).resolve().parents[1]
LINUXCNC = Path(__file__).parent / "data" / "linuxcnc"
PAPER = ROOT / "data" / "paper_example.json"
#: rs274 prints coordinates with 4 decimals: positions +-5e-5, angles +-5e-5 deg, which
#: turn a tip up to 30 model units from the rotary centres by 30 * 8.7e-7 more.
RS274_ROUNDING = 0.5e-4 * math.sqrt(3) + 30 * math.radians(0.5e-4)
#: Samples per block of the controller's interpolation in the independent check.
PER_BLOCK = 6

CASES = {
    "paper-xyzac-linuxcnc": ("paper", {"kinematics": "xyzac-trt", "rot_point": [1.0, -2.0, 0.5],
                                       "offset": [0.0, 20.0, 10.0], "limits": {"a": [-5, 95]}},
                             "linuxcnc"),
    "paper-xyzbc-linuxcnc": ("paper", {"kinematics": "xyzbc-trt", "rot_point": [-3.0, 1.0, 2.0],
                                       "offset": [15.0, 0.0, 10.0], "limits": {"b": [-95, 5]}},
                             "linuxcnc"),
    "saddle-xyzac-tcp": ("saddle", {"kinematics": "xyzac-trt", "rot_point": [0.5, 0.5, 0.0],
                                    "offset": [0.0, 12.0, 8.0]}, "linuxcnc-tcp"),
    "saddle-xyzbc-linuxcnc": ("saddle", {"kinematics": "xyzbc-trt", "rot_point": [0.0, 2.0, -1.0],
                                         "offset": [10.0, 0.0, 5.0]}, "linuxcnc"),
    # the saddle's pass crosses the pole (axis along C) and A >= -5 leaves only the branch
    # on which C flips by 180 there: C turns in place
    "saddle-xyzac-pole": ("saddle", {"kinematics": "xyzac-trt", "rot_point": [0.5, 0.5, 0.0],
                                     "offset": [0.0, 12.0, 8.0], "limits": {"a": [-5, 95]}},
                          "linuxcnc"),
    "saddle-5axis-fanuc": ("saddle", {"kinematics": "5axiskins", "pivot_length": 40.0}, "fanuc-tcp"),
}


# ------------------------------------------------------------------ independent route
def kin_forward(m, j):
    """Tool tip and axis (work coordinates) of joints ``(n, 5)``: LinuxCNC's formulas."""
    X, Y, Z, T, C = (j[:, i] for i in range(5))
    t, c = np.radians(T), np.radians(C)
    xr, yr, zr = m.get("rot_point", [0, 0, 0])
    dx, dy, dz = m.get("offset", [0, 0, 0])
    kin = m["kinematics"]
    if kin == "xyzac-trt":
        x = (np.cos(c) * (X - xr) + np.sin(c) * np.cos(t) * (Y - dy - yr)
             + np.sin(c) * np.sin(t) * (Z - dz - zr) + np.sin(c) * dy + xr)
        y = (-np.sin(c) * (X - xr) + np.cos(c) * np.cos(t) * (Y - dy - yr)
             + np.cos(c) * np.sin(t) * (Z - dz - zr) + np.cos(c) * dy + yr)
        z = -np.sin(t) * (Y - dy - yr) + np.cos(t) * (Z - dz - zr) + dz + zr
        axis = np.stack([np.sin(t) * np.sin(c), np.sin(t) * np.cos(c), np.cos(t)], 1)
    elif kin == "xyzbc-trt":
        x = (np.cos(c) * np.cos(t) * (X - dx - xr) + np.sin(c) * (Y - yr)
             - np.cos(c) * np.sin(t) * (Z - dz - zr) + np.cos(c) * dx + xr)
        y = (-np.sin(c) * np.cos(t) * (X - dx - xr) + np.cos(c) * (Y - yr)
             + np.sin(c) * np.sin(t) * (Z - dz - zr) - np.sin(c) * dx + yr)
        z = np.sin(t) * (X - dx - xr) + np.cos(t) * (Z - dz - zr) + dz + zr
        axis = np.stack([-np.sin(t) * np.cos(c), np.sin(t) * np.sin(c), np.cos(t)], 1)
    else:  # 5axiskins: tip = joints + (0, 0, P) + s2r(P, C, 180 - B)
        p = m["pivot_length"]
        ph = np.radians(180.0) - t
        x = X + p * np.sin(ph) * np.cos(c)
        y = Y + p * np.sin(ph) * np.sin(c)
        z = Z + p + p * np.cos(ph)
        axis = np.stack([-np.sin(t) * np.cos(c), -np.sin(t) * np.sin(c), np.cos(t)], 1)
    return np.stack([x, y, z], 1), axis


def axis_of_angles(m, t, c):
    z = np.zeros((len(t), 5))
    z[:, 3], z[:, 4] = t, c
    return kin_forward(m, z)[1]


WORD = re.compile(r"([A-Z])(-?\d+(?:\.\d*)?)")


def parse_program(text, rot):
    """Cutting and rapid blocks of a program: list of dicts (mode, G93?, coords, F)."""
    blocks, inverse_time, pos = [], False, {}
    for raw in text.splitlines():
        line = re.sub(r"\([^)]*\)", "", raw).strip()
        if not line or line == "%":
            continue
        words = WORD.findall(line)
        g = [float(v) for k, v in words if k == "G"]
        if 93 in g:
            inverse_time = True
        if 94 in g:
            inverse_time = False
        coords = {k: float(v) for k, v in words if k in ("X", "Y", "Z", rot[0], rot[1])}
        if coords and (0 in g or 1 in g):
            pos = {**pos, **coords}
            f = next((float(v) for k, v in words if k == "F"), None)
            blocks.append({"rapid": 0 in g, "g93": inverse_time, "F": f,
                           "q": np.array([pos[k] for k in ("X", "Y", "Z", *rot)])})
    return blocks


def machine_path(m, dialect, q, per_block=PER_BLOCK):
    """Tips and axes along the controller's interpolation between block positions ``q``."""
    s = np.linspace(0.0, len(q) - 1, (len(q) - 1) * per_block + 1)
    k = np.clip(np.floor(s).astype(int), 0, len(q) - 2)
    f = (s - k)[:, None]
    lerp = (1 - f) * q[k] + f * q[k + 1]
    if dialect == "linuxcnc":
        return kin_forward(m, lerp)
    return lerp[:, :3], axis_of_angles(m, lerp[:, 3], lerp[:, 4])


def block_tips(m, dialect, q):
    return kin_forward(m, q) if dialect == "linuxcnc" else (q[:, :3], axis_of_angles(m, q[:, 3], q[:, 4]))


# ------------------------------------------------------------------ runs
def _config(tmp, case):
    surf, machine, dialect = CASES[case]
    if surf == "paper":
        path, at, op = PAPER, 0.3, {"cc_tolerance": 0.05, "tolerance": 0.01, "gouge_tolerance": 0.001,
                                    "smooth_postures": False}
    else:
        path = tmp / "saddle.json"
        path.write_text(json.dumps(surfaces.saddle()))
        at, op = 0.5, {"tolerance": 0.01, "gouge_tolerance": 0.001}
    return {"name": case, "surface": str(path), "cutter": {"radius": 0.3, "length": 3.0},
            "operation": {"direction": "v", "passes": [at], **op}, "machine": machine,
            "output": {"dir": str(tmp / "out"), "gcode": dialect, "feedrate": 1000.0,
                       "spindle_speed": 12000}}


@pytest.fixture(scope="module", params=[
    pytest.param(c, marks=pytest.mark.slow) if CASES[c][0] == "paper" else c for c in CASES])
def run(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(request.param)
    cfg = _config(tmp, request.param)
    res = camkit.run(cfg)
    return request.param, cfg, res, tmp / "out"


def _surface(cfg):
    from camkit.io.surface_file import load_surface
    return load_surface(cfg["surface"])


def test_program_maps_back_within_tolerances_and_limits(run):
    case, cfg, res, out = run
    m, dialect = cfg["machine"], cfg["output"]["gcode"]
    rot = tuple(a.upper() for a in camkit_axes(m)[3:])
    text = (out / "toolpath.ngc").read_text()
    assert text.startswith("%\nO0001") == (dialect == "fanuc-tcp")
    assert ("G43.4 H1" in text) == (dialect == "fanuc-tcp")
    assert ("M428" in text) == (dialect == "linuxcnc-tcp")
    blocks = parse_program(text, rot)
    cut = [b for b in blocks if not b["rapid"]]
    assert all(b["g93"] and b["F"] and b["F"] > 0 for b in cut)
    assert all(not b["g93"] for b in blocks if b["rapid"])
    q = np.array([b["q"] for b in cut])
    # limits
    for k, a in enumerate(camkit_axes(m)):
        lo, hi = m.get("limits", {}).get(a, (-np.inf, np.inf))
        assert q[:, k].min() >= lo - 1e-6 and q[:, k].max() <= hi + 1e-6
    # the controller's path, verified against the design surface
    surf = _surface(cfg)
    tips, axes = machine_path(m, dialect, q)
    side_sign = _side(res)
    pts, nrm = ind.design_samples(surf, side_sign, n=160)
    over = ind.overcut(pts, nrm, tips, axes, 0.3, 3.0)
    assert over.max() <= cfg["operation"]["gouge_tolerance"]
    # material left along the pass curve (design points under the pass)
    curve_pts, curve_nrm = _pass_points(surf, side_sign, cfg["operation"]["passes"][0])
    left = ind.material_left(curve_pts, curve_nrm, tips, axes, 0.3, 3.0)
    assert np.isfinite(left).all() and left.max() <= cfg["operation"]["tolerance"]
    # what summary.json says agrees
    mrec = res.summary["machine"]
    assert mrec["passes"][0]["blocks"] == len(q) and mrec["gcode"] == dialect
    assert mrec["passes"][0]["max_gouge"] <= cfg["operation"]["gouge_tolerance"]


def test_inverse_time_feed_is_the_planned_feed(run):
    """G93: F = 1 / minutes; the tip moves at the programmed feed unless a rotary axis
    would exceed max_rotary_speed, and then at exactly that rotary speed."""
    case, cfg, res, out = run
    m, dialect = cfg["machine"], cfg["output"]["gcode"]
    feed = cfg["output"]["feedrate"]
    vmax = m.get("max_rotary_speed", 3600.0)
    rot = tuple(a.upper() for a in camkit_axes(m)[3:])
    cut = [b for b in parse_program((out / "toolpath.ngc").read_text(), rot) if not b["rapid"]]
    approach = [b for b in parse_program((out / "toolpath.ngc").read_text(), rot) if b["rapid"]][0]
    q = np.array([approach["q"]] + [b["q"] for b in cut])
    minutes = 1.0 / np.array([b["F"] for b in cut])
    tips, _ = block_tips(m, dialect, q)
    tip_speed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / minutes
    rot_speed = np.abs(np.diff(q[:, 3:], axis=0)).max(axis=1) / minutes
    # the written numbers are rounded: F to 4 decimals, lengths and angles to 5 (each end
    # of a block), which over the block's time is this much speed
    rel = 1e-6 + 10 ** -4
    slack = 2 * 0.5e-5 * math.sqrt(3) / minutes
    assert np.all(tip_speed <= feed * (1 + rel) + slack)
    assert np.all(rot_speed <= vmax * (1 + rel) + slack)
    at_feed = np.abs(tip_speed - feed) <= feed * rel + slack
    at_rot = np.abs(rot_speed - vmax) <= vmax * rel + slack
    assert np.all(at_feed | at_rot)
    mrec = res.summary["machine"]
    assert mrec["machining_time_s"] == pytest.approx(60 * minutes.sum(), rel=1e-5)
    assert mrec["feed_limited_blocks"] == int(np.count_nonzero(~at_feed))


def _side(res):
    """Tool-side sign of the run (+1 or -1 times Su x Sv), from its first CL."""
    o = res.passes[0]
    cc_uv = o.result.cls.uv[0]
    s = res.surface
    d = s.derivatives(np.array([cc_uv[0]]), np.array([cc_uv[1]]), order=1)
    n = np.cross(d.su, d.sv)[0]
    return float(np.sign(np.dot(o.axes[0], n)))


def _pass_points(surf, side, at, n=400):
    (u0, u1), (v0, v1) = surf.domain
    v = np.linspace(v0, v1, n)[5:-5]      # the ends are left to the rim's reach
    d = surf.derivatives(np.full(len(v), at), v, order=1)
    nrm = side * np.cross(d.su, d.sv)
    return d.point, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)


def camkit_axes(m):
    return ("x", "y", "z", "a", "c") if m["kinematics"] == "xyzac-trt" else ("x", "y", "z", "b", "c")


# ------------------------------------------------------------------ LinuxCNC's interpreter
STRAIGHT = re.compile(r"STRAIGHT_(FEED|TRAVERSE)\(([^)]*)\)")


def test_linuxcnc_reads_it(run):
    case, cfg, res, out = run
    m, dialect = cfg["machine"], cfg["output"]["gcode"]
    if shutil.which("rs274") is None:
        pytest.skip("LinuxCNC's rs274 is not installed (apt-get install -y linuxcnc-uspace)")
    if dialect == "fanuc-tcp":
        pytest.skip("fanuc-tcp uses G43.4, which LinuxCNC's interpreter does not read")
    ini = LINUXCNC / ("rs274_xyzac.ini" if m["kinematics"] == "xyzac-trt" else "rs274_xyzbc.ini")
    # SUBROUTINE_PATH is relative to the working directory; rs274 writes $HOME/.tool.mmap
    env = {**os.environ, "HOME": str(out.parent)}
    proc = subprocess.run(["rs274", "-i", str(ini), "-g", str(out / "toolpath.ngc")], cwd=LINUXCNC,
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 0, proc.stdout[-500:] + proc.stderr[-500:]
    assert "error" not in (proc.stdout + proc.stderr).lower()
    # canonical STRAIGHT_FEED positions: x, y, z, a, b, c (then u, v, w)
    feeds = [list(map(float, g.split(",")))[:6] for kind, g in STRAIGHT.findall(proc.stdout)
             if kind == "FEED"]
    tilt_col = 3 if m["kinematics"] == "xyzac-trt" else 4
    q = np.array([[f[0], f[1], f[2], f[tilt_col], f[5]] for f in feeds])
    tips, axes = machine_path(m, dialect, q)
    surf = _surface(cfg)
    side = _side(res)
    pts, nrm = ind.design_samples(surf, side, n=160)
    over = ind.overcut(pts, nrm, tips, axes, 0.3, 3.0)
    assert over.max() <= cfg["operation"]["gouge_tolerance"] + RS274_ROUNDING
    cp, cn = _pass_points(surf, side, cfg["operation"]["passes"][0])
    left = ind.material_left(cp, cn, tips, axes, 0.3, 3.0)
    assert left.max() <= cfg["operation"]["tolerance"] + RS274_ROUNDING


def test_a_pass_the_machine_cannot_reach_does_not_wait_for_its_certificate(tmp_path, monkeypatch):
    """Skipped because its program is out of the machine's reach, a one-pass run's pass
    withdraws what it began: the helper, still certifying it (here slowed to a minute),
    is stopped at once rather than waited for; the run then reports that nothing could
    be machined."""
    import time

    import camkit.verify.certificate as cert
    from camkit.errors import InfeasibleError
    from camkit.verify import helper as hmod

    real, stopped = cert.certify_motion, []

    def slow(*args, **kwargs):  # in the helper's worker (forked after this patch)
        time.sleep(60.0)
        return real(*args, **kwargs)

    real_abandon = hmod.Helper.abandon

    def abandon(self):
        stopped.append(self.idle())
        real_abandon(self)

    monkeypatch.setattr(cert, "certify_motion", slow)
    monkeypatch.setattr(hmod.Helper, "abandon", abandon)
    cfg = _config(tmp_path, "paper-xyzac-linuxcnc")
    cfg["machine"]["limits"] = {"a": [-5, 20]}     # the paper pass needs A up to 60 deg
    cfg["operation"].update(on_infeasible="skip", workers=2)
    with pytest.raises(InfeasibleError, match="no pass could be machined safely"):
        camkit.run(cfg, write=False)
    assert stopped[:1] == [False]   # stopped while busy with the pass's certificate


def test_a_failed_program_waits_for_its_taken_ends_and_keeps_the_helper(tmp_path, monkeypatch):
    """The pass's certificate done, its approach and retract are taken by the helper
    (here slowed by 2 s); the program then out of reach, the run waits for them and
    keeps the helper (idle again: nothing of the piece's left) for what follows."""
    import time
    from concurrent.futures import Future

    import camkit.pipeline as pipeline
    from camkit.errors import InfeasibleError
    from camkit.verify import helper as hmod

    real_ends, real_begin, stopped = pipeline.pass_ends, pipeline._begin_pass_ends, []

    def slow_ends(*args, **kwargs):  # in the helper's worker (forked after this patch)
        time.sleep(2.0)
        return real_ends(*args, **kwargs)

    def begin_after_certificate(ctx, band, result, tips, axes):
        if isinstance(result.certificate, Future):
            result.certificate.result()  # done: the ends are offered to the helper
        return real_begin(ctx, band, result, tips, axes)

    real_abandon = hmod.Helper.abandon

    def abandon(self):
        stopped.append(self.idle())
        real_abandon(self)

    monkeypatch.setattr(pipeline, "pass_ends", slow_ends)
    monkeypatch.setattr(pipeline, "_begin_pass_ends", begin_after_certificate)
    monkeypatch.setattr(hmod.Helper, "abandon", abandon)
    cfg = _config(tmp_path, "paper-xyzac-linuxcnc")
    cfg["machine"]["limits"] = {"a": [-5, 20]}
    cfg["operation"].update(on_infeasible="skip", workers=2)
    with pytest.raises(InfeasibleError, match="no pass could be machined safely"):
        camkit.run(cfg, write=False)
    assert stopped == []


def test_unreachable_pass_is_an_error_and_nothing_is_written(tmp_path):
    """A pass that no branch reaches within the machine's limits: a one-line error that
    names the axis, a non-zero exit, no output directory."""
    cfg = _config(tmp_path, "paper-xyzac-linuxcnc")
    cfg["machine"]["limits"] = {"a": [-5, 20]}     # the paper pass needs A up to 60 deg
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump(cfg))
    proc = subprocess.run([sys.executable, "-m", "camkit", "run", str(path)], capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    pattern = r"machine\.limits\.a: pass v=0\.3 block \d+ .* a = [\d.]+ outside \[-5, 20\]"
    assert re.search(pattern, last), last
    assert not (tmp_path / "out").exists()
