"""``motion.json`` (FORMATS.md section 5): the exact rational motion of every pass.

Writing is deterministic (fixed key order, floats as Python's shortest round-trip
``repr``), so a file read back gives bitwise the same numbers; the write is atomic.
Reading validates the format string, every shape and that every number is finite, and
raises a one-line :class:`camkit.errors.InputError` naming the file and the key path
(e.g. ``passes[0].segments[3].control_dual_quaternions``). Unknown keys are ignored
(a later ``camkit.motion/1`` writer may add some).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camkit.errors import InputError, MotionError
from camkit.io.atomic import atomic_write_text
from camkit.io.files import read_user_text
from camkit.io.pipeline_config import CutterSpec
from camkit.motion.nurbs import RationalBSpline, trajectory_nurbs
from camkit.motion.rational_motion import RationalMotion
from camkit.options import CUTTER_TYPES, DIRECTIONS, UNITS

__all__ = ["FORMAT", "CutterLocation", "PassRecord", "MotionFile", "write_motion",
           "read_motion", "motion_to_dict", "MAX_MOTION_BYTES"]

FORMAT = "camkit.motion/1"
#: Motion files larger than this are refused before parsing (bytes).
MAX_MOTION_BYTES = 512 * 1024 * 1024
DQ_SIZE = 8
_CL_VECTORS = (("tip", 3), ("axis", 3), ("cc", 3), ("cc_uv", 2))
_CL_SCALARS = ("lead_deg", "tilt_deg")
#: Height (model units) above the tip of the second tool-axis point whose exact trajectory
#: ``passes[i].nurbs.axis_point`` holds: ``axis_point(x) - tip(x)`` is the unit tool axis.
AXIS_POINT_HEIGHT = 1.0


def _frozen_array(x, shape, name):
    a = np.array(x, dtype=float)  # a copy: the record does not alias caller data
    if a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    a.flags.writeable = False
    return a


@dataclass(frozen=True, eq=False)
class CutterLocation:
    """One interpolated cutter location.

    Attributes
    ----------
    tip : (3,) ndarray
        CL point (centre of the flat bottom).
    axis : (3,) ndarray
        Unit tool axis.
    cc : (3,) ndarray
        CC point on the surface.
    cc_uv : (2,) ndarray
        Surface parameters of the CC point.
    lead_deg, tilt_deg : float
        Lead (inclination) and tilt angles, degrees.
    """

    tip: np.ndarray
    axis: np.ndarray
    cc: np.ndarray
    cc_uv: np.ndarray
    lead_deg: float
    tilt_deg: float

    def __post_init__(self):
        for name, n in _CL_VECTORS:
            object.__setattr__(self, name, _frozen_array(getattr(self, name), (n,), name))
        for name in _CL_SCALARS:
            object.__setattr__(self, name, float(getattr(self, name)))


@dataclass(frozen=True, eq=False)
class PassRecord:
    """One pass: its iso-parameter, exact motion and the interpolated locations.

    Attributes
    ----------
    direction : str
        ``'u'`` or ``'v'``, the cutting direction.
    at : float
        The fixed parameter of the pass.
    motion : RationalMotion
    cl : tuple of CutterLocation
        ``cl[k]`` is the location interpolated at ``motion.knots[k]``.
    """

    direction: str
    at: float
    motion: RationalMotion
    cl: tuple[CutterLocation, ...]

    def __post_init__(self):
        if self.direction not in DIRECTIONS:
            raise ValueError(f"direction must be one of {DIRECTIONS}, got {self.direction!r}")
        object.__setattr__(self, "at", float(self.at))
        object.__setattr__(self, "cl", tuple(self.cl))


@dataclass(frozen=True, eq=False)
class MotionFile:
    """Contents of a ``motion.json``."""

    units: str
    cutter: CutterSpec
    passes: tuple[PassRecord, ...]


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------
def _floats(a) -> list:
    arr = np.asarray(a, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise ValueError("motion.json can only hold finite numbers")
    return arr.tolist()


def _finite(x) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise ValueError("motion.json can only hold finite numbers")
    return x


def _nurbs_dict(c: RationalBSpline) -> dict:
    return {"degree": int(c.degree), "knots": _floats(c.knots),
            "control_points": _floats(c.control_points), "weights": _floats(c.weights)}


def motion_to_dict(passes, cutter: CutterSpec, units: str, nurbs: bool = False) -> dict:
    """The JSON document of :func:`write_motion` as plain Python objects."""
    if units not in UNITS:
        raise ValueError(f"units must be one of {UNITS}, got {units!r}")
    out_passes = []
    for i, rec in enumerate(passes):
        m = rec.motion
        if len(rec.cl) != m.knots.size:
            raise ValueError(f"pass {i}: {len(rec.cl)} cutter locations for "
                             f"{m.knots.size} knots; cl[k] must be the location at knots[k]")
        record = {
            "direction": rec.direction,
            "at": _finite(rec.at),
            "knots": _floats(m.knots),
            "segments": [{"control_dual_quaternions": _floats(seg)} for seg in m.control],
            "cl": [{"tip": _floats(c.tip), "axis": _floats(c.axis), "cc": _floats(c.cc),
                    "cc_uv": _floats(c.cc_uv), "lead_deg": _finite(c.lead_deg),
                    "tilt_deg": _finite(c.tilt_deg)} for c in rec.cl],
        }
        if nurbs:  # exact trajectories of the tip and of a point on the axis
            record["nurbs"] = {
                "axis_point_height": AXIS_POINT_HEIGHT,
                "tip": _nurbs_dict(trajectory_nurbs(m, (0.0, 0.0, 0.0))),
                "axis_point": _nurbs_dict(trajectory_nurbs(m, (0.0, 0.0, AXIS_POINT_HEIGHT)))}
        out_passes.append(record)
    return {
        "format": FORMAT,
        "units": units,
        "cutter": {"type": getattr(cutter, "type", "flat_end"),
                   "radius": _finite(cutter.radius), "length": _finite(cutter.length)},
        "passes": out_passes,
    }


def _dump(obj, indent: int = 0) -> str:
    """JSON with short arrays and small records on one line (deterministic)."""
    flat = json.dumps(obj, allow_nan=False)
    if not isinstance(obj, (dict, list)) or _is_leaf(obj):
        return flat
    pad, inner = " " * indent, " " * (indent + 1)
    if isinstance(obj, dict):
        items = [f"{inner}{json.dumps(k)}: {_dump(v, indent + 1)}" for k, v in obj.items()]
        return "{\n" + ",\n".join(items) + "\n" + pad + "}"
    if not obj:
        return "[]"
    items = [inner + _dump(v, indent + 1) for v in obj]
    return "[\n" + ",\n".join(items) + "\n" + pad + "]"


def _is_numbers(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, (int, float)) for x in v)


def _is_leaf(obj) -> bool:
    """One line for arrays of numbers and records of scalars / arrays of numbers."""
    if isinstance(obj, list):
        return _is_numbers(obj)
    return all(not isinstance(v, (dict, list)) or _is_numbers(v) for v in obj.values())


def write_motion(path, passes, cutter: CutterSpec, units: str, nurbs: bool = False) -> Path:
    """Write ``motion.json`` atomically.

    Parameters
    ----------
    path : str or os.PathLike
    passes : sequence of PassRecord
    cutter : CutterSpec
        Or any object with ``radius`` and ``length`` (``type`` defaults to flat_end).
    units : str
        ``'mm'`` or ``'inch'``.
    nurbs : bool
        Also write each pass's exact tip and axis-point trajectories as NURBS curves
        (``passes[i].nurbs``, :mod:`camkit.motion.nurbs`); ``camkit run`` does. The
        motion must be regular (:meth:`RationalMotion.check_weights`).

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        For non-finite numbers or a pass whose ``cl`` does not match its knots.
    MotionError
        With ``nurbs``, for a motion whose weight vanishes somewhere.
    """
    text = _dump(motion_to_dict(passes, cutter, units, nurbs)) + "\n"
    return atomic_write_text(path, text)


# ----------------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------------
class _Reader:
    def __init__(self, source: str):
        self.source = source

    def error(self, key, message) -> InputError:
        return InputError(message, source=self.source, key=key or None)

    def get(self, d: dict, key: str, path: str):
        full = f"{path}.{key}" if path else key
        if key not in d:
            raise self.error(full, "required key is missing")
        return d[key], full

    def mapping(self, x, path: str) -> dict:
        if not isinstance(x, dict):
            raise self.error(path, f"expected an object, got {_kind(x)}")
        return x

    def number(self, x, path: str) -> float:
        if not isinstance(x, (int, float)) or isinstance(x, bool):
            raise self.error(path, f"expected a number, got {_kind(x)}")
        x = float(x)
        if not math.isfinite(x):
            raise self.error(path, "must be a finite number")
        return x

    def array(self, x, shape: tuple, path: str) -> np.ndarray:
        """A nested list of finite numbers; ``None`` in ``shape`` means any length >= 1."""
        self._check(x, shape, path)
        return np.array(x, dtype=float)

    def _check(self, x, shape, path):
        if not shape:
            self.number(x, path)
            return
        n = shape[0]
        want = f"a list of {n}" if n is not None else "a non-empty list"
        if not isinstance(x, list) or (n is not None and len(x) != n) or not x:
            got = f"{len(x)} items" if isinstance(x, list) else _kind(x)
            raise self.error(path, f"expected {want} {_item_name(shape[1:])}, got {got}")
        for i, v in enumerate(x):
            self._check(v, shape[1:], f"{path}[{i}]")


def _item_name(rest) -> str:
    return "numbers" if not rest else "lists"


def _kind(x) -> str:
    if x is None:
        return "null"
    if isinstance(x, bool):
        return "a boolean"
    if isinstance(x, str):
        return "a string"
    if isinstance(x, dict):
        return "an object"
    if isinstance(x, list):
        return "a list"
    return type(x).__name__


def _reject_constant(name):
    raise ValueError(f"non-finite number {name}")


def read_motion(path) -> MotionFile:
    """Read and validate a ``motion.json``.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    MotionFile

    Raises
    ------
    InputError
        One line naming the file, the key path and what is wrong.
    """
    path = Path(path)
    src = str(path)
    text = read_user_text(path, "motion", MAX_MOTION_BYTES)
    try:
        doc = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as e:
        raise InputError(f"not valid JSON: {e.msg} (column {e.colno})", source=src,
                         line=e.lineno) from None
    except ValueError as e:
        raise InputError(f"not valid JSON: {e}", source=src) from None
    return _parse(doc, _Reader(src))


def _parse(doc, r: _Reader) -> MotionFile:
    doc = r.mapping(doc, "")
    fmt, key = r.get(doc, "format", "")
    if fmt != FORMAT:
        raise r.error(key, f"unsupported format {fmt!r}; expected '{FORMAT}'")
    units, key = r.get(doc, "units", "")
    if units not in UNITS:
        raise r.error(key, f"units {units!r} not allowed; allowed: {', '.join(UNITS)}")
    cut, ckey = r.get(doc, "cutter", "")
    cut = r.mapping(cut, ckey)
    ctype = cut.get("type", "flat_end")
    if ctype not in CUTTER_TYPES:
        raise r.error("cutter.type", f"cutter type {ctype!r} not allowed; allowed: "
                                     f"{', '.join(CUTTER_TYPES)}")
    dims = {}
    for name in ("radius", "length"):
        value, key = r.get(cut, name, ckey)
        dims[name] = r.number(value, key)
        if dims[name] <= 0:
            raise r.error(key, "must be > 0")
    cutter = CutterSpec(type=ctype, **dims)
    raw_passes, pkey = r.get(doc, "passes", "")
    if not isinstance(raw_passes, list):
        raise r.error(pkey, f"expected a list of passes, got {_kind(raw_passes)}")
    passes = tuple(_parse_pass(p, f"passes[{i}]", r) for i, p in enumerate(raw_passes))
    return MotionFile(units=units, cutter=cutter, passes=passes)


def _parse_pass(p, path: str, r: _Reader) -> PassRecord:
    p = r.mapping(p, path)
    direction, key = r.get(p, "direction", path)
    if direction not in DIRECTIONS:
        raise r.error(key, f"direction {direction!r} not allowed; allowed: u, v")
    at = r.number(*r.get(p, "at", path))
    knots_raw, kkey = r.get(p, "knots", path)
    knots = r.array(knots_raw, (None,), kkey)
    if knots.size < 2:
        raise r.error(kkey, f"expected at least 2 knots, got {knots.size}")
    if np.any(np.diff(knots) <= 0):
        i = int(np.flatnonzero(np.diff(knots) <= 0)[0])
        raise r.error(f"{kkey}[{i + 1}]", "knots must be strictly increasing")
    segs_raw, skey = r.get(p, "segments", path)
    if not isinstance(segs_raw, list) or len(segs_raw) != knots.size - 1:
        got = f"{len(segs_raw)}" if isinstance(segs_raw, list) else _kind(segs_raw)
        raise r.error(skey, f"expected a list of {knots.size - 1} segments (one fewer than "
                            f"knots), got {got}")
    control = []
    degree = None
    for i, seg in enumerate(segs_raw):
        spath = f"{skey}[{i}]"
        seg = r.mapping(seg, spath)
        cdq_raw, ckey = r.get(seg, "control_dual_quaternions", spath)
        cdq = r.array(cdq_raw, (None, DQ_SIZE), ckey)
        if cdq.shape[0] < 2:
            raise r.error(ckey, "a segment needs at least 2 control dual quaternions")
        if degree is None:
            degree = cdq.shape[0] - 1
        elif cdq.shape[0] - 1 != degree:
            raise r.error(ckey, f"segment degree {cdq.shape[0] - 1} differs from the first "
                                f"segment's degree {degree}")
        control.append(cdq)
    try:
        motion = RationalMotion(knots, np.stack(control))
    except MotionError as e:
        raise r.error(path, str(e)) from None
    cl_raw, clkey = r.get(p, "cl", path)
    if not isinstance(cl_raw, list) or len(cl_raw) != knots.size:
        got = f"{len(cl_raw)}" if isinstance(cl_raw, list) else _kind(cl_raw)
        raise r.error(clkey, f"expected a list of {knots.size} cutter locations (one per "
                             f"knot), got {got}")
    cls = []
    for k, c in enumerate(cl_raw):
        cpath = f"{clkey}[{k}]"
        c = r.mapping(c, cpath)
        vals = {}
        for name, n in _CL_VECTORS:
            raw, key = r.get(c, name, cpath)
            vals[name] = r.array(raw, (n,), key)
        if not np.any(vals["axis"]):
            raise r.error(f"{cpath}.axis", "tool axis is the zero vector")
        for name in _CL_SCALARS:
            vals[name] = r.number(*r.get(c, name, cpath))
        cls.append(CutterLocation(**vals))
    return PassRecord(direction=direction, at=at, motion=motion, cl=tuple(cls))
