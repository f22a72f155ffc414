"""One iso-parametric pass, end to end: the paper's section 4 as a loop.

1. CC points on the pass curve (Eqs. 11-12), :func:`~camkit.toolpath.cc_points.cc_parameters`;
2. gouge- and collision-free CLs (Eq. 10 and the correction of 4.1.2),
   :func:`~camkit.toolpath.orientation.orient`;
3. the C2 cubic rational motion through them (4.2),
   :func:`~camkit.motion.interpolate.interpolate_poses`;
4. verification along the whole motion (4.3.1), :func:`~camkit.verify.motion_check.verify_motion`,
   and modification (4.3.2): for each failing segment the worst sample's CC-curve point
   ``P(0, t)`` is projected onto the pass curve and becomes a supplementary CC point;
   its CL is found as in step 2 and the motion is rebuilt. Repeat until the motion
   passes, or stop at ``max_iterations`` with an :class:`~camkit.errors.InfeasibleError`
   that says where and why.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.errors import InfeasibleError
from camkit.geometry import dualquat as dqm
from camkit.motion.interpolate import interpolate_poses, pose_knots
from camkit.toolpath.cc_points import cc_parameters
from camkit.toolpath.frames import local_frames
from camkit.toolpath.orientation import check_postures, orient
from camkit.verify.motion_check import verify_motion

__all__ = ["PassSettings", "PassResult", "Round", "plan_pass", "MIN_GAP_FRACTION"]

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
    """Everything a pass needs besides the geometry (lengths in model units)."""

    cc_tolerance: float
    limits: object              # verify.motion_check.Limits
    rules: object               # toolpath.orientation.OrientationRules
    max_iterations: int = 10
    samples_per_segment: int = 32
    end_condition: str = "bessel"
    correct: bool = True        # False: keep the default posture (paper Fig. 8a)
    smooth: bool = True         # spread stronger postures to neighbours (see _smooth)
    confirm_tolerance: float = 0.0  # > 0: confirm a passing motion at its GOTO samples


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
    direction, at : the pass ``S(at, w)`` (``v``) or ``S(w, at)`` (``u``).
    w : (m,) ndarray
        Running parameters of the final CC points (knots of the motion in order).
    cc_uv, cc : (m, 2), (m, 3) ndarray
    lead, tilt : (m,) ndarray, degrees
    poses : (m, 8) ndarray
    motion : RationalMotion
    check : MotionCheck of the final motion
    rounds : tuple of Round, the first being the initial motion
    history : tuple of (RationalMotion, (k,) motion parameters of gouging/colliding pose
        samples, (j,) pass parameters of fitness samples out of tolerance), per round: the
        paper's Fig. 9
    initial : Orientation at the first CC points with the default posture measured
        (``initial.gouge`` is the paper's Fig. 8a)
    """

    direction: str
    at: float
    w: np.ndarray
    cc_uv: np.ndarray
    cc: np.ndarray
    lead: np.ndarray
    tilt: np.ndarray
    poses: np.ndarray
    motion: object
    check: object
    rounds: tuple
    history: tuple
    initial_w: np.ndarray
    initial_default_gouge: np.ndarray
    initial_default_collision: np.ndarray

    @property
    def n_modifications(self) -> int:
        return len(self.rounds) - 1


def _check_regular(curve):
    """Refuse a pass on which the cutting direction is undefined (a pole, a collapsed edge).

    Raises
    ------
    InfeasibleError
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
        raise InfeasibleError(
            f"pass {curve.direction}={curve.at:g}: {what} of the surface at (u, v)=({uv[0]:.6g}, "
            f"{uv[1]:.6g}), point ({point[k, 0]:.6g}, {point[k, 1]:.6g}, {point[k, 2]:.6g}): the "
            f"cutting direction is undefined there")


def _infeasible(curve, w, ori, idx, rules):
    uv = curve.uv(w[idx])
    pt = curve.points(w[idx])
    what = "gouges" if ori.gouge[idx] > ori.collision[idx] else "collides"
    return InfeasibleError(
        f"pass {curve.direction}={curve.at:g}: no gouge-free, collision-free posture at CC "
        f"(u, v)=({uv[0]:.6g}, {uv[1]:.6g}), point ({pt[0]:.6g}, {pt[1]:.6g}, {pt[2]:.6g}) "
        f"within max_lead={rules.max_lead:g} and max_tilt={rules.max_tilt:g} deg: the default "
        f"posture {what} by {max(ori.gouge[idx], ori.collision[idx]):.4g}")


def plan_pass(curve, cutter, checker, scene, settings: PassSettings, progress=None):
    """Plan, verify and modify one pass.

    Parameters
    ----------
    curve : PassCurve
    cutter : FlatEndCutter
    checker : InterferenceChecker
    scene : CollisionScene
    settings : PassSettings
    progress : callable, optional
        ``progress(message)`` for a line on each round.

    Returns
    -------
    PassResult

    Raises
    ------
    InfeasibleError
        A CC point has no admissible posture, or the loop does not converge.
    """
    rules = settings.rules
    limits = settings.limits
    _check_regular(curve)
    w = cc_parameters(curve, settings.cc_tolerance)
    accept = CL_GOUGE_FRACTION * limits.gouge
    ori = orient(curve, w, cutter, checker, scene, accept, rules, correct=settings.correct)
    initial_w, g0, c0 = w.copy(), ori.default_gouge, ori.default_collision
    if settings.correct and not ori.feasible.all():
        raise _infeasible(curve, w, ori, int(np.flatnonzero(~ori.feasible)[0]), rules)
    lead, tilt, poses = ori.lead, ori.tilt, ori.poses
    if settings.correct and settings.smooth:
        lead, tilt, poses = _smooth(curve, w, lead, tilt, poses, cutter, checker, scene, accept)
    rounds, history = [], []
    for it in range(settings.max_iterations + 1):
        poses = dqm.align_signs(poses)
        motion = interpolate_poses(poses, pose_knots(poses, cutter.radius), settings.end_condition)
        motion.check_weights()
        check = verify_motion(motion, curve, w, checker, scene, cutter, limits,
                              settings.samples_per_segment)
        if check.ok and settings.confirm_tolerance > 0:
            check = _confirm(motion, curve, check, checker, scene, cutter,
                             settings.confirm_tolerance)
        pf, ff = check.pose_fails, check.fit_fails
        rounds.append(Round(len(w), check.max_gouge, check.max_deviation, check.collisions,
                            int(pf.sum()), int(ff.sum()), check.hull_flags))
        history.append((motion, check.x[pf], check.fit_w[ff]))
        if progress:
            progress(f"pass {curve.direction}={curve.at:g} round {it}: {len(w)} CLs, "
                     f"max gouge {check.max_gouge:.3g}, max deviation {check.max_deviation:.3g}, "
                     f"{int(pf.sum())} gouging/colliding poses, {int(ff.sum())} points out of "
                     f"tolerance")
        if check.ok or not settings.correct:
            break
        if it == settings.max_iterations:
            raise InfeasibleError(
                f"pass {curve.direction}={curve.at:g}: the verify-and-modify loop did not "
                f"converge in max_iterations={settings.max_iterations}: "
                + _worst(curve, check))
        new_w = _supplementary(curve, cutter, motion, check, w)
        new_lead, new_tilt, new_poses = _supplementary_postures(
            curve, w, lead, tilt, new_w, cutter, checker, scene, accept, rules)
        order = np.argsort(np.concatenate([w, new_w]), kind="stable")
        w = np.concatenate([w, new_w])[order]
        lead = np.concatenate([lead, new_lead])[order]
        tilt = np.concatenate([tilt, new_tilt])[order]
        poses = np.concatenate([poses, new_poses])[order]
        if settings.smooth:
            lead, tilt, poses = _smooth(curve, w, lead, tilt, poses, cutter, checker, scene, accept)
    origin, _ = local_frames(curve, w)
    return PassResult(curve.direction, float(curve.at), w, curve.uv(w), origin, lead, tilt,
                      dqm.align_signs(poses), motion, check, tuple(rounds), tuple(history),
                      initial_w, g0, c0)


def _supplementary_postures(curve, w, lead, tilt, new_w, cutter, checker, scene, accept, rules):
    """Postures of supplementary CC points: the neighbours' posture interpolated along the
    pass when it passes the checks (no orientation jump for the motion to ring over),
    else the search of :func:`orient`. Raises :class:`InfeasibleError` if neither works."""
    lead_i = np.interp(new_w, w, lead)
    tilt_i = np.interp(new_w, w, tilt)
    poses, g, c = check_postures(curve, new_w, lead_i, tilt_i, cutter, checker, scene)
    ok = (g <= accept) & (c <= accept)
    if ok.all():
        return lead_i, tilt_i, poses
    bad = np.flatnonzero(~ok)
    found = orient(curve, new_w[bad], cutter, checker, scene, accept, rules)
    if not found.feasible.all():
        raise _infeasible(curve, new_w[bad], found, int(np.flatnonzero(~found.feasible)[0]), rules)
    lead_i[bad], tilt_i[bad], poses[bad] = found.lead, found.tilt, found.poses
    return lead_i, tilt_i, poses


#: Sweeps of :func:`_smooth` at most.
SMOOTH_SWEEPS = 8
#: Posture difference (degrees) below which neighbouring postures count as equal.
SMOOTH_DEG = 0.5


def _smooth(curve, w, lead, tilt, poses, cutter, checker, scene, accept):
    """Spread stronger postures to neighbouring CLs where the checks allow it.

    The first feasible posture of each CC point (the paper's rule, the default) can jump
    between neighbours; a C2 spline through such a jump rings. With
    ``operation.smooth_postures`` a CL whose neighbour is turned further from the default
    (larger ``lead + |tilt|``) takes that neighbour's posture when it passes the same
    checks: fewer CLs and calmer rotary axes, at the price of a lead larger than needed.
    """
    lead, tilt, poses = lead.copy(), tilt.copy(), poses.copy()
    idx = np.arange(len(w))
    for _ in range(SMOOTH_SWEEPS):
        strength = lead + np.abs(tilt)
        nb = np.full((2, len(w)), -np.inf)
        nb[0, 1:], nb[1, :-1] = strength[:-1], strength[1:]
        src = np.where(np.argmax(nb, axis=0) == 0, idx - 1, idx + 1)
        cand = np.flatnonzero(nb.max(axis=0) > strength + SMOOTH_DEG)
        if cand.size == 0:
            break
        p, g, c = check_postures(curve, w[cand], lead[src[cand]], tilt[src[cand]], cutter,
                                 checker, scene)
        ok = (g <= accept) & (c <= accept)
        if not ok.any():
            break
        take = cand[ok]
        lead[take], tilt[take], poses[take] = lead[src[take]], tilt[src[take]], p[ok]
    return lead, tilt, poses


def _confirm(motion, curve, check, checker, scene, cutter, tolerance):
    """Re-check a passing motion at the parameters it will be written at (its GOTOs).

    Those are dense where the motion turns fast, which is where a sharp dip between the
    uniform samples would hide. The fitness points are also measured against the whole
    bottom face at those poses (:func:`~camkit.verify.fitness.sampled_deviation`): where
    the face (type I) passes lower than the rim (type II), the lower one is what is left.
    Any failure joins the check, so the loop adds CLs.
    """
    from camkit.post.sampling import machine_samples
    from camkit.verify.fitness import sampled_deviation
    from camkit.verify.interference import PoseChecks
    from camkit.verify.motion_check import MotionCheck, check_poses

    x = machine_samples(motion, cutter.radius, tolerance)
    x = np.sort(np.concatenate([x, 0.5 * (x[1:] + x[:-1])]))
    x2, c2, flags = check_poses(motion.matrices, x, checker, scene, cutter, check.limits)
    allx = np.concatenate([check.x, x2])
    order = np.argsort(allx, kind="stable")
    merged = PoseChecks.concatenate([check.checks, c2]).take(order)
    pts, _, _, normals = curve.derivatives(check.fit_w, order=1)
    face = sampled_deviation(motion.matrices, x, cutter.radius, pts, normals)
    fit_h = np.where(np.isfinite(face) & ~(check.fit_h <= face), face, check.fit_h)
    return MotionCheck(allx[order], merged, check.fit_w, fit_h, check.fit_x,
                       check.hull_flags + flags, check.limits)


def _worst(curve, check):
    """One line on the worst remaining problem of a check."""
    c, lim = check.checks, check.limits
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


def _supplementary(curve, cutter, motion, check, w):
    """Supplementary CC points (paper 4.3.1): one per failing CL interval.

    A gouging or colliding pose sample contributes the point of the pass curve nearest
    its CC-curve point ``P(0, t)`` (Eq. 13); a fitness sample out of tolerance
    contributes its own design point. Per interval the worst one (relative to its limit)
    is kept, strictly inside the interval.
    """
    c, lim = check.checks, check.limits
    cand_w, cand_bad = [], []
    pf = np.flatnonzero(check.pose_fails)
    if pf.size:
        seg, t = motion.locate(check.x[pf])
        cc = motion.transform(check.x[pf], np.array([cutter.radius, 0.0, 0.0]))
        seed = w[seg] + t * (w[seg + 1] - w[seg])
        cand_w.append(curve.closest_parameter(cc, seed))
        cand_bad.append(np.maximum(c.gouge[pf], c.collision[pf]) / lim.gouge)
    ff = np.flatnonzero(check.fit_fails)
    if ff.size:
        cand_w.append(check.fit_w[ff])
        h = check.fit_h[ff]
        cand_bad.append(np.where(np.isfinite(h), h / lim.deviation, np.inf))
    cw, cb = np.concatenate(cand_w), np.concatenate(cand_bad)
    interval = np.clip(np.searchsorted(w, cw, side="right") - 1, 0, len(w) - 2)
    out = []
    for s in np.unique(interval):
        idx = np.flatnonzero(interval == s)
        wn = float(cw[idx[np.argmax(cb[idx])]])
        a, b = w[s], w[s + 1]
        gap = MIN_GAP_FRACTION * (b - a)
        if not (a + gap <= wn <= b - gap):
            wn = 0.5 * (a + b)
        out.append(wn)
    return np.array(out)
