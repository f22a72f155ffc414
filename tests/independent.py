"""An independent checker of written tool paths, for the tests.

It shares no code with ``camkit.verify`` or ``camkit.motion``: it reads ``motion.json`` and
``toolpath.apt`` as plain JSON / text, evaluates the Bezier curves of dual quaternions
with its own Bernstein sums and quaternion products, samples the designed surface on a
dense grid, and measures by ray casting against the cutter cylinder:

* overcut at a design point ``P`` with tool-side normal ``n``: the length of the ray
  ``P - s n`` (into the material) that lies inside the cutter solid (any part of it:
  bottom or shank), maximised over poses;
* material left at ``P``: the distance along ``P + s n`` to the first cutter solid hit,
  minimised over poses.
"""
from __future__ import annotations

import json
import re
from math import comb

import numpy as np


def qmul(a, b):
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def conj(a):
    return a * np.array([-1, -1, -1, 1.0])


def poses_from_motion(path, per_segment=50):
    """Tips and axes ``(n, 3)`` sampled ``per_segment`` times per segment, per pass."""
    doc = json.loads(open(path).read())
    out = []
    for p in doc["passes"]:
        tips, axes = [], []
        for seg in p["segments"]:
            d = np.array(seg["control_dual_quaternions"], dtype=float)
            n = len(d) - 1
            t = np.linspace(0, 1, per_segment + 1)
            b = np.stack([comb(n, i) * t ** i * (1 - t) ** (n - i) for i in range(n + 1)], 1)
            Q = b @ d
            q, q0 = Q[:, :4], Q[:, 4:]
            w = np.sum(q * q, axis=1, keepdims=True)
            tip = 2 * qmul(q0, conj(q))[:, :3] / w                 # Eq. (5) at the origin
            ez = np.array([0, 0, 1, 0.0])
            axis = qmul(qmul(q, np.broadcast_to(ez, q.shape)), conj(q))[:, :3] / w
            tips.append(tip)
            axes.append(axis)
        out.append((np.concatenate(tips), np.concatenate(axes)))
    return out


def poses_from_apt(path, per_move=8):
    """Tips and axes of the cutting moves, linearly interpolated (tip lerp, axis slerp)."""
    tips, axes, rapid_next, passes = [], [], False, []
    for line in open(path):
        line = line.strip().upper()
        if line.startswith("RAPID"):
            if len(tips) > 1:
                passes.append((np.array(tips), np.array(axes)))
            tips, axes, rapid_next = [], [], True
            continue
        m = re.match(r"GOTO/(.*)", line)
        if m:
            v = [float(x) for x in m.group(1).split(",")]
            if rapid_next:
                rapid_next = False
                continue
            tips.append(v[:3])
            axes.append(v[3:6])
    if len(tips) > 1:
        passes.append((np.array(tips), np.array(axes)))
    out = []
    for tp, ax in passes:
        ax = ax / np.linalg.norm(ax, axis=1, keepdims=True)
        s = np.linspace(0, 1, per_move + 1)[:-1]
        a, b = ax[:-1, None], ax[1:, None]
        ang = np.arccos(np.clip(np.sum(a * b, -1, keepdims=True), -1, 1))
        sn = np.maximum(np.sin(ang), 1e-15)
        ss = s[None, :, None]
        slerp = np.where(ang > 1e-9, (np.sin((1 - ss) * ang) * a + np.sin(ss * ang) * b) / sn,
                         (1 - ss) * a + ss * b)
        tips = ((1 - ss) * tp[:-1, None] + ss * tp[1:, None]).reshape(-1, 3)
        axes = slerp.reshape(-1, 3)
        out.append((np.vstack([tips, tp[-1:]]), np.vstack([axes, ax[-1:]])))
    return out


def feed_moves_from_apt(path):
    """Every feed move of an APT program as ``(start tip, start axis, end tip, end axis)``
    rows ``(k, 12)``: a GOTO not after RAPID is reached at feed from the point before it
    (the plunge into a pass included, FORMATS.md section 6)."""
    rows, prev, rapid_next = [], None, False
    for line in open(path):
        line = line.strip().upper()
        if line.startswith("RAPID"):
            rapid_next = True
            continue
        m = re.match(r"GOTO/(.*)", line)
        if m:
            v = [float(x) for x in m.group(1).split(",")]
            if not rapid_next and prev is not None:
                rows.append(prev + v[:6])
            prev, rapid_next = v[:6], False
    return np.array(rows, float).reshape(-1, 12)


def ray_cylinder(o, d, r, length):
    """Entry and exit ray parameters of ``o + s d`` through the solid cylinder (cutter frame).

    ``o``, ``d``: ``(..., 3)``. Returns ``(s_in, s_out)``; ``s_in > s_out`` means no hit.
    """
    eps = 1e-300
    with np.errstate(divide="ignore", invalid="ignore"):
        dz = np.where(np.abs(d[..., 2]) < 1e-15, 1e-15, d[..., 2])
        z0 = (0 - o[..., 2]) / dz
        z1 = (length - o[..., 2]) / dz
        zin, zout = np.minimum(z0, z1), np.maximum(z0, z1)
        a = d[..., 0] ** 2 + d[..., 1] ** 2
        b = 2 * (o[..., 0] * d[..., 0] + o[..., 1] * d[..., 1])
        c = o[..., 0] ** 2 + o[..., 1] ** 2 - r * r
        disc = b * b - 4 * a * c
        sq = np.sqrt(np.maximum(disc, 0))
        rin = np.where(a > eps, (-b - sq) / (2 * np.maximum(a, eps)), np.where(c <= 0, -np.inf, np.inf))
        rout = np.where(a > eps, (-b + sq) / (2 * np.maximum(a, eps)), np.where(c <= 0, np.inf, -np.inf))
        rin = np.where((a > eps) & (disc < 0), np.inf, rin)
        rout = np.where((a > eps) & (disc < 0), -np.inf, rout)
    return np.maximum(zin, rin), np.minimum(zout, rout)


def frames(tips, axes):
    z = axes / np.linalg.norm(axes, axis=1, keepdims=True)
    ref = np.eye(3)[np.argmin(np.abs(z), axis=1)]
    x = ref - np.sum(ref * z, 1, keepdims=True) * z
    x /= np.linalg.norm(x, axis=1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=2)  # columns


def overcut(points, normals, tips, axes, r, length, reach=None, chunk=64):
    """Per design point: the deepest overcut over all poses, ``(m,)`` (>= 0).

    ``reach`` limits the search to design points within that distance of the tip (a
    kd-tree ball); default: the whole cutter (``sqrt(r^2 + length^2)``).
    """
    from scipy.spatial import cKDTree

    R = frames(tips, axes)
    over = np.zeros(len(points))
    tree = cKDTree(points)
    ball = np.hypot(r, length) if reach is None else reach
    for k in range(0, len(tips), chunk):
        near = tree.query_ball_point(tips[k:k + chunk], ball)
        ki = np.concatenate([np.full(len(n), k + j) for j, n in enumerate(near)]).astype(int)
        mi = np.concatenate([np.asarray(n, dtype=int) for n in near])
        if mi.size == 0:
            continue
        o = np.einsum("nji,nj->ni", R[ki], points[mi] - tips[ki])
        inside = (o[:, 0] ** 2 + o[:, 1] ** 2 < r * r) & (o[:, 2] > 0) & (o[:, 2] < length)
        ki, mi, o = ki[inside], mi[inside], o[inside]
        d = np.einsum("nji,nj->ni", R[ki], normals[mi])
        # into the material: ray P - s n; overcut = the inside length from s = 0
        _, s_out = ray_cylinder(o, -d, r, length)
        np.maximum.at(over, mi, s_out)
    # a NaN would pass every `<=` check of a caller's max(): never let one through
    assert not np.isnan(over).any(), "an overcut is undefined"
    return over


def material_left(points, normals, tips, axes, r, length):
    """Per design point: distance along its normal to the nearest cutter pose, ``(m,)``."""
    R = frames(tips, axes)
    o = np.einsum("kji,kmj->kmi", R, points[None] - tips[:, None])
    d = np.einsum("kji,mj->kmi", R, normals)
    s_in, s_out = ray_cylinder(o, d, r, length)
    hit = (s_out >= s_in) & (s_out >= 0)
    return np.min(np.where(hit, np.maximum(s_in, 0.0), np.inf), axis=0)


#: Where the partials' cross product vanishes (a pole: a whole edge of the patch at one
#: point), :func:`design_samples` takes the normal this fraction of the domain inside it.
POLE_STEP = 1e-6


def design_samples(surface, side, n=200, u_range=None, v_range=None):
    """Dense grid points and tool-side normals of a surface ``(m, 3), (m, 3)``.

    At a pole ``Su x Sv`` is zero; the normal there is the limit of the normals around it,
    taken ``POLE_STEP`` of the domain toward its centre (a NaN normal would drop the point
    from every check, and with it, through ``max``, the pose's whole overcut).
    """
    (u0, u1), (v0, v1) = surface.domain
    u = np.linspace(*(u_range or (u0, u1)), n)
    v = np.linspace(*(v_range or (v0, v1)), n)
    g = surface.evaluate_grid(u, v, order=1)
    nrm = np.cross(g.su, g.sv).reshape(-1, 3)
    length = np.linalg.norm(nrm, axis=-1)
    uu, vv = (a.ravel() for a in np.meshgrid(u, v, indexing="ij"))
    for i in np.flatnonzero(~(length > 1e-12 * length.max())):
        ui = uu[i] + POLE_STEP * (0.5 * (u0 + u1) - uu[i])
        vi = vv[i] + POLE_STEP * (0.5 * (v0 + v1) - vv[i])
        gi = surface.evaluate_grid(np.array([ui]), np.array([vi]), order=1)
        nrm[i] = np.cross(gi.su, gi.sv).reshape(3)
        length[i] = np.linalg.norm(nrm[i])
    nrm = side * nrm / length[:, None]
    assert np.isfinite(nrm).all(), "a design normal is undefined"
    return g.point.reshape(-1, 3), nrm


def motion_pose_function(path, pass_index=0):
    """``f(x) -> (tips, axes)`` of the motion in ``motion.json`` at global parameters ``x``."""
    doc = json.loads(open(path).read())
    p = doc["passes"][pass_index]
    knots = np.array(p["knots"], dtype=float)
    ctrl = np.array([s["control_dual_quaternions"] for s in p["segments"]], dtype=float)
    n = ctrl.shape[1] - 1

    def f(x):
        x = np.clip(np.asarray(x, dtype=float), knots[0], knots[-1])
        seg = np.clip(np.searchsorted(knots, x, side="right") - 1, 0, len(knots) - 2)
        t = (x - knots[seg]) / (knots[seg + 1] - knots[seg])
        b = np.stack([comb(n, i) * t ** i * (1 - t) ** (n - i) for i in range(n + 1)], -1)
        Q = np.einsum("ki,kic->kc", b, ctrl[seg])
        q, q0 = Q[:, :4], Q[:, 4:]
        w = np.sum(q * q, axis=1, keepdims=True)
        tip = 2 * qmul(q0, conj(q))[:, :3] / w
        ez = np.broadcast_to(np.array([0, 0, 1, 0.0]), q.shape)
        return tip, qmul(qmul(q, ez), conj(q))[:, :3] / w

    return f, knots


def polyline_pose_function(tips, axes):
    """``f(s) -> (tips, axes)`` of a GOTO poly-line (tip lerp, axis slerp), ``s`` in [0, m-1]."""
    ax = axes / np.linalg.norm(axes, axis=1, keepdims=True)

    def f(s):
        s = np.clip(np.asarray(s, dtype=float), 0, len(tips) - 1)
        k = np.clip(np.floor(s).astype(int), 0, len(tips) - 2)
        u = (s - k)[:, None]
        a, b = ax[k], ax[k + 1]
        ang = np.arccos(np.clip(np.sum(a * b, 1, keepdims=True), -1, 1))
        sn = np.maximum(np.sin(ang), 1e-15)
        sl = np.where(ang > 1e-9, (np.sin((1 - u) * ang) * a + np.sin(u * ang) * b) / sn,
                      (1 - u) * a + u * b)
        return (1 - u) * tips[k] + u * tips[k + 1], sl / np.linalg.norm(sl, axis=1, keepdims=True)

    return f


def _disc_height(points, normals, tip, axis, r):
    """Height along the normal of the bottom disc of each pose above each point (inf if off)."""
    den = np.sum(normals * axis, axis=1)
    h = np.sum((tip - points) * axis, axis=1) / den
    hit = points + h[:, None] * normals
    return np.where(np.sum((hit - tip) ** 2, axis=1) <= (r * (1 + 1e-9)) ** 2, h, np.inf)


def material_left_continuous(points, normals, pose_fn, lo, hi, r, samples=4000):
    """Material left at design points by a continuous motion: min over the path parameter.

    Dense sampling finds the best parameter per point; brute-force zooming into the
    bracket around it refines the minimum of the disc height.
    """
    xs = np.linspace(lo, hi, samples + 1)
    tips, axes = pose_fn(xs)
    best = np.full(len(points), np.inf)
    arg = np.zeros(len(points), dtype=int)
    for k in range(len(xs)):
        h = _disc_height(points, normals, tips[k], axes[k], r)
        better = h < best
        best[better], arg[better] = h[better], k
    a = xs[np.clip(arg - 1, 0, samples)]
    b = xs[np.clip(arg + 1, 0, samples)]
    # brute-force zoom: 101 samples of the bracket, keep +-1 sample around the best, 5 times
    for _ in range(5):
        x = np.linspace(0, 1, 101)[None, :] * (b - a)[:, None] + a[:, None]
        t, ax = pose_fn(x.ravel())
        h = _disc_height(np.repeat(points, 101, 0), np.repeat(normals, 101, 0), t, ax, r).reshape(x.shape)
        j = np.argmin(h, axis=1)
        best = np.minimum(best, h[np.arange(len(j)), j])
        step = (b - a) / 100
        c = x[np.arange(len(j)), j]
        a, b = c - step, c + step
    return best
