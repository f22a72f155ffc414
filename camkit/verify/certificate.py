"""Certified motions: a guaranteed upper bound on gouge and collision over the whole motion.

Sampled checks (:mod:`camkit.verify.interference`) look at poses; between them they hope.
Here nothing is sampled. Under a rational motion (Eqs. 6-7) the homogeneous image of a
cutter-frame point ``X`` is ``sum_k B_k^{2n}(t) [H_k] X``; the cutter's boundary parts
are rational patches of degree ``(1, 2)`` in the cutter frame (a radius or height line
times a quarter of the exact rational circle), so each part swept over a motion segment
is a rational Bezier volume of degree ``(2n, 1, 2)`` whose homogeneous control points
are ``[H_k] X_ab``. Its weights ``[H_k]_44 w_b`` are made positive by de Casteljau
halving in ``t`` (they converge to ``|q(t)|^2 w_b > 0``); then every point of the swept
part lies in the convex hull of the Cartesian control points. The design surface is its
rational Bezier patches (:mod:`camkit.geometry.bezier_patches`), each with the Bernstein
net of its normal field, so each piece also has a cone holding all its normals.

**What is bounded.** A cutter point ``p`` is ``delta`` deep in the part when ``p = q -
delta n(q)`` for a surface point ``q`` with tool-side unit normal ``n(q)`` (a foot point
of ``p``, as the sampled checks' projection finds it; up to the
``EDGE_TANGENTIAL_FRACTION`` slack with which they accept a foot on the patch edge). For
a cutter piece ``D`` and a surface piece ``S`` whose normal cone has axis ``a``, half
angle ``beta`` and ``c = cos beta > 0``: ``a . (q - p) = delta a . n >= delta c``, so

    delta <= (max_S a . q - min_D a . p) / c = Delta(D, S),

and along any ``e`` perpendicular to ``a``, ``|e . (p - q)| <= delta sin beta``: a pair
whose extents along ``e`` are further apart than ``Delta sin beta`` has no such point.
Within that window across ``a``, the cutter piece also lies in a slab ``|m . p - d| <=
w`` (``m`` the least direction of its control points), which puts a plane under it over
the window: ``a . p >= (d - w - max_window(m_1 x + m_2 y)) / m_0`` in the pair's frame
(where ``m_0 = m . a`` is not small), a tighter ``min_D a . p`` for a tilted flat piece.
Every foot point lies on some surface piece and every cutter point on some cutter
piece, so the largest ``Delta`` over the pairs not ruled out bounds the depth of every
point of the swept part. Undecided pairs (``Delta`` above what is already known to be
reached plus ``resolution``, or above the limit) are split (de Casteljau, exact): first
whichever piece is more than ``LOCALITY`` times as wide across, else the one that adds
more to the bound (the surface piece's thickness along ``a``, the cutter piece's slab
thickness), each halved once and shared by all its pairs. Meanwhile the centres and
lowest corners of the worst undecided cutter pieces are measured exactly (the motion's
pose, the sampled checks' signed distance): the deepest such point is a witness, and
once it is beyond the limit the motion is not certified (the refinement then goes on
only until the bound is within twice the witness's depth plus ``resolution``: a figure
of the gouge, not of the first hulls).

``gouge_bound`` covers the bottom face and the side up to the sampled checks' lowest
side circle (``InterferenceChecker.side_z_min``: the region the rim stands for);
``collision_bound`` the rest of the side and the top face (with a holder, its boundary
instead of the top face). Both are depths of points of
the cutter's boundary, as the sampled checks measure them. Not bounded here: design
material inside the cutter solid that no boundary point is deep in, i.e. the surface's
own open edge reaching into the cutter, or a thin feature the cutter swallows whole
between open edges (the sampled edge check, :meth:`InterferenceChecker._edge_intrusion`,
and the FCL scene's surface points inside the cutter cover those).

**Floating point.** Every comparison is widened by ``FP_MARGIN_ULPS`` units in the last
place of the scene's largest coordinate: de Casteljau steps are convex combinations
(each off by at most a few ulps of the coordinates), and fewer than ``CERT_MAX_LEVELS``
of them, each of at most ``2n`` steps (and one division and product by the weights: the
cutter pieces keep Cartesian points and weights, not homogeneous nets), stand between
the input and any hull.

See ``docs/certificate.md``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from camkit.cutter import FlatEndCutter
from camkit.errors import InfeasibleError, MotionError
from camkit.geometry.bezier_patches import bezier_patches, creases, normal_net
from camkit.geometry.surface import Surface
from camkit.motion.bezier import de_casteljau_split
from camkit.motion.rational_motion import RationalMotion
from camkit.verify.distance import EDGE_TANGENTIAL_FRACTION, SurfaceDistance

__all__ = ["Certificate", "Witness", "certify_motion", "CERT_RESOLUTION_FRACTION"]

#: Refinement stops where a pair's bound is within this fraction of the limit above the
#: deepest point already found (the bound's tightness).
CERT_RESOLUTION_FRACTION = 0.25
#: Surface pieces are split before pairing until their normal cones are narrower than this.
CONE_MAX_HALF_ANGLE_DEG = 60.0
#: Halvings of a surface piece at most while its normal cone is too wide.
CONE_MAX_SPLITS = 16
#: Splitting rounds at most.
CERT_MAX_LEVELS = 64
#: Live (cutter piece, surface piece) pairs at most in one round; more: undecided.
CERT_MAX_PAIRS = 600_000
#: Pairs examined in all rounds at most (per group of cutter parts); more: undecided.
CERT_MAX_TOTAL_PAIRS = 4_000_000
#: Pairs evaluated at once (temporaries of about 1 kB a pair).
PAIR_BLOCK = 16384
#: Undecided cutter pieces whose centres are measured per round, the worst first.
WITNESS_PIECES = 256
#: Floating-point margin in ulps of the scene's largest coordinate (module notes).
FP_MARGIN_ULPS = 4096
#: A motion with a witness beyond the limit is refined until its bound is within this
#: fraction of the witness's depth above it (plus the resolution).
NOT_CERTIFIED_SLACK = 1.0
#: Motion segments certified at a time (each chunk with its own pools of pieces): the
#: pools set the helper's memory (case C of bench/speed.py: 117 MB peak RSS at 8 against
#: 172 MB at 16, the same bounds, about 18 % more time off the run's critical path).
CERT_CHUNK_SEGMENTS = 8
#: The surface pieces split for one chunk are kept for the next until they hold more
#: than this many bytes (then the next starts from the roots again): the same bounds
#: either way. Kept for every chunk, case C of bench/speed.py held 49 MB at its end
#: (16k pieces; its helper's peak 16 MB higher); with this cap it starts again after
#: four of its seven chunks, 12-20 MB each. The A and B certificates: 1.16x and 1.11x
#: (with the halving measure computed only for pieces split, :func:`_halving_measure`).
SURFACE_POOL_MAX_BYTES = 16 * 2**20
#: Once the deepest point found is within the resolution of the limit (so that it no
#: longer moves the threshold), the witness search runs every this many levels only.
PROBE_STRIDE = 4
#: A Bezier weight counts as positive above this fraction of the segment's largest.
MIN_WEIGHT_FRACTION = 1e-9
#: Halvings in ``t`` at most while a segment's weights are not all positive.
MAX_WEIGHT_SPLITS = 16
#: Normal-net coefficients shorter than this fraction of the longest are left out of a
#: piece's cone (they add nothing to a non-negative combination).
ZERO_NORMAL_FRACTION = 1e-12

#: A piece more than this many times as wide across as its partner is halved first.
LOCALITY = 2.0
#: The window bound of a pair uses the cutter piece's slab only where the slab's normal
#: is at least this close to the surface piece's axis (the bound divides by it).
MIN_SLAB_COSINE = 0.1
#: Piece pools start with room for ``POOL_GROWTH`` times their first pieces plus
#: ``POOL_MIN_CAPACITY``, and grow by ``POOL_GROWTH`` when full.
POOL_GROWTH = 4
POOL_MIN_CAPACITY = 4096
#: A surface piece whose normal cone is wider than this (degrees) is halved across the
#: direction in which its normals turn most (a crease's fan), not by its thickness.
FAN_SPLIT_DEG = 5.0
#: A surface piece thinner along its axis than this fraction of its control legs is
#: halved across its longer side instead.
FLAT_FRACTION = 1e-6

_SQRT_HALF = np.sqrt(0.5)


@dataclass(frozen=True)
class Witness:
    """A concrete point of the motion beyond the limit.

    Attributes
    ----------
    x : float
        Motion parameter of the pose.
    cutter_point : (3,) tuple
        The point in the cutter frame.
    point : (3,) tuple
        Its workpiece position at ``x``.
    depth : float
        Its depth below the design surface (the sampled checks' signed distance).
    uv : (2,) tuple
        Its foot point's surface parameters.
    """

    x: float
    cutter_point: tuple
    point: tuple
    depth: float
    uv: tuple


@dataclass(frozen=True)
class Bound:
    """What the refinement proved for one group of cutter parts.

    Attributes
    ----------
    bound : float
        Upper bound of the depth of every point of the parts over the whole motion.
    found : float
        Deepest depth actually measured (a lower bound of the true maximum).
    witness : Witness or None
        The point of ``found`` when it exceeds the limit.
    worst_x : float or None
        Motion parameter of the worst undecided piece (where to look when undecided).
    pairs : int
        Pairs of pieces examined.
    decided : bool
        False when the refinement ran out of rounds or pairs.
    """

    bound: float
    found: float
    witness: Witness | None
    worst_x: float | None
    pairs: int
    decided: bool


@dataclass(frozen=True)
class Certificate:
    """A pass's certificate.

    Attributes
    ----------
    certified : bool
        Both bounds within ``limit``.
    gouge_bound, collision_bound : float
        Upper bounds (model units) of the bottom's depth and the side's and top's depth in
        the part over the whole continuous motion (module notes; margins included).
    gouge_found, collision_found : float
        Deepest depths measured at pieces' centres (lower bounds of the true maxima).
    limit : float
    pieces : int
        Pairs of (cutter piece, surface piece) examined.
    seconds : float
    witness : Witness or None
        A point beyond the limit, when one was found.
    worst_x : float or None
        Where the bound is worst (the witness's ``x`` when there is one).
    decided : bool
        False when the refinement stopped on its budget before deciding.
    margin : float
        The floating-point margin included in the bounds.
    """

    certified: bool
    gouge_bound: float
    collision_bound: float
    gouge_found: float
    collision_found: float
    limit: float
    pieces: int
    seconds: float
    witness: Witness | None
    worst_x: float | None
    decided: bool
    margin: float

    def as_dict(self) -> dict:
        """The ``summary.json`` record (FORMATS.md section 10)."""
        w = self.witness
        return {"certified": bool(self.certified), "gouge_bound": float(self.gouge_bound),
                "collision_bound": float(self.collision_bound),
                "gouge_found": float(self.gouge_found),
                "collision_found": float(self.collision_found), "limit": float(self.limit),
                "pieces": int(self.pieces), "seconds": float(self.seconds),
                "decided": bool(self.decided), "margin": float(self.margin),
                "worst_x": None if self.worst_x is None else float(self.worst_x),
                "witness": None if w is None else {
                    "x": w.x, "cutter_point": list(w.cutter_point), "point": list(w.point),
                    "depth": w.depth, "uv": list(w.uv)}}


# ---------------------------------------------------------------------------- cutter parts
def _arc_nets(radius: float, z: float) -> np.ndarray:
    """The circle of ``radius`` at height ``z`` as four exact rational quarter arcs:
    homogeneous control points ``(4, 3, 4)``."""
    out = np.zeros((4, 3, 4))
    for j in range(4):
        a0, a1 = j * np.pi / 2, (j + 1) * np.pi / 2
        am = 0.5 * (a0 + a1)
        out[j, 0] = (radius * np.cos(a0), radius * np.sin(a0), z, 1.0)
        # middle point at r / cos(45 deg), weight cos(45 deg): homogeneous (r cos am, r sin am)
        out[j, 1] = (radius * np.cos(am), radius * np.sin(am), z * _SQRT_HALF, _SQRT_HALF)
        out[j, 2] = (radius * np.cos(a1), radius * np.sin(a1), z, 1.0)
    return out


def _centre_nets(z: float) -> np.ndarray:
    """The point ``(0, 0, z)`` with the quarter arcs' weights: ``(4, 3, 4)``."""
    w = np.array([1.0, _SQRT_HALF, 1.0])
    out = np.zeros((4, 3, 4))
    out[:, :, 2] = z * w
    out[:, :, 3] = w
    return out


def cutter_parts(cutter: FlatEndCutter, z_split: float):
    """The boundary of the cutter as rational patches of degree ``(1, 2)`` in its frame.

    Returns
    -------
    bottom, top : (k, 2, 3, 4) ndarray
        Homogeneous nets, first index the radius / height line, second the arc: ``bottom``
        the face and the side up to ``z_split``, ``top`` the side above it and the top face
        (with a holder: its bottom annulus, its side and its top face instead of the
        cutter's top face; the boundary of the whole tool).
    """
    r, length = cutter.radius, cutter.length
    rim, low, high = _arc_nets(r, 0.0), _arc_nets(r, z_split), _arc_nets(r, length)
    face = np.stack([_centre_nets(0.0), rim], axis=1)
    band = np.stack([rim, low], axis=1)
    side = np.stack([low, high], axis=1)
    h = cutter.holder
    if h is None:
        lid = np.stack([_centre_nets(length), high], axis=1)
        return np.concatenate([face, band]), np.concatenate([side, lid])
    base, top = _arc_nets(h.radius, length), _arc_nets(h.top_radius, length + h.length)
    annulus = np.stack([high, base], axis=1)
    wall = np.stack([base, top], axis=1)
    lid = np.stack([_centre_nets(length + h.length), top], axis=1)
    return np.concatenate([face, band]), np.concatenate([side, annulus, wall, lid])


# ---------------------------------------------------------------------------- motion pieces
def _positive_segments(motion: RationalMotion):
    """``[H_k]`` of every motion segment, halved in ``t`` until its weights are positive.

    Returns
    -------
    h : (m, 2n + 1, 4, 4) ndarray
    x : (m, 2) ndarray
        Global parameter ranges of the pieces.
    """
    hs, xs = [], []
    h_all = motion.h_controls()
    shape = h_all.shape[1:]
    for i in range(motion.n_segments):  # per segment: L is small, the splits are recursive
        stack = [(h_all[i], float(motion.knots[i]), float(motion.knots[i + 1]), 0)]
        while stack:
            h, x0, x1, depth = stack.pop()
            w = h[:, 3, 3]
            if np.all(w > MIN_WEIGHT_FRACTION * np.abs(w).max()):
                hs.append(h)
                xs.append((x0, x1))
                continue
            if depth >= MAX_WEIGHT_SPLITS:
                raise MotionError(f"motion weights on [{x0:.6g}, {x1:.6g}] stay non-positive "
                                  f"after {MAX_WEIGHT_SPLITS} halvings: the motion is "
                                  "near-singular there")
            left, right = de_casteljau_split(h.reshape(shape[0], 16), 0.5)
            xm = 0.5 * (x0 + x1)
            stack += [(right.reshape(shape), xm, x1, depth + 1),
                      (left.reshape(shape), x0, xm, depth + 1)]
    order = np.argsort([x[0] for x in xs])
    return np.stack(hs)[order], np.array(xs)[order]


def _halving(n):
    """Matrix of shape ``(2 (n + 1), n + 1)``: the de Casteljau halves at 1/2 of a
    degree-``n`` Bezier polygon ``P`` are the two halves of ``M P`` (``L_ij = C(i, j) /
    2^i`` on top, its mirror below)."""
    from math import comb

    left = np.array([[comb(i, j) / 2.0 ** i if j <= i else 0.0 for j in range(n + 1)]
                     for i in range(n + 1)])
    return np.concatenate([left, left[::-1, ::-1]])


_HALVINGS = {n: _halving(n) for n in range(1, 25)}


def _split(nets, axis):
    """De Casteljau halves of nets along ``axis`` (an axis of each net, counted from 1):
    one matrix product for both (exact up to rounding, as de Casteljau's steps)."""
    shape, n = nets.shape, nets.shape[axis]
    rows = int(np.prod(shape[:axis]))
    both = np.matmul(_HALVINGS[n - 1], nets.reshape(rows, n, -1))       # (rows, 2n, rest)
    both = both.reshape(shape[:axis] + (2 * n,) + shape[axis + 1:])
    index = [slice(None)] * len(shape)
    index[axis] = slice(0, n)
    left = both[tuple(index)]
    index[axis] = slice(n, 2 * n)
    return left, both[tuple(index)]


def _group_split(nets, axes, n_axes):
    """Halves of ``nets`` with each net split along its own ``axes[i]`` (1-based)."""
    left, right = np.empty_like(nets), np.empty_like(nets)
    for ax in range(1, n_axes + 1):  # over the few parametric directions
        sel = np.flatnonzero(axes == ax)
        if sel.size:
            left[sel], right[sel] = _split(nets[sel], ax)
    return left, right


def _thickest(flat_t, axis, shape):
    """Net direction (1: motion, 2: line, 3: arc) along which each cutter piece's control
    points ``(m, 3, K)`` spread most along its ``axis (m, 3)``."""
    h = np.matmul(axis[:, None, :], flat_t)[:, 0].reshape((-1,) + tuple(shape))
    # the spread along each direction with elementwise maxima over its few rows (much
    # cheaper than strided reductions)
    spread = np.empty((len(h), 3))
    for ax in range(3):
        rows = np.moveaxis(h, ax + 1, 0)
        top, bot = rows[0].copy(), rows[0].copy()
        for r in rows[1:]:
            np.maximum(top, r, out=top)
            np.minimum(bot, r, out=bot)
        spread[:, ax] = (top - bot).reshape(len(h), -1).max(axis=1)
    return np.argmax(spread, axis=1) + 1


def _halve_boxes(box, axes, n_axes):
    """Parameter boxes ``(m, 2 n_axes)`` of the halves along ``axes`` (1-based)."""
    left, right = box.copy(), box.copy()
    for ax in range(1, n_axes + 1):
        sel = axes == ax
        lo, hi = 2 * (ax - 1), 2 * (ax - 1) + 1
        mid = 0.5 * (box[sel, lo] + box[sel, hi])
        left[sel, hi] = mid
        right[sel, lo] = mid
    return np.concatenate([left, right])


def _cutter_halves(pool, todo, axes) -> dict:
    """Arrays of the halves of cutter pieces ``todo`` along ``axes`` (1: motion, 2: line,
    3: arc): left halves, then right."""
    left, right = _group_split(_homogeneous(pool.flat_t[todo], pool.weight[todo]), axes, 3)
    part = pool.part[todo]
    near = pool.nearest[todo]
    return _cutter_arrays(np.concatenate([left, right]), _halve_boxes(pool.box[todo], axes, 3),
                          np.concatenate([part, part]), np.concatenate([near, near]))


def _surface_halves(pool, todo) -> dict:
    """Arrays of the halves of surface pieces ``todo`` (net and normal net alike), along
    the direction :func:`_halving_measure` picks."""
    axes = np.argmax(_halving_measure(pool.nets[todo], pool.normals[todo], pool.thick[todo],
                                      pool.cos[todo]), axis=1) + 1
    left, right = _group_split(pool.nets[todo], axes, 2)
    nl, nr = _group_split(pool.normals[todo], axes, 2)
    return _surface_arrays(np.concatenate([left, right]), np.concatenate([nl, nr]),
                           _halve_boxes(pool.box[todo], axes, 2), pool.side, pool.domain)


def _cones(normals, side):
    """Cone of each piece's normals: unit axes ``(m, 3)`` and ``cos beta`` ``(m,)``
    (``-1`` where the cone is not narrower than a half space)."""
    n = side * normals.reshape(len(normals), -1, 3)
    length = np.linalg.norm(n, axis=2)
    keep = length > ZERO_NORMAL_FRACTION * length.max(axis=1, keepdims=True)
    unit = np.where(keep[..., None], n / np.where(keep, length, 1.0)[..., None], 0.0)
    axis = unit.sum(axis=1)
    norm = np.linalg.norm(axis, axis=1)
    ok = norm > 0
    axis = np.where(ok[:, None], axis / np.where(ok, norm, 1.0)[:, None], np.array([0.0, 0.0, 1.0]))
    cos = np.where(keep, np.einsum("mkc,mc->mk", unit, axis), 1.0).min(axis=1)
    return axis, np.where(ok & keep.any(axis=1), cos, -1.0)


def _frames(axis):
    """Two unit vectors perpendicular to each axis ``(m, 3)`` and to each other."""
    helper = np.where(np.abs(axis[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    e1 = np.cross(axis, helper)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(axis, e1)


def _surface_arrays(nets, normals, box, side, domain) -> dict:
    """Surface pieces with what the pair tests need of them, one row per piece:
    ``nets, normals, box``; ``dirs (m, 3, 3)`` (the cone axis and two directions across
    it); ``lo, hi (m, 3)`` (the net's extents along them); ``cos (m,)`` (of the cone's
    half angle); ``c_eff, s_eff (m,)`` (its cosine and sine with the edge slack); ``thick
    (m, 2)`` (the net's thickness along the axis across ``u`` and ``v``: where to halve
    it, :func:`_halving_measure`); ``root (m,)`` (False: a half of another piece)."""
    cart = nets[..., :3] / nets[..., 3:]
    flat = cart.reshape(len(cart), -1, 3)
    axis, cos = _cones(normals, side)
    e1, e2 = _frames(axis)
    dirs = np.stack([axis, e1, e2], axis=1)
    h = np.matmul(dirs, flat.transpose(0, 2, 1))                           # (m, 3, K)
    ha = h[:, 0].reshape(cart.shape[:3])
    thick = np.stack([np.ptp(ha, axis=ax).max(axis=1) for ax in (1, 2)], axis=1)
    # a foot on the patch edge is accepted by the sampled checks with a tangential offset
    # up to EDGE_TANGENTIAL_FRACTION of the distance: pieces on the edge allow it
    (u0, u1), (v0, v1) = domain
    on_edge = (box[:, 0] <= u0) | (box[:, 1] >= u1) | (box[:, 2] <= v0) | (box[:, 3] >= v1)
    slack = np.where(on_edge, 2.0 * EDGE_TANGENTIAL_FRACTION, 0.0)
    return {"nets": nets, "normals": normals, "box": box, "dirs": dirs, "lo": h.min(axis=2),
            "hi": h.max(axis=2), "cos": cos, "c_eff": cos - slack,
            "s_eff": np.sqrt(np.clip(1.0 - cos ** 2, 0.0, 1.0)) + slack, "thick": thick,
            "root": np.zeros(len(nets), bool)}


def _halving_measure(nets, normals, thick, cos):
    """How much halving each surface piece across ``u`` or ``v`` gains: ``(m, 2)``, the
    larger is the direction to halve it in. The net's thickness along the cone axis, or,
    for a flat piece, its longer legs (so that it also shrinks off the patch edge); but
    a piece whose normals fan widely (a crease) is halved across the fan. Computed only
    for the pieces that are split (about half of those made)."""
    cart = nets[..., :3] / nets[..., 3:]
    legs = [np.linalg.norm(np.diff(cart, axis=ax), axis=-1).max(axis=(1, 2)) for ax in (1, 2)]
    var = np.stack([np.maximum(thick[:, i], FLAT_FRACTION * legs[i]) for i in (0, 1)], axis=1)
    unit = normals / np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-300)
    fan = np.stack([np.linalg.norm(np.diff(unit, axis=ax), axis=-1).max(axis=(1, 2))
                    for ax in (1, 2)], axis=1)
    return np.where((cos < np.cos(np.deg2rad(FAN_SPLIT_DEG)))[:, None], fan, var)


def _surface_pool(surface: Surface, side: float) -> _Pool:
    """The surface's Bezier patches, split until every normal cone is narrower than
    ``CONE_MAX_HALF_ANGLE_DEG``; those pieces are the roots of the pool."""
    bp = bezier_patches(surface)
    normals = normal_net(bp.nets)
    c_nets, c_normals, c_boxes = creases(surface, bp, normals)
    pool = _Pool(_surface_arrays(np.concatenate([bp.nets, c_nets]),
                                 np.concatenate([normals, c_normals]),
                                 np.concatenate([bp.boxes, c_boxes]), side, surface.domain))
    pool.side, pool.domain = side, surface.domain
    cos_min = np.cos(np.deg2rad(CONE_MAX_HALF_ANGLE_DEG))
    ids = np.arange(pool.n)
    for _ in range(CONE_MAX_SPLITS):
        wide = pool.cos[ids] < cos_min
        pool.root[ids[~wide]] = True
        if not wide.any():
            return pool
        left, right = pool.halves(ids[wide], lambda todo: _surface_halves(pool, todo))
        ids = np.concatenate([left, right])
    u0, u1, v0, v1 = pool.box[ids[pool.cos[ids] < cos_min][0]]
    raise InfeasibleError(
        f"surface '{surface.name}': its normals cannot be bounded near (u, v) = "
        f"({0.5 * (u0 + u1):.6g}, {0.5 * (v0 + v1):.6g}) after {CONE_MAX_SPLITS} halvings "
        "(the patch is degenerate there): no certificate")


def _evaluate_parts(part_nets, part, s, a):
    """Cutter-frame points of parts ``part (k,)`` at line / arc parameters ``(k,)``."""
    net = part_nets[part]                                                  # (k, 2, 3, 4)
    bs = np.stack([1.0 - s, s], axis=1)
    ba = np.stack([(1.0 - a) ** 2, 2.0 * a * (1.0 - a), a ** 2], axis=1)
    h = np.einsum("ki,kj,kijc->kc", bs, ba, net)
    return h[:, :3] / h[:, 3:]


def _least_axes(cov):
    """Unit eigenvectors ``(m, 3)`` of the least eigenvalues of symmetric ``cov (m, 3, 3)``.

    The eigenvalue in closed form (the trigonometric solution of the characteristic cubic),
    the vector as the longest cross product of two rows of ``cov - lambda I``; where those
    all vanish (a repeated least eigenvalue) ``numpy.linalg.eigh`` decides. Any unit
    vector gives a sound slab (its width is measured on the points); this one is the
    thinnest, and about three times cheaper than ``eigh`` on many small matrices.
    """
    q = np.trace(cov, axis1=1, axis2=2) / 3.0
    a = cov - q[:, None, None] * np.eye(3)
    p = np.sqrt((a ** 2).sum(axis=(1, 2)) / 6.0)
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = (
        (a[:, i, 0], a[:, i, 1], a[:, i, 2]) for i in range(3))
    det = a00 * (a11 * a22 - a12 * a21) - a01 * (a10 * a22 - a12 * a20) + a02 * (a10 * a21 - a11 * a20)
    ps = np.where(p > 0.0, p, 1.0)
    phi = np.arccos(np.clip(0.5 * det / ps ** 3, -1.0, 1.0)) / 3.0
    mu = 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)          # least eigenvalue of cov, less q
    r0, r1, r2 = a[:, 0].copy(), a[:, 1].copy(), a[:, 2].copy()
    r0[:, 0] -= mu
    r1[:, 1] -= mu
    r2[:, 2] -= mu

    def cross(x, y):
        return np.stack([x[:, 1] * y[:, 2] - x[:, 2] * y[:, 1], x[:, 2] * y[:, 0] - x[:, 0] * y[:, 2],
                         x[:, 0] * y[:, 1] - x[:, 1] * y[:, 0]], axis=1)

    cands = np.stack([cross(r0, r1), cross(r0, r2), cross(r1, r2)], axis=1)  # (m, 3, 3)
    length = np.sqrt((cands ** 2).sum(axis=2))
    best = np.argmax(length, axis=1)
    rows = np.arange(len(cov))
    top = length[rows, best]
    out = cands[rows, best] / np.where(top > 0.0, top, 1.0)[:, None]
    weak = top <= 1e-6 * np.maximum(q, 1e-300) ** 2
    if weak.any():
        out[weak] = np.linalg.eigh(cov[weak])[1][:, :, 0]
    return out


def _slabs(flat_t):
    """The thinnest-fitting slab of each piece's control points ``(m, 3, K)``: unit
    normals ``(m, 3)`` (the covariance's least direction), mid-plane offsets ``(m,)`` and
    half-widths ``(m,)``; the hull, and so the piece, lies in ``|n . p - d| <= w``."""
    d = flat_t - flat_t.mean(axis=2, keepdims=True)
    normals = _least_axes(np.matmul(d, d.transpose(0, 2, 1)))
    h = np.matmul(normals[:, None, :], flat_t)[:, 0]
    lo, hi = h.min(axis=1), h.max(axis=1)
    return normals, 0.5 * (lo + hi), 0.5 * (hi - lo)


def _probe_points(pool, cand, axis, shape, part_nets):
    """Where to measure cutter pieces ``cand``: the centre of each and its corner lowest
    along ``axis (k, 3)`` (corners of a Bezier volume lie on it).

    Returns
    -------
    x : (2k,) ndarray
        Motion parameters.
    local : (2k, 3) ndarray
        Cutter-frame points.
    """
    b = pool.box[cand]
    h = np.einsum("mck,mc->mk", pool.flat_t[cand], axis).reshape((-1,) + tuple(shape))
    corners = h[:, [0, -1]][:, :, [0, -1]][:, :, :, [0, -1]].reshape(len(h), 8)
    k = np.argmin(corners, axis=1)
    f = np.concatenate([np.full((len(b), 3), 0.5),
                        np.stack([(k >> 2) & 1, (k >> 1) & 1, k & 1], axis=1).astype(float)])
    bb = np.concatenate([b, b])
    at = bb[:, 0::2] + f * (bb[:, 1::2] - bb[:, 0::2])
    part = np.concatenate([pool.part[cand], pool.part[cand]])
    return at[:, 0], _evaluate_parts(part_nets, part, at[:, 1], at[:, 2])


class _Pool:
    """Pieces in growable arrays, each split at most once (its two halves memoised), so
    that pairs sharing a piece share its halves.

    ``arrays`` maps names to arrays with one row per piece; ``left`` / ``right`` hold the
    children's indices (``-1``: not split yet).
    """

    def __init__(self, arrays: dict):
        self.n = n = len(next(iter(arrays.values())))
        cap = POOL_GROWTH * n + POOL_MIN_CAPACITY
        self.arrays = {}
        for k, v in arrays.items():
            self.arrays[k] = np.empty((cap,) + np.shape(v)[1:], np.asarray(v).dtype)
            self.arrays[k][:n] = v
        self.left = np.full(cap, -1)
        self.right = np.full(cap, -1)

    def __getattr__(self, name):
        try:
            return self.__dict__["arrays"][name][:self.__dict__["n"]]
        except KeyError:
            raise AttributeError(name) from None

    def _append(self, arrays: dict) -> np.ndarray:
        k = len(next(iter(arrays.values())))
        need = self.n + k
        cap = len(self.left)
        if need > cap:  # grow by doubling: amortised copies
            new_cap = max(need, POOL_GROWTH * cap)
            for name, v in self.arrays.items():
                grown = np.empty((new_cap,) + v.shape[1:], v.dtype)
                grown[:self.n] = v[:self.n]
                self.arrays[name] = grown
            for name in ("left", "right"):
                grown = np.full(new_cap, -1)
                grown[:self.n] = getattr(self, name)[:self.n]
                setattr(self, name, grown)
        for name, v in arrays.items():
            self.arrays[name][self.n:need] = v
        ids = np.arange(self.n, need)
        self.n = need
        return ids

    @property
    def nbytes(self) -> int:
        """Bytes the pool's pieces hold."""
        return sum(v[:self.n].nbytes for v in self.arrays.values()) + 16 * self.n

    def fresh(self) -> _Pool:
        """A new pool of this one's root pieces only (no halves), other attributes kept."""
        ids = np.flatnonzero(self.root)
        pool = _Pool({k: v[:self.n][ids] for k, v in self.arrays.items()})
        for k, v in self.__dict__.items():
            if k not in ("arrays", "n", "left", "right"):
                setattr(pool, k, v)
        return pool

    def halves(self, ids, make):
        """Children ``(left, right)`` of pieces ``ids``; ``make(todo)`` gives the arrays
        of the halves of pieces not split before (left halves, then right)."""
        todo = ids[self.left[ids] < 0]
        if todo.size:
            new = self._append(make(todo))
            self.left[todo], self.right[todo] = new[:todo.size], new[todo.size:]
        return self.left[ids], self.right[ids]


def _cutter_arrays(nets, box, part, nearest=None) -> dict:
    """Cutter pieces with what the pair tests need, one row per piece: the Cartesian
    control points ``flat_t (m, 3, K)`` and the weights ``weight (m, 2n + 1, 2, 3)`` (the
    homogeneous net, rebuilt for a split by :func:`_homogeneous`, is not kept: it would
    double the memory), ``box``, ``part``, the slab, ``nearest`` and ``probed``."""
    weight = nets[..., 3]
    cart = nets[..., :3] / weight[..., None]
    flat_t = np.ascontiguousarray(cart.reshape(len(cart), -1, 3).transpose(0, 2, 1))
    n, d, w = _slabs(flat_t)
    return {"weight": weight, "box": box, "part": part, "flat_t": flat_t, "slab_n": n,
            "slab_d": d, "slab_w": w,
            "nearest": np.full(len(nets), np.inf) if nearest is None else nearest,
            "probed": np.zeros(len(nets), bool)}


def _homogeneous(flat_t, weight):
    """Homogeneous nets ``(m, 2n + 1, 2, 3, 4)`` of cutter pieces from their Cartesian
    control points ``(m, 3, K)`` and weights ``(m, 2n + 1, 2, 3)``."""
    cart = flat_t.transpose(0, 2, 1).reshape(weight.shape + (3,))
    return np.concatenate([cart * weight[..., None], weight[..., None]], axis=-1)


def _threshold(found, resolution, limit):
    """Where a pair is settled, per group ``(n_g,)``: within ``resolution`` of the deepest
    point found and within the limit; once a point beyond the limit is found (not
    certified), within ``NOT_CERTIFIED_SLACK`` times its depth plus ``resolution``, so
    that the bound of a gouging motion is still a figure of it."""
    return np.where(found > limit, (1.0 + NOT_CERTIFIED_SLACK) * found + resolution,
                    np.minimum(found + resolution, limit))


def _bound_parts(motion, hseg, xseg, groups, surf: _Pool, distance: SurfaceDistance,
                 limit, resolution, margin, max_pairs, found0=None) -> list[Bound]:
    """The refinement of the module notes for groups of cutter parts, one bound each.

    ``groups`` is a sequence of ``(k_g, 2, 3, 4)`` part nets (:func:`cutter_parts`); the
    groups are refined together (one pass over the levels, shared pools) but decided
    apart: each has its own deepest point, threshold, pair budget and bound. ``surf`` is
    the pool of surface pieces (:func:`_surface_pool`). ``found0 (n_g,)``: depths
    already reached elsewhere in the motion (the thresholds start from them; a group
    already beyond the limit is refined to :func:`_threshold`'s slack); ``max_pairs``
    per group, ``(n_g,)`` or a number.
    """
    part_nets = np.concatenate(groups)
    n_g = len(groups)
    part_group = np.repeat(np.arange(n_g), [len(g) for g in groups])
    m, k = len(hseg), len(part_nets)
    nets = np.einsum("skij,pabj->spkabi", hseg, part_nets).reshape(m * k, hseg.shape[1], 2, 3, 4)
    box = np.zeros((m * k, 6))
    box[:, 0] = np.repeat(xseg[:, 0], k)
    box[:, 1] = np.repeat(xseg[:, 1], k)
    box[:, 3] = box[:, 5] = 1.0
    pool = _Pool(_cutter_arrays(nets, box, np.tile(np.arange(k), m)))
    shape = nets.shape[1:4]
    roots = np.flatnonzero(surf.root)
    ia = np.repeat(np.arange(pool.n), roots.size)
    js = np.tile(roots, pool.n)
    found = np.zeros(n_g) if found0 is None else np.array(found0, float)
    settled, last = np.zeros(n_g), np.zeros(n_g)
    pairs = np.zeros(n_g, int)
    witness, worst_x = [None] * n_g, [None] * n_g
    decided, active = np.ones(n_g, bool), np.ones(n_g, bool)
    for _level in range(CERT_MAX_LEVELS):
        pairs += np.bincount(part_group[pool.part[ia]], minlength=n_g)
        flat_t, dirs, s_lo, s_hi = pool.flat_t, surf.dirs, surf.lo, surf.hi
        slab_n, slab_d, slab_w = pool.slab_n, pool.slab_d, pool.slab_w
        lat = np.empty(ia.size)
        near_lo = np.empty(ia.size)
        c_eff, s_eff = surf.c_eff, surf.s_eff
        delta = np.empty(ia.size)
        ext_a = np.empty(ia.size)
        alive = np.empty(ia.size, bool)
        for b0 in range(0, ia.size, PAIR_BLOCK):  # blocks keep the (pairs, 3, K) temporaries small
            sl = slice(b0, b0 + PAIR_BLOCK)
            a_idx, s_idx = ia[sl], js[sl]
            h = np.matmul(dirs[s_idx], flat_t[a_idx])                      # (P, 3, K)
            lo, hi = h.min(axis=2), h.max(axis=2)
            d = (s_hi[s_idx, 0] - lo[:, 0] + margin) / c_eff[s_idx]
            reach = np.maximum(d, 0.0) * s_eff[s_idx] + margin
            apart = ((lo[:, 1:] > s_hi[s_idx, 1:] + reach[:, None])
                     | (hi[:, 1:] < s_lo[s_idx, 1:] - reach[:, None])).any(axis=1)
            # the window: only cutter points within reach of the surface piece across its
            # axis matter, and over that window the piece's slab lies above a plane
            win_lo = np.maximum(lo[:, 1:], s_lo[s_idx, 1:] - reach[:, None])
            win_hi = np.minimum(hi[:, 1:], s_hi[s_idx, 1:] + reach[:, None])
            mm = np.einsum("pc,pdc->pd", slab_n[a_idx], dirs[s_idx])       # slab normal, pair frame
            sign = np.where(mm[:, 0] < 0.0, -1.0, 1.0)
            mm = mm * sign[:, None]
            flat_ok = (mm[:, 0] > MIN_SLAB_COSINE) & ~apart
            m0 = np.where(flat_ok, mm[:, 0], 1.0)
            rise = np.maximum(mm[:, 1:] * win_lo, mm[:, 1:] * win_hi).sum(axis=1)
            floor = (slab_d[a_idx] * sign - slab_w[a_idx] - rise - margin) / m0
            low = np.where(flat_ok, np.maximum(lo[:, 0], floor), lo[:, 0])
            d = (s_hi[s_idx, 0] - low + margin) / c_eff[s_idx]
            # what the cutter piece adds to the bound: its slab's thickness where the
            # window bound holds (a flat piece adds nothing), else its thickness along the axis
            ext = np.where(flat_ok, 2.0 * slab_w[a_idx] / m0, hi[:, 0] - lo[:, 0])
            lat[sl] = (hi[:, 1:] - lo[:, 1:]).max(axis=1)
            delta[sl], ext_a[sl] = d, ext
            alive[sl] = (d > 0.0) & ~apart
            # a foot on this surface piece is at least this far from the cutter piece
            gap = np.maximum(np.maximum(lo - s_hi[s_idx], s_lo[s_idx] - hi), 0.0)
            near_lo[sl] = np.sqrt((gap ** 2).sum(axis=1)) - margin
        # the nearest foot: a pair whose feet are all farther from the cutter piece than
        # a known surface point is from all of it holds no point's nearest foot (a thin
        # rib's far wall is not the foot of the points beyond it)
        alive &= near_lo <= pool.nearest[ia]
        ia, js, delta, ext_a, lat, near_lo = (v[alive] for v in (ia, js, delta, ext_a, lat, near_lo))
        grp = part_group[pool.part[ia]]
        open_ = delta > _threshold(found, resolution, limit)[grp]
        # measure the worst undecided pieces not measured before: the witness search
        stride = np.where(found + resolution >= limit, PROBE_STRIDE, 2)
        fresh = open_ & ~pool.probed[ia] & (_level % stride == 0)[grp]
        if fresh.any():
            # the most promising first: a deep bound on a piece that meets the surface
            # piece's hull (not one whose feet are all some way off)
            order = np.flatnonzero(fresh)[np.argsort(near_lo[fresh] - delta[fresh])]
            cand, first = np.unique(ia[order[:WITNESS_PIECES]], return_index=True)
            xc, local = _probe_points(pool, cand, dirs[js[order[first]], 0], shape, part_nets)
            world = motion.transform(xc, local)
            # measured from the nearest grid point; a point that is deeper than the
            # witness so far is measured again from the worst pair's surface piece (the
            # foot a narrow feature hides from the grid) and counts as deep only as far as
            # both say (a local foot on the far side of a thin wall is not the nearest)
            k = len(cand)
            deep = lambda v: np.where(np.isfinite(v), np.maximum(-v, 0.0), 0.0)  # noqa: E731
            sd, uv = distance(world)
            depth = deep(sd)
            gap = np.linalg.norm(distance.surface.evaluate(uv[:, 0], uv[:, 1]) - world, axis=1)
            probe_group = np.tile(part_group[pool.part[cand]], 2)
            again = np.flatnonzero(depth > found[probe_group])
            if again.size:
                sb = surf.box[np.tile(js[order[first]], 2)[again]]
                sd2, uv2 = distance(world[again], uv_seed=np.stack([sb[:, :2].mean(axis=1),
                                                                    sb[:, 2:].mean(axis=1)], axis=1))
                gap2 = np.linalg.norm(distance.surface.evaluate(uv2[:, 0], uv2[:, 1]) - world[again],
                                      axis=1)
                depth[again] = np.minimum(depth[again], deep(sd2))
                nearer = gap2 < gap[again]
                uv[again[nearer]] = uv2[nearer]
                gap[again] = np.minimum(gap[again], gap2)
            # each measured piece is within (its centre to a foot) + (its radius) of the
            # surface: no point of it has a nearest foot farther than that
            radius = np.linalg.norm(pool.flat_t[cand] - world[:k, :, None], axis=1).max(axis=1)
            pool.nearest[cand] = np.minimum(pool.nearest[cand],
                                            gap[:k] + radius + margin)
            pool.probed[cand] = True
            for g in range(n_g):
                in_g = np.flatnonzero(probe_group == g)
                if in_g.size and depth[in_g].max() > found[g]:
                    j = in_g[np.argmax(depth[in_g])]
                    found[g] = float(depth[j])
                    witness[g] = Witness(float(xc[j]), tuple(map(float, local[j])),
                                         tuple(map(float, world[j])), found[g],
                                         tuple(map(float, uv[j])))
            open_ = delta > _threshold(found, resolution, limit)[grp]
        for g in range(n_g):  # the worst undecided place, as the witness search orders them
            og = np.flatnonzero(open_ & (grp == g))
            if og.size:
                worst_x[g] = float(pool.box[ia[og[np.argmin(near_lo[og] - delta[og])]], :2].mean())
        # a group stops when its pairs run out (then every pair of it still open counts,
        # as in the bound below)
        np.maximum.at(settled, grp[~open_], delta[~open_])
        open_count = np.bincount(grp[open_], minlength=n_g)
        over = active & ((open_count > CERT_MAX_PAIRS) | (pairs > max_pairs))
        decided[over] = False
        if over.any():
            np.maximum.at(last, grp[open_ & over[grp]], delta[open_ & over[grp]])
            active &= ~over
        keep = open_ & active[grp]
        ia, js, delta, ext_a, lat = ia[keep], js[keep], delta[keep], ext_a[keep], lat[keep]
        open_group = grp[keep]   # of the pairs about to be split (their bounds: delta)
        if ia.size == 0:
            break
        # split the side of each open pair that is thicker along the pair's axis
        split_a = ext_a >= (s_hi[js, 0] - s_lo[js, 0]) + delta * (1.0 - c_eff[js])
        # ... but first keep the two about the same size across (a wide piece meets many)
        lat_s = (s_hi[js, 1:] - s_lo[js, 1:]).max(axis=1)
        split_a = np.where(lat > LOCALITY * lat_s, True, np.where(lat_s > LOCALITY * lat, False, split_a))
        ga = np.flatnonzero(split_a)
        gs = np.flatnonzero(~split_a)
        # a cutter piece is halved where its hull is thickest along its worst pair's axis
        by_delta = ga[np.argsort(-delta[ga], kind="stable")]
        ua, first = np.unique(ia[by_delta], return_index=True)
        axis_of = np.zeros((pool.n, 3))
        axis_of[ua] = dirs[js[by_delta[first]], 0]
        la, ra = pool.halves(ia[ga], lambda todo, axis_of=axis_of, flat_t=flat_t: _cutter_halves(
            pool, todo, _thickest(flat_t[todo], axis_of[todo], shape)))
        ls, rs = surf.halves(js[gs], lambda todo: _surface_halves(surf, todo))
        ia = np.concatenate([la, ra, ia[gs], ia[gs]])
        js = np.concatenate([js[ga], js[ga], ls, rs])
    else:  # out of levels: the groups with open pairs are undecided at their bounds
        decided[np.unique(open_group)] = False
        np.maximum.at(last, open_group, delta)
    bounds = []
    for g in range(n_g):
        beyond = found[g] > limit
        bounds.append(Bound(float(max(settled[g], last[g], found[g])), float(found[g]),
                            witness[g] if beyond else None,
                            witness[g].x if beyond and witness[g] else worst_x[g], int(pairs[g]),
                            bool(decided[g] or beyond)))
    return bounds


def certify_motion(motion: RationalMotion, surface: Surface, cutter: FlatEndCutter, side: float,
                   limit: float, z_split: float | None = None,
                   resolution: float | None = None, max_pairs: int = CERT_MAX_TOTAL_PAIRS,
                   distance: SurfaceDistance | None = None) -> Certificate:
    """Certify a rational motion against a surface (module notes).

    Parameters
    ----------
    motion : RationalMotion
    surface : Surface
    cutter : FlatEndCutter
    side : float
        ``+1`` / ``-1``: the tool is on the side of ``+-Su x Sv``.
    limit : float
        The gouge limit (model units) both bounds must meet.
    z_split : float, optional
        Height that separates the bottom (gouge) from the side (collision); default the
        sampled checks' lowest side circle, ``L / SIDE_LEVELS^2``.
    resolution : float, optional
        Tightness: refinement stops where a bound is within it of the deepest point found;
        default ``CERT_RESOLUTION_FRACTION * limit``.
    max_pairs : int
        Pairs of pieces examined per group of parts at most; beyond, undecided (not
        certified, the bound as far as it got).
    distance : SurfaceDistance, optional
        The exact signed distance for the witness search (built if not given).

    Returns
    -------
    Certificate
    """
    from camkit.verify.interference import SIDE_LEVELS

    t0 = time.perf_counter()
    z_split = cutter.length / SIDE_LEVELS ** 2 if z_split is None else float(z_split)
    resolution = CERT_RESOLUTION_FRACTION * limit if resolution is None else float(resolution)
    distance = distance or SurfaceDistance(surface, side)
    hseg, xseg = _positive_segments(motion)
    tips, _ = motion.tip_axis(motion.knots)
    scale = max(float(np.abs(surface.control_points).max()), float(np.abs(tips).max()),
                cutter.top + cutter.max_radius)
    margin = FP_MARGIN_ULPS * np.finfo(float).eps * scale
    surf = _surface_pool(surface, side)
    parts = cutter_parts(cutter, z_split)
    # a few segments at a time, each with a fresh pool of cutter pieces: the memory is
    # that of a chunk (the pieces of a whole fine pass ran to some 300 MB), the depths
    # found carry on. The surface pieces split are kept for the next chunks (a piece's
    # halves depend on it alone: the same bounds), which meet many of them again (the
    # coarse levels, the overlap), until they hold SURFACE_POOL_MAX_BYTES
    merged = [None, None]
    for c0 in range(0, len(hseg), CERT_CHUNK_SEGMENTS):
        chunk = slice(c0, c0 + CERT_CHUNK_SEGMENTS)
        if surf.nbytes > SURFACE_POOL_MAX_BYTES:
            surf = surf.fresh()
        found0 = [0.0 if m is None else m.found for m in merged]
        budget = [max_pairs - (0 if m is None else m.pairs) for m in merged]
        got = _bound_parts(motion, hseg[chunk], xseg[chunk], parts, surf, distance,
                           limit, resolution, margin, np.array(budget), found0)
        merged = [b if m is None else _merge(m, b) for m, b in zip(merged, got, strict=True)]
    g, c = merged
    certified = g.bound <= limit and c.bound <= limit
    witness = g.witness or c.witness
    worst = g if g.bound >= c.bound else c
    return Certificate(bool(certified), g.bound, c.bound, g.found, c.found, float(limit),
                       g.pairs + c.pairs, time.perf_counter() - t0, witness,
                       witness.x if witness else worst.worst_x,
                       g.decided and c.decided, float(margin))


def _merge(a: Bound, b: Bound) -> Bound:
    """The bound of one group over two stretches of the motion (``b`` refined after ``a``,
    starting from ``a.found``); a witness beyond the limit decides."""
    deeper = b if b.found > a.found else a
    worse = b if b.bound > a.bound else a
    witness = deeper.witness or a.witness or b.witness
    return Bound(max(a.bound, b.bound), max(a.found, b.found), witness,
                 witness.x if witness else worse.worst_x, a.pairs + b.pairs,
                 (a.decided and b.decided) or witness is not None)
