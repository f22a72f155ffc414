"""Verification of a whole motion, not only its CLs (paper section 4.3.1).

The motion is sampled ``samples_per_segment`` times per segment and every sample pose
goes through the exact checks (:class:`~camkit.verify.interference.InterferenceChecker`).
Between samples, FCL checks the swept segments (convex hulls of the bottom disc and of
the shank at consecutive samples) against the conservative offset meshes of
:class:`~camkit.verify.scene.CollisionScene`. An interval that FCL flags while the exact
checks pass at both its ends is bisected and checked exactly again, up to
``REFINE_DEPTH`` times, so that the exact narrow phase decides wherever the broad phase
saw a possible problem.

Fitness is checked on the design side: at ``samples_per_segment`` points of the pass
curve per CL interval, the material the swept bottom circle leaves along the normal
(:func:`~camkit.verify.fitness.swept_deviation`, exact on the rational swept surface).
The same checks run on a poly-line (APT) path through :func:`check_poses` and
:func:`~camkit.verify.fitness.sampled_deviation`.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from camkit.motion.linear import interpolate_tip_axis, machine_samples, pose_matrices
from camkit.verify.fitness import sampled_deviation, swept_deviation
from camkit.verify.interference import PoseChecks

if TYPE_CHECKING:  # the verifier calls these functions with itself
    from camkit.verify.verifier import Verifier

__all__ = ["Limits", "MotionCheck", "PolyLine", "PathCheck", "verify_motion", "verify_polyline",
           "begin_polyline", "verify_path", "begin_path",
           "check_poses", "sample_parameters", "REFINE_DEPTH", "FIT_SPACING"]

#: Bisections of an interval that FCL flags but whose end samples pass.
REFINE_DEPTH = 2
#: Largest tip distance between the poses of a poly-line's fitness samples, in radii.
FIT_SPACING = 0.05


@dataclass(frozen=True)
class Limits:
    """What the verified motion must satisfy (model units).

    Attributes
    ----------
    deviation : float
        Largest admissible gap between the bottom circle and the surface.
    gouge : float
        Largest admissible depth of the bottom below the surface, and of the side inside
        the material.
    obstacle_margin : float
        How far the tool must keep from obstacles (:mod:`camkit.verify.obstacles`): the
        tool is grown by it in their checks. A motion keeps the share that its machine's
        poly-line may deviate from it, so that the poly-line (checked with 0) is clear too.
    """

    deviation: float
    gouge: float
    obstacle_margin: float = 0.0


@dataclass(frozen=True, eq=False)
class MotionCheck:
    """What the checks of a motion (or poly-line path) found.

    Attributes
    ----------
    x : (n,) ndarray
        Path parameters of the pose samples, sorted.
    checks : PoseChecks
        Gouge and collision at the pose samples.
    fit_w : (k,) ndarray
        Pass-curve parameters of the fitness samples.
    fit_h : (k,) ndarray
        Material left there (``nan``: the normal line missed the swept surface).
    fit_x : (k,) ndarray
        Path parameter at which the cutter leaves that material.
    hull_flags : int
        Swept segments FCL flagged (before the exact checks decided); 0 for a motion whose
        samples failed (:func:`verify_motion` does not look between them then).
    limits : Limits
    goto_x : (m,) ndarray or None
        A motion's GOTO parameters (:func:`verify_motion` with ``goto_tolerance``), set
        once its samples pass; None otherwise.
    goto_checks : PoseChecks or None
        The samples-only checks (``between=False`` of :func:`check_poses`) at ``goto_x``,
        set once the motion was checked there: the GOTO path's checks at its blocks, the
        same poses (:meth:`PathCheck.result`).
    """

    x: np.ndarray
    checks: PoseChecks
    fit_w: np.ndarray
    fit_h: np.ndarray
    fit_x: np.ndarray
    hull_flags: int
    limits: Limits
    goto_x: np.ndarray | None = None
    goto_checks: PoseChecks | None = None

    @property
    def pose_fails(self):
        return _pose_fails(self.checks, self.limits)

    @property
    def fit_fails(self):
        """Fitness samples beyond the tolerance, where the swept surface was missed, or
        where the rim passes below the design curve by more than the gouge limit."""
        return ~(self.fit_h <= self.limits.deviation) | (self.fit_h < -self.limits.gouge)

    @property
    def ok(self) -> bool:
        return not (self.pose_fails.any() or self.fit_fails.any())

    @property
    def max_gouge(self) -> float:
        """Deepest gouge of the pose samples and of the rim below the design curve."""
        h = self.fit_h[np.isfinite(self.fit_h)]
        return float(max(self.checks.gouge.max(initial=0.0), -h.min(initial=0.0)))

    @property
    def max_deviation(self) -> float:
        h = self.fit_h[np.isfinite(self.fit_h)]
        return float(max(h.max(initial=0.0), 0.0))

    @property
    def max_collision(self) -> float:
        return float(self.checks.collision.max(initial=0.0))

    @property
    def max_obstacle(self) -> float:
        """Deepest contact of the tool with an obstacle (0: none touched)."""
        return float(self.checks.obstacle.max(initial=0.0))

    @property
    def collisions(self) -> int:
        """Pose samples whose side is inside the material by more than the limit."""
        return int(np.count_nonzero(self.checks.collision > self.limits.gouge))


def check_poses(verifier: Verifier, pose_at, x, limits: Limits, prove_clear: bool = False,
                between: bool = True, known: PoseChecks | None = None):
    """Gouge and collision of the poses ``pose_at(x)``, refined where FCL flags.

    Parameters
    ----------
    verifier : Verifier
        Cutter, exact checker and FCL scene.
    pose_at : callable
        ``(k,) -> (k, 4, 4)`` cutter-to-workpiece matrices at parameters.
    x : (n,) ndarray
        Increasing sample parameters.
    limits : Limits
    prove_clear : bool
        First prove poses clear of the part by FCL (:meth:`Verifier.clear_of_part`) and
        measure exactly only the others: for moves away from the surface (links), where
        most poses are clear and their exact check is the costly part.
    between : bool
        Also check between the samples (FCL's swept segments, refined where they are
        flagged). ``False``: the samples only, the side measured where FCL finds the shank
        (a cylinder at the pose) touching the clearance mesh; ``hull_flags`` is 0.
    known : PoseChecks, optional
        The samples-only checks (``between=False``) of the same ``x``, reused: of the
        samples only those whose side the swept test adds are measured again (the shank
        at a pose lies in the hulls of both its segments, so the swept side mask holds
        the samples-only one).

    Returns
    -------
    x : (n,) ndarray
        All sample parameters, sorted (refinements included).
    checks : PoseChecks
    hull_flags : int
    """
    checker, scene, cutter = verifier.checker, verifier.scene, verifier.cutter
    obstacles, grow = verifier.obstacles, limits.obstacle_margin
    x = np.asarray(x, dtype=float)
    mats = pose_at(x)
    z0 = checker.side_z_min

    def swept(ma, mb):
        """FCL flags of the segments: (part shank or holder, part bottom, obstacle)."""
        s = scene.swept_shank_hits(ma, mb, cutter.radius, z0, cutter.length, cutter.holder)
        g = scene.swept_bottom_gouges(ma, mb, cutter.radius)
        f = (obstacles.swept_hits(ma, mb, cutter, grow) if obstacles is not None
             else np.zeros(len(ma), bool))
        return s, g, f

    def exact(m, side_mask):
        if not prove_clear:
            out = verifier.exact(m, side_mask)
        else:
            clear = verifier.clear_of_part(m)
            out = PoseChecks.zeros(len(m))
            if not clear.all():
                out = out.put(~clear, verifier.exact(m[~clear], side_mask[~clear]))
        if obstacles is not None:
            out = out.with_obstacle(obstacles.depth(m, cutter, grow)[0])
        return out

    def pose_side():
        return scene.shank_hits(mats, cutter.radius, z0, cutter.length, cutter.holder)

    if not between:
        return x, exact(mats, pose_side()), 0
    shank, bottom, fix = swept(mats[:-1], mats[1:])
    hull_flags = int(np.count_nonzero(shank | bottom | fix))
    side = np.zeros(len(x), bool)
    side[:-1] |= shank
    side[1:] |= shank
    if known is None:
        res = exact(mats, side)
    else:
        more = np.flatnonzero(side & ~pose_side())
        res = known if more.size == 0 else known.put(more, exact(mats[more], side[more]))
    xs, parts = [x], [res]
    fail = _pose_fails(res, limits)
    flagged = np.flatnonzero((shank | bottom | fix) & ~fail[:-1] & ~fail[1:])
    lo, hi, sh, fx = x[flagged], x[flagged + 1], shank[flagged], fix[flagged]
    for _ in range(REFINE_DEPTH):
        if lo.size == 0:
            break
        mid = 0.5 * (lo + hi)
        m_lo, m_mid, m_hi = pose_at(lo), pose_at(mid), pose_at(hi)
        r_mid = exact(m_mid, sh)
        xs.append(mid)
        parts.append(r_mid)
        ok_mid = ~_pose_fails(r_mid, limits)
        # the halves that FCL still flags, with passing ends, go one level deeper
        nxt = []
        for a, b, ma, mb in ((lo, mid, m_lo, m_mid), (mid, hi, m_mid, m_hi)):
            s, g, f = swept(ma, mb)
            keep = (s | g | f) & ok_mid
            nxt.append((a[keep], b[keep], s[keep], f[keep]))
        lo, hi, sh, fx = (np.concatenate(parts_) for parts_ in zip(*nxt, strict=True))
    if lo.size:  # FCL still flags: the scene's surface points decide (rib, bulge)
        # at both ends and the middle of each interval; neighbouring intervals share an end
        xk, inverse = np.unique(np.concatenate([lo, 0.5 * (lo + hi), hi]), return_inverse=True)
        shk = np.zeros(len(xk), bool)
        np.logical_or.at(shk, inverse, np.tile(sh, 3))
        xs.append(xk)
        parts.append(verifier.intrusion(pose_at(xk), shk))
        if fx.any():  # an obstacle still flagged between clear samples counts as touched
            d, _ = obstacles.swept_depth(pose_at(lo[fx]), pose_at(hi[fx]), cutter, grow)
            xs.append(0.5 * (lo[fx] + hi[fx]))
            parts.append(PoseChecks.zeros(int(fx.sum())).with_obstacle(d))
    allx = np.concatenate(xs)
    order = np.argsort(allx, kind="stable")
    return allx[order], PoseChecks.concatenate(parts).take(order), hull_flags


def _pose_fails(res: PoseChecks, limits: Limits):
    """Gouge or collision beyond the limit, or any contact with an obstacle."""
    return (res.gouge > limits.gouge) | (res.collision > limits.gouge) | (res.obstacle > 0.0)


def sample_parameters(knots, samples_per_segment):
    """``samples_per_segment`` uniform samples per segment plus the last knot: ``(L s + 1,)``."""
    knots = np.asarray(knots, dtype=float)
    t = np.arange(samples_per_segment) / samples_per_segment
    x = (knots[:-1, None] + t[None, :] * np.diff(knots)[:, None]).ravel()
    return np.append(x, knots[-1])


def verify_motion(verifier: Verifier, motion, curve, w_knots, limits: Limits,
                  samples_per_segment, ahead=None, goto_tolerance: float = 0.0):
    """Check a rational motion of one pass along its whole length.

    In two stages: the pose samples and the fitness first; only a motion that passes
    them is checked between the samples (FCL's swept segments, refined), its sample
    checks reused. A failing check thus lists what the first stage found (``hull_flags``
    0): the planner mends that first, and the between-samples stage runs on every motion
    it accepts.

    With ``goto_tolerance``, the second stage also holds the motion's GOTO parameters
    (:func:`~camkit.motion.linear.machine_samples` at that tolerance) and their
    midpoints: those poses are checked exactly too, and the FCL sweeps run between
    consecutive parameters of the union of both sets. The GOTOs are dense where the
    motion turns fast, which is where a sharp dip between the uniform samples would hide,
    and every interval of the union lies inside an interval of each set, so the sweeps
    test no longer stretch of the motion than either set alone would (one pass of the
    between-samples stage instead of one per set). The fitness points are also measured
    against the whole bottom face at the GOTO poses and their midpoints
    (:func:`~camkit.verify.fitness.sampled_deviation`): where the face (type I) passes
    lower than the rim (type II), the lower one is what is left. The GOTOs go to ``ahead``
    with the first stage's check (``goto_x``), and the result carries its samples-only
    checks there (``goto_checks``): the GOTO path's blocks are these poses
    (:meth:`PathCheck.result`).

    Parameters
    ----------
    verifier : Verifier
    motion : RationalMotion
    curve : PassCurve
        The pass the motion machines.
    w_knots : (L + 1,) ndarray
        Pass-curve parameters of the CC points at the motion's knots.
    limits : Limits
    samples_per_segment : int
        Pose samples per motion segment and fitness samples per CL interval.
    ahead : callable, optional
        ``ahead(motion, check)`` when the first stage passes, before the second, with the
        first stage's check (work that may begin beside it: the certificate and the
        GOTO path's checks, which the between-samples stage rarely undoes).
    goto_tolerance : float
        ``> 0``: the interpolation tolerance of the GOTOs the motion is written at
        (model units); 0: the uniform samples only.

    Returns
    -------
    MotionCheck
    """
    x = sample_parameters(motion.knots, samples_per_segment)
    _, at_samples, _ = check_poses(verifier, motion.matrices, x, limits, between=False)
    w = sample_parameters(w_knots, samples_per_segment)
    pts, _, _, normals = curve.derivatives(w, order=1)
    h, fx = swept_deviation(motion, verifier.cutter.radius, pts, normals, np.interp(w, w_knots, motion.knots))
    check = MotionCheck(x, at_samples, w, h, fx, 0, limits)
    if not check.ok:  # the planner adds CLs for these first; between samples once they pass
        return check
    gotos = (machine_samples(motion, verifier.cutter.radius, goto_tolerance)
             if goto_tolerance > 0 else None)
    if ahead is not None:
        ahead(motion, replace(check, goto_x=gotos))
    if gotos is None:
        x, checks, flags = check_poses(verifier, motion.matrices, x, limits, known=at_samples)
        return MotionCheck(x, checks, w, h, fx, flags, limits)
    written = np.sort(np.concatenate([gotos, 0.5 * (gotos[1:] + gotos[:-1])]))
    new = np.setdiff1d(written, x)
    _, at_new, _ = check_poses(verifier, motion.matrices, new, limits, between=False)
    both = np.concatenate([x, new])
    order = np.argsort(both, kind="stable")
    both = both[order]
    known = PoseChecks.concatenate([at_samples, at_new]).take(order)
    at_gotos = known.take(np.searchsorted(both, gotos))  # every GOTO is in both, exactly
    x, checks, flags = check_poses(verifier, motion.matrices, both, limits, known=known)
    face = sampled_deviation(motion.tip_axis, written, verifier.cutter.radius, pts, normals)
    h = np.where(np.isfinite(face) & ~(h <= face), face, h)
    return MotionCheck(x, checks, w, h, fx, flags, limits, gotos, at_gotos)


def verify_polyline(verifier: Verifier, tips, axes, curve, limits: Limits,
                    samples_per_move, fitness_samples, rim_grow=0.0, spins=None):
    """Check a machine's poly-line path (GOTOs, tip lerp and axis slerp between them).

    Parameters
    ----------
    verifier : Verifier
    tips, axes : (m, 3) ndarray
        The GOTO points of one pass.
    curve : PassCurve
    limits : Limits
    samples_per_move : int
        Pose samples per GOTO interval.
    fitness_samples : int
        Fitness samples along the whole pass curve.
    rim_grow : float
        As :func:`verify_path`.
    spins : (m, 3) ndarray, optional
        Where the cutter frame's ``x`` points at the GOTOs (:class:`PolyLine`): best the
        direction of the CC point (the motion's own frames), where the swept bottom's
        front pieces lie and are tested first.

    Returns
    -------
    MotionCheck
        ``x`` is the poly-line parameter (GOTO index plus fraction).
    """
    return begin_polyline(verifier, tips, axes, curve, limits, samples_per_move,
                          fitness_samples, rim_grow, spins).result()


def begin_polyline(verifier: Verifier, tips, axes, curve, limits: Limits, samples_per_move,
                   fitness_samples, rim_grow=0.0, spins=None) -> PathCheck:
    """:func:`verify_polyline` begun: its fitness offered to the verifier's helper
    process, its ``result()`` the check."""
    path = PolyLine(np.asarray(tips, dtype=float), np.asarray(axes, dtype=float),
                    None if spins is None else np.asarray(spins, dtype=float))
    return begin_path(verifier, path.matrices, tips, curve, limits, samples_per_move,
                      fitness_samples, rim_grow, path.tip_axis)


@dataclass(frozen=True, eq=False)
class PolyLine:
    """A machine's poly-line path: GOTO tips and unit axes ``(m, 3)``, the tip lerp and
    axis slerp between them; path parameter ``s``: GOTO index plus fraction. A value
    (picklable: its fitness may be measured in the helper process).

    ``spins (m, 3)``, optional: where the cutter frame's ``x`` points at the GOTOs, lerped
    between them (:func:`~camkit.motion.linear.pose_matrices`). The cutter is symmetric
    about its axis, so this changes no pose, only where on the rim the checks' samples
    and pieces fall; default the frame of :func:`~camkit.motion.linear.pose_matrices`,
    which turns continuously with the axis.
    """

    tips: np.ndarray
    axes: np.ndarray
    spins: np.ndarray | None = None

    def _move(self, si):
        """The GOTO each parameter's move starts at and the fraction of it: ``(k,), (k,)``."""
        k = np.clip(np.floor(si).astype(int), 0, len(self.tips) - 2)
        return k, si - k

    def tip_axis(self, si):
        """Tips and unit axes at path parameters ``si (k,)``: ``((k, 3), (k, 3))``."""
        k, t = self._move(si)
        return interpolate_tip_axis(self.tips[k], self.axes[k], self.tips[k + 1],
                                    self.axes[k + 1], t)

    def matrices(self, si):
        """Cutter-to-workpiece matrices at ``si``: ``(k, 4, 4)``."""
        if self.spins is None:
            return pose_matrices(*self.tip_axis(si))
        k, t = self._move(si)
        spins = (1.0 - t[:, None]) * self.spins[k] + t[:, None] * self.spins[k + 1]
        return pose_matrices(*self.tip_axis(si), spins)


def verify_path(verifier: Verifier, pose_at, tips, curve, limits: Limits, samples_per_move,
                fitness_samples, rim_grow=0.0, tip_axis_at=None) -> MotionCheck:
    """Check a machine's path of moves between blocks, whatever it interpolates: its pose
    checks here, its fitness perhaps beside them in the helper (:func:`begin_path`)."""
    return begin_path(verifier, pose_at, tips, curve, limits, samples_per_move,
                      fitness_samples, rim_grow, tip_axis_at).result()


def begin_path(verifier: Verifier, pose_at, tips, curve, limits: Limits, samples_per_move,
               fitness_samples, rim_grow=0.0, tip_axis_at=None) -> PathCheck:
    """Begin the check of a machine's path of moves between blocks, whatever it
    interpolates.

    Parameters
    ----------
    verifier : Verifier
    pose_at : callable
        ``(k,) -> (k, 4, 4)``: the cutter pose at path parameters ``s`` (block index plus
        fraction, ``0 <= s <= m - 1``), as the machine moves (poly-line, joint-linear, ...).
    tips : (m, 3) ndarray
        Tool tips at the blocks (they set the density of the fitness samples).
    curve : PassCurve
    limits : Limits
    samples_per_move : int
        Pose samples per move.
    fitness_samples : int
        Fitness samples along the whole pass curve.
    rim_grow : float
        The surface error is measured with the bottom disc grown by this much (gouge,
        collision and obstacles with the true tool): a machine path that stays within
        ``e`` of a verified motion (every tool point within ``e`` of where the motion puts
        it) moves the rim, where the design points of the pass curve lie (the CC points
        are rim points), by up to ``e`` sideways, which would drop a point just off the
        disc and measure it against a farther pose; the pass's share ``e`` is given here.
    tip_axis_at : callable, optional
        ``(k,) -> ((k, 3), (k, 3))``: the tips and unit axes of ``pose_at`` (all the
        fitness needs, cheaper than whole matrices); default: read from ``pose_at``.
        Given, it must pickle (a method of a value such as :class:`PolyLine`): the
        fitness is then offered to the verifier's helper process (:meth:`Verifier.begin`),
        beside the pose checks, which are done here (they need the FCL scene, whose
        BVHs a worker would have to build again; their batches of exact checks are split
        with the worker while it is idle).

    Returns
    -------
    PathCheck
        Its ``result()`` is the :class:`MotionCheck`, ``x`` the path parameter.
    """
    radius = verifier.cutter.radius
    s = sample_parameters(np.arange(len(tips), dtype=float), samples_per_move)
    w = np.linspace(*curve.domain, fitness_samples + 1)
    pts, _, _, normals = curve.derivatives(w, order=1)
    # fitness samples no farther apart than a twentieth of the radius, so that every design point
    # lies under the disc of some sample before the bracket is refined
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    per_move = np.maximum(1, np.ceil(steps / (FIT_SPACING * radius)).astype(int))
    dense = np.concatenate([k + np.arange(n) / n for k, n in enumerate(per_move)] + [[len(tips) - 1.0]])
    here = tip_axis_at is None  # a closure over pose_at does not pickle: measured here
    if here:
        def tip_axis_at(si):
            m = pose_at(si)
            return m[..., :3, 3], m[..., :3, 2]
    fitness = verifier.begin(sampled_deviation, tip_axis_at, dense, radius + rim_grow, pts,
                             normals, here=here)

    def poses(at_blocks=None):
        known = None
        if at_blocks is not None:  # the blocks measured already: the samples between them here
            blocks = np.arange(0, len(s), samples_per_move)
            rest = np.setdiff1d(np.arange(len(s)), blocks)
            if verifier.obstacles is not None:  # at this path's margin
                depth, _ = verifier.obstacles.depth(pose_at(s[blocks]), verifier.cutter,
                                                    limits.obstacle_margin)
                at_blocks = at_blocks.with_obstacle(depth)
            _, at_rest, _ = check_poses(verifier, pose_at, s[rest], limits, between=False)
            order = np.argsort(np.concatenate([blocks, rest]))
            known = PoseChecks.concatenate([at_blocks, at_rest]).take(order)
        return check_poses(verifier, pose_at, s, limits, known=known)
    return PathCheck(poses, fitness, w, limits)


@dataclass(frozen=True, eq=False)
class PathCheck:
    """A machine path's check begun: its pose checks (``poses(at_blocks)``: ``x, checks,
    hull_flags`` of :func:`check_poses`), done here when the result is asked for, and
    its fitness (``fitness.result()``: the heights at ``w``), an
    :class:`~camkit.verify.helper.Offer` to the verifier's helper process
    (:meth:`Verifier.begin`) or a :class:`~camkit.verify.helper.Here`."""

    poses: Callable
    fitness: object
    w: np.ndarray
    limits: Limits

    def result(self, at_blocks: PoseChecks | None = None) -> MotionCheck:
        """The path's check: the pose checks here, then the fitness (the worker's if it
        took it meanwhile, else done here).

        ``at_blocks``, optional: the samples-only checks (``between=False`` of
        :func:`check_poses`) of the path's poses at its blocks, already made, reused
        (their obstacle depths measured again at this path's margin): the GOTO path's
        blocks are its motion's poses at the GOTOs (:attr:`MotionCheck.goto_checks`).
        Its figures are the same as those measured here, up to the rounding in which the
        two build the same pose."""
        x, checks, flags = self.poses(at_blocks)
        return MotionCheck(x, checks, self.w, self.fitness.result(),
                           np.full(len(self.w), np.nan), flags, self.limits)

    def cancel(self):
        """Withdraw the fitness where the worker has not taken it."""
        self.fitness.cancel()
