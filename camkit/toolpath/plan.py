"""One iso-parametric pass, end to end: the paper's section 4 as a loop.

1. CC points on the pass curve (Eqs. 11-12), :func:`~camkit.toolpath.cc_points.cc_parameters`;
2. gouge- and collision-free CLs (Eq. 10 and the correction of 4.1.2),
   :func:`~camkit.toolpath.orientation.orient`;
3. the path through them: the paper's C2 cubic rational motion (4.2), or any other
   :class:`~camkit.toolpath.interpolation.Interpolation` (the benchmarks' linear path);
4. verification along the whole path (4.3.1) by the
   :class:`~camkit.verify.verifier.Verifier`, and modification (4.3.2): for each failing
   CL interval the worst sample's CC-curve point ``P(0, t)`` is projected onto the pass
   curve and becomes a supplementary CC point; its CL is found as in step 2 and the path
   is rebuilt. Repeat until the path passes, or stop at ``max_iterations`` with an
   :class:`~camkit.errors.InfeasibleError` that says where and why.
"""
from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import Future
from dataclasses import dataclass

import numpy as np

from camkit.errors import DegenerateError, InfeasibleError
from camkit.geometry import dualquat as dqm
from camkit.motion.rational_motion import RationalMotion
from camkit.options import OPERATION_DEFAULTS
from camkit.toolpath.cc_points import cc_parameters
from camkit.toolpath.cls import PassCLs
from camkit.toolpath.frames import AcrossCurve, PassCurve
from camkit.toolpath.interpolation import Interpolation, LinearPath, RationalInterpolation
from camkit.toolpath.orientation import Orientation, OrientationRules, orient
from camkit.verify.certificate import Certificate
from camkit.verify.motion_check import MotionCheck
from camkit.verify.verifier import Verifier

__all__ = ["PassSettings", "PassResult", "Round", "plan_pass", "certificate_line", "MIN_GAP_FRACTION"]

#: A supplementary CC point closer than this fraction of its interval to an existing CC
#: point is moved to the middle of the interval instead.
MIN_GAP_FRACTION = 0.15
#: Samples along a pass at which its regularity is checked.
REGULARITY_SAMPLES = 257
#: A pass whose speed |C'(w)| falls below this fraction of its mean is degenerate there.
DEGENERATE_SPEED = 1e-6

#: A CL's own posture must gouge (and collide) by at most this fraction of the gouge
#: limit: the paper's "distance close to 0" at a CL; the rest of the budget is left for
#: the motion between CLs.
CL_GOUGE_FRACTION = 0.1


@dataclass(frozen=True)
class PassSettings:
    """Everything a pass needs besides the geometry and the verifier.

    Attributes
    ----------
    cc_tolerance : float
        The paper's ``tau`` of Eqs. 11-12 (model units).
    rules : OrientationRules
    max_iterations : int
        Verify-and-modify rounds after the first at most.
    samples_per_segment : int
        Pose samples per motion segment and fitness samples per CL interval.
    correct : bool
        False: keep the default posture and do not modify (the paper's Fig. 8a).
    smooth : bool
        Spread stronger postures to neighbours (:func:`_smooth`).
    verification : str
        ``sampled``: the sampled checks decide the loop; ``certified``: a motion they pass
        must also be certified (:meth:`Verifier.certify`), and where it is not, the
        witness (or the worst undecided place) becomes a supplementary CC point. The
        certificate is computed for the final motion either way.
    probe_blocked : bool
        A pass blocked at some CC points searches postures along the whole pass
        (``BLOCK_PROBE_RADII`` apart) to report every blocked stretch in
        :attr:`InfeasibleError.blocked`; for a caller that cuts the pass where it can
        (``on_infeasible: skip``), else only the CC points are reported.
    """

    cc_tolerance: float
    rules: OrientationRules
    max_iterations: int = OPERATION_DEFAULTS["max_iterations"]
    samples_per_segment: int = OPERATION_DEFAULTS["samples_per_segment"]
    correct: bool = True
    smooth: bool = OPERATION_DEFAULTS["smooth_postures"]
    verification: str = OPERATION_DEFAULTS["verification"]
    probe_blocked: bool = False


@dataclass(frozen=True, eq=False)
class Round:
    """One verify-and-modify round: what the motion had and what the checks found."""

    n_cl: int
    max_gouge: float
    max_deviation: float
    collisions: int
    pose_fails: int
    fitness_fails: int
    hull_flags: int


@dataclass(frozen=True, eq=False)
class PassResult:
    """A verified pass.

    Attributes
    ----------
    direction : str
        ``v``: the pass ``S(at, w)``; ``u``: ``S(w, at)``.
    at : float
        The fixed parameter.
    cls : PassCLs
        The final CLs, in order (the motion's knots are at them).
    motion : RationalMotion or LinearPath
        The verified path.
    check : MotionCheck
        The checks of the final path.
    rounds : tuple of Round
        One per verify-and-modify round, the first being the initial path.
    history : tuple of (path, (k,) ndarray, (j,) ndarray)
        Per round: the path, the path parameters of its gouging or colliding pose
        samples, and the running parameters of its fitness samples out of tolerance
        (the paper's Fig. 9).
    initial_w : (m0,) ndarray
        Running parameters of the first CC points (Eqs. 11-12).
    initial_default_gouge, initial_default_collision : (m0,) ndarray
        Exact depths there at the default posture, before any correction (the paper's
        Fig. 8a).
    certificate : Certificate or None
        The bound over the whole continuous motion (None for a path that is not a
        rational motion).
    reverse : bool
        Cut against the surface parameter (:class:`~camkit.toolpath.frames.PassCurve`):
        the running parameters ``w`` above stand for ``lo + hi - w``.
    across : AcrossCurve or None
        The curve of a curved (iso-scallop) pass; ``at`` is then its label.
    """

    direction: str
    at: float
    cls: PassCLs
    motion: RationalMotion | LinearPath
    check: MotionCheck
    rounds: tuple[Round, ...]
    history: tuple
    initial_w: np.ndarray
    initial_default_gouge: np.ndarray
    initial_default_collision: np.ndarray
    certificate: Certificate | None = None
    reverse: bool = False
    across: AcrossCurve | None = None

    @property
    def n_modifications(self) -> int:
        return len(self.rounds) - 1


def _check_regular(curve):
    """Refuse a pass on which the cutting direction is undefined (a pole, a collapsed edge).

    Raises
    ------
    DegenerateError
        Naming the first degenerate point.
    """
    w = np.linspace(*curve.domain, REGULARITY_SAMPLES)
    point, dw, _, normal = curve.derivatives(w, order=1)
    speed = np.linalg.norm(dw, axis=1)
    finite = np.all(np.isfinite(point), axis=1) & np.all(np.isfinite(normal), axis=1)
    bad = ~finite | (speed <= DEGENERATE_SPEED * max(float(np.mean(speed)), np.finfo(float).tiny))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        uv = curve.uv(w[k])
        what = ("the whole pass lies on a collapsed edge (pole)" if bad.all() else
                "the pass runs through a degenerate point (pole or cusp)")
        raise DegenerateError(
            f"pass {curve.label}: {what} of the surface at (u, v)=({uv[0]:.6g}, "
            f"{uv[1]:.6g}), point ({point[k, 0]:.6g}, {point[k, 1]:.6g}, {point[k, 2]:.6g}): the "
            f"cutting direction is undefined there")


def _infeasible(curve, w, ori: Orientation, idx, rules: OrientationRules, verifier=None):
    uv = curve.uv(w[idx])
    pt = curve.points(w[idx])
    if np.isinf(ori.collision[idx]):  # Verifier.check_postures: an obstacle is touched
        name = "a fixture, or another patch of the part deeper than gouge_tolerance"
        if verifier is not None and verifier.obstacles is not None:
            m = dqm.dq_to_matrix(ori.poses[idx][None])
            _, at = verifier.obstacles.depth(m, verifier.cutter, verifier.limits.obstacle_margin)
            if np.all(np.isfinite(at[0])):
                name = verifier.obstacles.name_at(at[0])
        what = f"touches an obstacle ({name})"
    else:
        what = ("gouges" if ori.gouge[idx] > ori.collision[idx] else "collides") + \
            f" by {max(ori.gouge[idx], ori.collision[idx]):.4g}"
    return InfeasibleError(
        f"pass {curve.label}: no gouge-free, collision-free posture at CC "
        f"(u, v)=({uv[0]:.6g}, {uv[1]:.6g}), point ({pt[0]:.6g}, {pt[1]:.6g}, {pt[2]:.6g}) "
        f"within max_lead={rules.max_lead:g} and max_tilt={rules.max_tilt:g} deg: the default "
        f"posture {what}", at_s=float(curve.surface_parameter(w[idx])))


#: Where a pass is blocked, the postures are searched again at points this many cutter
#: radii apart along it (by arc length), so that every blocked stretch is found at once
#: (the pieces of the pass are then cut beside all of them, not one CC point at a time).
BLOCK_PROBE_RADII = 0.5
#: Chords of the arc-length table of that probe.
BLOCK_PROBE_CHORDS = 512


def _blocked(curve: PassCurve, w_bad, verifier: Verifier, accept, rules: OrientationRules):
    """The running surface parameters (sorted) of the CC points ``w_bad`` without a
    posture and of every probe point without one, ``BLOCK_PROBE_RADII`` radii apart."""
    t = np.linspace(*curve.domain, BLOCK_PROBE_CHORDS + 1)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(curve.points(t), axis=0),
                                                          axis=1))])
    n = max(2, int(np.ceil(arc[-1] / (BLOCK_PROBE_RADII * verifier.cutter.radius))) + 1)
    probe = np.interp(np.linspace(0.0, arc[-1], n), arc, t)
    ok = orient(curve, probe, verifier, accept, rules).feasible
    return np.sort(curve.surface_parameter(np.concatenate([w_bad, probe[~ok]])))


def plan_pass(curve: PassCurve, verifier: Verifier, settings: PassSettings,
              interpolation: Interpolation | None = None,
              progress: Callable[[str], None] | None = None,
              certify: Callable | None = None,
              ahead: Callable | None = None) -> PassResult:
    """Plan, verify and modify one pass.

    Parameters
    ----------
    curve : PassCurve
    verifier : Verifier
        The checks and their limits (best the pass's band, :meth:`Verifier.for_pass`).
    settings : PassSettings
    interpolation : Interpolation, optional
        How the path runs between CLs; default the paper's
        :class:`~camkit.toolpath.interpolation.RationalInterpolation`.
    progress : callable, optional
        ``progress(message)`` for a line on each round.
    certify : callable, optional
        ``certify(motion)``: the certificate of a motion that passes the checks; default
        :meth:`Verifier.certify`. With ``verification: sampled`` it decides nothing, and it
        may return a ``concurrent.futures.Future`` (computed beside the work that follows,
        :meth:`Verifier.certify_in`), which :attr:`PassResult.certificate` then holds for
        the caller to resolve; it is then called as soon as the motion's checks at its
        samples pass, before those between them (and at its GOTO parameters), and its
        result ignored if they fail.
    ahead : callable, optional
        ``ahead(motion, check)`` as soon as a motion's checks at its samples pass
        (``check``: theirs), before those between them: work on the motion that may begin
        beside them (the pipeline begins the checks of its GOTO path: their fitness offered
        to the helper process). It may return what it began, with a ``cancel()`` method,
        which is called if the motion then fails its checks (or, with ``verification:
        certified``, its certificate).

    Returns
    -------
    PassResult

    Raises
    ------
    InfeasibleError
        A CC point has no admissible posture, or the loop does not converge.
    """
    interpolation = interpolation or RationalInterpolation()
    rules = settings.rules
    radius = verifier.cutter.radius
    _check_regular(curve)
    w = cc_parameters(curve, settings.cc_tolerance)
    accept = CL_GOUGE_FRACTION * verifier.limits.gouge
    ori = orient(curve, w, verifier, accept, rules, correct=settings.correct)
    initial_w, g0, c0 = w.copy(), ori.default_gouge, ori.default_collision
    if settings.correct and not ori.feasible.all():
        e = _infeasible(curve, w, ori, int(np.flatnonzero(~ori.feasible)[0]), rules, verifier)
        e.blocked = (_blocked(curve, w[~ori.feasible], verifier, accept, rules)
                     if settings.probe_blocked else
                     np.sort(curve.surface_parameter(w[~ori.feasible])))
        raise e
    cls = PassCLs.at(curve, w, ori.lead, ori.tilt, ori.poses)
    if settings.correct and settings.smooth:
        cls = _smooth(curve, cls, verifier, accept)
    rounds, history = [], []
    certificate = None
    deferred = certify is not None and settings.verification == "sampled"
    for it in range(settings.max_iterations + 1):
        cls = cls.aligned()
        path = interpolation.build(cls, radius)
        begun = []  # a deferred certificate starts once the samples pass (the rest rarely fails)
        started = []  # what ``ahead`` began: withdrawn unless the pass ends with this motion

        def early(p, c, b=begun, s=started):
            if deferred:
                b.append(certify(p))
            if ahead is not None:
                s.append(ahead(p, c))
        check = interpolation.verify(path, curve, cls, verifier, settings.samples_per_segment,
                                     ahead=early if deferred or ahead is not None else None)
        pf, ff = check.pose_fails, check.fit_fails
        rounds.append(Round(len(cls), check.max_gouge, check.max_deviation, check.collisions,
                            int(pf.sum()), int(ff.sum()), check.hull_flags))
        history.append((path, check.x[pf], check.fit_w[ff]))
        if progress:
            progress(f"pass {curve.label} round {it}: {len(cls)} CLs, "
                     f"max gouge {check.max_gouge:.3g}, max deviation {check.max_deviation:.3g}, "
                     f"{int(pf.sum())} gouging/colliding poses, {int(ff.sum())} points out of "
                     f"tolerance")
        certificate = None
        if begun and not check.ok and isinstance(begun[0], Future):
            # the checks between samples (or at the GOTOs) failed: not the motion to
            # certify. Its certificate has mostly begun already (the helper was idle) and
            # then runs to its end, its result ignored; a later motion's queues behind it
            begun[0].cancel()
        if check.ok and isinstance(path, RationalMotion):
            certificate = (begun[0] if begun else certify(path)) if deferred else verifier.certify(path)
            if progress and not deferred:
                progress(f"pass {curve.label} round {it}: " + certificate_line(certificate))
        decided = (not settings.correct or
                   (check.ok and (settings.verification == "sampled" or certificate is None
                                  or certificate.certified)))
        if not (check.ok and decided):  # a failed check, or a certificate that decides so
            for work in started:
                if work is not None:
                    work.cancel()
        if decided:
            break
        if it == settings.max_iterations:
            e = InfeasibleError(
                f"pass {curve.label}: the verify-and-modify loop did not "
                f"converge in max_iterations={settings.max_iterations}: "
                + (_worst(curve, check, path, verifier) if not check.ok
                   else certificate_line(certificate)))
            if pf.any():  # where the poses still fail: the stretches a piece must leave out
                cc, seed = interpolation.contacts(path, check.x[pf], cls, radius)
                e.blocked = np.sort(curve.surface_parameter(curve.closest_parameter(cc, seed)))
            raise e
        if check.ok:  # sampled checks pass, the certificate does not: refine where it fails
            new_w = _at_motion(curve, interpolation, path, cls, radius,
                               np.array([certificate.worst_x]))
        else:
            new_w = _supplementary(curve, interpolation, path, check, cls, radius)
        cls = cls.insert(_supplementary_cls(curve, cls, new_w, verifier, accept, rules))
        if settings.smooth:
            cls = _smooth(curve, cls, verifier, accept)
    return PassResult(curve.direction, float(curve.at), cls.on(curve).aligned(), path, check,
                      tuple(rounds), tuple(history), initial_w, g0, c0, certificate,
                      curve.reverse, curve.across)


def certificate_line(c: Certificate) -> str:
    """One line on a certificate."""
    head = "certified" if c.certified else "not certified"
    where = (f", witness {c.witness.depth:.3g} deep at x={c.witness.x:.6g}" if c.witness else
             ("" if c.certified else f", undecided near x={c.worst_x:.6g}"))
    return (f"{head}: gouge <= {c.gouge_bound:.3g}, collision <= {c.collision_bound:.3g} "
            f"(limit {c.limit:.3g}){where}")


def _supplementary_cls(curve, cls: PassCLs, new_w, verifier: Verifier, accept,
                       rules: OrientationRules) -> PassCLs:
    """CLs at supplementary CC points: the neighbours' posture interpolated along the
    pass when it passes the checks (no orientation jump for the motion to ring over),
    else the search of :func:`orient`. Raises :class:`InfeasibleError` if neither works."""
    lead_i = np.interp(new_w, cls.w, cls.lead)
    tilt_i = np.interp(new_w, cls.w, cls.tilt)
    poses, g, c = verifier.check_postures(curve, new_w, lead_i, tilt_i)
    ok = (g <= accept) & (c <= accept)
    if not ok.all():
        bad = np.flatnonzero(~ok)
        found = orient(curve, new_w[bad], verifier, accept, rules)
        if not found.feasible.all():
            raise _infeasible(curve, new_w[bad], found,
                              int(np.flatnonzero(~found.feasible)[0]), rules, verifier)
        lead_i[bad], tilt_i[bad], poses[bad] = found.lead, found.tilt, found.poses
    return PassCLs.at(curve, new_w, lead_i, tilt_i, poses)


#: Sweeps of :func:`_smooth` at most.
SMOOTH_SWEEPS = 8
#: Posture difference (degrees) below which neighbouring postures count as equal.
SMOOTH_DEG = 0.5


def _smooth(curve, cls: PassCLs, verifier: Verifier, accept) -> PassCLs:
    """Spread stronger postures to neighbouring CLs where the checks allow it.

    The first feasible posture of each CC point (the paper's rule) can jump between
    neighbours; a C2 spline through such a jump rings. With
    ``operation.smooth_postures`` a CL whose neighbour is turned further from the default
    (larger ``lead + |tilt|``) takes that neighbour's posture when it passes the same
    checks: fewer CLs and calmer rotary axes, at the price of a lead larger than needed.
    """
    idx = np.arange(len(cls))
    for _ in range(SMOOTH_SWEEPS):
        strength = cls.lead + np.abs(cls.tilt)
        nb = np.full((2, len(cls)), -np.inf)
        nb[0, 1:], nb[1, :-1] = strength[:-1], strength[1:]
        src = np.where(np.argmax(nb, axis=0) == 0, idx - 1, idx + 1)
        cand = np.flatnonzero(nb.max(axis=0) > strength + SMOOTH_DEG)
        if cand.size == 0:
            break
        p, g, c = verifier.check_postures(curve, cls.w[cand], cls.lead[src[cand]],
                                          cls.tilt[src[cand]])
        ok = (g <= accept) & (c <= accept)
        if not ok.any():
            break
        take = cand[ok]
        cls = cls.with_postures(take, cls.lead[src[take]], cls.tilt[src[take]], p[ok])
    return cls


def _obstacle_near(path, x, verifier):
    """The name of the obstacle nearest the tool at motion parameter ``x`` (its contact
    may lie between samples: the tool grown by a radius is asked), or None."""
    if verifier is None or verifier.obstacles is None or not hasattr(path, "matrices"):
        return None
    m = np.asarray(path.matrices(np.array([x])), float).reshape(-1, 4, 4)
    _, at = verifier.obstacles.depth(m, verifier.cutter, verifier.cutter.radius)
    return verifier.obstacles.name_at(at[0]) if np.all(np.isfinite(at[0])) else None


def _worst(curve, check, path=None, verifier=None):
    """One line on the worst remaining problem of a check (the obstacle named when
    ``path`` and ``verifier`` are given)."""
    c, lim = check.checks, check.limits
    if (c.obstacle > 0.0).any():
        k = int(np.argmax(c.obstacle))
        name = _obstacle_near(path, float(check.x[k]), verifier)
        return (f"the tool touches an obstacle{f' ({name})' if name else ''} "
                f"({c.obstacle[k]:.3g} deep) at motion parameter {check.x[k]:.4g}")
    if check.pose_fails.any():
        k = int(np.argmax(np.maximum(c.gouge, c.collision)))
        kind, depth = (("gouge", c.gouge[k]) if c.gouge[k] >= c.collision[k]
                       else ("collision", c.collision[k]))
        uv = c.gouge_uv[k] if kind == "gouge" else c.collision_uv[k]
        return (f"{kind} {depth:.3g} (limit {lim.gouge:.3g}) near (u, v)=({uv[0]:.4g}, "
                f"{uv[1]:.4g})")
    h = np.where(np.isfinite(check.fit_h), check.fit_h, np.inf)
    k = int(np.argmax(h))
    uv = curve.uv(check.fit_w[k])
    return (f"surface error {h[k]:.3g} (limit {lim.deviation:.3g}) at (u, v)=({uv[0]:.4g}, "
            f"{uv[1]:.4g})")


def _supplementary(curve, interpolation: Interpolation, path, check: MotionCheck,
                   cls: PassCLs, radius: float):
    """Running parameters of supplementary CC points (paper 4.3.1): one per failing CL
    interval, ``(k,)``.

    A gouging or colliding pose sample contributes the point of the pass curve nearest
    its CC-curve point ``P(0, t)`` (Eq. 13); a fitness sample out of tolerance
    contributes its own design point. Per interval the worst one (relative to its limit)
    is kept, strictly inside the interval.
    """
    c, lim, w = check.checks, check.limits, cls.w
    cand_w, cand_bad = [], []
    pf = np.flatnonzero(check.pose_fails)
    if pf.size:
        cc, seed = interpolation.contacts(path, check.x[pf], cls, radius)
        cand_w.append(curve.closest_parameter(cc, seed))
        bad = np.maximum(c.gouge[pf], c.collision[pf]) / lim.gouge
        cand_bad.append(np.where(c.obstacle[pf] > 0.0, np.inf, bad))
    ff = np.flatnonzero(check.fit_fails)
    if ff.size:
        cand_w.append(check.fit_w[ff])
        h = check.fit_h[ff]
        cand_bad.append(np.where(np.isfinite(h), h / lim.deviation, np.inf))
    return _one_per_interval(w, np.concatenate(cand_w), np.concatenate(cand_bad))


def _at_motion(curve, interpolation: Interpolation, path, cls: PassCLs, radius: float, x):
    """Supplementary CC points where the motion is at parameters ``x (k,)``: the pass
    curve's points nearest the poses' CC-curve points, one per CL interval."""
    cc, seed = interpolation.contacts(path, x, cls, radius)
    cw = curve.closest_parameter(cc, seed)
    return _one_per_interval(cls.w, cw, np.ones(len(cw)))


def _one_per_interval(w, cw, cb):
    """Of candidate running parameters ``cw`` with badness ``cb``, the worst of each CL
    interval of ``w``, kept ``MIN_GAP_FRACTION`` inside it (else its middle): ``(k,)``."""
    interval = np.clip(np.searchsorted(w, cw, side="right") - 1, 0, len(w) - 2)
    out = []
    for s in np.unique(interval):  # one per failing interval: a handful per round
        idx = np.flatnonzero(interval == s)
        wn = float(cw[idx[np.argmax(cb[idx])]])
        a, b = w[s], w[s + 1]
        gap = MIN_GAP_FRACTION * (b - a)
        if not (a + gap <= wn <= b - gap):
            wn = 0.5 * (a + b)
        out.append(wn)
    return np.array(out)
