"""``camkit verify``: simulate an APT program (any CAM system's) on a stock, compare the
machined stock with the design surface, write ``report.html`` and ``verify.json``.

Also :func:`report_run`, the same report for a :class:`camkit.pipeline.RunResult`
(``output.report: true``), with the program's own before/after-correction checks.
"""
from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from camkit.errors import InputError
from camkit.geometry.nearest import point_tree
from camkit.io.atomic import atomic_output_dir, atomic_write_text
from camkit.io.surface_file import load_surface
from camkit.options import OPERATION_DEFAULTS, comparison_band
from camkit.post.apt import read_apt
from camkit.post.gcode import block_times
from camkit.removal.compare import DEFAULT_GRID, deviation_map
from camkit.removal.mesh import to_trimesh
from camkit.removal.simulate import machine
from camkit.removal.stock import box_stock, offset_stock, stl_stock
from camkit.report.html import verdict, write_index, write_report
from camkit.toolpath.frames import PassCurve, tool_side_sign
from camkit.toolpath.links import cutting_run

__all__ = ["verify_apt", "report_run", "make_stock", "simulate_and_compare",
           "VERIFY_FORMAT"]

VERIFY_FORMAT = "camkit.verify/1"
#: Default offset-stock allowance, as a divisor of the cutter radius (``radius / 6``):
#: thin enough to simulate fast, thick enough to show material left by the pass.
OFFSET_MARGIN_DIVISOR = 6.0
#: A pose's gouge (without the program's own checks) is the deepest gouge of the grid
#: points within this many cutter radii of its tip: the bottom disc plus a small slack
#: for the grid spacing.
POSE_GOUGE_REACH = 1.05
#: Gouge and excess regions listed in ``verify.json`` (the deepest first).
MAX_JSON_REGIONS = 50
#: Decimals of the wall-clock times in ``verify.json``.
TIMING_DECIMALS = 4


def _positive(name, value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}", source="argument",
                         key=name) from None
    if not (x > 0 and math.isfinite(x)):
        raise InputError(f"{name} must be a positive number, got {value!r}",
                         source="argument", key=name)
    return x


def make_stock(surface, side, stock, margin, radius):
    """``stock``: ``None``/``"offset"`` (the part offset by ``margin``, default
    ``radius / 6``), ``"box"`` (bounds + ``margin``, default ``radius``), or an STL
    path. Returns ``(Manifold, description dict)``."""
    kind = "offset" if stock in (None, "offset") else ("box" if stock == "box" else "stl")
    if kind == "offset":
        m = radius / OFFSET_MARGIN_DIVISOR if margin is None else _positive("margin", margin)
        return offset_stock(surface, side, m), {"kind": "offset", "thickness": m}
    if kind == "box":
        m = radius if margin is None else float(margin)
        return box_stock(surface, m), {"kind": "box", "margin": m}
    return stl_stock(stock), {"kind": "stl", "path": str(stock)}


def simulate_and_compare(surface, side, stock, passes, radius, length, *, band,
                         gouge_tolerance, tolerance, grid=DEFAULT_GRID, progress=False, **sim):
    """Machine ``stock`` along ``passes`` ([(tips, axes), ...]) and compare.

    ``grid`` is the deviation map's points per parameter direction; ``sim`` goes to
    :func:`camkit.removal.simulate.machine`. Returns ``(SimulationResult, DeviationMap)``.
    """
    sim_res = machine(stock, [t for t, _ in passes], [a for _, a in passes], radius, length,
                      surface=surface, band=band, progress=progress, **sim)
    dmap = deviation_map(sim_res.mesh, surface, side, n=grid, band=band,
                         gouge_tolerance=gouge_tolerance, tolerance=tolerance,
                         stock_mesh=to_trimesh(stock), progress=progress)
    return sim_res, dmap


def _sim_dict(sim):
    return {"n_poses": sim.n_poses, "n_hulls": sim.n_hulls, "n_culled": sim.n_culled,
            "reach": sim.reach, "segments": sim.segments, "facet_error": sim.facet_error,
            "coarsen_tol": sim.coarsen_tol, "hull_sagitta": sim.hull_sagitta,
            "resolution": sim.resolution, "tiles": sim.tiles, "processes": sim.processes,
            "removed_volume": sim.removed_volume,
            "timings_s": {k: round(v, TIMING_DECIMALS) for k, v in sim.timings_s.items()}}


def _worst_location(dmap, passes, moves=None):
    """The worst gouge with the nearest pose (pass, index, APT line)."""
    if dmap.worst is None:
        return None
    w = dict(dmap.worst)
    tips = np.concatenate([t for t, _ in passes])
    owner = np.concatenate([np.full(len(t), i) for i, (t, _) in enumerate(passes)])
    local = np.concatenate([np.arange(len(t)) for t, _ in passes])
    _, j = point_tree(tips).query(w["point"])
    w["pass"] = int(owner[j])
    w["goto_index"] = int(local[j])
    if moves is not None:
        w["apt_line"] = int(moves[w["pass"]][w["goto_index"]].line)
    return w


def _pose_gouge(dmap, tips, radius):
    """Per pose: the deepest gouge of the grid points within ``POSE_GOUGE_REACH`` radii of
    its tip."""
    g = np.zeros(len(tips))
    bad = np.nonzero(np.nan_to_num(dmap.deviation) < -dmap.gouge_tolerance)[0]
    if len(bad) == 0:
        return g
    tree = point_tree(dmap.points[bad])
    for i, lst in enumerate(tree.query_ball_point(tips, radius * POSE_GOUGE_REACH)):
        if lst:
            g[i] = float(-dmap.deviation[bad[lst]].min())
    return g


def verify_apt(surface_path, apt_path, radius, length, stock=None, out_dir=None,
               gouge_tolerance=OPERATION_DEFAULTS["gouge_tolerance"],
               tolerance=OPERATION_DEFAULTS["tolerance"], margin=None, band=None,
               grid=DEFAULT_GRID, progress=False, **sim):
    """Verify an APT program against a design surface by material-removal simulation.

    Parameters
    ----------
    surface_path : path or dict
        The surface file (FORMATS.md).
    apt_path : path
        The APT program (GOTO/x,y,z,i,j,k; RAPID moves are not cut, every other
        move is: a pass's plunge from the rapid point before it included).
    radius, length : float
        The flat-end cutter.
    stock : None, "offset", "box" or an STL path
        The stock (default: the part offset by ``margin``).
    out_dir : path, optional
        If given, ``report.html``, ``verify.json``, ``machined.stl`` and
        ``deviation.ply`` are written there atomically (all or nothing).
    gouge_tolerance, tolerance : float
        Limits of the gouge and of the material left (default: the pipeline's,
        :data:`camkit.options.OPERATION_DEFAULTS`).
    margin : float, optional
        Offset thickness (default ``radius / OFFSET_MARGIN_DIVISOR``) / box margin
        (default ``radius``).
    band : float, optional
        Comparison band (default :func:`camkit.options.comparison_band`).
    grid : int
        Deviation grid points per parameter direction.
    progress : bool
        Progress on stderr.
    **sim
        Passed to :func:`camkit.removal.simulate.machine` (``segments``, ``tiles`` ...).

    Returns
    -------
    dict
        The ``verify.json`` content: ``max_gouge``, ``max_excess``, ``gouge_points``,
        ``worst`` (``depth, point, uv, pass, goto_index, apt_line``), ``stats``,
        ``gouge_regions``, ``simulation``, ...
    """
    t0 = time.perf_counter()
    radius = _positive("radius", radius)
    length = _positive("length", length)
    gouge_tolerance = _positive("gouge-tolerance", gouge_tolerance)
    tolerance = _positive("tolerance", tolerance)
    for name, p in (("surface", surface_path), ("apt", apt_path)):
        if not isinstance(p, dict) and not Path(p).is_file():
            raise InputError(f"{name} file not found", source=str(p))
    surface = load_surface(surface_path)
    program = read_apt(apt_path)
    passes = [(t, a) for t, a in program.pass_arrays() if len(t)]
    if not passes:
        raise InputError("the APT program has no cutting GOTO", source=str(apt_path))
    side = tool_side_sign(surface, "auto")
    if band is None:
        band = comparison_band(tolerance, gouge_tolerance, radius)
    band = _positive("band", band)
    stock_m, stock_desc = make_stock(surface, side, stock, margin, radius)
    sim_res, dmap = simulate_and_compare(surface, side, stock_m, program.feed_runs(), radius,
                                         length, band=band, gouge_tolerance=gouge_tolerance,
                                         tolerance=tolerance, grid=grid,
                                         progress=progress, **sim)
    moves = [p for p in program.passes if len(p)]
    st = dmap.stats
    result = {
        "format": VERIFY_FORMAT,
        "surface": str(surface_path) if not isinstance(surface_path, dict) else "<dict>",
        "apt": str(apt_path),
        "cutter": {"radius": radius, "length": length, "shape": sim.get("shape", "flat_end")},
        "units": program.units,
        "stock": stock_desc,
        "gouge_tolerance": gouge_tolerance, "tolerance": tolerance, "band": band,
        "grid": list(dmap.shape),
        "n_passes": len(passes), "n_goto": int(sum(len(t) for t, _ in passes)),
        "max_gouge": st["max_gouge"], "max_excess": st["max_excess"],
        "gouge_points": st["gouge_points"], "excess_points": st["excess_points"],
        "worst": _worst_location(dmap, passes, moves),
        "resolution": sim_res.resolution,
        "stats": st,
        "gouge_regions": dmap.gouge_regions[:MAX_JSON_REGIONS],
        "excess_regions": dmap.excess_regions[:MAX_JSON_REGIONS],
        "simulation": _sim_dict(sim_res),
    }
    result["timings_s"] = {"total": round(time.perf_counter() - t0, TIMING_DECIMALS)}
    if out_dir is not None:
        views = []
        for i, (t, a) in enumerate(passes):
            views.append({"name": f"pass {i + 1} ({len(t)} GOTOs)", "tips": t, "axes": a,
                          "pose_gouge": _pose_gouge(dmap, t, radius)})
        summary = {k: v for k, v in result.items()
                   if k not in ("stats", "gouge_regions", "excess_regions")}
        with atomic_output_dir(out_dir) as tmp:
            write_report(tmp, surface, views, dmap, summary, machined=sim_res,
                         radius=radius, title=f"camkit verify: {Path(str(apt_path)).name}",
                         progress=progress)
            result["timings_s"]["total"] = round(time.perf_counter() - t0, TIMING_DECIMALS)
            atomic_write_text(Path(tmp) / "verify.json",
                              json.dumps(result, indent=1, default=float) + "\n")
    return result


#: Points per motion segment of the round figures.
ROUND_SAMPLES = 24


def _pass_uv(r, surface, w):
    """Surface parameters ``(k, 2)`` of running parameters ``w`` along pass ``r`` (a
    PassResult; cut back with ``reverse``), as its :class:`PassCurve` maps them."""
    curve = PassCurve(surface, r.direction, float(r.at), 1.0, bool(getattr(r, "reverse", False)),
                      getattr(r, "across", None))
    return curve.uv(np.asarray(w, float))


def _round_views(r, surface, radius):
    """Per verify-and-modify round (paper Fig. 9): the CC-point path ``P(0, t)`` of the
    motion, its CLs, the gouging/colliding samples and the design points out of tolerance."""
    cc = np.array([radius, 0.0, 0.0])
    out = []
    for motion, gouge_x, fit_w in getattr(r, "history", ()):
        x = np.linspace(*motion.domain, ROUND_SAMPLES * motion.n_segments + 1)
        uv = _pass_uv(r, surface, fit_w)
        out.append({"path": motion.transform(x, cc), "cl": motion.transform(motion.knots, cc),
                    "gouge": motion.transform(np.asarray(gouge_x, float), cc),
                    "fit": surface.evaluate(uv[:, 0], uv[:, 1]) if len(uv) else np.zeros((0, 3))})
    return out


def joint_view(cfg, program) -> dict:
    """The rotary joints of a machine program over the time of its feed moves (rapids take
    no time here: the machine's rapid rate is not known), for the report's joint figure."""
    m = cfg.machine
    angles, times, t0 = [], [], 0.0
    for p in program:
        seq = np.vstack([p.approach[None], p.blocks])
        dt, _, _ = block_times(m, seq, cfg.output.feedrate)
        times.append(t0 + np.concatenate([[0.0], np.cumsum(dt)]))
        angles.append(seq[:, 3:])
        t0 = times[-1][-1]
    return {"axes": m.axes[3:], "angles": np.vstack(angles), "time_min": np.concatenate(times),
            "limits": dict(m.limits), "max_rotary_speed": m.max_rotary_speed,
            "kinematics": m.kinematics, "gcode": cfg.output.gcode}


def report_run(result, out_dir=None, stock=None, margin=None, band=None, grid=DEFAULT_GRID,
               progress=False, **sim):
    """The report for camkit's own run (``output.report: true``).

    Simulates the APT GOTOs of every pass, compares, and writes ``report.html``,
    ``machined.stl``, ``deviation.ply`` and ``verify.json`` into ``out_dir`` (default
    ``result.out_dir``/``config.output.dir``), each file atomically. The path figure
    shows the default posture's gouge at the initial CC points (before correction,
    paper Fig. 8a) next to the corrected motion's per-pose gouge (Fig. 9).

    Parameters
    ----------
    result : camkit.pipeline.RunResult
    out_dir : path, optional
    stock, margin, band, grid, progress, **sim
        As for :func:`verify_apt`; the tolerances and the cutter are the run's.

    Returns
    -------
    dict
        The ``verify.json`` content.
    """
    cfg = result.config
    target = Path(out_dir or getattr(result, "out_dir", None) or cfg.output.dir)
    target.mkdir(parents=True, exist_ok=True)
    surfaces = tuple(getattr(result, "surfaces", ()) or (result.surface,))
    if len(surfaces) == 1:
        out = _report_surface(result, surfaces[0], list(result.passes), target, stock, margin,
                              band, grid, progress, sim)
    else:  # a multi-patch part: one report per patch, and an index
        index, records = [], []
        for surface in surfaces:
            own = [p for p in result.passes if p.patch == surface.name]
            if not own:  # every pass of it skipped: nothing to simulate
                index.append((surface.name, "", "no pass could be machined on this patch"))
                records.append({"patch": surface.name, "verdict": index[-1][2],
                                "max_gouge": None, "max_excess": None})
                continue
            sub = target / "patches" / surface.name
            sub.mkdir(parents=True, exist_ok=True)
            rec = _report_surface(result, surface, own, sub, stock, margin, band, grid, progress,
                                  sim, near=_passes_near(surface, result.passes,
                                                         float(cfg.cutter.radius)))
            records.append(dict(rec, patch=surface.name))
            index.append((surface.name, f"patches/{surface.name}/report.html", rec["verdict"]))
        done = [r for r in records if r["max_gouge"] is not None]
        out = {"format": VERIFY_FORMAT, "source": "camkit run", "patches": records,
               "max_gouge": max((r["max_gouge"] for r in done), default=None),
               "max_excess": max((r["max_excess"] for r in done), default=None)}
        write_index(target, f"camkit run: {getattr(cfg, 'name', '')}", index,
                    (getattr(result, "summary", None) or {}).get("surface_finish"))
    atomic_write_text(target / "verify.json", json.dumps(out, indent=1, default=float) + "\n")
    return out


def _passes_near(surface, passes, radius):
    """The passes whose GOTOs come within the cutter's reach of ``surface`` (a
    neighbour's pass near a shared edge cuts this patch too)."""
    cp = np.asarray(surface.control_points, float).reshape(-1, 3)
    lo, hi = cp.min(axis=0) - 2 * radius, cp.max(axis=0) + 2 * radius
    return [p for p in passes
            if np.any(np.all((p.tips >= lo) & (p.tips <= hi), axis=1))]


def _report_surface(result, surface, passes_shown, target, stock, margin, band, grid,
                    progress, sim, near=None):
    """Simulate ``near`` (default: ``passes_shown``) on ``surface``'s stock, compare,
    write ``report.html`` (showing ``passes_shown``), ``machined.stl`` and
    ``deviation.ply`` into ``target``; returns the ``verify.json`` content."""
    cfg = result.config
    radius, length = float(cfg.cutter.radius), float(cfg.cutter.length)
    gt, tol = float(cfg.operation.gouge_tolerance), float(cfg.operation.tolerance)
    side = tool_side_sign(surface, getattr(cfg.operation, "tool_side", "auto"))
    if band is None:
        band = comparison_band(tol, gt, radius)
    try:
        stock_m, stock_desc = make_stock(surface, side, stock, margin, radius)
    except InputError:
        if stock is not None:
            raise
        # the part offset fails on a patch with a pole: the bounding box instead
        stock_m, stock_desc = make_stock(surface, side, "box", margin, radius)
        stock_desc = dict(stock_desc, note="the offset stock failed on this patch (a pole)")
    cut = passes_shown if near is None else near
    passes = [(np.asarray(p.tips, float), np.asarray(p.axes, float)) for p in cut]
    # what is cut: each pass's feed moves, its plunge and lead-out included
    routes_of = dict(zip(map(id, result.passes), getattr(result, "routes", ()) or (), strict=False))
    runs = [cutting_run(p.tips, p.axes, routes_of.get(id(p))) for p in cut]
    sim_res, dmap = simulate_and_compare(surface, side, stock_m, runs, radius, length,
                                         band=band, gouge_tolerance=gt, tolerance=tol,
                                         grid=grid, progress=progress, **sim)
    views = []
    all_passes = list(result.passes)
    for p in passes_shown:
        i = next(j for j, q in enumerate(all_passes) if q is p)
        r = p.result
        v = {"name": f"pass {i + 1}: {r.direction} = {r.at}", "tips": p.tips, "axes": p.axes,
             "reverse": bool(getattr(r, "reverse", False))}
        routes = result.summary.get("links", {}).get("routes", [])
        if i < len(routes):
            v["routes"] = routes[i]
        try:
            uv = _pass_uv(r, surface, r.initial_w)
            v["before"] = {"points": surface.evaluate(uv[:, 0], uv[:, 1]),
                           "gouge": np.asarray(r.initial_default_gouge, float)}
        except Exception:  # noqa: BLE001 - the figure is optional
            v["before"] = None
        try:
            chk = r.check
            tips_x, _ = r.motion.tip_axis(np.asarray(chk.x, float))
            g = np.asarray(chk.checks.gouge, float)
            _, j = point_tree(tips_x).query(np.asarray(p.tips, float))
            v["pose_gouge"] = g[j]
            v["fit_h"] = (np.asarray(chk.fit_w, float), np.asarray(chk.fit_h, float))
        except Exception:  # noqa: BLE001
            v["pose_gouge"] = _pose_gouge(dmap, p.tips, radius)
        v["rounds"] = _round_views(r, surface, radius)
        views.append(v)
    st = dmap.stats
    out = {"format": VERIFY_FORMAT, "source": "camkit run", "stock": stock_desc,
           "cutter": {"radius": radius, "length": length}, "gouge_tolerance": gt,
           "tolerance": tol, "band": band, "grid": list(dmap.shape),
           "max_gouge": st["max_gouge"], "max_excess": st["max_excess"],
           "gouge_points": st["gouge_points"], "excess_points": st["excess_points"],
           "worst": _worst_location(dmap, passes), "resolution": sim_res.resolution,
           "stats": st, "gouge_regions": dmap.gouge_regions[:MAX_JSON_REGIONS],
           "simulation": _sim_dict(sim_res)}
    summary = {k: v for k, v in out.items() if k not in ("stats", "gouge_regions")}
    run_summary = getattr(result, "summary", None) or {}
    summary["passes"] = [q for q in run_summary.get("passes", [])
                         if q.get("patch") in (None, surface.name)]
    finish = run_summary.get("surface_finish")
    if finish and finish.get("patches"):
        finish = next((f for f in finish["patches"] if f.get("patch") == surface.name), None)
    joints = joint_view(cfg, result.program) if getattr(result, "program", ()) else None
    title = f"camkit run: {getattr(cfg, 'name', '')}"
    if getattr(result, "surfaces", ()) and len(result.surfaces) > 1:
        title += f", patch {surface.name}"
    smap = (getattr(result, "scallop_maps", None) or {}).get(surface.name)
    write_report(target, surface, views, dmap, summary, machined=sim_res, radius=radius,
                 title=title, progress=progress, joints=joints, finish=finish, scallop_map=smap)
    out["verdict"] = verdict(dmap, finish)[1]
    return out
