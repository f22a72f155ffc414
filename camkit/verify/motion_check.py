"""Verification of a whole motion, not only its CLs (paper section 4.3.1).

The motion is sampled ``samples_per_segment`` times per segment and every sample pose
goes through the exact checks (:class:`~camkit.verify.interference.InterferenceChecker`).
Between samples, FCL checks the swept segments (convex hulls of the bottom disc and of
the shank at consecutive samples) against the conservative offset meshes of
:class:`~camkit.verify.scene.CollisionScene`. An interval that FCL flags while the exact
checks pass at both its ends is bisected and checked exactly again, up to
``REFINE_DEPTH`` times, so that the exact narrow phase decides wherever the broad phase
saw a possible problem. The same routine checks a poly-line (APT) path through
:func:`check_poses`.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.verify.interference import PoseChecks

__all__ = ["Limits", "MotionCheck", "verify_motion", "check_poses", "REFINE_DEPTH"]

#: Bisections of an interval that FCL flags but whose end samples pass.
REFINE_DEPTH = 2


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
    """

    deviation: float
    gouge: float


@dataclass(frozen=True, eq=False)
class MotionCheck:
    """The checks of a motion at its samples, sorted by parameter.

    Attributes
    ----------
    x : (n,) ndarray
        Global motion parameters of the samples.
    checks : PoseChecks
    fails : (n,) bool ndarray
        Samples that break a limit.
    hull_flags : int
        Swept segments FCL flagged (before the exact checks decided).
    """

    x: np.ndarray
    checks: PoseChecks
    fails: np.ndarray
    hull_flags: int
    limits: Limits

    @property
    def ok(self) -> bool:
        return not bool(self.fails.any())

    @property
    def max_gouge(self) -> float:
        return float(self.checks.gouge.max(initial=0.0))

    @property
    def max_deviation(self) -> float:
        d = self.checks.deviation[np.isfinite(self.checks.deviation)]
        return float(max(d.max(initial=0.0), 0.0))

    @property
    def max_collision(self) -> float:
        return float(self.checks.collision.max(initial=0.0))

    @property
    def collisions(self) -> int:
        """Samples whose side is inside the material by more than the limit."""
        return int(np.count_nonzero(self.checks.collision > self.limits.gouge))

    def kinds(self):
        """Per sample, which limits fail: boolean arrays ``gouge, deviation, collision``."""
        c = self.checks
        dev = np.where(np.isfinite(c.deviation), c.deviation, 0.0)
        return c.gouge > self.limits.gouge, dev > self.limits.deviation, c.collision > self.limits.gouge


def check_poses(pose_at, x, checker, scene, cutter, limits: Limits):
    """Checks of the poses ``pose_at(x)`` at the sample parameters ``x``, refined where FCL flags.

    Parameters
    ----------
    pose_at : callable
        ``(k,) -> (k, 4, 4)`` cutter-to-workpiece matrices at parameters.
    x : (n,) ndarray
        Increasing sample parameters.
    checker, scene, cutter, limits
        As in :func:`verify_motion`.

    Returns
    -------
    MotionCheck
    """
    x = np.asarray(x, dtype=float)
    mats = pose_at(x)
    z0 = checker.side_z_min
    shank = scene.swept_shank_hits(mats[:-1], mats[1:], cutter.radius, z0, cutter.length)
    bottom = scene.swept_bottom_gouges(mats[:-1], mats[1:], cutter.radius)
    hull_flags = int(np.count_nonzero(shank | bottom))
    side = np.zeros(len(x), bool)
    side[:-1] |= shank
    side[1:] |= shank
    res = checker.check(mats, side_mask=side)
    xs, parts = [x], [res]
    fail = _fails(res, limits)
    flagged = np.flatnonzero((shank | bottom) & ~fail[:-1] & ~fail[1:])
    lo, hi, sh = x[flagged], x[flagged + 1], shank[flagged]
    for _ in range(REFINE_DEPTH):
        if lo.size == 0:
            break
        mid = 0.5 * (lo + hi)
        m_lo, m_mid, m_hi = pose_at(lo), pose_at(mid), pose_at(hi)
        r_mid = checker.check(m_mid, side_mask=sh)
        xs.append(mid)
        parts.append(r_mid)
        ok_mid = ~_fails(r_mid, limits)
        # the halves that FCL still flags, with passing ends, go one level deeper
        nxt = []
        for a, b, ma, mb in ((lo, mid, m_lo, m_mid), (mid, hi, m_mid, m_hi)):
            s = scene.swept_shank_hits(ma, mb, cutter.radius, z0, cutter.length)
            g = scene.swept_bottom_gouges(ma, mb, cutter.radius)
            keep = (s | g) & ok_mid
            nxt.append((a[keep], b[keep], s[keep]))
        lo, hi, sh = (np.concatenate(parts_) for parts_ in zip(*nxt))
    allx = np.concatenate(xs)
    order = np.argsort(allx, kind="stable")
    checks = PoseChecks.concatenate(parts).take(order)
    return MotionCheck(allx[order], checks, _fails(checks, limits), hull_flags, limits)


def _fails(res: PoseChecks, limits: Limits):
    dev = np.where(np.isfinite(res.deviation), res.deviation, 0.0)
    return (res.gouge > limits.gouge) | (res.collision > limits.gouge) | (dev > limits.deviation)


def sample_parameters(knots, samples_per_segment):
    """``samples_per_segment`` uniform samples per segment plus the last knot: ``(L s + 1,)``."""
    knots = np.asarray(knots, dtype=float)
    t = np.arange(samples_per_segment) / samples_per_segment
    x = (knots[:-1, None] + t[None, :] * np.diff(knots)[:, None]).ravel()
    return np.append(x, knots[-1])


def verify_motion(motion, checker, scene, cutter, limits: Limits, samples_per_segment):
    """Check a rational motion along its whole length.

    Parameters
    ----------
    motion : RationalMotion
    checker : InterferenceChecker
    scene : CollisionScene
    cutter : FlatEndCutter
    limits : Limits
    samples_per_segment : int

    Returns
    -------
    MotionCheck
    """
    return check_poses(motion.matrices, sample_parameters(motion.knots, samples_per_segment),
                       checker, scene, cutter, limits)
