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
        lead = np.broadcast_to(np.asarray(lead, dtype=float), w.shape).copy()
        tilt = np.broadcast_to(np.asarray(tilt, dtype=float), w.shape).copy()
        poses = np.asarray(poses, dtype=float).reshape(len(w), 8)
        return cls(w, curve.uv(w), origin, lead, tilt, poses)

    def on(self, curve: PassCurve) -> PassCLs:
        """The same CLs with CC points and parameters evaluated again on ``curve`` in one
        batch (batched surface evaluation can differ from that of its parts in the last
        bit; a pass's outputs are evaluated once, on its final CLs)."""
        return PassCLs.at(curve, self.w, self.lead, self.tilt, self.poses)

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
