"""A self-contained HTML report of a material-removal verification.

Figures are rendered with matplotlib's Agg backend and embedded as base64 PNGs, so
``report.html`` opens anywhere without its directory. Next to it: ``machined.stl`` (the
simulated machined stock) and ``deviation.ply`` (the design surface as a grid mesh with
vertex colours from the deviation map; colours survive PLY, not STL).

matplotlib (and trimesh) load only when a report is written: this module is imported
by :mod:`camkit.pipeline`, which plans without them.
"""
from __future__ import annotations

import base64
import html
import io
import json
import warnings
from pathlib import Path

import numpy as np

from camkit.geometry.nearest import point_tree
from camkit.io.atomic import atomic_write_bytes, atomic_write_text
from camkit.progress import Progress

__all__ = ["write_report", "deviation_colors", "pass_profiles"]

#: Resolution of the embedded PNG figures (dots per inch): sharp at the page width,
#: small enough to keep ``report.html`` a few MB.
FIGURE_DPI = 90
#: Surface samples per parameter direction of the tool-path figure and of each round's
#: (smaller) figure: a shaded backdrop, not a measurement.
PATH_FIGURE_GRID = 41
ROUNDS_FIGURE_GRID = 31
#: Postures drawn per pass in the tool-path figure (plus every gouging one): more would
#: hide the path.
MAX_POSTURES_DRAWN = 40
#: Length of a drawn tool axis, in cutter radii.
POSTURE_LENGTH_RADII = 4
#: Cutter radius assumed for that drawing when none is given.
DEFAULT_DRAWING_RADIUS = 0.1
#: Round figures per row.
ROUNDS_PER_ROW = 4
#: Camera of the 3-D figures (degrees): looking down at the front-left corner.
VIEW_ELEVATION = 35
VIEW_AZIMUTH = -60
#: Colour of grid points the stock does not cover (grey, opaque).
NOT_COVERED_RGBA = (0.6, 0.6, 0.6, 1.0)
#: Gouge regions starred in the deviation map, and regions listed in the HTML tables.
MAP_REGION_MARKERS = 10
MAX_GOUGE_ROWS = 20
MAX_EXCESS_ROWS = 10
#: Decimals of points and parameters in the tables (uv extents one fewer).
TABLE_DECIMALS = 4


def _png(fig) -> str:
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=FIGURE_DPI, bbox_inches="tight")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _cmap_norm(dmap):
    from matplotlib.colors import TwoSlopeNorm

    lim = dmap.band
    return "coolwarm_r", TwoSlopeNorm(vmin=-lim, vcenter=0.0, vmax=lim)


def deviation_colors(dmap):
    """RGBA uint8 per grid point (red = gouge, blue = material left, grey = not
    covered)."""
    import matplotlib

    name, norm = _cmap_norm(dmap)
    cmap = matplotlib.colormaps[name]
    d = dmap.deviation
    rgba = cmap(norm(np.nan_to_num(d, nan=0.0)))
    rgba[np.isnan(d)] = NOT_COVERED_RGBA
    return (rgba * 255).astype(np.uint8)


def _grid_mesh(dmap):
    import trimesh

    nu, nv = dmap.shape
    idx = np.arange(nu * nv).reshape(nu, nv)
    a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return trimesh.Trimesh(vertices=dmap.points, faces=faces,
                           vertex_colors=deviation_colors(dmap), process=False)


def pass_profiles(dmap, passes):
    """Per pass: for each pose, min and max in-band deviation of the grid points whose
    nearest pose it is: ``[(min (m,), max (m,)), ...]`` (NaN where none)."""
    tips = np.concatenate([np.asarray(p["tips"], float) for p in passes]) if passes else np.zeros((0, 3))
    if len(tips) == 0:
        return []
    owner = np.concatenate([np.full(len(p["tips"]), i) for i, p in enumerate(passes)])
    local = np.concatenate([np.arange(len(p["tips"])) for p in passes])
    sel = np.nonzero(dmap.in_band | (np.nan_to_num(dmap.deviation) < 0))[0]
    out = [(np.full(len(p["tips"]), np.nan), np.full(len(p["tips"]), np.nan)) for p in passes]
    if len(sel) == 0:
        return out
    _, j = point_tree(tips).query(dmap.points[sel])
    for k, jj in zip(sel, j, strict=True):
        lo, hi = out[owner[jj]]
        d = dmap.deviation[k]
        i = local[jj]
        lo[i] = d if np.isnan(lo[i]) else min(lo[i], d)
        hi[i] = d if np.isnan(hi[i]) else max(hi[i], d)
    return out


def _fig_path(surface, passes, dmap, radius):
    import matplotlib.pyplot as plt

    (u0, u1), (v0, v1) = surface.domain
    g = PATH_FIGURE_GRID
    uu, vv = np.meshgrid(np.linspace(u0, u1, g), np.linspace(v0, v1, g), indexing="ij")
    P = surface.evaluate(uu.ravel(), vv.ravel()).reshape(g, g, 3)
    has_before = any(p.get("before") is not None for p in passes)
    ncol = 2 if has_before else 1
    fig = plt.figure(figsize=(7.5 * ncol, 6))
    titles = (["before correction: CC points, default posture (red = gouges)",
               "after correction: tool path and postures (red = gouge)"] if has_before
              else ["tool path and postures (red = gouge found)"])
    tol = dmap.gouge_tolerance
    for c in range(ncol):
        ax = fig.add_subplot(1, ncol, c + 1, projection="3d")
        ax.plot_surface(P[..., 0], P[..., 1], P[..., 2], color="0.85", alpha=0.55,
                        linewidth=0, antialiased=False, shade=True)
        for p in passes:
            tips, axes = np.asarray(p["tips"], float), np.asarray(p["axes"], float)
            if c == 0 and has_before:
                b = p.get("before")
                if b is None:
                    continue
                pts, gg = np.asarray(b["points"]), np.asarray(b["gouge"])
                bad = gg > tol
                ax.scatter(*pts[~bad].T, c="tab:green", s=18, depthshade=False)
                ax.scatter(*pts[bad].T, c="red", s=30, depthshade=False)
                continue
            ax.plot(*tips.T, color="k", lw=1.0)
            pg = p.get("pose_gouge")
            bad = (np.asarray(pg) > tol) if pg is not None else np.zeros(len(tips), bool)
            step = max(1, len(tips) // MAX_POSTURES_DRAWN)
            for i in list(range(0, len(tips), step)) + list(np.nonzero(bad)[0]):
                top = tips[i] + POSTURE_LENGTH_RADII * radius * axes[i]
                ax.plot(*np.stack([tips[i], top]).T, color="red" if bad[i] else "tab:blue",
                        lw=1.6 if bad[i] else 0.8)
        if dmap.worst is not None and c == ncol - 1:
            ax.scatter(*np.asarray(dmap.worst["point"])[:, None], c="magenta", s=80,
                       marker="*", depthshade=False)
        ax.set_title(titles[c], fontsize=9)
        ax.set_xlabel("x")
        ax.set_ylabel("y")
        ax.set_zlabel("z")
        ax.view_init(elev=VIEW_ELEVATION, azim=VIEW_AZIMUTH)
    return _png(fig)


def _fig_rounds(surface, p):
    """The motion of each verify-and-modify round (paper Fig. 9): CC-point path and CLs,
    yellow where the gouge/collision checks failed, magenta where the surface error was
    out of tolerance."""
    import matplotlib.pyplot as plt

    rounds = p.get("rounds") or []
    if not rounds:
        return None
    (u0, u1), (v0, v1) = surface.domain
    g = ROUNDS_FIGURE_GRID
    uu, vv = np.meshgrid(np.linspace(u0, u1, g), np.linspace(v0, v1, g), indexing="ij")
    P = surface.evaluate(uu.ravel(), vv.ravel()).reshape(g, g, 3)
    ncol = min(len(rounds), ROUNDS_PER_ROW)
    nrow = -(-len(rounds) // ncol)
    fig = plt.figure(figsize=(4.2 * ncol, 3.8 * nrow))
    for i, rd in enumerate(rounds):
        ax = fig.add_subplot(nrow, ncol, i + 1, projection="3d")
        ax.plot_surface(P[..., 0], P[..., 1], P[..., 2], color="0.85", alpha=0.45,
                        linewidth=0, antialiased=False, shade=True)
        ax.plot(*np.asarray(rd["path"]).T, color="k", lw=0.9)
        ax.scatter(*np.asarray(rd["cl"]).T, c="tab:blue", s=10, depthshade=False)
        if len(rd["gouge"]):
            ax.scatter(*np.asarray(rd["gouge"]).T, c="gold", s=14, depthshade=False)
        if len(rd["fit"]):
            ax.scatter(*np.asarray(rd["fit"]).T, c="magenta", s=14, depthshade=False)
        label = "initial motion" if i == 0 else f"modification {i}"
        ax.set_title(f"{label}: {len(rd['cl'])} CLs, {len(rd['gouge'])} gouging samples, "
                     f"{len(rd['fit'])} out of tolerance", fontsize=7)
        ax.view_init(elev=VIEW_ELEVATION, azim=VIEW_AZIMUTH)
        ax.set_xticklabels([])
        ax.set_yticklabels([])
        ax.set_zticklabels([])
    return _png(fig)


def _fig_map(dmap):
    import matplotlib.pyplot as plt

    name, norm = _cmap_norm(dmap)
    nu, nv = dmap.shape
    uv = dmap.uv.reshape(nu, nv, 2)
    d = dmap.deviation.reshape(nu, nv)
    fig, axs = plt.subplots(1, 2, figsize=(13, 5.2))
    im = axs[0].pcolormesh(uv[..., 1], uv[..., 0], np.ma.masked_invalid(d), cmap=name,
                           norm=norm, shading="auto")
    axs[0].set_xlabel("v")
    axs[0].set_ylabel("u")
    axs[0].set_title("signed deviation on the design surface (u, v)\n"
                     "red = gouge, blue = material left, clipped at the band")
    for r in dmap.gouge_regions[:MAP_REGION_MARKERS]:
        axs[0].plot(r["uv"][1], r["uv"][0], "k*", ms=10)
    fig.colorbar(im, ax=axs[0], label="deviation")
    P = dmap.points.reshape(nu, nv, 3)
    with warnings.catch_warnings():  # a curved patch's (x, y) are not monotonic cell centres
        warnings.simplefilter("ignore", UserWarning)
        im2 = axs[1].pcolormesh(P[..., 0], P[..., 1], np.ma.masked_invalid(d), cmap=name,
                                norm=norm, shading="auto")
    axs[1].set_aspect("equal")
    axs[1].set_xlabel("x")
    axs[1].set_ylabel("y")
    axs[1].set_title("the same, plan view (x, y)")
    fig.colorbar(im2, ax=axs[1], label="deviation")
    return _png(fig)


def _fig_hist(dmap):
    import matplotlib.pyplot as plt

    counts, edges = dmap.histogram
    fig, ax = plt.subplots(figsize=(8, 3.6))
    centers = 0.5 * (edges[1:] + edges[:-1])
    colors = ["red" if c < -dmap.gouge_tolerance else
              ("tab:orange" if c > dmap.tolerance else "tab:blue") for c in centers]
    ax.bar(centers, counts, width=np.diff(edges), color=colors, edgecolor="none")
    ax.axvline(-dmap.gouge_tolerance, color="red", ls="--", lw=1, label="-gouge_tolerance")
    ax.axvline(dmap.tolerance, color="tab:orange", ls="--", lw=1, label="tolerance")
    ax.set_yscale("log")
    ax.set_xlabel("signed deviation (in band)")
    ax.set_ylabel("grid points")
    ax.legend(fontsize=8)
    ax.set_title(f"histogram of {int(counts.sum())} in-band points")
    return _png(fig)


def _fig_pass(p, prof, tol):
    import matplotlib.pyplot as plt

    lo, hi = prof
    tips = np.asarray(p["tips"], float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(tips, axis=0), axis=1))])
    fig, ax = plt.subplots(figsize=(8, 3.2))
    ax.fill_between(s, lo, hi, color="tab:blue", alpha=0.3, step="mid",
                    label="machined stock: min..max deviation near the pose")
    ax.plot(s, lo, color="tab:blue", lw=0.8)
    if p.get("pose_gouge") is not None:
        ax.plot(s, -np.asarray(p["pose_gouge"], float), color="red", lw=0.8,
                label="program's own check: -gouge per pose")
    if p.get("fit_h") is not None:
        x, h = p["fit_h"]
        x = np.asarray(x, float)
        sx = np.interp(np.linspace(0, 1, len(x)), np.linspace(0, 1, len(s)), s)
        ax.plot(sx, h, color="tab:green", lw=0.8, label="exact swept surface: material left")
    ax.axhline(-tol, color="red", ls="--", lw=0.8)
    ax.axhline(0.0, color="k", lw=0.5)
    ax.set_xlabel("arc length of the tip path")
    ax.set_ylabel("deviation")
    ax.set_title(p.get("name", "pass"))
    ax.legend(fontsize=7, loc="upper right")
    return _png(fig)


def _fig_joints(m):
    """Rotary joints over machining time: the tilt and C angles and their speeds, with the
    machine's limits drawn (``m``: :func:`camkit.report.verify_apt.joint_view`)."""
    import matplotlib.pyplot as plt

    t = m["time_min"]
    fig, axs = plt.subplots(2, 2, figsize=(11, 6), sharex=True)
    for col, name in enumerate(m["axes"]):
        q = m["angles"][:, col]
        ax = axs[0, col]
        ax.plot(t, q, lw=1)
        lim = m["limits"].get(name)
        if lim is not None:
            for v in lim:
                ax.axhline(v, color="r", ls="--", lw=1)
        ax.set_ylabel(f"{name.upper()} (deg)")
        sp = axs[1, col]
        dt = np.diff(t)
        speed = np.divide(np.diff(q), dt, out=np.zeros(len(dt)), where=dt > 0)
        sp.step(t[1:], np.abs(speed), where="pre", lw=1)
        sp.axhline(m["max_rotary_speed"], color="r", ls="--", lw=1)
        sp.set_ylabel(f"|d{name.upper()}/dt| (deg/min)")
        sp.set_xlabel("machining time of the feed moves (min)")
    fig.suptitle(f"{m['kinematics']}, {m['gcode']}: rotary joints (limits and "
                 f"max_rotary_speed dashed red)")
    return _png(fig)


def _uv_extent(region) -> str:
    return (f"(u, v) {_rounded(region['uv_min'], TABLE_DECIMALS - 1)} .. "
            f"{_rounded(region['uv_max'], TABLE_DECIMALS - 1)}")


def verdict(dm, finish=None):
    """The report's headline: the finish, not only the gouges: ``(ok, text)``. OK only
    when no grid point is gouged, none is left above the tolerance, all of them were
    machined and (with ``finish``, the run's ``surface_finish`` record) every measured
    strip is within the scallop limit and reached; otherwise each problem with how much,
    how many and where."""
    st = dm.stats
    n = max(1, st["n_points"])
    problems = []
    if st["gouge_points"]:
        problems.append(f"{st['gouge_points']} grid points gouged beyond gouge_tolerance "
                        f"{dm.gouge_tolerance:g}; deepest {st['max_gouge']:.4g} at "
                        f"{_rounded(dm.worst['point'])}")
    left = st["excess_points"] + st["n_excess_beyond_band"]
    if left:
        where = f", largest region {_uv_extent(dm.excess_regions[0])}" if dm.excess_regions else ""
        most = (f"more than the comparison band {dm.band:g} at {st['n_excess_beyond_band']} of them"
                if st["n_excess_beyond_band"] else f"up to {st['max_excess']:.4g}")
        problems.append(f"material left above tolerance {dm.tolerance:g} at {left} grid points "
                        f"({100 * left / n:.1f} %), {most}{where}")
    unmachined = st["n_unmachined"] + st["n_not_covered"]
    if unmachined:
        problems.append(f"{100 * unmachined / n:.1f} % of the surface not machined "
                        f"({st['n_unmachined']} grid points untouched, {st['n_not_covered']} "
                        f"outside the stock): grey and dark blue in the map")
    if finish:
        if finish["max_scallop"] > finish["scallop_limit"]:
            where = (f" at (u, v) {_rounded(finish['worst_uv'], TABLE_DECIMALS - 1)}"
                     if finish.get("worst_uv") else "")
            problems.append(f"scallop up to {finish['max_scallop']:.4g} above the limit "
                            f"{finish['scallop_limit']:g}{where}")
        for un in _as_list(finish.get("unreached")):
            why = "; ".join(sorted(set(_short(b) for b in un.get("because", []))))
            what = (f"{un['grid_points']} scallop grid points" if un.get("grid_points")
                    else "the whole region")
            problems.append(what + (f" of patch {un['patch']}" if un.get("patch") else "")
                            + f" reached by no pass, u {_rounded(un['u'], 3)}, "
                              f"v {_rounded(un['v'], 3)}" + (f" ({why})" if why else ""))
    if not problems:
        return True, (f"Finished: no grid point gouged beyond gouge_tolerance "
                      f"{dm.gouge_tolerance:g}, none left above tolerance {dm.tolerance:g}, "
                      f"all of the surface machined"
                      + (f", scallop within {finish['scallop_limit']:g}" if finish else "") + ".")
    return False, "; ".join(problems) + "."


def _as_list(x):
    return [] if not x else (x if isinstance(x, list) else [x])


def _short(reason: str) -> str:
    """What a skipped pass's reason says after its place: ``...: the default posture
    touches an obstacle (patch spout_0)`` -> ``the default posture touches ...``."""
    return reason.rsplit(": ", 1)[-1]


def _verdict_html(dm, finish=None) -> str:
    ok, text = verdict(dm, finish)
    return f'<p class="{"ok" if ok else "bad"}">' + html.escape(text) + "</p>"


def _fig_left(dm, scallop_map, limit):
    """Material left beside the limit: the simulation's (machined stock above the design,
    along the normal) and the analytic scallop of the finish (the exact swept surfaces
    of neighbouring passes), both over (u, v), one colour scale; grey: not reached."""
    import matplotlib.pyplot as plt

    nu, nv = dm.shape
    uv = dm.uv.reshape(nu, nv, 2)
    d = np.clip(dm.deviation.reshape(nu, nv), 0.0, None)
    top = 2.0 * limit
    fig, axs = plt.subplots(1, 2, figsize=(13, 5.2))
    axs[0].set_facecolor("0.8")
    im = axs[0].pcolormesh(uv[..., 1], uv[..., 0], np.ma.masked_invalid(d), cmap="viridis",
                           vmin=0.0, vmax=top, shading="auto")
    axs[0].set_title("simulation: stock left above the design")
    suv, left = scallop_map
    axs[1].set_facecolor("0.8")
    ok = np.isfinite(left)
    axs[1].scatter(suv[~ok, 1], suv[~ok, 0], c="0.5", s=4, marker="x", label="no pass reaches")
    axs[1].scatter(suv[ok, 1], suv[ok, 0], c=left[ok], cmap="viridis", vmin=0.0, vmax=top, s=6)
    axs[1].set_title(f"analytic scallop of the finish (limit {limit:g})")
    if (~ok).any():
        axs[1].legend(loc="upper right")
    for ax in axs:
        ax.set_xlabel("v")
        ax.set_ylabel("u")
        ax.set_xlim(float(uv[..., 1].min()), float(uv[..., 1].max()))
        ax.set_ylim(float(uv[..., 0].min()), float(uv[..., 0].max()))
    fig.colorbar(im, ax=axs, label=f"material left (clipped at {top:g})")
    return _png(fig)


def _rounded(values, decimals=TABLE_DECIMALS):
    return [round(x, decimals) for x in values]


def _table(rows):
    out = ["<table>"]
    for k, v in rows:
        if isinstance(v, float):
            v = f"{v:.6g}"
        elif isinstance(v, (dict, list)):
            v = json.dumps(v, default=float)
        out.append(f"<tr><th>{html.escape(str(k))}</th><td>{html.escape(str(v))}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


_CSS = """body{font-family:sans-serif;max-width:1250px;margin:1em auto;color:#222}
h1{font-size:1.5em}h2{font-size:1.15em;border-bottom:1px solid #ccc;margin-top:1.5em}
table{border-collapse:collapse;font-size:.85em}th,td{border:1px solid #ddd;padding:2px 8px;
text-align:left}th{background:#f4f4f4}img{max-width:100%}.bad{color:#b00;font-weight:bold}
.ok{color:#070;font-weight:bold}"""


def _order_table(passes) -> list[str]:
    """The passes in cutting order with their direction and non-cutting routes (the
    section is left out when the passes carry no routes)."""
    rows = []
    for i, p in enumerate(passes):
        r = p.get("routes")
        if r is None:
            continue
        rows.append(f"<tr><td>{i + 1}</td><td>{html.escape(str(p.get('name', '')))}</td>"
                    f"<td>{'back' if p.get('reverse') else 'forward'}</td>"
                    f"<td>{html.escape(str(r.get('approach')))}</td>"
                    f"<td>{html.escape(str(r.get('retract')))}</td>"
                    f"<td>{html.escape(str(r.get('to_next') or '-'))}</td></tr>")
    if not rows:
        return []
    return ["<h2>Pass order and links</h2>",
            "<table><tr><th>#</th><th>pass</th><th>cut</th><th>approach</th><th>retract</th>"
            f"<th>link to the next</th></tr>{''.join(rows)}</table>",
            "<p>Routes (toolpath.apt, FORMATS.md section 6): axial = up the tool axis, "
            "normal = up the surface normal, tangent = along the pass beyond its end; "
            "direct = straight to the next approach, safe = over the safe plane. Each is "
            "the first of its kind clear of the part.</p>"]


def write_report(out_dir, surface, passes, deviation_map, summary, *, machined=None,
                 radius=None, title="camkit material-removal verification",
                 progress=False, joints=None, finish=None, scallop_map=None):
    """Write ``report.html`` (+ ``machined.stl``, ``deviation.ply``) into ``out_dir``.

    Parameters
    ----------
    out_dir : path
        An existing directory (e.g. the temporary one of ``atomic_output_dir``); each
        file is written atomically.
    surface : Surface
    passes : list of dict
        What the report shows of each pass: ``name`` (str), ``tips``, ``axes`` ((m, 3)
        poses, the GOTOs or the motion's samples) and optionally ``pose_gouge`` ((m,)
        gouge per pose from the program's own checks; > 0 is a gouge), ``before``
        (``{"points": (k, 3) CC points, "gouge": (k,)}``: the default posture's gouge
        before correction, paper Fig. 8a), ``fit_h`` (``(x, h)`` material left along
        the pass from the exact swept surface), ``rounds`` (per verify-and-modify
        round: ``path``, ``cl``, ``gouge``, ``fit`` point arrays, paper Fig. 9),
        ``reverse`` (cut back, ``order: zigzag``) and ``routes`` (``{approach, retract,
        to_next}`` kinds: the pass-order table).
    deviation_map : camkit.removal.compare.DeviationMap
    summary : dict
        Shown as a table (the ``verify.json`` or ``summary.json`` content).
    machined : SimulationResult or trimesh.Trimesh, optional
        Written as ``machined.stl``.
    radius : float, optional
        Cutter radius (posture drawing scale; default ``DEFAULT_DRAWING_RADIUS``).
    title : str, optional
        The page's title and heading.
    progress : bool, optional
        Progress on stderr.
    joints : dict, optional
        The machine program's rotary joints over time
        (:func:`camkit.report.verify_apt.joint_view`), drawn with the limits.
    finish : dict, optional
        The run's ``surface_finish`` record (of this patch): its scallop and what no
        pass reaches join the headline.
    scallop_map : ((k, 2), (k,)) ndarray pair, optional
        The finish's measured grid points and material left (``inf``: unreached): the
        material-left map beside the simulation's.

    Returns
    -------
    Path
        The ``report.html`` path.
    """
    import matplotlib

    matplotlib.use("Agg", force=True)
    out_dir = Path(out_dir)
    dm = deviation_map
    radius = float(radius or DEFAULT_DRAWING_RADIUS)
    # steps: path, map and histogram figures, one per pass, the mesh files
    with Progress(3 + len(passes) + 1, "report: figures", enabled=progress) as bar:
        fig_path = _fig_path(surface, passes, dm, radius)
        bar.update()
        fig_map = _fig_map(dm)
        bar.update()
        fig_hist = _fig_hist(dm)
        bar.update()
        profs = pass_profiles(dm, passes)
        figs_pass, figs_rounds = [], []
        # no profiles when no pass has a pose: then no pass figures either
        for p, prof in zip(passes, profs, strict=False):
            figs_pass.append(_fig_pass(p, prof, dm.gouge_tolerance))
            figs_rounds.append(_fig_rounds(surface, p))
            bar.update()
        ply = _grid_mesh(dm).export(file_type="ply")
        atomic_write_bytes(out_dir / "deviation.ply", ply if isinstance(ply, bytes) else ply.encode())
        if machined is not None:
            import trimesh

            mesh = machined if isinstance(machined, trimesh.Trimesh) else machined.mesh
            atomic_write_bytes(out_dir / "machined.stl", mesh.export(file_type="stl"))
        bar.update()
    st = dm.stats
    headline = _verdict_html(dm, finish)
    fig_left = (_fig_left(dm, scallop_map, finish["scallop_limit"])
                if scallop_map is not None and finish and len(scallop_map[1]) else None)
    regions = "".join(
        f"<tr><td>{i + 1}</td><td>{r['n_points']}</td><td>{r['depth']:.5g}</td>"
        f"<td>{_rounded(r['point'])}</td><td>{_rounded(r['uv'])}</td>"
        f"<td>{_rounded(r['uv_min'], TABLE_DECIMALS - 1)} .. "
        f"{_rounded(r['uv_max'], TABLE_DECIMALS - 1)}</td></tr>"
        for i, r in enumerate(dm.gouge_regions[:MAX_GOUGE_ROWS]))
    excess = "".join(
        f"<tr><td>{i + 1}</td><td>{r['n_points']}</td><td>{r['depth']:.5g}</td>"
        f"<td>{_rounded(r['point'])}</td></tr>"
        for i, r in enumerate(dm.excess_regions[:MAX_EXCESS_ROWS]))
    flat = [(k, v) for k, v in summary.items() if not isinstance(v, (dict, list))]
    nested = [(k, v) for k, v in summary.items() if isinstance(v, (dict, list))]
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
             f"</title><style>{_CSS}</style></head><body>",
             f"<h1>{html.escape(title)}</h1>", headline,
             "<h2>Summary</h2>", _table(flat),
             "<h2>Deviation statistics (machined stock vs design, along the normal)</h2>",
             _table(list(st.items())),
             "<h2>Tool path and cutter postures</h2>",
             f"<img alt='tool path' src='data:image/png;base64,{fig_path}'>",
             ("<p>Left: before correction, the initial CC points coloured by the gouge of "
              "the default posture (red = gouges, paper Fig. 8). Right: after correction, "
              "the tool path with cutter postures, red where the program's own checks "
              "still found a gouge (paper Fig. 9); the star marks the deepest gouge of the "
              "simulation.</p>" if any(p.get("before") is not None for p in passes) else
              "<p>The tool path with cutter postures; red where the simulation found a "
              "gouge within a cutter radius of the pose; the star marks the deepest "
              "gouge.</p>"),
             "<h2>Deviation colour map</h2>",
             f"<img alt='deviation map' src='data:image/png;base64,{fig_map}'>",
             *(["<h2>Material left: simulation and analytic scallop</h2>",
                f"<img alt='material left' src='data:image/png;base64,{fig_left}'>",
                "<p>Left: what the material-removal simulation leaves above the design "
                "surface. Right: the scallop the finish measured between neighbouring "
                "passes on their exact swept surfaces (grey crosses: no pass reaches the "
                "point). Both on one scale, twice the scallop limit at the top.</p>"]
               if fig_left else []),
             "<h2>Histogram</h2>",
             f"<img alt='histogram' src='data:image/png;base64,{fig_hist}'>",
             "<h2>Gouge regions (beyond gouge_tolerance)</h2>",
             ("<table><tr><th>#</th><th>points</th><th>depth</th><th>deepest at</th>"
              f"<th>uv</th><th>uv extent</th></tr>{regions}</table>" if regions else
              "<p>none</p>"),
             "<h2>Material left beyond tolerance (in band)</h2>",
             ("<table><tr><th>#</th><th>points</th><th>max</th><th>at</th></tr>"
              f"{excess}</table>" if excess else "<p>none</p>"),
             *_order_table(passes),
             "<h2>Per pass</h2>"]
    for p, f, fr in zip(passes, figs_pass, figs_rounds, strict=False):  # see the figures
        parts.append(f"<h3>{html.escape(str(p.get('name', 'pass')))}</h3>"
                     f"<img alt='pass' src='data:image/png;base64,{f}'>")
        if fr is not None:
            parts.append("<p>The verify-and-modify rounds (paper Fig. 9): the CC-point path "
                         "of each round's motion with its CLs (blue); yellow where the "
                         "gouge or collision checks failed, magenta where the surface "
                         "error was out of tolerance.</p>"
                         f"<img alt='rounds' src='data:image/png;base64,{fr}'>")
    if joints is not None:
        parts.append("<h2>Machine joints (toolpath.ngc)</h2>"
                     f"<img alt='joints' src='data:image/png;base64,{_fig_joints(joints)}'>")
    parts.append("<h2>Details</h2>")
    for k, v in nested:
        parts.append(f"<h3>{html.escape(str(k))}</h3><pre>"
                     f"{html.escape(json.dumps(v, indent=1, default=float))}</pre>")
    parts.append("<p>Files: machined.stl (simulated machined stock), deviation.ply "
                 "(design surface coloured by deviation).</p></body></html>")
    path = out_dir / "report.html"
    atomic_write_text(path, "\n".join(parts))
    return path


def write_index(out_dir, title, entries, finish=None):
    """``report.html`` of a multi-patch run: the finish over all patches and one line per
    patch (``entries``: ``(name, relative link, verdict text)``) linking its report."""
    rows = "".join("<tr><td>" + (f"<a href='{html.escape(link)}'>{html.escape(name)}</a>"
                                  if link else html.escape(name))
                   + f"</td><td>{html.escape(text)}</td></tr>" for name, link, text in entries)
    head = ""
    if finish:
        head = _table([(k, v) for k, v in finish.items() if k not in ("patches", "unreached")])
    parts = [f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
             f"</title><style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>",
             "<h2>Finish over all patches</h2>", head,
             "<h2>Patches</h2><table><tr><th>patch</th><th>verdict</th></tr>", rows, "</table>"]
    if finish and finish.get("unreached"):
        parts.append("<h2>Not reached</h2><pre>"
                     + html.escape(json.dumps(finish["unreached"], indent=1, default=float))
                     + "</pre>")
    parts.append("</body></html>")
    path = Path(out_dir) / "report.html"
    atomic_write_text(path, "\n".join(parts))
    return path
