"""``toolpath.apt``: APT CLDATA, ISO 4343 style, one record a line (FORMATS.md section 6).

Written layout::

    PARTNO/<name>
    UNITS/MM                (or UNITS/INCHES)
    MULTAX/ON
    CUTTER/<diameter>
    per pass:
      RAPID
      GOTO/<approach>       each waypoint of the approach (rapid; by default one,
                            first tip + rapid_clearance * first axis)
      FEDRAT/<feedrate>
      GOTO/<tip_0> ... GOTO/<tip_m-1>   at feed (the first one is the plunge)
      GOTO/<lead-out>       the retract's feed waypoints (the tangent lead-out), at feed
      RAPID
      GOTO/<retract>        each other waypoint of the retract (rapid; by default one,
                            last tip + rapid_clearance * last axis)
      RAPID
      GOTO/<link>           each waypoint of the link to the next pass (rapid; by
                            default none)
    FINI

The routes are :class:`camkit.toolpath.links.PassLinks` (``links``), as the planner
chose and checked them; without, the default axial ones above.

``GOTO/x,y,z,i,j,k`` holds the CL point with :data:`COORD_DECIMALS` (6) decimals and
the renormalised unit tool axis with :data:`AXIS_DECIMALS` (9) decimals: rounding
moves a point by at most ``0.5e-6 * sqrt(3)`` model units and turns the axis by about
``1e-9`` rad, far below any machining tolerance.

:func:`read_apt` reads this and common CLDATA variants: case and whitespace are free,
``$$`` starts a comment, a line ending in ``$`` continues on the next line, ``GOTO/x,y,z``
(three numbers) is a 3-axis move with axis ``(0, 0, 1)``, ``RAPID`` makes only the next
GOTO a rapid, records after ``FINI`` are ignored, and unknown records are ignored.
A malformed GOTO (wrong count of numbers, a non-number, a non-finite number, a zero
axis) is an :class:`~camkit.errors.InputError` ``"file:line: what is wrong"``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from camkit.errors import InputError
from camkit.io.atomic import atomic_write_text
from camkit.io.files import read_user_text
from camkit.toolpath.links import axial_links

__all__ = ["write_apt", "read_apt", "format_goto", "AptMove", "AptProgram",
           "COORD_DECIMALS", "AXIS_DECIMALS", "APT_UNITS"]

COORD_DECIMALS = 6
AXIS_DECIMALS = 9
#: Decimals of CUTTER and FEDRAT values (trailing zeros are dropped).
VALUE_DECIMALS = 6
#: Conventional maximum length of PARTNO text.
MAX_PARTNO_CHARS = 66
#: An axis shorter than this is "zero" (cannot be normalised).
MIN_AXIS_NORM = 1e-12
#: camkit units -> APT UNITS word, and the words accepted when reading.
APT_UNITS = {"mm": "MM", "inch": "INCHES"}
_READ_UNITS = {"MM": "mm", "MILLIMETERS": "mm", "INCHES": "inch", "INCH": "inch",
               "IN": "inch"}
_COMMENT = "$$"
_CONTINUATION = "$"
_DEFAULT_AXIS = (0.0, 0.0, 1.0)
_GOTO_3AXIS, _GOTO_5AXIS = 3, 6
#: Upper limit of the APT file size that :func:`read_apt` accepts (bytes).
MAX_APT_BYTES = 1024 * 1024 * 1024


# ----------------------------------------------------------------------------------------
# writing
# ----------------------------------------------------------------------------------------
def _fixed(x: float, decimals: int) -> str:
    s = f"{x:.{decimals}f}"
    if s.lstrip("-").strip("0.") == "":  # no "-0.000000"
        s = s.lstrip("-")
    return s


def _short(x: float) -> str:
    """Fixed-point with trailing zeros dropped but one decimal kept (``0.6``, ``1000.0``)."""
    s = _fixed(x, VALUE_DECIMALS).rstrip("0")
    return s + "0" if s.endswith(".") else s


def format_goto(tip, axis) -> str:
    """``GOTO/x,y,z,i,j,k`` for one CL point and (renormalised) tool axis."""
    t = [float(v) for v in tip]
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    return ("GOTO/" + ",".join(_fixed(v, COORD_DECIMALS) for v in t) + ","
            + ",".join(_fixed(float(v), AXIS_DECIMALS) for v in a))


def _check_pass(i, tips, axes):
    tips = np.asarray(tips, dtype=float)
    axes = np.asarray(axes, dtype=float)
    if tips.ndim != 2 or tips.shape[1] != 3 or tips.shape[0] < 1 or axes.shape != tips.shape:
        raise ValueError(f"pass {i}: tips and axes must both have shape (m, 3) with m >= 1, "
                         f"got {tips.shape} and {axes.shape}")
    if not (np.all(np.isfinite(tips)) and np.all(np.isfinite(axes))):
        raise ValueError(f"pass {i}: tips and axes must be finite")
    norms = np.linalg.norm(axes, axis=1)
    if np.any(norms < MIN_AXIS_NORM):
        raise ValueError(f"pass {i}: zero tool axis at point {int(np.argmin(norms))}")
    return tips, axes / norms[:, None]


def _partno(name: str) -> str:
    text = " ".join(str(name).split()).replace(_CONTINUATION, "_")
    return text[:MAX_PARTNO_CHARS] or "camkit"


def write_apt(path, name: str, units: str, cutter_diameter: float, passes,
              feedrate: float, rapid_clearance: float, links=None) -> Path:
    """Write an APT CLDATA program atomically.

    Parameters
    ----------
    path : str or os.PathLike
    name : str
        PARTNO text (whitespace collapsed, ``$`` replaced, at most 66 characters).
    units : str
        ``'mm'`` or ``'inch'``.
    cutter_diameter : float
        ``2 r`` of the flat-end cutter (> 0).
    passes : sequence of (tips (m, 3), axes (m, 3))
        CL points and tool axes of each pass, in cutting order.
    feedrate : float
        Cutting feed (> 0), written once per pass after the approach.
    rapid_clearance : float
        Distance (>= 0, model units) of the approach/retract point from the first/last
        CL point along the tool axis (without ``links``).
    links : sequence of PassLinks, optional
        One per pass: its approach, retract and link waypoints
        (:func:`camkit.toolpath.links.plan_links`); default
        :func:`~camkit.toolpath.links.axial_links` of ``rapid_clearance``.

    Returns
    -------
    Path
    """
    if units not in APT_UNITS:
        raise ValueError(f"units must be one of {tuple(APT_UNITS)}, got {units!r}")
    for label, v, low_ok in (("cutter_diameter", cutter_diameter, False),
                             ("feedrate", feedrate, False),
                             ("rapid_clearance", rapid_clearance, True)):
        v = float(v)
        if not math.isfinite(v) or v < 0 or (v == 0 and not low_ok):
            raise ValueError(f"{label} must be a finite number > 0 (>= 0 for "
                             f"rapid_clearance), got {v!r}")
    lines = [f"PARTNO/{_partno(name)}", f"UNITS/{APT_UNITS[units]}", "MULTAX/ON",
             f"CUTTER/{_short(float(cutter_diameter))}"]
    passes = [_check_pass(i, tips, axes) for i, (tips, axes) in enumerate(passes)]
    links = axial_links(passes, float(rapid_clearance)) if links is None else list(links)
    if len(links) != len(passes):
        raise ValueError(f"links: {len(links)} given for {len(passes)} passes")
    feed = f"FEDRAT/{_short(float(feedrate))}"

    def rapids(route, skip=0):
        out = []
        for t, a in zip(route.tips[skip:], route.axes[skip:], strict=True):
            out += ["RAPID", format_goto(t, a)]
        return out

    for (tips, axes), link in zip(passes, links, strict=True):
        lines += rapids(link.approach) + [feed]
        lines += [format_goto(t, a) for t, a in zip(tips, axes, strict=True)]
        f = link.retract.feed
        lines += [format_goto(t, a) for t, a in zip(link.retract.tips[:f], link.retract.axes[:f],
                                                     strict=True)]
        lines += rapids(link.retract, f)
        if link.to_next is not None:
            lines += rapids(link.to_next)
    lines.append("FINI")
    return atomic_write_text(path, "\n".join(lines) + "\n")


# ----------------------------------------------------------------------------------------
# reading
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class AptMove:
    """One GOTO.

    Attributes
    ----------
    tip : (3,) ndarray
    axis : (3,) ndarray
        Unit tool axis (``(0, 0, 1)`` for a 3-axis GOTO).
    rapid : bool
        True if the GOTO follows a ``RAPID`` record.
    line : int
        1-based line of the record.
    feedrate : float or None
        The last ``FEDRAT`` value in effect (None if none yet, or for rapids).
    """

    tip: np.ndarray
    axis: np.ndarray
    rapid: bool
    line: int = 0
    feedrate: float | None = None


@dataclass(frozen=True, eq=False)
class AptProgram:
    """A parsed APT program.

    Attributes
    ----------
    partno : str or None
    units : str or None
        ``'mm'`` or ``'inch'``, None if the file has no UNITS record.
    cutter_diameter : float or None
    moves : tuple of AptMove
        Every GOTO in order.
    passes : tuple of tuple of AptMove
        The maximal runs of consecutive cutting (non-rapid) moves.
    """

    partno: str | None
    units: str | None
    cutter_diameter: float | None
    moves: tuple[AptMove, ...]
    passes: tuple[tuple[AptMove, ...], ...]

    def pass_arrays(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """``[(tips (m, 3), axes (m, 3)), ...]``, one per pass."""
        return [(np.array([m.tip for m in p]), np.array([m.axis for m in p]))
                for p in self.passes]

    def feed_runs(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The cut of each pass: :meth:`pass_arrays` with the point its first move (the
        plunge, at feed) starts from put first, where a move comes before it."""
        index = {id(m): i for i, m in enumerate(self.moves)}
        out = []
        for (tips, axes), p in zip(self.pass_arrays(), self.passes, strict=True):
            i = index[id(p[0])]
            if i > 0:
                tips = np.vstack([self.moves[i - 1].tip, tips])
                axes = np.vstack([self.moves[i - 1].axis, axes])
            out.append((tips, axes))
        return out


def _records(text: str):
    """Logical records ``(line, text)``: comments cut, ``$`` continuations joined."""
    pending, start = "", None
    for lineno, raw in enumerate(text.splitlines(), start=1):
        body = raw.split(_COMMENT, 1)[0].strip()
        if start is None:
            start = lineno
        if body.endswith(_CONTINUATION):
            pending += body[:-1]
            continue
        record = (pending + body).strip()
        pending = ""
        if record:
            yield start, record
        start = None
    if pending.strip():
        yield start, pending.strip()


def _first_number(args: str):
    try:
        return float(args.split(",")[0])
    except ValueError:
        return None


def _parse_goto(args: str, src: str, line: int):
    fields = [f.strip() for f in args.split(",")]
    if len(fields) not in (_GOTO_3AXIS, _GOTO_5AXIS):
        raise InputError(f"GOTO needs {_GOTO_3AXIS} (x,y,z) or {_GOTO_5AXIS} (x,y,z,i,j,k) "
                         f"numbers, got {len(fields)}", source=src, line=line)
    values = []
    for f in fields:
        try:
            v = float(f)
        except ValueError:
            raise InputError(f"GOTO: {f!r} is not a number", source=src, line=line) from None
        if not math.isfinite(v):
            raise InputError(f"GOTO: {f!r} is not a finite number", source=src,
                             line=line) from None
        values.append(v)
    tip = np.array(values[:3])
    axis = np.array(values[3:] if len(values) == _GOTO_5AXIS else _DEFAULT_AXIS)
    norm = float(np.linalg.norm(axis))
    if norm < MIN_AXIS_NORM:
        raise InputError("GOTO: the tool axis (i,j,k) is the zero vector", source=src,
                         line=line)
    return tip, axis / norm


def read_apt(path) -> AptProgram:
    """Read an APT CLDATA program.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    AptProgram

    Raises
    ------
    InputError
        ``"file:line: what is wrong"`` for a missing/unreadable file or a malformed GOTO.
    """
    path = Path(path)
    src = str(path)
    text = read_user_text(path, "APT", MAX_APT_BYTES)
    partno = units = diameter = feed = None
    rapid_next = False
    moves: list[AptMove] = []
    for line, record in _records(text):
        major, slash, args = record.partition("/")
        major = "".join(major.split()).upper()
        args = args.strip()
        if major == "GOTO":
            if not slash or not args:
                raise InputError("GOTO without coordinates", source=src, line=line)
            tip, axis = _parse_goto(args, src, line)
            moves.append(AptMove(tip=tip, axis=axis, rapid=rapid_next, line=line,
                                 feedrate=None if rapid_next else feed))
            rapid_next = False
        elif major == "RAPID":
            rapid_next = True
        elif major == "FEDRAT":
            value = _first_number(args)
            feed = value if value is not None else feed
        elif major == "UNITS":
            units = _READ_UNITS.get("".join(args.split()).upper(), units)
        elif major == "CUTTER":
            value = _first_number(args)
            diameter = value if value is not None else diameter
        elif major == "PARTNO":
            partno = args
        elif major == "FINI":
            break
    passes, run = [], []
    for m in moves:
        if m.rapid:
            if run:
                passes.append(tuple(run))
            run = []
        else:
            run.append(m)
    if run:
        passes.append(tuple(run))
    return AptProgram(partno=partno, units=units, cutter_diameter=diameter,
                      moves=tuple(moves), passes=tuple(passes))
