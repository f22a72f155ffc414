"""The machine's linear interpolation between poses, and the tool-axis frame.

One place for the model every part of camkit uses for a poly-line (APT) path: the
verification of GOTO paths, the removal simulation, the links between passes.

A 5-axis controller moves between two GOTOs with the tip on the straight line and the
axis on the great circle (FORMATS.md section 6). Between samples ``a`` and ``b`` of the
exact motion, at the fraction ``s`` of the way, that puts the cutter bottom off the exact
pose by at most

    e(s) = |tip(x) - lerp(tip_a, tip_b, s)| + r * angle(axis(x), slerp(axis_a, axis_b, s))

(any bottom-disc point moves by at most the tip error plus ``r`` times the axis error).
Each segment of the motion is split uniformly into ``2^k`` pieces, ``k`` the smallest for
which ``e`` at the probes of every piece is within ``tolerance``.
"""
from __future__ import annotations

import numpy as np

from camkit.geometry.dualquat import dq_from_rotation_translation, dq_mul
from camkit.motion.rational_motion import RationalMotion

__all__ = ["machine_samples", "interpolate_tip_axis", "pose_matrices", "axis_frames",
           "translated_motion", "PROBES", "MAX_LEVEL", "SLERP_SMALL_SIN"]

#: Fractions of each piece at which the interpolation error is probed.
PROBES = np.array([0.125, 0.25, 0.375, 0.5, 0.625, 0.75, 0.875])
#: At most ``2^MAX_LEVEL`` pieces per motion segment.
MAX_LEVEL = 12
#: Below this ``sin(angle)`` between two axes, slerp falls back to lerp (the axes are
#: parallel to working precision; the weights ``sin(s a) / sin(a)`` tend to ``s``).
SLERP_SMALL_SIN = 1e-12


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def translated_motion(pose, d):
    """The straight move from ``pose`` by ``d``, orientation kept, as an exact motion.

    The degree-1 Bezier curve of dual quaternions from ``D`` to ``T(d) D`` (``T(d) =
    [1, d / 2]`` the translation, Eq. 4) is ``(1 + t T'(d)) D`` with ``T'(d) = [0, d / 2]``:
    at every ``t`` a unit dual quaternion, the pose ``D`` moved by ``t d``. The tip moves
    on the line and the axis stays: the machine's linear move at a constant axis.

    Parameters
    ----------
    pose : (8,) array_like
        Unit dual quaternion of the start pose.
    d : (3,) array_like
        Translation (model units).

    Returns
    -------
    RationalMotion
        One segment over ``[0, 1]``.
    """
    pose = np.asarray(pose, dtype=float)
    moved = dq_mul(dq_from_rotation_translation(np.array([0.0, 0.0, 0.0, 1.0]), d), pose)
    return RationalMotion(np.array([0.0, 1.0]), np.stack([pose, moved])[None])


def interpolate_tip_axis(tip_a, axis_a, tip_b, axis_b, s):
    """The machine's linear move: lerp of the tips, slerp of the axes.

    Parameters
    ----------
    tip_a, axis_a, tip_b, axis_b : (..., 3) array_like
    s : (...) array_like in ``[0, 1]``

    Returns
    -------
    tip, axis : (..., 3) ndarray
    """
    s = np.asarray(s, dtype=float)[..., None]
    tip = (1.0 - s) * tip_a + s * tip_b
    a, b = _unit(np.asarray(axis_a, float)), _unit(np.asarray(axis_b, float))
    cos = np.clip(np.sum(a * b, axis=-1, keepdims=True), -1.0, 1.0)
    ang = np.arccos(cos)
    sin = np.sin(ang)
    small = sin < SLERP_SMALL_SIN
    wa = np.where(small, 1.0 - s, np.sin((1.0 - s) * ang) / np.where(small, 1.0, sin))
    wb = np.where(small, s, np.sin(s * ang) / np.where(small, 1.0, sin))
    return tip, _unit(wa * a + wb * b)


def _error(motion, xa, xb, radius):
    """Largest ``e`` over the probes of pieces ``[xa, xb]``: ``(k,)``."""
    ta, aa = motion.tip_axis(xa)
    tb, ab = motion.tip_axis(xb)
    x = xa[:, None] + PROBES[None, :] * (xb - xa)[:, None]
    tx, ax = motion.tip_axis(x)
    tl, al = interpolate_tip_axis(ta[:, None], aa[:, None], tb[:, None], ab[:, None], PROBES[None, :])
    ang = np.arccos(np.clip(np.sum(ax * al, axis=-1), -1.0, 1.0))
    return np.max(np.linalg.norm(tx - tl, axis=-1) + radius * ang, axis=1)


def machine_samples(motion, radius, tolerance):
    """Motion parameters of the GOTO points: ``(n,)`` increasing, knots included.

    Parameters
    ----------
    motion : RationalMotion
    radius : float
        Cutter radius ``r``.
    tolerance : float
        Largest admissible ``e`` between consecutive GOTOs.
    """
    knots = motion.knots
    level = np.zeros(motion.n_segments, dtype=int)
    todo = np.arange(motion.n_segments)
    while todo.size:
        n = 2 ** level[todo]
        seg = np.repeat(todo, n)
        j = np.concatenate([np.arange(k) for k in n])
        h = (knots[seg + 1] - knots[seg]) / np.repeat(n, n)
        xa = knots[seg] + j * h
        err = _error(motion, xa, xa + h, radius)
        bad = np.unique(seg[err > tolerance])
        bad = bad[level[bad] < MAX_LEVEL]
        level[bad] += 1
        todo = bad
    parts = [knots[i] + np.arange(2 ** level[i]) * (knots[i + 1] - knots[i]) / 2 ** level[i]
             for i in range(motion.n_segments)]
    return np.append(np.concatenate(parts), knots[-1])


def axis_frames(axes):
    """Two unit vectors completing each tool axis to a right-handed frame.

    The cutter is symmetric about its axis, so the rotation about it is arbitrary; the
    frame's ``x`` is the component of whichever world axis is least parallel to the
    tool axis, made orthogonal to it, and ``y = z x x``.

    Parameters
    ----------
    axes : (..., 3) array_like
        Tool axes (any length).

    Returns
    -------
    x, y : (..., 3) ndarray
        Unit vectors, ``x . z = y . z = x . y = 0``.
    """
    return _frame_of_unit(_unit(np.asarray(axes, dtype=float)))


def _frame_of_unit(z):
    ref = np.eye(3)[np.argmin(np.abs(z), axis=-1)]
    x = _unit(ref - np.sum(ref * z, axis=-1, keepdims=True) * z)
    return x, np.cross(z, x)


#: A spin direction whose part across the axis is shorter than this is not used (the
#: frame of :func:`_transported_frame` instead).
MIN_SPIN_NORM = 1e-6


def _transported_frame(z):
    """A frame ``(x, y)`` for unit axes ``z (..., 3)`` that turns continuously with them
    away from the equator ``z_z = 0``: world ``X`` carried by the smallest rotation from
    the pole ``+Z`` (``z_z >= 0``) or ``-Z`` to ``z``. (The rule of :func:`axis_frames`
    jumps by 90 deg wherever the least parallel world axis changes, which happens near
    a vertical axis; pose checks that pair the cutter's stretches at two poses need the
    frame not to jump between them.)"""
    pole = np.where(z[..., 2:3] >= 0.0, 1.0, -1.0)
    c = pole[..., 0] * z[..., 2]                       # cos of the turn from the pole, >= 0
    # R X for R the smallest rotation from p = (0, 0, pole) to z (Rodrigues with
    # k = p x z = pole (-z_y, z_x, 0)): X c + k x X + k (k . X) / (1 + c)
    kx, ky = -pole[..., 0] * z[..., 1], pole[..., 0] * z[..., 0]
    x = np.stack([c + kx * kx / (1.0 + c), kx * ky / (1.0 + c), -ky], axis=-1)
    x = _unit(x - np.sum(x * z, axis=-1, keepdims=True) * z)  # rounding: exactly across z
    return x, np.cross(z, x)


def pose_matrices(tips, axes, spins=None):
    """Cutter-to-workpiece matrices ``(n, 4, 4)`` of poses given by tip and axis only.

    The cutter is symmetric about its axis, so the frame's turn about it is free: its
    ``x`` is the part of ``spins (n, 3)`` across the axis, normalised, where given (and
    not within ``MIN_SPIN_NORM`` of the axis), else that of :func:`_transported_frame`,
    which turns continuously with the axis (except across the equator ``z_z = 0``).
    """
    tips = np.asarray(tips, dtype=float)
    z = _unit(np.asarray(axes, dtype=float))
    x, y = _transported_frame(z)
    if spins is not None:
        d = np.asarray(spins, dtype=float)
        d = d - np.sum(d * z, axis=-1, keepdims=True) * z
        norm = np.linalg.norm(d, axis=-1, keepdims=True)
        ok = norm > MIN_SPIN_NORM
        x = np.where(ok, d / np.where(ok, norm, 1.0), x)
        y = np.cross(z, x)
    m = np.zeros(tips.shape[:-1] + (4, 4))
    m[..., :3, 0], m[..., :3, 1], m[..., :3, 2], m[..., :3, 3] = x, y, z, tips
    m[..., 3, 3] = 1.0
    return m
