"""Gouge- and collision-free cutter orientation at CC points (paper section 4.1.2).

The paper's correction: start from the default lead ``lambda`` and tilt ``omega``;
while the posture gouges or collides, raise ``lambda`` by a step up to the machine limit
``max_lead``; then change ``omega`` by a step (camkit tries ``+`` and ``-`` alternately,
within ``max_tilt``) with ``lambda`` back at its default, and repeat. A CC point for which
no candidate passes is *infeasible* and is reported, never used.

``mode="curvature"`` starts the lead search at the smallest lead that satisfies the
second-order local gouge condition of the whole bottom disk (MOTION_MATH.md section 5)::

    lambda_max(D K' D) <= sin(lambda) / r,   D = diag(cos(lambda), 1),  K' = R_w^T K R_w

(``K`` the second fundamental form in the local frame, signed toward the tool), then
confirms it with the same exact checks, so it keeps the paper's guarantees.

The search is vectorised over all CC points and over chunks of candidate leads.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit import options
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames
from camkit.verify.verifier import Verifier

__all__ = ["OrientationRules", "Orientation", "orient", "local_min_lead", "MODES"]

#: Re-exported from :mod:`camkit.options`.
MODES = options.ORIENTATIONS
#: Candidate leads checked together per CC point in one vectorised round.
LEAD_CHUNK = 8
#: Margin on the local condition, as a fraction of ``sin(lambda) / r``.
LOCAL_MARGIN = 0.05
#: Resolution (degrees) of the scan for the smallest lead of the local condition.
LOCAL_SCAN_STEP = 0.1


@dataclass(frozen=True)
class OrientationRules:
    """Default posture, machine limits and steps, in degrees (the ``operation`` keys of a
    pipeline, whose defaults live in :data:`camkit.options.OPERATION_DEFAULTS`)."""

    lead: float
    tilt: float
    max_lead: float
    max_tilt: float
    lead_step: float
    tilt_step: float
    mode: str = options.OPERATION_DEFAULTS["orientation"]

    @classmethod
    def from_operation(cls, op):
        """The rules of a validated ``OperationSpec``."""
        return cls(op.lead, op.tilt, op.max_lead, op.max_tilt, op.lead_step, op.tilt_step,
                   op.orientation)

    @classmethod
    def defaults(cls):
        """The rules of a pipeline that sets none of the posture keys."""
        d = options.OPERATION_DEFAULTS
        return cls(d["lead"], d["tilt"], d["max_lead"], d["max_tilt"], d["lead_step"],
                   d["tilt_step"], d["orientation"])

    def tilts(self):
        """Tilts in the order they are tried: default, then +-1, +-2 ... steps."""
        out = [self.tilt]
        k = 1
        while True:
            added = False
            for cand in (self.tilt + k * self.tilt_step, self.tilt - k * self.tilt_step):
                if abs(cand) <= self.max_tilt + 1e-9:
                    out.append(cand)
                    added = True
            if not added:
                return np.array(out)
            k += 1


@dataclass(frozen=True, eq=False)
class Orientation:
    """Postures found for ``m`` CC points.

    Attributes
    ----------
    lead, tilt : (m,) ndarray
        Degrees; for infeasible points, the default posture.
    feasible : (m,) bool ndarray
    poses : (m, 8) ndarray
        Unit dual quaternions of Eq. (10).
    gouge, collision : (m,) ndarray
        Exact depths measured at the chosen (or, if infeasible, the default) posture.
    default_gouge, default_collision : (m,) ndarray
        Exact depths at the default posture, before any correction (paper Fig. 8a).
    tried : int
        Candidate postures checked in all.
    """

    lead: np.ndarray
    tilt: np.ndarray
    feasible: np.ndarray
    poses: np.ndarray
    gouge: np.ndarray
    collision: np.ndarray
    default_gouge: np.ndarray
    default_collision: np.ndarray
    tried: int


def local_min_lead(curve, w, radius, tilt_deg, max_lead, lead=0.0):
    """Smallest lead in ``[lead, max_lead]`` meeting the local gouge condition (degrees).

    Returns ``nan`` where no lead up to ``max_lead`` meets it.
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    uv = curve.uv(w)
    surf = curve.surface
    _, rot = local_frames(curve, w)
    d = surf.derivatives(uv[:, 0], uv[:, 1], order=1)
    ff = surf.fundamental_forms(uv[:, 0], uv[:, 1])
    jac = np.stack([d.su, d.sv], axis=-1)                       # (m, 3, 2)
    ii = curve.side * np.stack([np.stack([ff.L, ff.M], -1), np.stack([ff.M, ff.N], -1)], -2)
    e = rot[:, :, :2]                                           # X_L, Y_L as columns
    coef = np.linalg.pinv(jac) @ e                              # (m, 2, 2): (du, dv) of X_L, Y_L
    k_local = np.einsum("mai,mab,mbj->mij", coef, ii, coef)     # (m, 2, 2) in (X_L, Y_L)
    om = np.deg2rad(np.broadcast_to(tilt_deg, w.shape))
    c, s = np.cos(om), np.sin(om)
    r_om = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
    k_rot = np.einsum("mji,mjk,mkl->mil", r_om, k_local, r_om)
    lams = np.arange(lead, max_lead + 1e-9, LOCAL_SCAN_STEP)
    lam = np.deg2rad(lams)
    dmat = np.zeros((len(lam), 2, 2))
    dmat[:, 0, 0] = np.cos(lam)
    dmat[:, 1, 1] = 1.0
    dkd = np.einsum("lab,mbc,lcd->mlad", dmat, k_rot, dmat)
    top = np.linalg.eigvalsh(dkd)[..., -1]                      # (m, n_lambda)
    ok = top <= (1.0 - LOCAL_MARGIN) * np.sin(lam)[None, :] / radius
    first = np.argmax(ok, axis=1)
    return np.where(ok.any(axis=1), lams[first], np.nan)


def orient(curve: PassCurve, w, verifier: Verifier, gouge_limit: float,
           rules: OrientationRules, correct: bool = True) -> Orientation:
    """Find the posture of each CC point ``C(w)`` (vectorised over CC points).

    Parameters
    ----------
    curve : PassCurve
    w : (m,) array_like
        Running parameters of the CC points.
    verifier : Verifier
        Checks each candidate posture (:meth:`Verifier.check_postures`).
    gouge_limit : float
        Largest admissible gouge or collision depth.
    rules : OrientationRules
    correct : bool
        ``False`` keeps the default posture everywhere (the paper's Fig. 8a) and only
        measures it.

    Returns
    -------
    Orientation
    """
    w = np.atleast_1d(np.asarray(w, dtype=float))
    m = len(w)
    origin, rot = local_frames(curve, w)
    lead = np.full(m, float(rules.lead))
    tilt = np.full(m, float(rules.tilt))
    feasible = np.zeros(m, bool)
    gouge = np.full(m, np.inf)
    collision = np.full(m, np.inf)
    tried = 0

    def measure(idx, lam, om):
        nonlocal tried
        tried += len(idx)
        _, g, c = verifier.check_postures(curve, w[idx], lam, om)
        return g, c

    g0, c0 = measure(np.arange(m), lead, tilt)
    gouge[:], collision[:] = g0, c0
    feasible = (g0 <= gouge_limit) & (c0 <= gouge_limit)
    if correct:
        for om in rules.tilts():
            todo = np.flatnonzero(~feasible)
            if todo.size == 0:
                break
            start = np.full(todo.size, float(rules.lead))
            if rules.mode == "curvature":
                loc = local_min_lead(curve, w[todo], verifier.cutter.radius, om, rules.max_lead, rules.lead)
                start = np.where(np.isnan(loc), rules.lead, np.maximum(loc, rules.lead))
            n_steps = int(np.floor((rules.max_lead - rules.lead) / rules.lead_step + 1e-9)) + 1
            for first in range(0, n_steps, LEAD_CHUNK):
                active = todo[~feasible[todo]]
                if active.size == 0:
                    break
                steps = np.arange(first, min(first + LEAD_CHUNK, n_steps))
                st = start[np.searchsorted(todo, active)]
                lam = st[:, None] + steps[None, :] * rules.lead_step     # (a, k)
                valid = lam <= rules.max_lead + 1e-9
                if not valid.any():
                    break
                ai, ki = np.nonzero(valid)
                g, c = measure(active[ai], lam[ai, ki], np.full(ai.size, om))
                ok = (g <= gouge_limit) & (c <= gouge_limit)
                for j in np.unique(ai):  # first feasible candidate of each CC point
                    sel = np.flatnonzero((ai == j) & ok)
                    if sel.size:
                        best = sel[0]
                        p = active[j]
                        lead[p], tilt[p] = lam[j, ki[best]], om
                        gouge[p], collision[p] = g[best], c[best]
                        feasible[p] = True
    poses = cutter_poses(origin, rot, lead, tilt, verifier.cutter.radius)
    return Orientation(lead, tilt, feasible, poses, gouge, collision, g0, c0, tried)
