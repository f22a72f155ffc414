"""Patches joined into one surface where they meet smoothly, so that a pass continues
across their shared edge instead of stopping at it.

Two patches *join* along ``u`` when the first's ``u = u1`` edge is the second's ``u = u0``
edge with the same parametrisation: the same control points (within ``JOIN_POINT_TOL`` of
the model's size) and the same weights (equal, not only proportional: the joined net keeps
every member's weights as they are) along it, the same degree, knots and units; and when
the part is smooth there, the two normals at ``JOIN_SAMPLES_PER_SPAN`` points of every
knot span of the edge within ``JOIN_ANGLE_DEG`` (a crease stops a pass: the flat bottom's
posture would have to jump). Likewise along ``v``.

A rectangular block of patches joined along both parameters is exactly one clamped
B-spline surface (:func:`join`): the nets are concatenated, the shared rows once, and each
patch's knots mapped affinely onto ``[k, k + 1]`` of the joined parameter, the knot at a
shared edge of multiplicity the degree (the surface is C0 in its parameter there and G1 in
its geometry). The patch at block position ``(i, j)`` is the joined surface over ``u`` in
``[i, i + 1]``, ``v`` in ``[j, j + 1]``: :func:`member_at` names the patch of a parameter.

:func:`patch_blocks` groups a part's patches: chains along the running direction of the
passes first (a closed ring, such as a body of revolution made of four patches, stays
closed: its first and last patch join too), then chains of equal length stacked along the
step-over direction where every member joins its neighbour.
"""
from __future__ import annotations

import hashlib

import numpy as np

from camkit.geometry.surface import Surface

__all__ = ["JOIN_ANGLE_DEG", "JOIN_POINT_TOL", "JOIN_SAMPLES_PER_SPAN", "joins", "join",
           "joined_name", "member_at", "patch_blocks"]

#: Control points of two edges this close, relative to the larger patch's size, are one edge.
JOIN_POINT_TOL = 1e-9
#: Normals across a shared edge within this angle (degrees): the part is smooth there.
JOIN_ANGLE_DEG = 0.5
#: Edge points per knot span of the edge at which the normals of both sides are compared,
#: at least; an edge of degree q gets ``3 q + 2`` (the misfit of the normals is a
#: polynomial of about that degree along the span).
JOIN_SAMPLES_PER_SPAN = 9
#: Relative difference of two edges' weights under which they are the same.
JOIN_WEIGHT_TOL = 1e-12
#: A joined surface's name longer than this (bytes of UTF-8) names its first and last
#: patch and the count between, or, still longer, the count and a hash of the full name
#: (it names report directories: file names stay short).
MAX_JOINED_NAME = 120
#: Separator of the member names in a joined surface's name.
JOIN_SEPARATOR = "+"


def _size(s: Surface) -> float:
    return float(np.ptp(s.control_points.reshape(-1, 3), axis=0).max())


def _unit(knots, degree) -> np.ndarray:
    """Knots mapped affinely onto the domain ``[0, 1]``."""
    k = np.asarray(knots, float)
    return (k - k[degree]) / (k[-degree - 1] - k[degree])


def joins(a: Surface, b: Surface, axis: str) -> bool:
    """Whether ``a``'s far edge along ``axis`` ('u' or 'v') is ``b``'s near edge, with the
    same parametrisation, and the part smooth across it (module docstring)."""
    ax = 0 if axis == "u" else 1
    other = 1 - ax
    if (a.degree != b.degree or a.units != b.units
            or a.control_points.shape[other] != b.control_points.shape[other]):
        return False
    ea = np.take(a.control_points, -1, axis=ax)
    eb = np.take(b.control_points, 0, axis=ax)
    tol = JOIN_POINT_TOL * max(_size(a), _size(b))
    if np.abs(ea - eb).max() > tol or np.ptp(ea, axis=0).max() <= tol:   # not shared, or a pole
        return False
    ka = _unit((a.knots_u, a.knots_v)[other], a.degree[other])
    kb = _unit((b.knots_u, b.knots_v)[other], b.degree[other])
    wa, wb = np.take(a.weights, -1, axis=ax), np.take(b.weights, 0, axis=ax)
    if np.abs(ka - kb).max() > 1e-12 or np.abs(wa - wb).max() > JOIN_WEIGHT_TOL * wa.max():
        return False
    (a0, a1), (b0, b1) = a.domain[other], b.domain[other]
    breaks = np.unique(ka)
    f = np.linspace(0.0, 1.0, max(JOIN_SAMPLES_PER_SPAN, 3 * a.degree[other] + 2))
    t = np.unique(np.concatenate([lo + f * (hi - lo) for lo, hi in zip(breaks[:-1], breaks[1:],
                                                                      strict=True)]))
    ta, tb = a0 + t * (a1 - a0), b0 + t * (b1 - b0)
    at_a = np.full(len(t), a.domain[ax][1])
    at_b = np.full(len(t), b.domain[ax][0])
    na = a.normal(at_a, ta) if ax == 0 else a.normal(ta, at_a)
    nb = b.normal(at_b, tb) if ax == 0 else b.normal(tb, at_b)
    cos = np.clip(np.sum(na * nb, axis=-1), -1.0, 1.0)
    return bool(np.all(cos >= np.cos(np.radians(JOIN_ANGLE_DEG))))


def _joined_knots(rows, degree) -> np.ndarray:
    """The knots of patches joined one after the other, the k-th on ``[k, k + 1]``."""
    out = [np.zeros(degree + 1)]
    for k, knots in enumerate(rows):
        u = _unit(knots, degree)
        out.append(k + u[degree + 1:len(u) - degree - 1])     # its interior knots
        out.append(np.full(degree if k < len(rows) - 1 else degree + 1, k + 1.0))
    return np.concatenate(out)


def join(grid) -> Surface:
    """One clamped B-spline surface of a block of joined patches.

    Parameters
    ----------
    grid : sequence of sequences of Surface
        ``grid[i][j]``: the patch at block position ``(i, j)``, ``i`` along ``u``; every
        ``grid[i][j]`` joins ``grid[i + 1][j]`` along u and ``grid[i][j + 1]`` along v
        (:func:`joins`).

    Returns
    -------
    Surface
        Domain ``[0, len(grid)] x [0, len(grid[0])]``; named by its members' names in
        row order joined by ``JOIN_SEPARATOR`` (longer than ``MAX_JOINED_NAME``: the first,
        the count between, the last); a single patch is returned as it is.

    Raises
    ------
    ValueError
        Rows of different lengths, or members whose degrees or nets do not fit together.
    """
    grid = [list(r) for r in grid]
    if len({len(r) for r in grid}) != 1:
        raise ValueError("a block of patches must be rectangular")
    if len(grid) == 1 and len(grid[0]) == 1:
        return grid[0][0]
    first = grid[0][0]
    p, q = first.degree
    if any(s.degree != (p, q) for r in grid for s in r):
        raise ValueError("joined patches must have the same degree")
    rows = []
    for i, r in enumerate(grid):
        nets = [s.control_points[(1 if i else 0):, (1 if j else 0):] for j, s in enumerate(r)]
        wts = [s.weights[(1 if i else 0):, (1 if j else 0):] for j, s in enumerate(r)]
        rows.append((np.concatenate(nets, axis=1), np.concatenate(wts, axis=1)))
    cp = np.concatenate([c for c, _ in rows], axis=0)
    w = np.concatenate([wt for _, wt in rows], axis=0)
    ku = _joined_knots([r[0].knots_u for r in grid], p)
    kv = _joined_knots([s.knots_v for s in grid[0]], q)
    rational = any(s.is_rational for r in grid for s in r)
    name = joined_name([s.name for r in grid for s in r])
    return Surface(name, (p, q), cp, w, ku, kv, kind="nurbs" if rational else "bspline",
                   units=first.units)


def joined_name(names) -> str:
    """The name of patches ``names`` joined: ``a+b+c``; longer than ``MAX_JOINED_NAME``
    bytes, ``a+N more+z``; still longer, ``N joined patches <hash>``."""
    full = JOIN_SEPARATOR.join(names)
    if len(full.encode()) <= MAX_JOINED_NAME:
        return full
    short = f"{names[0]}{JOIN_SEPARATOR}{len(names) - 2} more{JOIN_SEPARATOR}{names[-1]}"
    if len(short.encode()) <= MAX_JOINED_NAME:
        return short
    return f"{len(names)} joined patches {hashlib.sha1(full.encode()).hexdigest()[:12]}"


def member_at(names, uv) -> list[str]:
    """The member patches of a joined surface at parameters ``uv (k, 2)``, each once, in
    the order first met: ``names[i][j]`` the block's names (:func:`patch_blocks`)."""
    names = [list(r) for r in names]
    gu, gv = len(names), len(names[0])
    uv = np.asarray(uv, float).reshape(-1, 2)
    i = np.clip(np.floor(uv[:, 0]).astype(int), 0, gu - 1)
    j = np.clip(np.floor(uv[:, 1]).astype(int), 0, gv - 1)
    cells, first = np.unique(i * gv + j, return_index=True)
    return [names[c // gv][c % gv] for c in cells[np.argsort(first)]]


def _chains(order, after, before):
    """Maximal chains of ``order`` along the links ``after[x] = y``; a cycle starts at its
    first member in ``order``."""
    seen, out = set(), []
    for n in order:
        if n in seen:
            continue
        start = n
        while True:
            prev = before.get(start)
            if prev == n:                   # a cycle: it starts at n
                start = n
                break
            if prev is None or prev in seen:
                break
            start = prev
        chain = [start]
        seen.add(start)
        while (nxt := after.get(chain[-1])) is not None and nxt not in seen:
            chain.append(nxt)
            seen.add(nxt)
        out.append(chain)
    return out


def _links(surfaces, axis):
    """``after[a] = b`` where ``a`` joins exactly one ``b`` along ``axis`` and ``b`` is
    joined by ``a`` only (an edge shared by three patches joins none)."""
    ax = 0 if axis == "u" else 1
    found = {}
    # candidates first: the edges' end points (cheap, all pairs at once), then :func:`joins`
    far = np.array([np.take(s.control_points, -1, axis=ax)[[0, -1]] for s in surfaces])
    near = np.array([np.take(s.control_points, 0, axis=ax)[[0, -1]] for s in surfaces])
    size = np.array([_size(s) for s in surfaces])
    gap = np.abs(far[:, None] - near[None, :]).max(axis=(2, 3))
    close = gap <= JOIN_POINT_TOL * np.maximum(size[:, None], size[None, :])
    for i, j in zip(*np.nonzero(close), strict=True):
        a, b = surfaces[i], surfaces[j]
        if i != j and joins(a, b, axis):
            found.setdefault(a.name, []).append(b.name)
    after = {a: bs[0] for a, bs in found.items() if len(bs) == 1}
    targets = list(after.values())
    after = {a: b for a, b in after.items() if targets.count(b) == 1}
    return after, {b: a for a, b in after.items()}


def _rotations(chain, cyclic):
    if not cyclic:
        return [chain]
    return [chain[k:] + chain[:k] for k in range(len(chain))]


def patch_blocks(surfaces, running: str) -> list[list[list[str]]]:
    """Group patches into blocks that join into one surface each (module docstring).

    Parameters
    ----------
    surfaces : sequence of Surface
        The patches to machine, in the user's order.
    running : {'u', 'v'}
        The parameter the passes run along.

    Returns
    -------
    list of blocks
        Each block ``names[i][j]`` (``i`` along u) for :func:`join`; a patch that joins
        none is a block of its own; blocks in the order of their first member.
    """
    stepping = "u" if running == "v" else "v"
    order = [s.name for s in surfaces]
    run_after, run_before = _links(surfaces, running)
    step_after, _ = _links(surfaces, stepping)
    chains = _chains(order, run_after, run_before)
    cyclic = {tuple(c): len(c) > 1 and run_after.get(c[-1]) == c[0] for c in chains}
    # chains stacked along the step-over direction
    by_first = {}
    for c in chains:
        for r in _rotations(c, cyclic[tuple(c)]):
            by_first[r[0]] = (tuple(c), r)
    after, before = {}, {}
    for c in chains:
        nb = step_after.get(c[0])
        if nb is None or nb not in by_first:
            continue
        key, rot = by_first[nb]
        if key == tuple(c) or len(rot) != len(c):
            continue
        if all(step_after.get(x) == y for x, y in zip(c, rot, strict=True)):
            after[tuple(c)] = key
            before[key] = tuple(c)
    stacks = _chains([tuple(c) for c in chains], after, before)
    blocks = []
    for stack in stacks:
        rows = [list(stack[0])]
        for _ in stack[1:]:
            rows.append([step_after[x] for x in rows[-1]])
        blocks.append(rows if stepping == "u" else [list(col) for col in zip(*rows, strict=True)])
    return blocks
