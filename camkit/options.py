"""The project's choice lists and defaults, in one place.

The pipeline reader (:mod:`camkit.io.pipeline_config`), the domain code, the command
line's help and the README all take their allowed values and defaults from here, so they
cannot disagree. Lengths are in model units, angles in degrees.
"""
from __future__ import annotations

__all__ = [
    "UNITS", "SURFACE_UNITS", "UNIT_ALIASES", "CUTTER_TYPES", "HOLDER_TYPES", "STRATEGIES", "DIRECTIONS",
    "TOOL_SIDES", "ORIENTATIONS", "ON_INFEASIBLE", "END_CONDITIONS", "SURFACE_TYPES",
    "KINEMATICS", "GCODE_DIALECTS", "MACHINE_DEFAULTS", "FEEDRATE_PER_UNIT",
    "OPERATION_DEFAULTS", "OUTPUT_DEFAULTS", "DEFAULT_UNITS", "DEFAULT_OUTPUT_ROOT",
    "comparison_band",
]

# ---------------------------------------------------------------------------- choices
#: Units of a pipeline, ``motion.json`` and APT (APT has no metre).
UNITS = ("mm", "inch")
#: Units a surface file may declare (a surface in ``m`` is readable but its pipeline
#: must then say so; FORMATS.md section 3).
SURFACE_UNITS = ("mm", "inch", "m")
#: Accepted spellings, normalised to one of the lists above.
UNIT_ALIASES = {"in": "inch"}
CUTTER_TYPES = ("flat_end",)
#: Holder shapes (``holder.type``): a cylinder, or a cone frustum widening or narrowing upward.
HOLDER_TYPES = ("cylinder", "cone")
STRATEGIES = ("isoparametric", "isoscallop")
#: ``v``: passes at constant ``u``, the cutter runs along ``v``; ``u`` the other way.
DIRECTIONS = ("u", "v")
#: Side of the surface the tool is on: decided from the geometry, or along ``+-Su x Sv``.
TOOL_SIDES = ("auto", "+normal", "-normal")
#: ``search``: the paper's stepwise correction; ``curvature``: start at the local
#: second-order minimum lead, then the same exact checks.
ORIENTATIONS = ("search", "curvature")
ON_INFEASIBLE = ("error", "skip")
#: End conditions of the C2 cubic interpolation of the poses.
END_CONDITIONS = ("bessel", "natural")
#: What decides the verify-and-modify loop: the sampled checks, or the certificate
#: (a bound over the whole continuous motion, camkit.verify.certificate).
VERIFICATIONS = ("sampled", "certified")
#: ``operation.order``: every pass in the same direction, or every second one reversed.
ORDERS = ("oneway", "zigzag")
SURFACE_TYPES = ("bezier", "bspline", "nurbs")
#: Machine geometries, with LinuxCNC's kinematics names (:mod:`camkit.machine.kinematics`).
KINEMATICS = ("xyzac-trt", "xyzbc-trt", "5axiskins")
#: G-code dialects of ``output.gcode`` (:mod:`camkit.post.gcode`): ``linuxcnc`` joint
#: coordinates for a controller without TCP; ``linuxcnc-tcp`` work coordinates with
#: LinuxCNC's TCP kinematics; ``fanuc-tcp`` work coordinates under G43.4.
GCODE_DIALECTS = ("linuxcnc", "linuxcnc-tcp", "fanuc-tcp")

# --------------------------------------------------------------------------- defaults
DEFAULT_UNITS = "mm"
DEFAULT_OUTPUT_ROOT = "out"

#: With ``stepover: {scallop: h}`` each pass may leave along its own path (between its
#: CLs) at most this share of ``h`` (and at most ``tolerance``): the material left between
#: two passes is their cusp plus what they leave there, and a CL costs far less than a
#: pass (on a gently curved patch at h = 0.01 with tolerance 0.01, the passes' own 0.01
#: pushed 7 of 11 first-guess strips above h; at 0.0025 none, 12 passes instead of 19).
FINISH_DEVIATION_SHARE = 0.25
#: Defaults of the optional ``operation`` keys (FORMATS.md section 4). ``gouge_tolerance``
#: is ``min(this, tolerance)``; ``max_lead`` / ``max_tilt`` are at least ``lead`` /
#: ``|tilt|``.
OPERATION_DEFAULTS = {
    "strategy": "isoparametric",
    "direction": "v",
    "cc_tolerance": 0.05,
    "tolerance": 0.01,
    "gouge_tolerance": 0.001,
    "lead": 5.0,
    "tilt": 0.0,
    "max_lead": 60.0,
    "max_tilt": 60.0,
    "lead_step": 1.0,
    "tilt_step": 5.0,
    "tool_side": "auto",
    "orientation": "search",
    "max_iterations": 10,
    "samples_per_segment": 16,
    "on_infeasible": "error",
    "end_condition": "bessel",
    "smooth_postures": True,
    "verification": "sampled",
    "order": "oneway",
    # a whole-surface finish joins the machined patches that meet smoothly into one surface
    "join_patches": True,
    # passes planned at once on a local process pool; None: the machine's cores
    "workers": None,
}

#: Defaults of the optional ``output`` keys: feed in model units per minute, clearance
#: of the approach and retract along the tool axis in model units.
#: Default cutting feed per unit system: 1000 mm/min, 40 in/min (about the same).
FEEDRATE_PER_UNIT = {"mm": 1000.0, "inch": 40.0}
OUTPUT_DEFAULTS = {
    "report": False,
    "feedrate": FEEDRATE_PER_UNIT["mm"],
    "rapid_clearance": 5.0,
}

#: Defaults of the optional ``machine`` keys: lengths in model units, speed in deg/min.
MACHINE_DEFAULTS = {
    "rot_point": (0.0, 0.0, 0.0),
    "offset": (0.0, 0.0, 0.0),
    "max_rotary_speed": 3600.0,
}

#: The stock-vs-design comparison band is ``max(BAND_TOLERANCES * tolerance,
#: BAND_GOUGES * gouge_tolerance)``, at most ``radius / BAND_RADIUS_DIVISOR``: wide
#: enough to see a gouge or excess well beyond the tolerances, narrow enough that the
#: normal ray does not reach across a thin part.
BAND_TOLERANCES = 10.0
BAND_GOUGES = 20.0
BAND_RADIUS_DIVISOR = 3.0


def comparison_band(tolerance: float, gouge_tolerance: float, radius: float) -> float:
    """Default half-width of the stock-vs-design comparison band (model units)."""
    return min(max(BAND_TOLERANCES * tolerance, BAND_GOUGES * gouge_tolerance),
               radius / BAND_RADIUS_DIVISOR)
