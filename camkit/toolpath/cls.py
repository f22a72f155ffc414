"""The cutter locations of one pass as one value: parameter, CC point, posture, pose."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.geometry import dualquat as dqm
from camkit.toolpath.frames import PassCurve, local_frames

__all__ = ["PassCLs"]


@dataclass(frozen=True, eq=False)
class PassCLs:
    """The ``m`` CLs of a pass, in the order of their running parameter.

    Attributes
    ----------
    w : (m,) ndarray
        Running parameters of the CC points on the pass curve, increasing.
    uv : (m, 2) ndarray
        Their surface parameters.
    cc : (m, 3) ndarray
        The CC points ``C(w)``.
    lead, tilt : (m,) ndarray
        Posture, degrees (Eq. 10: ``lambda`` about ``Y_L``, ``omega`` about ``Z_L``).
    poses : (m, 8) ndarray
        Unit dual quaternions of the cutter (Eq. 10).
    """

    w: np.ndarray
    uv: np.ndarray
    cc: np.ndarray
    lead: np.ndarray
    tilt: np.ndarray
    poses: np.ndarray

    @classmethod
    def at(cls, curve: PassCurve, w, lead, tilt, poses) -> PassCLs:
        """CLs at running parameters ``w`` of ``curve`` with the given postures and poses."""
        w = np.atleast_1d(np.asarray(w, dtype=float))
        origin, _ = local_frames(curve, w)
        return cls(w, curve.uv(w), origin, np.asarray(lead, dtype=float),
                   np.asarray(tilt, dtype=float), np.asarray(poses, dtype=float))

    def __len__(self) -> int:
        return len(self.w)

    def insert(self, other: PassCLs) -> PassCLs:
        """Both sets of CLs in one, ordered by running parameter (stable: on a tie the
        existing CL comes first)."""
        order = np.argsort(np.concatenate([self.w, other.w]), kind="stable")

        def merge(a, b):
            return np.concatenate([a, b])[order]

        return PassCLs(merge(self.w, other.w), merge(self.uv, other.uv), merge(self.cc, other.cc),
                       merge(self.lead, other.lead), merge(self.tilt, other.tilt),
                       merge(self.poses, other.poses))

    def with_postures(self, index, lead, tilt, poses) -> PassCLs:
        """The same CLs with new postures (and their poses) at ``index``."""
        new = [a.copy() for a in (self.lead, self.tilt, self.poses)]
        for arr, val in zip(new, (lead, tilt, poses), strict=True):
            arr[index] = val
        return PassCLs(self.w, self.uv, self.cc, *new)

    def aligned(self) -> PassCLs:
        """The same CLs with the signs of consecutive poses aligned (``q`` and ``-q`` are
        one pose; the interpolation needs the nearer representative)."""
        return PassCLs(self.w, self.uv, self.cc, self.lead, self.tilt,
                       dqm.align_signs(self.poses))
