"""``toolpath.ngc``: G-code for a 5-axis machine, in three dialects.

``linuxcnc``
    Joint coordinates (``X Y Z`` and the rotaries ``A``/``B`` ``C``) for a controller
    that interpolates joints linearly (LinuxCNC with trivial kinematics): camkit's
    inverse kinematics of ``machine`` and the subdivision of
    :mod:`camkit.machine.program` keep the cutter on the planned motion.
``linuxcnc-tcp``
    Work coordinates of the tool tip and the rotary angles, with LinuxCNC's TCP
    kinematics switched on by ``M428`` and off by ``M429``, the way LinuxCNC's 5-axis
    sim configs (``xyzac-trt``, ``xyzbc-trt``, switchkins) do.
``fanuc-tcp``
    Work coordinates under tool centre point control ``G43.4 H1`` ... ``G49``.

Every program: a header comment (camkit version, machine, tool, tolerances), units
``G21``/``G20`` from the pipeline's units, ``T1 M6``, the spindle started (``S.. M3``,
``output.spindle_speed``) and stopped (``M5``) at the end, rapids under ``G94`` and cutting
moves under ``G93`` inverse-time feed: each cutting block's ``F`` is ``1 / t`` with
``t`` (minutes) the tip path of the block over ``output.feedrate``, or the rotary
travel over ``machine.max_rotary_speed`` where that is longer (the feed is then
limited), and ``M2`` at the end (``M30`` for Fanuc). Numbers are fixed-point:
:data:`LINEAR_DECIMALS` for lengths (one more in inches), :data:`ANGLE_DECIMALS` for
degrees, :data:`FEED_DECIMALS` for F.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from camkit.io.atomic import atomic_write_text
from camkit.machine.kinematics import Machine, forward
from camkit.options import GCODE_DIALECTS

__all__ = ["GcodePass", "write_gcode", "block_times", "LINEAR_DECIMALS", "ANGLE_DECIMALS",
           "FEED_DECIMALS", "MIN_BLOCK_MINUTES"]

LINEAR_DECIMALS = {"mm": 5, "inch": 6}
ANGLE_DECIMALS = 5
FEED_DECIMALS = 4
#: Shortest block time (minutes) written: a block that moves nothing still gets a
#: finite inverse-time F.
MIN_BLOCK_MINUTES = 1e-6
_UNITS_CODE = {"mm": "G21", "inch": "G20"}


@dataclass(frozen=True, eq=False)
class GcodePass:
    """One pass of a program: rapids to its approach point, plunge and cutting blocks,
    rapids from its retract point.

    Attributes
    ----------
    label : str
        Shown in a comment (``"v=0.3"``).
    approach, retract : (5,) ndarray
        Joints of the approach point (where the plunge starts) and the retract point
        (the first after the last cutting block).
    blocks : (m, 5) ndarray
        Joints of the cutting blocks (the first ends the plunge).
    before, after : (k, 5) ndarray
        Joints of the rapid waypoints before the approach point (the link from the
        previous pass and the rest of the approach route) and after the retract point.
    """

    label: str
    approach: np.ndarray
    blocks: np.ndarray
    retract: np.ndarray
    before: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))
    after: np.ndarray = field(default_factory=lambda: np.zeros((0, 5)))


def block_times(machine: Machine, joints, feedrate: float):
    """Minutes of the feed moves between consecutive ``joints (m, 5)``, and whether the
    rotary speed limited each: ``(t (m - 1,), limited (m - 1,) bool, demanded (m - 1,))``.

    ``demanded`` is the rotary speed (deg/min) the block would need at the programmed
    feed.
    """
    j = np.asarray(joints, dtype=float)
    tips, _ = forward(machine, j)
    t_feed = np.linalg.norm(np.diff(tips, axis=0), axis=1) / feedrate
    rot = np.abs(np.diff(j[:, 3:], axis=0)).max(axis=1)
    t_rot = rot / machine.max_rotary_speed
    t = np.maximum(np.maximum(t_feed, t_rot), MIN_BLOCK_MINUTES)
    demanded = rot / np.maximum(t_feed, MIN_BLOCK_MINUTES)
    return t, t_rot > t_feed, demanded


def _fmt(v: float, decimals: int) -> str:
    s = f"{v:.{decimals}f}"
    if s.lstrip("-").strip("0.") == "":
        s = s.lstrip("-")
    return s


def _words(machine: Machine, dialect: str, joints, units: str) -> list[str]:
    """Coordinate words of each block: joints, or work tip and rotaries for TCP."""
    j = np.asarray(joints, dtype=float).reshape(-1, 5)
    xyz = j[:, :3] if dialect == "linuxcnc" else forward(machine, j)[0]
    tilt, c = machine.axes[3].upper(), machine.axes[4].upper()
    ld = LINEAR_DECIMALS[units]
    return [f"X{_fmt(p[0], ld)} Y{_fmt(p[1], ld)} Z{_fmt(p[2], ld)} {tilt}{_fmt(r[0], ANGLE_DECIMALS)} "
            f"{c}{_fmt(r[1], ANGLE_DECIMALS)}" for p, r in zip(xyz, j[:, 3:], strict=True)]


def _comment(text: str) -> str:
    """A G-code comment: parentheses inside become brackets (comments do not nest)."""
    return "(" + text.replace("(", "[").replace(")", "]") + ")"


def write_gcode(path, dialect: str, name: str, units: str, machine: Machine, header: list[str],
                passes, feedrate: float, spindle_speed: float) -> Path:
    """Write a G-code program atomically.

    Parameters
    ----------
    path : str or os.PathLike
    dialect : str
        One of :data:`camkit.options.GCODE_DIALECTS`.
    name : str
        Program name (header comment).
    units : str
        ``'mm'`` or ``'inch'``.
    machine : Machine
    header : list of str
        More header comment lines (tool, tolerances, ...).
    passes : sequence of GcodePass
    feedrate : float
        Tip feed (model units per minute).
    spindle_speed : float
        Rev/min, started with ``M3`` after the tool change and stopped with ``M5``.

    Returns
    -------
    Path
    """
    if dialect not in GCODE_DIALECTS:
        raise ValueError(f"dialect must be one of {GCODE_DIALECTS}, got {dialect!r}")
    out = []
    if dialect == "fanuc-tcp":
        out += ["%", "O0001 " + _comment(name)]
    out += [_comment(f"camkit: {name}")] + [_comment(h) for h in header]
    out += [f"{_UNITS_CODE[units]} G90 G17 G40 G49 G80 G94", "T1 M6"]
    if dialect == "fanuc-tcp":
        out.append("G43.4 H1 " + _comment("tool centre point control on"))
    else:
        out.append("G43 H1")
    out.append(f"S{_fmt(spindle_speed, 1)} M3")
    if dialect == "linuxcnc-tcp":
        out.append("M428 " + _comment("TCP kinematics on"))
    for p in passes:
        out.append(_comment(f"pass {p.label}"))
        out += ["G0 " + w for w in _words(machine, dialect, p.before, units)] if len(p.before) else []
        seq = np.vstack([p.approach[None], p.blocks])
        words = _words(machine, dialect, seq, units)
        t, _, _ = block_times(machine, seq, feedrate)
        out.append("G0 " + words[0])
        out.append("G93")
        out += [f"G1 {w} F{_fmt(1.0 / tk, FEED_DECIMALS)}" for w, tk in zip(words[1:], t, strict=True)]
        out.append("G94")
        out.append("G0 " + _words(machine, dialect, p.retract, units)[0])
        out += ["G0 " + w for w in _words(machine, dialect, p.after, units)] if len(p.after) else []
    out.append("M5")
    if dialect == "linuxcnc-tcp":
        out.append("M429 " + _comment("identity kinematics"))
    if dialect == "fanuc-tcp":
        out += ["G49 " + _comment("tool centre point control off"), "M30", "%"]
    else:
        out.append("M2")
    return atomic_write_text(Path(path), "\n".join(out) + "\n")
