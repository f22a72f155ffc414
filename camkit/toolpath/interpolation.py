"""How a pass moves between its CLs: what :func:`camkit.toolpath.plan.plan_pass` interpolates.

The verify-and-modify loop is the same for any interpolation; what differs is how the
path is built from the CLs, how it is verified, and where a failing sample lies on the
pass. Two interpolations:

- :class:`RationalInterpolation`, the paper's: the C2 cubic rational motion through the
  poses (section 4.2), verified along its whole length on the exact swept surface;
- :class:`LinearInterpolation`, a conventional path for comparison: GOTOs at the CLs,
  the machine's tip lerp and axis slerp between them, verified as a poly-line.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from camkit.geometry import dualquat as dqm
from camkit.motion.interpolate import interpolate_poses, pose_knots
from camkit.motion.rational_motion import RationalMotion
from camkit.options import OPERATION_DEFAULTS
from camkit.toolpath.cls import PassCLs
from camkit.toolpath.frames import PassCurve
from camkit.verify.motion_check import MotionCheck
from camkit.verify.verifier import Verifier

__all__ = ["Interpolation", "RationalInterpolation", "LinearInterpolation", "LinearPath"]


class Interpolation(Protocol):
    """What the planning loop needs of an interpolation."""

    def build(self, cls: PassCLs, radius: float):
        """The path through the CLs (their poses already sign-aligned)."""

    def verify(self, path, curve: PassCurve, cls: PassCLs, verifier: Verifier,
               samples_per_segment: int, ahead: Callable | None = None) -> MotionCheck:
        """Check the whole path; ``ahead(path, check)`` is called once the path's checks
        at its samples pass (``check``: theirs), before the costlier ones that follow
        (work that may start early)."""

    def contacts(self, path, x, cls: PassCLs, radius: float):
        """CC-curve points of the poses at path parameters ``x`` and a running-parameter
        seed for each: ``((k, 3), (k,))``."""


@dataclass(frozen=True)
class RationalInterpolation:
    """The paper's rational motion (4.2) through the CLs.

    Attributes
    ----------
    end_condition : str
        One of :data:`camkit.options.END_CONDITIONS`.
    goto_tolerance : float
        ``> 0``: a motion whose samples pass is also checked at its GOTO parameters for
        this interpolation tolerance and their midpoints, the sweeps between samples run
        on the union of both sets (``goto_tolerance`` of :meth:`Verifier.verify_motion`).
    """

    end_condition: str = OPERATION_DEFAULTS["end_condition"]
    goto_tolerance: float = 0.0

    def build(self, cls: PassCLs, radius: float) -> RationalMotion:
        """The C2 cubic motion, knots by chord plus ``radius`` times the rotation angle;
        refused (:class:`~camkit.errors.MotionError`) if its weight nearly vanishes."""
        motion = interpolate_poses(cls.poses, pose_knots(cls.poses, radius), self.end_condition)
        motion.check_weights()
        return motion

    def verify(self, path: RationalMotion, curve: PassCurve, cls: PassCLs, verifier: Verifier,
               samples_per_segment: int, ahead: Callable | None = None) -> MotionCheck:
        """The motion's checks (:meth:`Verifier.verify_motion`, which calls ``ahead(path,
        check)`` once its samples pass: a certificate and the GOTO path's checks begun
        beside the checks between them), at its GOTO parameters too (``goto_tolerance``)."""
        return verifier.verify_motion(path, curve, cls.w, samples_per_segment, ahead=ahead,
                                      goto_tolerance=self.goto_tolerance)

    def contacts(self, path: RationalMotion, x, cls: PassCLs, radius: float):
        """The motion's CC-curve point ``P(0, t)`` (Eq. 13) and the running parameter at
        the same fraction of its segment."""
        seg, t = path.locate(x)
        cc = path.transform(x, np.array([radius, 0.0, 0.0]))
        return cc, cls.w[seg] + t * (cls.w[seg + 1] - cls.w[seg])


@dataclass(frozen=True, eq=False)
class LinearPath:
    """GOTOs at the CLs: tips and unit axes ``(m, 3)``; parameter ``x`` is the GOTO index
    plus the fraction of the move."""

    tips: np.ndarray
    axes: np.ndarray

    @property
    def n_segments(self) -> int:
        return len(self.tips) - 1


@dataclass(frozen=True)
class LinearInterpolation:
    """A conventional path: linear moves between the CLs.

    Attributes
    ----------
    samples_per_move : int
        Pose samples per move.
    fitness_per_cl : int
        Fitness samples along the pass per CL.
    """

    samples_per_move: int = 8
    fitness_per_cl: int = 40

    def build(self, cls: PassCLs, radius: float) -> LinearPath:
        m = dqm.dq_to_matrix(cls.poses)
        return LinearPath(m[:, :3, 3], m[:, :3, 2])

    def verify(self, path: LinearPath, curve: PassCurve, cls: PassCLs, verifier: Verifier,
               samples_per_segment: int, ahead: Callable | None = None) -> MotionCheck:
        """The poly-line's checks (:meth:`Verifier.verify_polyline`); ``ahead`` is not
        called (a poly-line has no certificate)."""
        return verifier.verify_polyline(path.tips, path.axes, curve, self.samples_per_move,
                                        self.fitness_per_cl * len(cls))

    def contacts(self, path: LinearPath, x, cls: PassCLs, radius: float):
        """The CC points and running parameters of the move's ends, interpolated."""
        seg = np.clip(np.floor(x).astype(int), 0, path.n_segments - 1)
        t = (np.asarray(x, dtype=float) - seg)[:, None]
        cc = (1.0 - t) * cls.cc[seg] + t * cls.cc[seg + 1]
        return cc, cls.w[seg] + t[:, 0] * (cls.w[seg + 1] - cls.w[seg])
