"""camkit: 5-axis finishing tool paths as exact rational Bezier motions of a flat-end cutter.

The data flow of the paper, one subpackage a stage::

    geometry/   surfaces (Bezier, B-spline, NURBS), dual quaternions     (Eqs. 1-5)
    motion/     rational Bezier motions, point trajectories, swept circle (Eqs. 6-9)
    toolpath/   CC points, cutter frames and orientation                  (Eqs. 10-12)
    verify/     FCL scene, gouge / collision / deviation checks           (section 4.3)
    post/       APT output
    io/         surface files, pipeline YAML, motion.json, atomic writes
    pipeline.py the verify-and-modify loop of one run; cli.py the command line

Heavy modules are imported lazily so that ``camkit --help`` stays instant.
"""
from __future__ import annotations

__version__ = "0.1.0"
__all__ = ["load_surface", "run", "CamkitError", "__version__"]

from camkit.errors import CamkitError


def __getattr__(name):  # lazy public API (PEP 562)
    if name == "load_surface":
        from camkit.io.surface_file import load_surface
        return load_surface
    if name == "run":
        from camkit.pipeline import run
        return run
    raise AttributeError(f"module 'camkit' has no attribute {name!r}")
