"""A pass as a machine runs it: joint blocks, subdivided until the machine's own
interpolation stays on the planned motion, then verified as it moves.

Between two blocks a controller interpolates

* ``joint`` (no TCP, ``gcode: linuxcnc``): every joint linearly, so the cutter follows
  the forward kinematics of the joint-linear move, off the straight line and the great
  circle that APT assumes;
* ``tcp`` (``linuxcnc-tcp``, ``fanuc-tcp``): the tip linearly in work coordinates and
  the rotary angles linearly, so the axis follows ``tool_axis(lerp(angles))``.

:func:`machine_pass` starts from the GOTO parameters of the APT path and halves every
block whose interpolated cutter leaves the planned rational motion by more than the
interpolation share of the tolerances (the same share the APT path has), measured at
:data:`DEVIATION_SAMPLES` points of each block as ``|d tip| + r * angle(axes)`` (every
point of the bottom disc moves at most that far, the cutter being symmetric about its
axis). Where the tool axis crosses the C axis (the pole) and the limits leave only the branch
on which C flips by 180 degrees there, halving cannot make the block smooth: once the
block's tilt is within :func:`_pole_tilt`, C turns in place instead (the tip held on
the motion, the axis within twice that tilt of the planned one), in blocks fine enough
for the share; those blocks are slow (the rotary speed limits them). The subdivided
path is then checked like the APT path
(:meth:`~camkit.verify.verifier.Verifier.verify_path`: gouge, collision, surface
error, with the machine's interpolation between blocks).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit.errors import InfeasibleError
from camkit.machine.joints import solve_joints
from camkit.machine.kinematics import Machine, forward, inverse, tool_axis
from camkit.motion.linear import pose_matrices
from camkit.verify.motion_check import Limits, MotionCheck

__all__ = ["MachinePass", "machine_pass", "interpolate", "MODELS", "DEVIATION_SAMPLES",
           "MAX_SUBDIVISIONS"]

#: How each G-code dialect's controller interpolates between blocks.
MODELS = {"linuxcnc": "joint", "linuxcnc-tcp": "tcp", "fanuc-tcp": "tcp"}
#: Interior points per block at which the interpolation is compared with the motion.
DEVIATION_SAMPLES = 8
#: Rounds of halving at most (each halves every block still out of the share).
MAX_SUBDIVISIONS = 24
#: A block whose C turns by more than this (degrees) while its tilt stays within the
#: pole tilt (:func:`_pole_tilt`) crosses the pole: C turns in place there.
POLE_TURN_MIN_DEG = 20.0


@dataclass(frozen=True, eq=False)
class MachinePass:
    """One pass as joint blocks, and what its interpolated path measured.

    Attributes
    ----------
    x : (m,) ndarray
        Motion parameters of the blocks.
    tips, axes : (m, 3) ndarray
        Planned tips and unit axes there (work coordinates).
    joints : (m, 5) ndarray
        Joint positions ``(x, y, z, tilt, c)`` there.
    model : str
        ``'joint'`` or ``'tcp'``.
    check : MotionCheck
        The checks of the machine's interpolated path (path parameter: block index).
    deviation : float
        Largest interpolation deviation from the motion after subdivision.
    deviation_unsubdivided : float
        The same at the APT path's GOTOs, before subdivision.
    added : int
        Blocks added by subdivision.
    """

    x: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    joints: np.ndarray
    model: str
    check: MotionCheck
    deviation: float
    deviation_unsubdivided: float
    added: int


def interpolate(machine: Machine, model: str, joints, s):
    """Tips and unit axes ``(k, 3)`` of the machine's path at block parameters ``s (k,)``
    (block index plus fraction) between the blocks ``joints (m, 5)``."""
    j = np.asarray(joints, dtype=float)
    s = np.asarray(s, dtype=float)
    k = np.clip(np.floor(s).astype(int), 0, len(j) - 2)
    f = (s - k)[:, None]
    lerp = (1.0 - f) * j[k] + f * j[k + 1]
    if model == "joint":
        return forward(machine, lerp)
    tip_a, _ = forward(machine, j[k])
    tip_b, _ = forward(machine, j[k + 1])
    return (1.0 - f) * tip_a + f * tip_b, tool_axis(machine, lerp[:, 3], lerp[:, 4])


def _deviation(machine, model, motion, x, joints, radius):
    """Per block, the largest ``|d tip| + r angle`` between the interpolated and the
    planned motion at ``DEVIATION_SAMPLES`` interior points: ``(m - 1,)``."""
    f = np.arange(1, DEVIATION_SAMPLES + 1) / (DEVIATION_SAMPLES + 1)
    k = np.repeat(np.arange(len(x) - 1), len(f))
    ff = np.tile(f, len(x) - 1)
    tip_p, axis_p = motion.tip_axis(x[k] + ff * (x[k + 1] - x[k]))
    axis_p = axis_p / np.linalg.norm(axis_p, axis=1, keepdims=True)
    tip_m, axis_m = interpolate(machine, model, joints, k + ff)
    cosang = np.clip(np.sum(axis_p * axis_m, axis=1), -1.0, 1.0)
    d = np.linalg.norm(tip_m - tip_p, axis=1) + radius * np.arccos(cosang)
    return d.reshape(len(x) - 1, len(f)).max(axis=1)


def _pole_tilt(share, radius):
    """Largest tilt (degrees) at which C may turn in place: the axis then sweeps a cone of
    that half-angle about the C axis, at most ``2 tilt`` from the planned axis, which moves
    the disc by at most ``2 r tilt``; kept within half the share."""
    return float(np.degrees(share / (4.0 * radius)))


def _pole_turn(machine, model, motion, xa, xb, ja, jb, radius, share):
    """Blocks that turn C in place from ``ja`` to ``jb`` (joints at motion parameters
    ``xa < xb`` on either side of a pole crossing): C and the tilt stepped linearly, the
    tip on the motion, doubled until every sub-block keeps the share.

    Returns ``(x (k,), joints (k, 5))`` of the inner blocks (ends excluded)."""
    n = 2
    for _ in range(MAX_SUBDIVISIONS):
        f = np.linspace(0.0, 1.0, n + 1)
        x = xa + f * (xb - xa)
        rot = (1.0 - f)[:, None] * ja[3:] + f[:, None] * jb[3:]
        tips, _ = motion.tip_axis(x)
        joints = inverse(machine, tips, rot)
        joints[0], joints[-1] = ja, jb
        if _deviation(machine, model, motion, x, joints, radius).max() <= share:
            return x[1:-1], joints[1:-1]
        n *= 2
    raise InfeasibleError(f"the turn of C at the pole near tip ({tips[0, 0]:.6g}, "
                          f"{tips[0, 1]:.6g}, {tips[0, 2]:.6g}) does not stay within the "
                          f"interpolation share {share:.3g} in {n} blocks")


def machine_pass(machine: Machine, dialect: str, motion, x, verifier, curve, share: float,
                 limits: Limits, samples_per_move: int, fitness_samples: int,
                 start_c: float | None = None, label: str = "pass") -> MachinePass:
    """Joint blocks of one pass, subdivided and verified (module notes).

    Parameters
    ----------
    machine : Machine
    dialect : str
        One of :data:`MODELS`.
    motion : RationalMotion
    x : (m,) ndarray
        Motion parameters of the APT path's GOTOs.
    verifier : Verifier
        The pass's verifier (band).
    curve : PassCurve
    share : float
        Interpolation share of the tolerances (model units).
    limits : Limits
        What the machine's path must satisfy (the whole tolerances).
    samples_per_move, fitness_samples : int
        As for the APT path's check.
    start_c : float, optional
        C the pass continues from.
    label : str
        The pass in messages.

    Raises
    ------
    InfeasibleError
        A block out of the machine's reach, a block that does not converge, or a path
        that breaks the tolerances.
    """
    model = MODELS[dialect]
    radius = verifier.cutter.radius
    x = np.asarray(x, dtype=float)
    n0 = len(x)
    first = None
    pole_tilt = _pole_tilt(share, radius)
    for _ in range(MAX_SUBDIVISIONS + 1):
        tips, axes = motion.tip_axis(x)
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        joints = solve_joints(machine, tips, axes, start_c, label=f"{label} block")
        dev = _deviation(machine, model, motion, x, joints, radius)
        first = float(dev.max()) if first is None else first
        # a block that crosses the pole with C flipping cannot be halved smooth: once
        # its tilt is within the pole tilt, C turns in place there (below)
        turn = ((np.abs(np.diff(joints[:, 4])) > POLE_TURN_MIN_DEG)
                & (np.maximum(np.abs(joints[:-1, 3]), np.abs(joints[1:, 3])) <= pole_tilt))
        bad = np.flatnonzero((dev > share) & ~turn)
        if bad.size == 0:
            break
        x = np.sort(np.concatenate([x, 0.5 * (x[bad] + x[bad + 1])]))
    else:
        k = int(np.argmax(dev))
        raise InfeasibleError(
            f"{label}: the machine's {model} interpolation stays {dev[k]:.3g} off the planned "
            f"motion near tip ({tips[k, 0]:.6g}, {tips[k, 1]:.6g}, {tips[k, 2]:.6g}) after "
            f"{MAX_SUBDIVISIONS} halvings (share {share:.3g}): the rotary axes turn too fast "
            f"there (near the C-axis pole?)")

    turns = np.flatnonzero((dev > share) & turn)
    if turns.size:  # C turns in place at the pole crossings
        xs, js = [x[:1]], [joints[:1]]
        for k in range(len(x) - 1):
            if k in turns:
                xi, ji = _pole_turn(machine, model, motion, x[k], x[k + 1], joints[k], joints[k + 1],
                                    radius, share)
                xs.append(xi)
                js.append(ji)
            xs.append(x[k + 1:k + 2])
            js.append(joints[k + 1:k + 2])
        x, joints = np.concatenate(xs), np.concatenate(js)
        tips, axes = motion.tip_axis(x)
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        dev = _deviation(machine, model, motion, x, joints, radius)

    def pose_at(s):
        t, a = interpolate(machine, model, joints, s)
        return pose_matrices(t, a)

    check = verifier.verify_path(pose_at, tips, curve, samples_per_move, fitness_samples, limits,
                                 share)
    if not check.ok:
        raise InfeasibleError(
            f"{label}: the {dialect} program breaks the tolerances as the machine "
            f"interpolates it (gouge {check.max_gouge:.3g}, collision {check.max_collision:.3g}, "
            f"deviation {check.max_deviation:.3g}) although every block is within the "
            f"interpolation share; report this case")
    return MachinePass(x, tips, axes, joints, model, check, float(dev.max()), first, len(x) - n0)
