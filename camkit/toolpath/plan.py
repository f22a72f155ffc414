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
from camkit.toolpath.orientation import orient
from camkit.verify.motion_check import verify_motion

__all__ = ["PassSettings", "PassResult", "Round", "plan_pass", "MIN_GAP_FRACTION"]

#: A supplementary CC point closer than this fraction of its interval to an existing CC
#: point is moved to the middle of the interval instead.
MIN_GAP_FRACTION = 0.15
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


@dataclass(frozen=True, eq=False)
class Round:
    """One verify-and-modify round: what the motion had and what the checks found."""

    n_cl: int
    max_gouge: float
    max_deviation: float
    collisions: int
    failing_samples: int
    gouge_fails: int
    deviation_fails: int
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
    initial_w: np.ndarray
    initial_default_gouge: np.ndarray
    initial_default_collision: np.ndarray

    @property
    def n_modifications(self) -> int:
        return len(self.rounds) - 1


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
    w = cc_parameters(curve, settings.cc_tolerance)
    accept = CL_GOUGE_FRACTION * limits.gouge
    ori = orient(curve, w, cutter, checker, scene, accept, rules, correct=settings.correct)
    initial_w, g0, c0 = w.copy(), ori.default_gouge, ori.default_collision
    if settings.correct and not ori.feasible.all():
        raise _infeasible(curve, w, ori, int(np.flatnonzero(~ori.feasible)[0]), rules)
    lead, tilt, poses = ori.lead, ori.tilt, ori.poses
    rounds = []
    for it in range(settings.max_iterations + 1):
        poses = dqm.align_signs(poses)
        motion = interpolate_poses(poses, pose_knots(poses, cutter.radius), settings.end_condition)
        motion.check_weights()
        check = verify_motion(motion, checker, scene, cutter, limits, settings.samples_per_segment)
        gk, dk, _ = check.kinds()
        rounds.append(Round(len(w), check.max_gouge, check.max_deviation, check.collisions,
                            int(check.fails.sum()), int(gk.sum()), int(dk.sum()), check.hull_flags))
        if progress:
            progress(f"pass {curve.direction}={curve.at:g} round {it}: {len(w)} CLs, "
                     f"max gouge {check.max_gouge:.3g}, max deviation {check.max_deviation:.3g}, "
                     f"{int(check.fails.sum())} failing samples")
        if check.ok or not settings.correct:
            break
        if it == settings.max_iterations:
            k = int(np.flatnonzero(check.fails)[0])
            uv = check.checks.gouge_uv[k]
            raise InfeasibleError(
                f"pass {curve.direction}={curve.at:g}: the verify-and-modify loop did not "
                f"converge in max_iterations={settings.max_iterations}: at motion parameter "
                f"{check.x[k]:.6g} (near (u, v)=({uv[0]:.4g}, {uv[1]:.4g})) gouge "
                f"{check.checks.gouge[k]:.3g}, deviation {check.checks.deviation[k]:.3g}, "
                f"collision {check.checks.collision[k]:.3g}")
        new_w = _supplementary(curve, cutter, motion, check, w)
        new = orient(curve, new_w, cutter, checker, scene, accept, rules)
        if not new.feasible.all():
            raise _infeasible(curve, new_w, new, int(np.flatnonzero(~new.feasible)[0]), rules)
        order = np.argsort(np.concatenate([w, new_w]), kind="stable")
        w = np.concatenate([w, new_w])[order]
        lead = np.concatenate([lead, new.lead])[order]
        tilt = np.concatenate([tilt, new.tilt])[order]
        poses = np.concatenate([poses, new.poses])[order]
    origin, _ = local_frames(curve, w)
    return PassResult(curve.direction, float(curve.at), w, curve.uv(w), origin, lead, tilt,
                      dqm.align_signs(poses), motion, check, tuple(rounds), initial_w, g0, c0)


def _supplementary(curve, cutter, motion, check, w):
    """Supplementary CC points (paper 4.3.1): one per failing segment, at its worst sample.

    The worst sample's CC-curve point ``P(0, t)`` (Eq. 13) is projected onto the pass
    curve; the result is kept strictly inside the segment's interval of CC parameters.
    """
    seg, t = motion.locate(check.x)
    c = check.checks
    lim = check.limits
    badness = np.maximum.reduce([c.gouge / lim.gouge, c.collision / lim.gouge,
                                 np.where(np.isfinite(c.deviation), c.deviation, 0.0) / lim.deviation])
    out = []
    for s in np.unique(seg[check.fails]):
        idx = np.flatnonzero((seg == s) & check.fails)
        k = idx[np.argmax(badness[idx])]
        a, b = w[s], w[s + 1]
        cc_point = motion.transform(check.x[k], [cutter.radius, 0.0, 0.0])
        wn = float(curve.closest_parameter(cc_point[None], [a + t[k] * (b - a)])[0])
        gap = MIN_GAP_FRACTION * (b - a)
        if not (a + gap <= wn <= b - gap):
            wn = 0.5 * (a + b)
        out.append(wn)
    return np.array(out)
