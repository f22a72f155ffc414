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
Every foot point lies on some surface piece and every cutter point on some cutter
piece, so the largest ``Delta`` over the pairs not ruled out bounds the depth of every
point of the swept part. Undecided pairs (``Delta`` above what is already known to be
reached plus ``resolution``) are split (de Casteljau, exact), the cutter piece or the
surface piece, whichever hull is thicker along ``a``, until each pair is ruled out or
decided. Meanwhile the centre of each undecided cutter piece is measured exactly (the
motion's pose, the sampled checks' signed distance): the deepest such point is a
witness, and once it is beyond the limit the motion is not certified.

``gouge_bound`` covers the bottom face and the side up to the sampled checks' lowest
side circle (``InterferenceChecker.side_z_min``: the region the rim stands for);
``collision_bound`` the rest of the side and the top face. Both are the depth of the
cutter's boundary, which bounds the depth of the solid (a column through the solid
enters and leaves it through its boundary). Not bounded here: the surface's own open
edge reaching into the cutter where no cutter point is below the surface (the sampled
edge check, :meth:`InterferenceChecker._edge_intrusion`, covers it).

**Floating point.** Every comparison is widened by ``FP_MARGIN_ULPS`` units in the last
place of the scene's largest coordinate: de Casteljau steps are convex combinations
(each off by at most a few ulps of the coordinates), and fewer than ``CERT_MAX_LEVELS``
of them, each of at most ``2n`` steps, stand between the input and any hull.

See ``docs/certificate.md``.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from camkit.cutter import FlatEndCutter
from camkit.geometry.bezier_patches import bezier_patches, normal_net
from camkit.geometry.surface import Surface
from camkit.motion.bezier import de_casteljau_split
from camkit.motion.rational_motion import RationalMotion
from camkit.verify.distance import EDGE_TANGENTIAL_FRACTION, SurfaceDistance

__all__ = ["Certificate", "Witness", "certify_motion", "CERT_RESOLUTION_FRACTION"]

#: Refinement stops where a pair's bound is within this fraction of the limit above the
#: deepest point already found (the bound's tightness).
CERT_RESOLUTION_FRACTION = 0.2
#: Surface pieces are split before pairing until their normal cones are narrower than this.
CONE_MAX_HALF_ANGLE_DEG = 60.0
#: Splitting rounds at most.
CERT_MAX_LEVELS = 64
#: Live (cutter piece, surface piece) pairs at most in one round; more: undecided.
CERT_MAX_PAIRS = 600_000
#: Pairs evaluated at once (temporaries of about 1 kB a pair).
PAIR_BLOCK = 16384
#: Undecided cutter pieces whose centres are measured per round, the worst first.
WITNESS_PIECES = 1024
#: Floating-point margin in ulps of the scene's largest coordinate (module notes).
FP_MARGIN_ULPS = 4096
#: A Bezier weight counts as positive above this fraction of the segment's largest.
MIN_WEIGHT_FRACTION = 1e-9
#: Halvings in ``t`` at most while a segment's weights are not all positive.
MAX_WEIGHT_SPLITS = 16
#: Normal-net coefficients shorter than this fraction of the longest are left out of a
#: piece's cone (they add nothing to a non-negative combination).
ZERO_NORMAL_FRACTION = 1e-12

#: A surface piece thinner along its axis than this fraction of its control legs is
#: halved across its longer side instead.
FLAT_FRACTION = 1e-6

_SQRT_HALF = np.sqrt(0.5)
_DEBUG = False
_FOUND0 = 0.0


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
        the face and the side up to ``z_split``, ``top`` the side above it and the top face.
    """
    r, length = cutter.radius, cutter.length
    rim, low, high = _arc_nets(r, 0.0), _arc_nets(r, z_split), _arc_nets(r, length)
    face = np.stack([_centre_nets(0.0), rim], axis=1)
    band = np.stack([rim, low], axis=1)
    side = np.stack([low, high], axis=1)
    lid = np.stack([_centre_nets(length), high], axis=1)
    return np.concatenate([face, band]), np.concatenate([side, lid])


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
                raise ValueError(f"motion weights on [{x0:.6g}, {x1:.6g}] stay non-positive: "
                                 "the motion is near-singular there")
            left, right = de_casteljau_split(h.reshape(shape[0], 16), 0.5)
            xm = 0.5 * (x0 + x1)
            stack += [(right.reshape(shape), xm, x1, depth + 1),
                      (left.reshape(shape), x0, xm, depth + 1)]
    order = np.argsort([x[0] for x in xs])
    return np.stack(hs)[order], np.array(xs)[order]


@dataclass
class _Pieces:
    """Pieces of swept cutter parts: homogeneous nets ``(m, 2n + 1, 2, 3, 4)`` and
    parameter boxes ``(m, 6)``: ``x0, x1`` (motion), ``s0, s1`` (line), ``a0, a1`` (arc),
    with the index of the part's cutter-frame net ``(m,)``."""

    nets: np.ndarray
    box: np.ndarray
    part: np.ndarray

    def take(self, idx):
        return _Pieces(self.nets[idx], self.box[idx], self.part[idx])

    @staticmethod
    def concat(items):
        return _Pieces(np.concatenate([i.nets for i in items]),
                       np.concatenate([i.box for i in items]),
                       np.concatenate([i.part for i in items]))


@dataclass
class _Patches:
    """Surface pieces: homogeneous nets ``(m, p + 1, q + 1, 4)``, normal nets
    ``(m, a, b, 3)`` and parameter boxes ``(m, 4)``."""

    nets: np.ndarray
    normals: np.ndarray
    box: np.ndarray

    def take(self, idx):
        return _Patches(self.nets[idx], self.normals[idx], self.box[idx])

    @staticmethod
    def concat(items):
        return _Patches(np.concatenate([i.nets for i in items]),
                        np.concatenate([i.normals for i in items]),
                        np.concatenate([i.box for i in items]))


def _split(nets, axis):
    """De Casteljau halves of nets along ``axis`` (an axis of each net, counted from 1)."""
    moved = np.moveaxis(nets, axis, -2)
    shp = moved.shape
    flat = moved.reshape(shp[:-2] + (shp[-2], -1)) if moved.ndim > 2 else moved
    left, right = de_casteljau_split(flat, 0.5)
    left = np.moveaxis(left.reshape(shp), -2, axis)
    right = np.moveaxis(right.reshape(shp), -2, axis)
    return left, right


def _group_split(nets, axes, n_axes):
    """Halves of ``nets`` with each net split along its own ``axes[i]`` (1-based)."""
    left, right = np.empty_like(nets), np.empty_like(nets)
    for ax in range(1, n_axes + 1):  # over the few parametric directions
        sel = np.flatnonzero(axes == ax)
        if sel.size:
            left[sel], right[sel] = _split(nets[sel], ax)
    return left, right


def _thickest(flat, axis, shape):
    """Net direction (1: motion, 2: line, 3: arc) along which each cutter piece's control
    points ``(m, K, 3)`` spread most along its ``axis (m, 3)``."""
    if len(flat) == 0:
        return np.zeros(0, int)
    h = np.einsum("mkc,mc->mk", flat, axis).reshape((-1,) + tuple(shape))
    spread = np.stack([(h.max(axis=ax) - h.min(axis=ax)).reshape(len(h), -1).max(axis=1)
                       for ax in (1, 2, 3)], axis=1)
    return np.argmax(spread, axis=1) + 1


def _split_pieces(pc: _Pieces, axes) -> _Pieces:
    """Every piece halved along its ``axes`` (1: motion, 2: line, 3: arc); children
    ``[left..., right...]``."""
    left, right = _group_split(pc.nets, axes, 3)
    bl, br = pc.box.copy(), pc.box.copy()
    for ax in (1, 2, 3):
        sel = axes == ax
        lo, hi = 2 * (ax - 1), 2 * (ax - 1) + 1
        mid = 0.5 * (pc.box[sel, lo] + pc.box[sel, hi])
        bl[sel, hi] = mid
        br[sel, lo] = mid
    return _Pieces(np.concatenate([left, right]), np.concatenate([bl, br]),
                   np.concatenate([pc.part, pc.part]))


def _split_patches(pt: _Patches, axes) -> _Patches:
    """Every surface piece halved along its ``axes`` (1: u, 2: v), net and normal net alike."""
    left, right = _group_split(pt.nets, axes, 2)
    nl, nr = _group_split(pt.normals, axes, 2)
    bl, br = pt.box.copy(), pt.box.copy()
    for ax in (1, 2):
        sel = axes == ax
        lo, hi = 2 * (ax - 1), 2 * (ax - 1) + 1
        mid = 0.5 * (pt.box[sel, lo] + pt.box[sel, hi])
        bl[sel, hi] = mid
        br[sel, lo] = mid
    return _Patches(np.concatenate([left, right]), np.concatenate([nl, nr]),
                    np.concatenate([bl, br]))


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


class _SurfaceSide:
    """Surface pieces with their cones and extents (recomputed when split)."""

    def __init__(self, patches: _Patches, side: float, domain):
        self.p = patches
        self.side = side
        self.domain = domain
        self.cart = patches.nets[..., :3] / patches.nets[..., 3:]
        flat = self.cart.reshape(len(self.cart), -1, 3)
        self.axis, self.cos = _cones(patches.normals, side)
        e1, e2 = _frames(self.axis)
        self.dirs = np.stack([self.axis, e1, e2], axis=1)                 # (m, 3, 3)
        h = np.einsum("mkc,mdc->mdk", flat, self.dirs)
        self.lo, self.hi = h.min(axis=2), h.max(axis=2)                     # (m, 3)
        ha = h[:, 0].reshape(self.cart.shape[:3])
        # where to halve a piece: the direction of the net thickest along the axis, or, for
        # a flat piece, the longer one (so that it also shrinks off the patch edge)
        legs = [np.linalg.norm(np.diff(self.cart, axis=ax), axis=-1).max(axis=(1, 2)) for ax in (1, 2)]
        thick = [np.ptp(ha, axis=ax).max(axis=1) for ax in (1, 2)]
        self.var = np.stack([np.maximum(t, FLAT_FRACTION * g) for t, g in zip(thick, legs)], axis=1)
        # a foot on the patch edge is accepted by the sampled checks with a tangential
        # offset up to EDGE_TANGENTIAL_FRACTION of the distance: pieces on the edge allow it
        (u0, u1), (v0, v1) = domain
        b = patches.box
        on_edge = (b[:, 0] <= u0) | (b[:, 1] >= u1) | (b[:, 2] <= v0) | (b[:, 3] >= v1)
        slack = np.where(on_edge, 2.0 * EDGE_TANGENTIAL_FRACTION, 0.0)
        self.c_eff = self.cos - slack
        self.s_eff = np.sqrt(np.clip(1.0 - self.cos ** 2, 0.0, 1.0)) + slack


def _initial_patches(surface: Surface, side: float) -> _SurfaceSide:
    """The surface's Bezier patches split until every normal cone is narrow enough."""
    bp = bezier_patches(surface)
    pt = _Patches(bp.nets, normal_net(bp.nets), bp.boxes)
    cos_min = np.cos(np.deg2rad(CONE_MAX_HALF_ANGLE_DEG))
    done = []
    for _ in range(CERT_MAX_LEVELS):
        s = _SurfaceSide(pt, side, surface.domain)
        wide = s.cos < cos_min
        done.append(pt.take(~wide))
        if not wide.any():
            break
        pt = _split_patches(pt.take(wide), np.argmax(s.var[wide], axis=1) + 1)
    else:
        raise ValueError("the surface's normals cannot be bounded (degenerate patch)")
    return _SurfaceSide(_Patches.concat(done), side, surface.domain)


def _evaluate_parts(part_nets, part, s, a):
    """Cutter-frame points of parts ``part (k,)`` at line / arc parameters ``(k,)``."""
    net = part_nets[part]                                                  # (k, 2, 3, 4)
    bs = np.stack([1.0 - s, s], axis=1)
    ba = np.stack([(1.0 - a) ** 2, 2.0 * a * (1.0 - a), a ** 2], axis=1)
    h = np.einsum("ki,kj,kijc->kc", bs, ba, net)
    return h[:, :3] / h[:, 3:]


def _probe_points(pieces: _Pieces, cand, flat, axis, part_nets):
    """Where to measure cutter pieces ``cand``: the centre of each and its corner lowest
    along ``axis`` (corners of a Bezier volume lie on it).

    Returns
    -------
    x : (2k,) ndarray
        Motion parameters.
    local : (2k, 3) ndarray
        Cutter-frame points.
    """
    b = pieces.box[cand]
    shape = pieces.nets.shape[1:4]
    h = np.einsum("mkc,mc->mk", flat, axis).reshape((-1,) + tuple(shape))
    corners = h[:, [0, -1]][:, :, [0, -1]][:, :, :, [0, -1]].reshape(len(h), 8)
    k = np.argmin(corners, axis=1)
    ct, cs, ca = (k >> 2) & 1, (k >> 1) & 1, k & 1
    fx = np.concatenate([np.full(len(b), 0.5), ct.astype(float)])
    fs = np.concatenate([np.full(len(b), 0.5), cs.astype(float)])
    fa = np.concatenate([np.full(len(b), 0.5), ca.astype(float)])
    bb = np.concatenate([b, b])
    x = bb[:, 0] + fx * (bb[:, 1] - bb[:, 0])
    s = bb[:, 2] + fs * (bb[:, 3] - bb[:, 2])
    a = bb[:, 4] + fa * (bb[:, 5] - bb[:, 4])
    part = np.concatenate([pieces.part[cand], pieces.part[cand]])
    return x, _evaluate_parts(part_nets, part, s, a)


def _bound_parts(motion, hseg, xseg, part_nets, surf: _SurfaceSide, distance: SurfaceDistance,
                 limit, resolution, margin) -> Bound:
    """The refinement of the module notes for one group of cutter parts."""
    m, k = len(hseg), len(part_nets)
    nets = np.einsum("skij,pabj->spkabi", hseg, part_nets).reshape(m * k, hseg.shape[1], 2, 3, 4)
    box = np.zeros((m * k, 6))
    box[:, 0] = np.repeat(xseg[:, 0], k)
    box[:, 1] = np.repeat(xseg[:, 1], k)
    box[:, 3] = box[:, 5] = 1.0
    pieces = _Pieces(nets, box, np.tile(np.arange(k), m))
    ia = np.repeat(np.arange(len(pieces.nets)), len(surf.cos))
    js = np.tile(np.arange(len(surf.cos)), len(pieces.nets))
    found, witness, settled, pairs = _FOUND0, None, 0.0, 0
    worst_x, decided = None, True
    for _level in range(CERT_MAX_LEVELS):
        if ia.size == 0:
            break
        pairs += ia.size
        cart = pieces.nets[..., :3] / pieces.nets[..., 3:]
        flat = cart.reshape(len(cart), -1, 3)
        delta = np.empty(ia.size)
        ext_a = np.empty(ia.size)
        alive = np.empty(ia.size, bool)
        for b0 in range(0, ia.size, PAIR_BLOCK):  # blocks keep the (pairs, 42, 3) temporaries small
            sl = slice(b0, b0 + PAIR_BLOCK)
            a_idx, s_idx = ia[sl], js[sl]
            h = np.einsum("pkc,pdc->pdk", flat[a_idx], surf.dirs[s_idx])   # (P, 3, K)
            lo, hi = h.min(axis=2), h.max(axis=2)
            d = (surf.hi[s_idx, 0] - lo[:, 0] + margin) / surf.c_eff[s_idx]
            reach = np.maximum(d, 0.0) * surf.s_eff[s_idx] + margin
            apart = ((lo[:, 1:] > surf.hi[s_idx, 1:] + reach[:, None])
                     | (hi[:, 1:] < surf.lo[s_idx, 1:] - reach[:, None])).any(axis=1)
            delta[sl], ext_a[sl] = d, hi[:, 0] - lo[:, 0]
            alive[sl] = (d > 0.0) & ~apart
        ia, js, delta, ext_a = ia[alive], js[alive], delta[alive], ext_a[alive]
        open_ = delta > min(found + resolution, limit)
        # measure the worst undecided pieces' centres: the witness search
        if open_.any():
            order = np.argsort(-delta[open_])
            top = order[:WITNESS_PIECES]
            cand, first = np.unique(ia[open_][top], return_index=True)
            xc, local = _probe_points(pieces, cand, flat[cand], surf.dirs[js[open_][top][first], 0],
                                      part_nets)
            world = motion.transform(xc, local)
            sd, uv = distance(world)
            depth = np.where(np.isfinite(sd), np.maximum(-sd, 0.0), 0.0)
            j = int(np.argmax(depth))
            if depth[j] > found:
                found = float(depth[j])
                witness = Witness(float(xc[j]), tuple(map(float, local[j])),
                                  tuple(map(float, world[j])), found, tuple(map(float, uv[j])))
            worst_x = float(pieces.box[ia[open_][order[0]], :2].mean())
            open_ = delta > min(found + resolution, limit)
        if found > limit:
            break
        if (~open_).any():
            settled = max(settled, float(delta[~open_].max()))
        ia, js, delta, ext_a = ia[open_], js[open_], delta[open_], ext_a[open_]
        if _DEBUG:
            print(_level, pairs, "alive", int(alive.sum()), "open", ia.size, "pieces", len(pieces.nets), len(surf.cos), "found", found)
            if _level in (20, 28, 34):
                bb = pieces.box[ia]
                print("  part", np.bincount(pieces.part[ia]), "dx", np.percentile(bb[:,1]-bb[:,0], [5,50,95]), "ds", np.percentile(bb[:,3]-bb[:,2], [5,50,95]), "da", np.percentile(bb[:,5]-bb[:,4], [5,50,95]))
                sb = surf.p.box[js]
                print("  S du", np.percentile(sb[:,1]-sb[:,0], [5,50,95]), "dv", np.percentile(sb[:,3]-sb[:,2], [5,50,95]), "ext_a", np.percentile(ext_a,[5,50,95]), "S ext", np.percentile(surf.hi[js,0]-surf.lo[js,0],[5,50,95]), "delta", np.percentile(delta,[5,50,95]))
                print("  S per A", np.bincount(np.unique(np.stack([ia,js],1),axis=0)[:,0]).max(), "unique A", np.unique(ia).size, "unique S", np.unique(js).size)
        if ia.size == 0:
            break
        if ia.size > CERT_MAX_PAIRS:
            decided = False
            break
        # split the thicker side of each open pair
        s_thick = (surf.hi[js, 0] - surf.lo[js, 0]) + delta * (1.0 - surf.c_eff[js])
        split_a = ext_a >= s_thick
        # each cutter piece is halved where its hull is thickest along its worst pair's axis
        by_delta = np.argsort(-delta[split_a], kind="stable")
        ua, first = np.unique(ia[split_a][by_delta], return_index=True)
        axes_a = _thickest(flat[ua], surf.dirs[js[split_a][by_delta][first], 0], pieces.nets.shape[1:4])
        ua, inv_a = np.unique(ia[split_a], return_inverse=True)      # cutter pieces split
        ka, kinv_a = np.unique(ia[~split_a], return_inverse=True)    # ... kept whole
        us, inv_s = np.unique(js[~split_a], return_inverse=True)     # surface pieces split
        ks, kinv_s = np.unique(js[split_a], return_inverse=True)     # ... kept whole
        pieces = _Pieces.concat([pieces.take(ka)] + ([_split_pieces(pieces.take(ua), axes_a)] if ua.size else []))
        surf = _SurfaceSide(_Patches.concat([surf.p.take(ks)]
                                            + ([_split_patches(surf.p.take(us), np.argmax(surf.var[us], axis=1) + 1)] if us.size else [])),
                            surf.side, surf.domain)
        ia = np.concatenate([ka.size + inv_a, ka.size + ua.size + inv_a, kinv_a, kinv_a])
        js = np.concatenate([kinv_s, kinv_s, ks.size + inv_s, ks.size + us.size + inv_s])
    else:
        decided = False
    bound = max(settled, float(delta.max()) if delta.size else 0.0, found)
    beyond = found > limit
    return Bound(bound, found, witness if beyond else None,
                 witness.x if beyond else worst_x, pairs, decided or beyond)


def certify_motion(motion: RationalMotion, surface: Surface, cutter: FlatEndCutter, side: float,
                   limit: float, z_split: float | None = None,
                   resolution: float | None = None,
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
                cutter.length + cutter.radius)
    margin = FP_MARGIN_ULPS * np.finfo(float).eps * scale
    surf = _initial_patches(surface, side)
    bottom, top = cutter_parts(cutter, z_split)
    g = _bound_parts(motion, hseg, xseg, bottom, surf, distance, limit, resolution, margin)
    c = _bound_parts(motion, hseg, xseg, top, surf, distance, limit, resolution, margin)
    certified = g.bound <= limit and c.bound <= limit
    witness = g.witness or c.witness
    worst = g if g.bound >= c.bound else c
    return Certificate(bool(certified), g.bound, c.bound, g.found, c.found, float(limit),
                       g.pairs + c.pairs, time.perf_counter() - t0, witness,
                       witness.x if witness else worst.worst_x,
                       g.decided and c.decided, float(margin))
