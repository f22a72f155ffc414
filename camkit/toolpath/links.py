"""Non-cutting moves: how the cutter reaches each pass, leaves it, and goes to the next.

A pass is entered by its *approach* (rapid waypoints, then the plunge to the first CL at
feed) and left by its *retract* (rapid waypoints from the last CL); consecutive passes
are joined by a *link* (rapid waypoints from the end of one retract to the start of the
next approach). Every move is the machine's linear move (tip on the line, axis on the
great circle) and is checked against the part (:meth:`Verifier.move_intrusion`); of the
routes below, the first whose moves are all clear is taken, and only when none is does
the plan fail, naming each route and how deep it would cut.

Approach and retract (``c`` = ``output.rapid_clearance``, ``r`` the cutter radius):

``axial``
    ``c`` up the tool axis: the shortest, and what most CAM systems do.
``normal``
    ``c`` up the surface normal at the CC point.
``tangent``
    along the pass: from a point ``LEAD_DISTANCE r`` before the first CL (after the
    last) along the pass's direction there, taken in the tangent plane of the end CC
    point, and ``LEAD_LIFT r`` up the normal (0: the usual tangential lead-in at
    cutting height), which the cutter reaches and leaves ``c`` up the normal. It
    enters a pass from beyond the part's boundary, so a cutter under an overhang comes
    out sideways instead of lifting into it; it is tried only where the lead point lies
    off the part (``LEAD_PROBE``: at a pass end inside the surface its rapid would end
    on the surface). Its legs at cutting height are feed moves: the lead-in is the
    plunge, and the retract leaves the last CL at feed (:attr:`Route.feed`), so the
    disc, which trails the CC point by up to a diameter (Eq. 10), passes over the
    pass's last CC points: the edge of a region is cut like its inside.

A whole-surface finish (``stepover``) tries the routes in :data:`FINISH_ROUTES`
order, the tangent lead-in/out first: its passes end on the region's edge.

Links:

``direct``
    straight from the retract's last point to the next approach's first.
``safe``
    up (world ``+Z``) to the safe plane, across it, down: the plane is ``c + r`` above
    the surface's highest control point, so above every point of the surface (convex
    hull property) by more than the cutter's rim can dip.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.errors import InfeasibleError
from camkit.motion.linear import interpolate_tip_axis, pose_matrices

__all__ = ["Route", "PassLinks", "PassEnds", "pass_ends", "plan_links", "axial_links",
           "cutting_run", "LINK_SPACING", "LEAD_DISTANCE", "LEAD_LIFT", "APPROACH_ROUTES",
           "FINISH_ROUTES", "LINK_ROUTES"]

#: Largest tip travel between the checked samples of a non-cutting move, in cutter radii.
LINK_SPACING = 0.25
#: The tangent lead-in / lead-out starts / ends this many cutter radii along the pass
#: beyond its end CL (the cutter's disc then lies a radius beyond the CC point's edge).
LEAD_DISTANCE = 2.0
#: ... and this many cutter radii up the surface normal there (0: on the tangent line; a
#: lift of 0.1 r already rubbed the shank on the overhang of the floor-and-wall test part).
LEAD_LIFT = 0.0
#: The tangent route is taken only where its lead point lies off the part: where the
#: tool there, lowered this many cutter radii along the normal, still cuts no deeper than
#: the limit (beyond the part's edge). Over the part (a pass ending inside the surface)
#: its rapid would end at cutting height on the surface.
LEAD_PROBE = 0.1
#: Approach and retract routes, in the order they are tried.
APPROACH_ROUTES = ("axial", "normal", "tangent")
#: ... in a whole-surface finish: the tangent lead-in/out first, so that the region's
#: edge, where every pass ends, is cut (module notes).
FINISH_ROUTES = ("tangent", "axial", "normal")
#: Links between passes, in the order they are tried.
LINK_ROUTES = ("direct", "safe")


@dataclass(frozen=True, eq=False)
class Route:
    """Rapid waypoints of one non-cutting route.

    Attributes
    ----------
    kind : str
        One of :data:`APPROACH_ROUTES` or :data:`LINK_ROUTES`.
    tips, axes : (k, 3) ndarray
        The waypoints in the order the cutter passes them (``k >= 0`` for links,
        ``>= 1`` for approaches and retracts); unit axes.
    feed : int
        How many of the first waypoints are reached at feed, the rest at rapid (a
        retract's lead-out: 1 for ``tangent``; 0 otherwise). An approach's last move,
        the plunge to the first CL, is always at feed.
    """

    kind: str
    tips: np.ndarray
    axes: np.ndarray
    feed: int = 0


@dataclass(frozen=True, eq=False)
class PassLinks:
    """The non-cutting routes of one pass.

    Attributes
    ----------
    approach : Route
        Waypoints down to the start of the plunge (the plunge ends on the first CL).
    retract : Route
        Waypoints up from the last CL.
    to_next : Route or None
        Waypoints strictly between the retract's last point and the next pass's
        approach's first (None after the last pass).
    """

    approach: Route
    retract: Route
    to_next: Route | None


def _unit(v):
    return v / np.linalg.norm(v)


def cutting_run(tips, axes, ends):
    """The feed moves of a pass, as a machine cuts them: from the start of its plunge
    (its approach's last waypoint) through its GOTO points ``tips, axes (m, 3)`` to its
    retract's feed waypoints (the tangent lead-out).

    ``ends``: its :class:`PassLinks` or :class:`PassEnds` (None: the GOTOs alone).
    Returns ``(tips (k, 3), axes (k, 3))``, ``k = m + 1 + feed`` (``m`` without ends)."""
    tips, axes = np.asarray(tips, float), np.asarray(axes, float)
    if ends is None:
        return tips, axes
    f = ends.retract.feed
    return (np.vstack([ends.approach.tips[-1:], tips, ends.retract.tips[:f]]),
            np.vstack([ends.approach.axes[-1:], axes, ends.retract.axes[:f]]))


def _approach_candidates(tip, axis, lead, normal, clearance, at_start):
    """``{kind: (tips (k, 3), axes (k, 3), feed)}`` of the routes above, as the
    approach's waypoints (top first) or, mirrored, the retract's (first after the CL
    first); ``lead``: the tangent route's lead point (:func:`_lead_point`), ``normal``
    the unit surface normal at the end; ``feed``: :attr:`Route.feed`."""
    routes = {"axial": [tip + clearance * axis],
              "normal": [tip + clearance * normal],
              "tangent": [lead + clearance * normal, lead]}
    out = {}
    for kind, pts in routes.items():
        pts = np.array(pts)
        if not at_start:
            pts = pts[::-1]
        # the tangent lead-out leaves the last CL at feed, at cutting height
        feed = 1 if kind == "tangent" and not at_start else 0
        out[kind] = (pts, np.tile(axis, (len(pts), 1)), feed)
    return out


def _lead_point(tip, away, normal, radius):
    """The tangent route's lead point: ``LEAD_DISTANCE`` radii from ``tip`` along
    ``away`` taken in the tangent plane of the unit ``normal`` (the chord of the last
    move, extended, dips below it on a surface curving up along the feed, and the lead-in
    with it), ``LEAD_LIFT`` radii up the normal."""
    away = _unit(away - (away @ normal) * normal)
    return tip + LEAD_DISTANCE * radius * away + LEAD_LIFT * radius * normal


def _off_part(checker, lead, axis, normal, radius):
    """Whether the tangent route's lead point ``lead`` lies off the part: the tool there,
    lowered ``LEAD_PROBE`` radii along ``normal``, cuts no deeper than the limit."""
    depth, _ = checker.move(lead, axis, lead - LEAD_PROBE * radius * normal, axis)
    return depth <= checker.limits.gouge


def _safe_route(ta, aa, tb, ab, z_safe):
    """Waypoints of the ``safe`` link from ``(ta, aa)`` to ``(tb, ab)``."""
    pts, axes = [], []
    if ta[2] < z_safe:
        pts.append([ta[0], ta[1], z_safe])
        axes.append(aa)
    if tb[2] < z_safe:
        pts.append([tb[0], tb[1], z_safe])
        axes.append(ab)
    return np.array(pts, float).reshape(-1, 3), np.array(axes, float).reshape(-1, 3)


class _MoveChecker:
    """Checks chains of linear moves against the part and remembers the worst."""

    def __init__(self, verifier, reach, limits):
        self.verifier, self.reach, self.limits = verifier, reach, limits
        self.samples, self.worst = 0, 0.0
        self.radius = verifier.cutter.radius

    def move(self, ta, aa, tb, ab):
        """``(depth, at)`` of the move from ``(ta, aa)`` to ``(tb, ab)``."""
        n = max(2, int(np.ceil(np.linalg.norm(tb - ta) / (LINK_SPACING * self.radius))) + 1)
        s = np.linspace(0.0, 1.0, n)

        def pose_at(si):
            tt, ax = interpolate_tip_axis(ta, aa, tb, ab, si)
            return pose_matrices(tt, ax)

        k, depth, at = self.verifier.move_intrusion(pose_at, s, np.linspace(ta, tb, n),
                                                    self.reach, self.limits)
        self.samples += k
        return depth, at

    def chain(self, tips, axes):
        """``(depth, index of the worst move, at)`` of the moves between consecutive
        waypoints ``tips, axes (k, 3)``."""
        worst = (0.0, 0, 0.0)
        for i in range(len(tips) - 1):
            depth, at = self.move(tips[i], axes[i], tips[i + 1], axes[i + 1])
            if depth > worst[0]:
                worst = (depth, i, at)
        return worst


class _Both:
    """The move checks of two passes' verifiers (a link between patches): the worse."""

    def __init__(self, a: _MoveChecker, b: _MoveChecker):
        self.a, self.b, self.limits = a, b, a.limits

    def chain(self, tips, axes):
        wa = self.a.chain(tips, axes)
        return wa if wa[0] > self.limits.gouge else max(wa, self.b.chain(tips, axes),
                                                        key=lambda w: w[0])

    @property
    def worst(self):
        return max(self.a.worst, self.b.worst)

    @worst.setter
    def worst(self, value):
        self.a.worst = max(self.a.worst, value)


def per_pass(verifier, n: int) -> list:
    """``verifier`` for each of ``n`` passes: a sequence as given, one verifier repeated."""
    if isinstance(verifier, (list, tuple)):
        if len(verifier) != n:
            raise ValueError(f"{len(verifier)} verifiers for {n} passes")
        return list(verifier)
    return [verifier] * n


def _choose(checker, name, candidates, chain_of, refused=None):
    """The first candidate whose chain is clear; else an InfeasibleError naming each.
    ``refused(kind)``: why a kind is not tried (None: it is), asked only when the kinds
    before it are not clear."""
    tried = []
    for kind, (pts, axes, *feed) in candidates.items():
        why = refused(kind) if refused is not None else None
        if why is not None:
            tried.append(f"{kind} not tried ({why})")
            continue
        tips_c, axes_c = chain_of(pts, axes)
        depth, move, at = checker.chain(tips_c, axes_c)
        if depth <= checker.limits.gouge:
            checker.worst = max(checker.worst, depth)
            return Route(kind, pts, axes, *feed)
        what = "touches an obstacle" if np.isinf(depth) else f"cuts in by {depth:.4g}"
        tried.append(f"{kind} {what} (move {move + 1}, at {100 * at:.0f}%)")
    raise InfeasibleError(f"the {name} in toolpath.apt: no route is clear of the part ("
                          + "; ".join(tried) + "); change output.rapid_clearance or the pass")


def _safe_height(verifiers, clearance, radius):
    """The ``safe`` plane: ``clearance + r`` above the part and every obstacle (a fixture,
    the part's other patches)."""
    tops = [float(v.surface.control_points[..., 2].max()) for v in verifiers]
    tops += [float(v.obstacles.vertices[:, 2].max()) for v in verifiers
             if v.obstacles is not None and len(v.obstacles.vertices)]
    return max(tops, default=0.0) + clearance + radius


def escape(pass_, verifier, clearance: float, limits, reach: float,
           ends: PassEnds | None = None, routes=APPROACH_ROUTES) -> str | None:
    """Whether a pass can be entered from and left to the ``safe`` plane: None when its
    approach and retract (:func:`plan_links`) and the moves straight up from their far
    ends to the plane are clear, else why not (one line). A pass that passes this can be
    linked to any other one by the ``safe`` route (the plane itself is above everything).

    Parameters
    ----------
    pass_ : (tips (m, 3), axes (m, 3), normals (2, 3))
        As one item of :func:`plan_links`' ``passes``.
    verifier, clearance, limits, reach
        As :func:`plan_links`.
    ends : PassEnds, optional
        Its approach and retract if already chosen (:func:`pass_ends`).
    routes : sequence of str
        The approach and retract kinds to try, in order (:func:`pass_ends`).
    """
    if ends is None:
        try:
            ends = pass_ends(pass_, verifier, clearance, limits, reach, routes=routes)
        except InfeasibleError as e:
            return str(e)
    checker = _MoveChecker(verifier, reach, limits)
    z_safe = _safe_height([verifier], clearance, verifier.cutter.radius)
    ap, rt = ends.approach, ends.retract
    for name, t, a in (("retract", rt.tips[-1], rt.axes[-1]), ("approach", ap.tips[0], ap.axes[0])):
        if t[2] < z_safe:
            top = np.array([t[0], t[1], z_safe])
            depth, at = checker.move(t, a, top, a)
            if depth > limits.gouge:
                what = f"cuts in by {depth:.4g}"
                if np.isinf(depth):
                    obs = verifier.obstacles
                    near = f" ({obs.name_at(t + at * (top - t))})" if obs is not None else ""
                    what = f"touches an obstacle{near}"
                return f"the move from its {name} up to the safe plane {what}"
    return None


@dataclass(frozen=True, eq=False)
class PassEnds:
    """The checked approach and retract of one pass (:func:`pass_ends`).

    Attributes
    ----------
    approach, retract : Route
    samples : int
        Poses checked to choose them (the routes tried included).
    worst : float
        Deepest intrusion of the chosen routes (within ``limits.gouge``).
    """

    approach: Route
    retract: Route
    samples: int
    worst: float


def pass_ends(pass_, verifier, clearance: float, limits, reach: float,
              name: str = "pass 0", routes=APPROACH_ROUTES) -> PassEnds:
    """Choose and check the approach and retract of one pass (module notes): what
    :func:`plan_links` does for each pass, on its own (the pass's worker can do it).

    Parameters
    ----------
    pass_ : (tips (m, 3), axes (m, 3), normals (2, 3))
        As one item of :func:`plan_links`' ``passes``.
    verifier, clearance, limits, reach
        As :func:`plan_links` (the pass's verifier).
    name : str
        How an error names the pass.
    routes : sequence of str
        The route kinds to try, in order (:data:`APPROACH_ROUTES`, or
        :data:`FINISH_ROUTES` in a whole-surface finish).

    Raises
    ------
    InfeasibleError
        An end with no clear route.
    """
    checker = _MoveChecker(verifier, reach, limits)
    r = verifier.cutter.radius
    tips, axes, normals = pass_
    tips, axes = np.asarray(tips, float), np.asarray(axes, float)
    t0, t1 = tips[0], tips[-1]
    n0, n1 = (np.asarray(n, float) for n in normals)

    def end(tip, axis, away, normal, at_start):
        """The candidates of one end in ``routes`` order, and why a kind is refused."""
        lead = _lead_point(tip, away, normal, r)
        c = _approach_candidates(tip, axis, lead, normal, clearance, at_start)

        def refused(kind):
            if kind == "tangent" and not _off_part(checker, lead, axis, normal, r):
                return "its lead point lies on the part: the rapid would end on it"
            return None
        return {k: c[k] for k in routes}, refused

    c0, why0 = end(t0, axes[0], _unit(tips[0] - tips[1]), n0, True)
    approach = _choose(checker, f"approach of {name}", c0,
                       lambda p, a, t0=t0, a0=axes[0]: (np.vstack([p, t0]), np.vstack([a, a0])),
                       why0)
    c1, why1 = end(t1, axes[-1], _unit(tips[-1] - tips[-2]), n1, False)
    retract = _choose(checker, f"retract of {name}", c1,
                      lambda p, a, t1=t1, a1=axes[-1]: (np.vstack([t1, p]), np.vstack([a1, a])),
                      why1)
    return PassEnds(approach, retract, checker.samples, checker.worst)


def plan_links(passes, verifier, clearance: float, limits, reach: float, ends=None,
               routes=APPROACH_ROUTES):
    """Choose and check the non-cutting routes of a program (module notes).

    Parameters
    ----------
    passes : sequence of (tips (m, 3), axes (m, 3), normals (2, 3))
        GOTO points of each pass in cutting order, with the tool-side unit surface normal
        at its first and last CC point.
    verifier : Verifier or sequence of Verifier
        One for all passes, or one per pass (the verifier of the patch it cuts: its
        approach and retract are checked with it, a link with both passes' verifiers).
    clearance : float
        ``output.rapid_clearance`` (model units, > 0).
    limits : Limits
        A move is clear when it cuts no deeper than ``limits.gouge``.
    reach : float
        Band radius of the checks (:meth:`Verifier.move_intrusion`).
    ends : sequence of (PassEnds or None), optional
        Each pass's approach and retract as :func:`pass_ends` chose them (where the pass
        was planned); None: chosen here.
    routes : sequence of str
        The approach and retract kinds to try, in order (:func:`pass_ends`).

    Returns
    -------
    links : list of PassLinks
    record : dict
        ``{moves, samples, max_intrusion, routes}`` for ``summary.json``: ``routes`` per
        pass ``{approach, retract, to_next}`` kinds.

    Raises
    ------
    InfeasibleError
        A pass end or a link with no clear route.
    """
    verifiers = per_pass(verifier, len(passes))
    own = {}
    checkers = [own.setdefault(id(v), _MoveChecker(v, reach, limits)) for v in verifiers]
    r = verifiers[0].cutter.radius if verifiers else 0.0
    z_safe = _safe_height(verifiers, clearance, r)
    ends = list(ends) if ends is not None else [None] * len(passes)
    for i, pass_ in enumerate(passes):
        if ends[i] is None:
            ends[i] = pass_ends(pass_, verifiers[i], clearance, limits, reach, f"pass {i}",
                                routes)
    samples = sum(e.samples for e in ends)
    worst = max((e.worst for e in ends), default=0.0)
    ends = [(e.approach, e.retract) for e in ends]
    links, moves = [], 0
    for i, (approach, retract) in enumerate(ends):
        moves += len(approach.tips) + len(retract.tips)
        to_next = None
        if i + 1 < len(ends):
            nxt = ends[i + 1][0]
            ta, aa, tb, ab = retract.tips[-1], retract.axes[-1], nxt.tips[0], nxt.axes[0]
            cands = {"direct": (np.zeros((0, 3)), np.zeros((0, 3))),
                     "safe": _safe_route(ta, aa, tb, ab, z_safe)}
            a, b = checkers[i], checkers[i + 1]
            to_next = _choose(a if a is b else _Both(a, b), f"link from pass {i} to pass {i + 1}",
                              cands,
                              lambda p, a, ta=ta, aa=aa, tb=tb, ab=ab: (
                                  np.vstack([ta, p, tb]), np.vstack([aa, a, ab])))
            moves += len(to_next.tips) + 1
        links.append(PassLinks(approach, retract, to_next))
    record = {"moves": moves, "samples": samples + sum(c.samples for c in own.values()),
              "max_intrusion": max([worst] + [c.worst for c in own.values()]),
              "routes": [{"approach": pl.approach.kind, "retract": pl.retract.kind,
                          "to_next": None if pl.to_next is None else pl.to_next.kind}
                         for pl in links]}
    return links, record


def axial_links(passes, clearance: float):
    """The ``axial`` approach and retract and ``direct`` links of ``passes`` (sequence of
    ``(tips (m, 3), axes (m, 3))``), unchecked: what :func:`~camkit.post.apt.write_apt`
    writes when it is given no routes."""
    out = []
    empty = np.zeros((0, 3))
    for i, (tips, axes) in enumerate(passes):
        tips, axes = np.asarray(tips, float), np.asarray(axes, float)
        up0, up1 = tips[0] + clearance * axes[0], tips[-1] + clearance * axes[-1]
        out.append(PassLinks(Route("axial", up0[None], axes[:1]), Route("axial", up1[None], axes[-1:]),
                             Route("direct", empty, empty) if i + 1 < len(passes) else None))
    return out
