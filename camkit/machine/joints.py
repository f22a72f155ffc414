"""Joint positions for a sequence of cutter poses: branch choice, C unwinding, the pole.

Every tool axis off the C axis has two inverse-kinematics branches (``t, c`` and
``-t, c + 180``, :func:`camkit.machine.kinematics.rotary_angles`), and ``c`` is
defined modulo 360. :func:`solve_joints` picks, pose by pose, the branch and the turn of
``c`` that stay within ``machine.limits`` and minimise the rotary travel
``sum |d tilt| + |d c|`` over the whole sequence (a two-state dynamic programme, exact),
so ``c`` never jumps by 360: within a sequence each ``c`` is the turn nearest its
predecessor's, and only the first pose is moved by whole turns into the C limits; the
branch changes only where the tilt passes through zero (a change of the tilt by more
than :data:`MAX_TILT_STEP_DEG` between two poses would be a jump).

At the pole (the tool axis within :data:`POLE_DEG` of the C axis) ``c`` is undefined;
it is held at its neighbour's value there (the axis error is below
``2 * POLE_DEG`` and the motion checks measure it). Next to the pole ``c`` turns fast;
the feed of those blocks is limited by ``max_rotary_speed`` (:mod:`camkit.post.gcode`).

A sequence that no branch can follow within the limits is an
:class:`~camkit.errors.InfeasibleError` naming the pose and the axis.
"""
from __future__ import annotations

import numpy as np

from camkit.errors import InfeasibleError
from camkit.machine.kinematics import Machine, inverse, rotary_angles

__all__ = ["solve_joints", "POLE_DEG", "LIMIT_SLACK", "MAX_TILT_STEP_DEG"]

#: Tool axes within this angle (degrees) of the C axis hold C.
POLE_DEG = 1e-4
#: Largest change of the tilt (degrees) between two consecutive poses: a larger one is a
#: jump (a switch of branch away from the pole), not a continuation.
MAX_TILT_STEP_DEG = 10.0
#: Slack (degrees or model units) on the limits for rounding.
LIMIT_SLACK = 1e-9


def _unwrap_near(c, ref):
    """``c + 360 k`` nearest to ``ref`` (elementwise)."""
    return c + 360.0 * np.round((ref - c) / 360.0)


def _fit_c_limits(c, lim):
    """``c`` moved by whole turns into ``lim`` where that is possible (else unchanged)."""
    if lim is None:
        return c
    lo, hi = lim
    k_lo = np.ceil((lo - LIMIT_SLACK - c) / 360.0)   # smallest turn that reaches lo
    cand = c + 360.0 * k_lo
    return np.where(cand <= hi + LIMIT_SLACK, np.where((c >= lo - LIMIT_SLACK) &
                                                       (c <= hi + LIMIT_SLACK), c, cand), c)


def _inside(values, lim):
    if lim is None:
        return np.ones(np.shape(values), bool)
    return (values >= lim[0] - LIMIT_SLACK) & (values <= lim[1] + LIMIT_SLACK)


def solve_joints(machine: Machine, tips, axes, start_c: float | None = None,
                 label: str = "pose") -> np.ndarray:
    """Joint positions ``(n, 5)`` that follow the poses ``(tips, axes)`` (work coordinates).

    Parameters
    ----------
    machine : Machine
    tips, axes : (n, 3) array_like
        Tool tips and unit tool axes in work coordinates, in machining order.
    start_c : float, optional
        C (degrees) the sequence continues from (the previous pass's last); the first
        pose's ``c`` is unwound near it. Default: the first ``c`` in ``(-180, 180]``
        (or moved by whole turns into the C limits).
    label : str
        What a pose is called in errors (``"pass 0 GOTO"``: the index follows).

    Returns
    -------
    (n, 5) ndarray
        ``(x, y, z, tilt, c)`` per pose, model units and degrees.

    Raises
    ------
    InfeasibleError
        ``machine.limits.<axis>: <label> <k> ...`` for the first pose that neither branch
        reaches within the limits.
    """
    tips = np.asarray(tips, dtype=float).reshape(-1, 3)
    axes = np.asarray(axes, dtype=float).reshape(-1, 3)
    n = len(tips)
    names = machine.axes
    lim = {a: machine.limits.get(a) for a in names}
    b = np.stack(rotary_angles(machine, axes))             # (2, n, 2): branch, pose, (tilt, c)
    pole = np.abs(b[0, :, 0]) <= POLE_DEG
    # joints of both branches (c turns do not move x, y, z); pole poses get theirs below
    joints = np.stack([inverse(machine, tips, b[k]) for k in range(2)])   # (2, n, 5)
    ok = _inside(b[:, :, 0], lim[names[3]])
    for i, a in enumerate(names[:3]):
        ok &= _inside(joints[:, :, i], lim[a])
    # dynamic programme over the two branches (sequential by nature: each pose's c turn
    # depends on the chosen predecessor; n is the number of blocks of one pass)
    cost = np.full((n, 2), np.inf)
    cval = np.zeros((n, 2))
    back = np.zeros((n, 2), dtype=int)
    for k in range(2):
        c0 = b[k, 0, 1] if start_c is None or pole[0] else _unwrap_near(b[k, 0, 1], start_c)
        if pole[0] and start_c is not None:
            c0 = start_c
        c0 = _fit_c_limits(np.array(c0), lim["c"])
        cval[0, k] = c0
        if ok[k, 0] and _inside(c0, lim["c"]):
            cost[0, k] = 0.0 if start_c is None else abs(c0 - start_c)
    if not np.isfinite(cost[0]).any():
        raise _unreachable(machine, tips, axes, b, joints, 0, label, lim)
    for i in range(1, n):
        for k in range(2):
            best, arg, cbest = np.inf, 0, 0.0
            if not ok[k, i]:
                continue
            for p in range(2):
                if not np.isfinite(cost[i - 1, p]):
                    continue
                prev = cval[i - 1, p]
                c = prev if pole[i] else float(_unwrap_near(b[k, i, 1], prev))
                if not _inside(c, lim["c"]):  # a whole turn back into the limits would
                    continue                  # be a jump of C, not a continuation
                if abs(b[k, i, 0] - b[p, i - 1, 0]) > MAX_TILT_STEP_DEG:
                    continue
                step = abs(b[k, i, 0] - b[p, i - 1, 0]) + abs(c - prev)
                if cost[i - 1, p] + step < best:
                    best, arg, cbest = cost[i - 1, p] + step, p, c
            cost[i, k], back[i, k], cval[i, k] = best, arg, cbest
        if not np.isfinite(cost[i]).any():
            raise _unreachable(machine, tips, axes, b, joints, i, label, lim)
    # walk back the cheapest branch sequence
    k = int(np.argmin(cost[-1]))
    branch = np.zeros(n, dtype=int)
    c = np.zeros(n)
    for i in range(n - 1, -1, -1):
        branch[i], c[i] = k, cval[i, k]
        k = back[i, k]
    rows = np.arange(n)
    rot = np.column_stack([b[branch, rows, 0], c])
    out = inverse(machine, tips, rot)                  # exact tips for the chosen c turns
    bad = np.zeros(n, bool)
    for i, a in enumerate(names[:3]):
        bad |= ~_inside(out[:, i], lim[a])
    if bad.any():  # only a held c at the pole can move x, y, z off the branch's values
        raise _unreachable(machine, tips, axes, b, out[None].repeat(2, 0), int(np.flatnonzero(bad)[0]),
                           label, lim)
    return out


def _unreachable(machine, tips, axes, b, joints, i, label, lim) -> InfeasibleError:
    """The error for pose ``i``: per branch, the first axis outside its limits."""
    names = machine.axes
    t, a = tips[i], axes[i]
    where = (f"{label} {i} (tip ({t[0]:.6g}, {t[1]:.6g}, {t[2]:.6g}), axis ({a[0]:.4g}, "
             f"{a[1]:.4g}, {a[2]:.4g}))")
    reasons, first = [], None
    for k in range(2):
        values = {**{n: joints[k, i, j] for j, n in enumerate(names[:3])}, names[3]: b[k, i, 0]}
        bad = [n for n in names[:4] if not _inside(values[n], lim[n])]
        if bad:
            n = bad[0]
            first = first or n
            lo, hi = lim[n]
            reasons.append(f"{n} = {values[n]:.6g} outside [{lo:g}, {hi:g}]")
        else:
            first = first or "c"
            lo, hi = lim["c"] if lim["c"] is not None else (-np.inf, np.inf)
            reasons.append(f"c = {b[k, i, 1]:.6g} (any turn) outside [{lo:g}, {hi:g}] or not "
                           f"reachable from the previous pose")
    return InfeasibleError(f"machine.limits.{first}: {where} is out of reach: branch 1 needs "
                           f"{reasons[0]}; branch 2 needs {reasons[1]}")
