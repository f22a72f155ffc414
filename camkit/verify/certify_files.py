"""``camkit certify``: the certificate of every pass of a ``motion.json`` against a surface.

The file-level front of :mod:`camkit.verify.certificate`: it reads and checks the inputs
(one-line :class:`~camkit.errors.InputError` naming the file or argument), certifies each
pass against ``gouge_tolerance`` and returns one certificate object for the whole file.
"""
from __future__ import annotations

import math
import time
from pathlib import Path

from camkit.cutter import FlatEndCutter
from camkit.errors import InputError
from camkit.options import OPERATION_DEFAULTS, TOOL_SIDES

__all__ = ["certify_files"]


def _positive(name, value):
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{name} must be a number, got {value!r}", source="argument",
                         key=name) from None
    if not (x > 0 and math.isfinite(x)):
        raise InputError(f"{name} must be a positive number, got {value!r}", source="argument",
                         key=name)
    return x


def certify_files(surface_path, motion_path, radius, length,
                  gouge_tolerance=OPERATION_DEFAULTS["gouge_tolerance"],
                  tool_side=OPERATION_DEFAULTS["tool_side"]) -> dict:
    """Certify every pass of a motion file.

    Parameters
    ----------
    surface_path : path or dict
        The surface file (FORMATS.md section 3).
    motion_path : path
        A ``motion.json`` (FORMATS.md section 5).
    radius, length : float
        The flat-end cutter (model units).
    gouge_tolerance : float
        The limit both bounds must meet, for the exact motion (model units).
    tool_side : str
        One of :data:`camkit.options.TOOL_SIDES`.

    Returns
    -------
    dict
        ``certified`` (every pass), ``gouge_bound``, ``collision_bound`` (the largest),
        ``pieces``, ``seconds`` (summed), ``limit``, and ``passes``: per pass its
        ``direction``, ``at`` and certificate (:meth:`Certificate.as_dict`).
    """
    from camkit.io.motion_file import read_motion
    from camkit.io.surface_file import load_surface
    from camkit.toolpath.frames import tool_side_sign
    from camkit.verify.certificate import certify_motion
    from camkit.verify.distance import SurfaceDistance

    t0 = time.perf_counter()
    cutter = FlatEndCutter(_positive("radius", radius), _positive("length", length))
    limit = _positive("gouge-tolerance", gouge_tolerance)
    if tool_side not in TOOL_SIDES:
        raise InputError(f"tool-side must be one of {', '.join(TOOL_SIDES)}, got {tool_side!r}",
                         source="argument", key="tool-side")
    for name, p in (("surface", surface_path), ("motion", motion_path)):
        if not isinstance(p, dict) and not Path(p).is_file():
            raise InputError(f"{name} file not found", source=str(p))
    surface = load_surface(surface_path)
    motion = read_motion(motion_path)
    if motion.units != surface.units:
        raise InputError(f"motion units '{motion.units}' differ from the surface's "
                         f"'{surface.units}'", source=str(motion_path), key="units")
    if not motion.passes:
        raise InputError("the motion file has no pass", source=str(motion_path), key="passes")
    side = tool_side_sign(surface, tool_side)
    distance = SurfaceDistance(surface, side)
    passes = []
    for p in motion.passes:  # per pass: a handful
        c = certify_motion(p.motion, surface, cutter, side, limit, distance=distance)
        passes.append({"direction": p.direction, "at": p.at, **c.as_dict()})
    return {"certified": all(p["certified"] for p in passes),
            "gouge_bound": max(p["gouge_bound"] for p in passes),
            "collision_bound": max(p["collision_bound"] for p in passes),
            "limit": limit, "pieces": sum(p["pieces"] for p in passes),
            "seconds": time.perf_counter() - t0, "passes": passes}
