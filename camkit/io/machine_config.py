"""The ``machine`` section of a pipeline (FORMATS.md section 8) into a
:class:`~camkit.machine.kinematics.Machine`.

Keys::

    kinematics*       xyzac-trt | xyzbc-trt | 5axiskins (LinuxCNC's names)
    rot_point         [x, y, z]: the C-axis centre in machine coordinates (trt only)
    offset            [dx, dy, dz]: tilt-axis centre from the C centre; xyzac-trt uses
                      y and z (x must be 0), xyzbc-trt x and z (y must be 0) (trt only)
    pivot_length      > 0, pivot to tool tip; 5axiskins only (and required there)
    limits            {axis: [low, high]} for the machine's axes (x, y, z and a|b, c);
                      low < high; degrees for rotaries, model units for linear axes;
                      an axis not given is unlimited (C continuous)
    max_rotary_speed  > 0 deg/min (default 3600)
"""
from __future__ import annotations

import math

from camkit.io.yaml_checks import Ctx, describe, is_number
from camkit.machine.kinematics import AXIS_NAMES, Machine
from camkit.options import KINEMATICS, MACHINE_DEFAULTS

__all__ = ["MACHINE_KEYS", "parse_machine"]

MACHINE_KEYS = ("kinematics", "rot_point", "offset", "pivot_length", "limits",
                "max_rotary_speed")
#: Which offset component each trt geometry has no use for (it must be 0).
_UNUSED_OFFSET = {"xyzac-trt": 0, "xyzbc-trt": 1}
_AXIS_LETTER = "xyz"


def _vector(ctx: Ctx, d: dict, key: str, default) -> tuple[float, float, float]:
    path = f"machine.{key}"
    value = d.get(key, list(default))
    if not isinstance(value, list) or len(value) != 3:
        what = f"{len(value)} numbers" if isinstance(value, list) else describe(value)
        raise ctx.error(path, f"expected a list of 3 numbers [x, y, z], got {what}")
    out = []
    for i, v in enumerate(value):
        if not is_number(v) or not math.isfinite(float(v)):
            raise ctx.error(f"{path}[{i}]", f"expected a finite number, got {describe(v)}")
        out.append(float(v))
    return tuple(out)


def _limits(ctx: Ctx, d: dict, kinematics: str) -> dict:
    raw = d.get("limits")
    if raw is None:
        return {}
    names = AXIS_NAMES[kinematics]
    m = ctx.mapping(raw, "machine.limits", names)
    out = {}
    for axis, value in m.items():
        path = f"machine.limits.{axis}"
        if not (isinstance(value, list) and len(value) == 2 and all(is_number(v) for v in value)):
            raise ctx.error(path, f"expected [low, high], two numbers, got {describe(value)}")
        lo, hi = (float(v) for v in value)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ctx.error(path, "limits must be finite numbers")
        if not lo < hi:
            raise ctx.error(path, f"inverted or empty limits [{lo:g}, {hi:g}]: low must be "
                                  f"below high")
        out[axis] = (lo, hi)
    return out


def parse_machine(ctx: Ctx, data) -> Machine | None:
    """The validated machine, or None when the pipeline has no ``machine`` section."""
    if data is None:
        return None
    sec = "machine"
    d = ctx.mapping(data, sec, MACHINE_KEYS)
    if d.get("kinematics") is None:
        raise ctx.error("machine.kinematics",
                        f"required key is missing; allowed: {', '.join(KINEMATICS)}")
    kin = ctx.choice(d, sec, "kinematics", "", KINEMATICS)
    trt = kin != "5axiskins"
    if trt and "pivot_length" in d:
        raise ctx.error("machine.pivot_length", f"pivot_length is for 5axiskins (a spindle "
                                                f"head); {kin} tilts the table: remove it")
    if not trt:
        if "pivot_length" not in d:
            raise ctx.error("machine.pivot_length", "required for 5axiskins: the distance "
                                                    "from the pivot to the tool tip")
        for key in ("rot_point", "offset"):
            if key in d:
                raise ctx.error(f"machine.{key}", f"{key} is for the table machines "
                                                  f"(xyzac-trt, xyzbc-trt); 5axiskins "
                                                  f"uses pivot_length")
    pivot = (ctx.number(d, sec, "pivot_length", required=True, low=0.0, low_open=True)
             if not trt else None)
    rot_point = _vector(ctx, d, "rot_point", MACHINE_DEFAULTS["rot_point"])
    offset = _vector(ctx, d, "offset", MACHINE_DEFAULTS["offset"])
    if trt and offset[_UNUSED_OFFSET[kin]] != 0.0:
        i = _UNUSED_OFFSET[kin]
        used = [_AXIS_LETTER[k] for k in range(3) if k != i]
        raise ctx.error(f"machine.offset[{i}]", f"{kin} has no {_AXIS_LETTER[i]}-offset "
                                                f"(it uses {' and '.join(used)}): must be 0")
    speed = ctx.number(d, sec, "max_rotary_speed", MACHINE_DEFAULTS["max_rotary_speed"],
                       low=0.0, low_open=True)
    return Machine(kin, rot_point=rot_point, offset=offset, pivot_length=pivot,
                   limits=_limits(ctx, d, kin), max_rotary_speed=speed)

