"""5-axis machine kinematics, with LinuxCNC's conventions (forward and inverse).

Three geometries, each exactly as LinuxCNC 2.9 implements it (angles in degrees, the
default direction settings, lengths in model units):

``xyzac-trt`` (``xyzac-trt-kins``; ``src/emc/kinematics/trtfuncs.c``,
``xyzacKinematicsForward`` / ``Inverse``)
    Table tilting about X (A) carrying a rotary table (C). Joints ``(X, Y, Z, A, C)``;
    ``rot_point = (x_r, y_r, z_r)`` the C-axis centre in machine coordinates,
    ``offset = (0, d_y, d_z)`` the A-axis centre from it (``y-offset``, ``z-offset``).
    Forward, the tool tip in work (table) coordinates::

        x =  cos c (X - x_r) + sin c cos a (Y - d_y - y_r) + sin c sin a (Z - d_z - z_r) + sin c d_y + x_r
        y = -sin c (X - x_r) + cos c cos a (Y - d_y - y_r) + cos c sin a (Z - d_z - z_r) + cos c d_y + y_r
        z =                   -sin a (Y - d_y - y_r)        + cos a (Z - d_z - z_r)        + d_z + z_r

    and the tool axis (machine ``+Z``) in work coordinates ``(sin A sin C, sin A cos C, cos A)``.

``xyzbc-trt`` (``xyzbc-trt-kins``; same file, ``xyzbcKinematicsForward`` / ``Inverse``)
    Table tilting about Y (B) carrying C; ``offset = (d_x, 0, d_z)`` (``x-offset``,
    ``z-offset``)::

        x =  cos c cos b (X - d_x - x_r) + sin c (Y - y_r) - cos c sin b (Z - d_z - z_r) + cos c d_x + x_r
        y = -sin c cos b (X - d_x - x_r) + cos c (Y - y_r) + sin c sin b (Z - d_z - z_r) - sin c d_x + y_r
        z =  sin b (X - d_x - x_r)                        + cos b (Z - d_z - z_r)        + d_z + z_r

    tool axis ``(-sin B cos C, sin B sin C, cos B)``.

``5axiskins`` (``src/emc/kinematics/5axiskins.c``)
    Spindle head turning about C and tilting about B, the tool tip ``pivot_length`` from
    the pivot (tool length included, ``W = 0``)::

        tip = (X, Y, Z) + (0, 0, P) + P (sin B cos C, sin B sin C, -cos B)

    tool axis (tip to pivot) ``(-sin B cos C, -sin B sin C, cos B)``.

The tool tip is the controlled point; ``tool-offset`` is 0 (the controller applies the
tool length: G43 on the table machines). Every forward map is a rigid motion of the
work frame for fixed rotary angles, so the inverse is exact; the numerical round trip
is tested in ``tests/test_kinematics.py``.

Inverse kinematics has two branches for a tool axis off the C axis: the tilt ``t`` and
``-t`` with ``C + 180``; :func:`rotary_angles` returns both.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from camkit.options import KINEMATICS

__all__ = ["Machine", "rotary_angles", "forward", "inverse", "tool_axis", "AXIS_NAMES"]

#: Joint names of each geometry, in the order of the joint arrays.
AXIS_NAMES = {"xyzac-trt": ("x", "y", "z", "a", "c"), "xyzbc-trt": ("x", "y", "z", "b", "c"),
              "5axiskins": ("x", "y", "z", "b", "c")}


@dataclass(frozen=True)
class Machine:
    """A 5-axis machine (``machine`` section of a pipeline; lengths in model units).

    Attributes
    ----------
    kinematics : str
        One of :data:`camkit.options.KINEMATICS`.
    rot_point : (3,) tuple
        C-axis centre in machine coordinates (trt machines).
    offset : (3,) tuple
        Tilt-axis centre from the C centre: ``(0, y, z)`` for xyzac-trt, ``(x, 0, z)``
        for xyzbc-trt.
    pivot_length : float or None
        Pivot to tool tip (5axiskins).
    limits : dict
        Axis name -> ``(low, high)``: degrees for rotaries, model units for linear axes.
        An axis not given is unlimited (C is continuous unless given).
    max_rotary_speed : float
        Degrees per minute that the rotary axes reach at most.
    """

    kinematics: str
    rot_point: tuple = (0.0, 0.0, 0.0)
    offset: tuple = (0.0, 0.0, 0.0)
    pivot_length: float | None = None
    limits: dict = field(default_factory=dict)
    max_rotary_speed: float = 3600.0

    def __post_init__(self):
        if self.kinematics not in KINEMATICS:
            raise ValueError(f"kinematics must be one of {KINEMATICS}, got {self.kinematics!r}")
        if self.kinematics == "5axiskins" and not (self.pivot_length and self.pivot_length > 0):
            raise ValueError("5axiskins needs pivot_length > 0")

    @property
    def axes(self) -> tuple[str, ...]:
        """Joint names, in the order of the joint arrays (``x, y, z`` then the rotaries)."""
        return AXIS_NAMES[self.kinematics]

    @property
    def tilt_axis(self) -> str:
        return self.axes[3]


def tool_axis(machine: Machine, tilt, c) -> np.ndarray:
    """Unit tool axis in work coordinates at rotary angles (degrees) ``(n,) -> (n, 3)``."""
    t, c = np.radians(tilt), np.radians(c)
    st, ct, sc, cc = np.sin(t), np.cos(t), np.sin(c), np.cos(c)
    if machine.kinematics == "xyzac-trt":
        return np.stack([st * sc, st * cc, ct], axis=-1)
    if machine.kinematics == "xyzbc-trt":
        return np.stack([-st * cc, st * sc, ct], axis=-1)
    return np.stack([-st * cc, -st * sc, ct], axis=-1)


def rotary_angles(machine: Machine, axes) -> tuple[np.ndarray, np.ndarray]:
    """Both inverse-kinematics branches of the rotary angles for tool axes ``(n, 3)``.

    Returns
    -------
    first, second : (n, 2) ndarray
        ``(tilt, c)`` in degrees: the branch with ``tilt >= 0`` and ``c`` in
        ``(-180, 180]``, and ``(-tilt, c + 180)``. On the C axis (``tilt = 0``) ``c`` is
        0 (any value is exact there; :mod:`camkit.machine.joints` holds it instead).
    """
    k = np.asarray(axes, dtype=float).reshape(-1, 3)
    k = k / np.linalg.norm(k, axis=1, keepdims=True)
    s = np.hypot(k[:, 0], k[:, 1])
    tilt = np.degrees(np.arctan2(s, k[:, 2]))
    if machine.kinematics == "xyzac-trt":       # (sin t sin c, sin t cos c, cos t)
        c = np.degrees(np.arctan2(k[:, 0], k[:, 1]))
    elif machine.kinematics == "xyzbc-trt":     # (-sin t cos c, sin t sin c, cos t)
        c = np.degrees(np.arctan2(k[:, 1], -k[:, 0]))
    else:                                        # (-sin t cos c, -sin t sin c, cos t)
        c = np.degrees(np.arctan2(-k[:, 1], -k[:, 0]))
    c = np.where(s == 0.0, 0.0, c)
    return np.stack([tilt, c], axis=1), np.stack([-tilt, c + 180.0], axis=1)


def forward(machine: Machine, joints) -> tuple[np.ndarray, np.ndarray]:
    """Tool tips and unit tool axes in work coordinates at ``joints (n, 5)``.

    Joints are ``(x, y, z, tilt, c)`` in model units and degrees (:attr:`Machine.axes`).
    """
    j = np.asarray(joints, dtype=float).reshape(-1, 5)
    X, Y, Z = j[:, 0], j[:, 1], j[:, 2]
    axis = tool_axis(machine, j[:, 3], j[:, 4])
    t, c = np.radians(j[:, 3]), np.radians(j[:, 4])
    st, ct, sc, cc = np.sin(t), np.cos(t), np.sin(c), np.cos(c)
    if machine.kinematics == "5axiskins":
        p = machine.pivot_length
        tip = np.stack([X, Y, Z + p], axis=-1) - p * axis
        return tip, axis
    xr, yr, zr = machine.rot_point
    dx, dy, dz = machine.offset
    if machine.kinematics == "xyzac-trt":
        u, v, w = X - xr, Y - dy - yr, Z - dz - zr
        x = cc * u + sc * ct * v + sc * st * w + sc * dy + xr
        y = -sc * u + cc * ct * v + cc * st * w + cc * dy + yr
        z = -st * v + ct * w + dz + zr
    else:
        u, v, w = X - dx - xr, Y - yr, Z - dz - zr
        x = cc * ct * u + sc * v - cc * st * w + cc * dx + xr
        y = -sc * ct * u + cc * v + sc * st * w - sc * dx + yr
        z = st * u + ct * w + dz + zr
    return np.stack([x, y, z], axis=-1), axis


def inverse(machine: Machine, tips, rotary) -> np.ndarray:
    """Joints ``(n, 5)`` that put the tool tip at work points ``tips (n, 3)`` with the
    rotary angles ``rotary (n, 2)`` (degrees; from :func:`rotary_angles`).

    The inverse of :func:`forward` for the given angles (LinuxCNC's ``Inverse``
    functions, same formulas)."""
    p = np.asarray(tips, dtype=float).reshape(-1, 3)
    r = np.asarray(rotary, dtype=float).reshape(-1, 2)
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    if machine.kinematics == "5axiskins":
        pl = machine.pivot_length
        axis = tool_axis(machine, r[:, 0], r[:, 1])
        j = p + pl * axis - np.array([0.0, 0.0, pl])
        return np.column_stack([j, r])
    t, c = np.radians(r[:, 0]), np.radians(r[:, 1])
    st, ct, sc, cc = np.sin(t), np.cos(t), np.sin(c), np.cos(c)
    xr, yr, zr = machine.rot_point
    dx, dy, dz = machine.offset
    u, v, w = x - xr, y - yr, z - zr
    if machine.kinematics == "xyzac-trt":
        X = cc * u - sc * v + xr
        Y = sc * ct * u + cc * ct * v - st * w - ct * dy + st * dz + dy + yr
        Z = sc * st * u + cc * st * v + ct * w - st * dy - ct * dz + dz + zr
    else:
        X = cc * ct * u - sc * ct * v + st * w - ct * dx - st * dz + dx + xr
        Y = sc * u + cc * v + yr
        Z = -cc * st * u + sc * st * v + ct * w + st * dx - ct * dz + dz + zr
    return np.column_stack([X, Y, Z, r])
