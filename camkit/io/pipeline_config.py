"""Pipeline YAML (FORMATS.md section 4): loading and validation into frozen dataclasses.

The file is read with PyYAML's *safe* loader only, composed to a node tree first so
that every error can name the line of the offending key. Every problem raises a
one-line :class:`camkit.errors.InputError` ``"file:line, key 'k': what is wrong
(what is allowed)"``.

Keys (``*`` = required)::

    name            str, default: the pipeline file's stem
    units           mm | inch (alias in), default mm
    surface*        path relative to the pipeline file, optionally file.json#patch
    cutter:         type flat_end; radius* > 0; length* > 0 (with a holder: the stick-out)
    holder:         type cylinder|cone; radius* >= the cutter radius; length* > 0;
                    top_radius* (cone only) >= the cutter radius
    fixtures:       list of closed triangle meshes (STL, OBJ, PLY; relative to the
                    pipeline file) in part coordinates that the tool must never touch
    operation:      strategy isoparametric|isoscallop (stepover); direction u|v; passes* (list or one number);
                    cc_tolerance, tolerance, gouge_tolerance (> 0, gouge <= tolerance);
                    lead [0, 90), tilt (-90, 90), max_lead [lead, 90),
                    max_tilt [|tilt|, 90), lead_step, tilt_step > 0 (degrees);
                    tool_side auto|+normal|-normal; orientation search|curvature;
                    max_iterations int in [1, 1000]; samples_per_segment int in
                    [4, 4096]; at most 100000 passes;
                    on_infeasible error|skip; end_condition bessel|natural;
                    smooth_postures bool; verification sampled|certified; order
                    oneway|zigzag (zigzag: every second pass cut the other way);
                    workers int in [1, 1024] (default: the machine's cores; 1 plans
                    in this process); patches: names in a multi-patch file (default
                    the surface's #patch, else all); join_patches bool (with
                    stepover and no region: patches that meet smoothly are finished as
                    one surface, passes continuing across their shared edges)
    output:         dir (relative to the pipeline file; default out/<name>);
                    report bool; feedrate > 0; rapid_clearance > 0 (model units);
                    gcode linuxcnc|linuxcnc-tcp|fanuc-tcp (needs machine) and
                    spindle_speed > 0 rev/min (required with gcode)
    machine:        see camkit.io.machine_config (kinematics*, rot_point, offset,
                    pivot_length, limits, max_rotary_speed)

Notes
-----
- Integers are accepted for floats; booleans are never numbers.
- Plain (unquoted) scalars such as ``1e-3`` are numbers (PyYAML alone reads them as
  strings because YAML 1.1 wants a dot in a float).
- ``gouge_tolerance`` defaults to ``min(0.001, tolerance)`` (with ``stepover: {scallop:
  h}`` also at most ``h / 2``, its limit there); ``max_lead``/``max_tilt``
  default to 60 or the given lead/|tilt| if larger.
- Aliases and anchors work (an alias is walked once, so alias bombs are cheap).
- Duplicate keys are refused (PyYAML silently keeps the last one).
- Whether each pass lies in the surface's parameter domain is checked by the pipeline.
"""
from __future__ import annotations

import math
import os
from dataclasses import MISSING, dataclass, fields
from pathlib import Path

from camkit.errors import InputError
from camkit.io.files import read_user_text
from camkit.io.machine_config import parse_machine
from camkit.io.yaml_checks import Ctx, compose, describe, is_number
from camkit.machine.kinematics import Machine
from camkit.options import (
    CUTTER_TYPES,
    DEFAULT_OUTPUT_ROOT,
    DEFAULT_UNITS,
    DIRECTIONS,
    END_CONDITIONS,
    FEEDRATE_PER_UNIT,
    FINISH_DEVIATION_SHARE,
    GCODE_DIALECTS,
    HOLDER_TYPES,
    KINEMATICS,
    ON_INFEASIBLE,
    OPERATION_DEFAULTS,
    ORDERS,
    ORIENTATIONS,
    OUTPUT_DEFAULTS,
    STRATEGIES,
    TOOL_SIDES,
    UNIT_ALIASES,
    UNITS,
    VERIFICATIONS,
)

__all__ = ["CutterSpec", "HolderSpec", "OperationSpec", "OutputSpec", "PipelineConfig",
           "load_pipeline", "pipeline_from_dict", "MAX_PIPELINE_BYTES",
           "TOP_KEYS", "CUTTER_KEYS", "OPERATION_KEYS", "OUTPUT_KEYS", "UNITS"]

#: Pipeline files larger than this are refused before parsing (bytes).
MAX_PIPELINE_BYTES = 1024 * 1024
#: Angles (degrees) must stay strictly below this.
MAX_ANGLE_DEG = 90.0
MIN_SAMPLES_PER_SEGMENT = 4
#: Upper limits that catch typos (e.g. an extra digit) before a run takes hours.
MAX_SAMPLES_PER_SEGMENT = 4096
MAX_ITERATIONS = 1000
MAX_WORKERS = 1024
MAX_PASSES = 100_000


TOP_KEYS = ("name", "units", "surface", "cutter", "holder", "fixtures", "operation", "output",
            "machine")
CUTTER_KEYS = ("type", "radius", "length")
HOLDER_KEYS = ("type", "radius", "top_radius", "length")
OPERATION_KEYS = ("strategy", "direction", "passes", "cc_tolerance", "tolerance",
                  "gouge_tolerance", "lead", "tilt", "max_lead", "max_tilt", "lead_step",
                  "tilt_step", "tool_side", "orientation", "max_iterations",
                  "samples_per_segment", "on_infeasible", "end_condition",
                  "smooth_postures", "verification", "workers", "stepover", "region",
                  "order", "patches", "join_patches")
OUTPUT_KEYS = ("dir", "report", "feedrate", "rapid_clearance", "gcode", "spindle_speed")


# ----------------------------------------------------------------------------------------
# the configuration
# ----------------------------------------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class CutterSpec:
    """Flat-end cutter: radius ``r`` and flute/shank length ``L`` (model units)."""

    type: str = "flat_end"
    radius: float
    length: float

    @property
    def diameter(self) -> float:
        return 2.0 * self.radius


@dataclass(frozen=True, kw_only=True)
class HolderSpec:
    """Tool holder on top of the cutter (model units): ``top_radius == radius`` for a
    cylinder."""

    type: str
    radius: float
    top_radius: float
    length: float


@dataclass(frozen=True, kw_only=True)
class OperationSpec:
    """The finishing operation (angles in degrees, tolerances in model units)."""

    strategy: str = OPERATION_DEFAULTS["strategy"]
    direction: str = OPERATION_DEFAULTS["direction"]
    passes: tuple[float, ...] = ()
    #: scallop height of ``stepover: {scallop: h}`` (None: the listed ``passes``)
    stepover: float | None = None
    #: ``((u0, u1), (v0, v1))`` of ``region`` (None: the whole domain)
    region: tuple | None = None
    cc_tolerance: float = OPERATION_DEFAULTS["cc_tolerance"]
    tolerance: float = OPERATION_DEFAULTS["tolerance"]
    gouge_tolerance: float = OPERATION_DEFAULTS["gouge_tolerance"]
    lead: float = OPERATION_DEFAULTS["lead"]
    tilt: float = OPERATION_DEFAULTS["tilt"]
    max_lead: float = OPERATION_DEFAULTS["max_lead"]
    max_tilt: float = OPERATION_DEFAULTS["max_tilt"]
    lead_step: float = OPERATION_DEFAULTS["lead_step"]
    tilt_step: float = OPERATION_DEFAULTS["tilt_step"]
    tool_side: str = OPERATION_DEFAULTS["tool_side"]
    orientation: str = OPERATION_DEFAULTS["orientation"]
    max_iterations: int = OPERATION_DEFAULTS["max_iterations"]
    samples_per_segment: int = OPERATION_DEFAULTS["samples_per_segment"]
    on_infeasible: str = OPERATION_DEFAULTS["on_infeasible"]
    end_condition: str = OPERATION_DEFAULTS["end_condition"]
    smooth_postures: bool = OPERATION_DEFAULTS["smooth_postures"]
    verification: str = OPERATION_DEFAULTS["verification"]
    order: str = OPERATION_DEFAULTS["order"]
    #: patches of a multi-patch surface file to machine (empty: the ``#patch`` of
    #: ``surface``, else all of them); names are checked against the file by the pipeline
    patches: tuple[str, ...] = ()
    #: with ``stepover`` and no ``region``: machined patches that meet smoothly are joined
    #: into one surface (:mod:`camkit.geometry.join`), so passes continue across edges
    join_patches: bool = OPERATION_DEFAULTS["join_patches"]
    workers: int | None = OPERATION_DEFAULTS["workers"]

    @property
    def pass_tolerance(self) -> float:
        """The deviation each pass may leave along its own path: ``tolerance``, and with
        ``stepover`` at most ``FINISH_DEVIATION_SHARE`` of the scallop height (the material
        left between passes is the cusp plus what the passes leave there)."""
        if self.stepover is None:
            return self.tolerance
        return min(self.tolerance, FINISH_DEVIATION_SHARE * self.stepover)


@dataclass(frozen=True, kw_only=True)
class OutputSpec:
    """Where and how the results are written."""

    dir: Path
    report: bool = OUTPUT_DEFAULTS["report"]
    feedrate: float = OUTPUT_DEFAULTS["feedrate"]
    rapid_clearance: float = OUTPUT_DEFAULTS["rapid_clearance"]
    #: G-code dialect of ``toolpath.ngc`` (None: no G-code; needs a ``machine``)
    gcode: str | None = None
    #: spindle speed (rev/min) the G-code starts with ``M3`` (required with ``gcode``)
    spindle_speed: float | None = None


@dataclass(frozen=True, kw_only=True)
class PipelineConfig:
    """A validated pipeline.

    ``surface``, ``output.dir`` and (when loaded from a file) ``source`` are absolute.
    """

    name: str
    surface: Path
    patch: str | None
    cutter: CutterSpec
    operation: OperationSpec
    output: OutputSpec
    source: Path
    units: str = DEFAULT_UNITS
    machine: Machine | None = None
    holder: HolderSpec | None = None
    #: absolute paths of the fixture meshes (loaded and checked closed by the pipeline)
    fixtures: tuple[Path, ...] = ()


def _defaults(cls) -> dict:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


#: Defaults of the optional keys, taken from the dataclasses (one source of truth).
_CUT = _defaults(CutterSpec)
_OP = _defaults(OperationSpec)
_OUT = _defaults(OutputSpec)
_TOP = _defaults(PipelineConfig)


# ----------------------------------------------------------------------------------------
# sections
# ----------------------------------------------------------------------------------------
def _cutter(ctx: Ctx, data) -> CutterSpec:
    sec = "cutter"
    if data is None:
        raise ctx.error(sec, "required section is missing or empty; it needs radius and "
                             "length")
    d = ctx.mapping(data, sec, CUTTER_KEYS)
    return CutterSpec(
        type=ctx.choice(d, sec, "type", _CUT["type"], CUTTER_TYPES),
        radius=ctx.number(d, sec, "radius", required=True, low=0.0, low_open=True),
        length=ctx.number(d, sec, "length", required=True, low=0.0, low_open=True))


def _holder(ctx: Ctx, data, cutter: CutterSpec) -> HolderSpec | None:
    sec = "holder"
    if data is None:
        return None
    d = ctx.mapping(data, sec, HOLDER_KEYS)
    kind = ctx.choice(d, sec, "type", "cylinder", HOLDER_TYPES)
    radius = ctx.number(d, sec, "radius", required=True, low=0.0, low_open=True)
    length = ctx.number(d, sec, "length", required=True, low=0.0, low_open=True)
    if kind == "cone":
        top = ctx.number(d, sec, "top_radius", required=True, low=0.0, low_open=True)
    elif "top_radius" in d:
        raise ctx.error("holder.top_radius", "is for type: cone; a cylinder has one radius")
    else:
        top = radius
    for key, value in (("radius", radius), ("top_radius", top)):
        if value < cutter.radius:
            raise ctx.error(f"holder.{key}", f"{value:g} is narrower than the cutter radius "
                                             f"{cutter.radius:g} (the holder sits on top of "
                                             f"the cutter, which comes out of it)")
    return HolderSpec(type=kind, radius=radius, top_radius=top, length=length)


def _fixtures(ctx: Ctx, data, base_dir: Path) -> tuple[Path, ...]:
    key = "fixtures"
    if data is None:
        return ()
    items = data if isinstance(data, list) else [data]
    out = []
    for i, item in enumerate(items):
        k = f"{key}[{i}]" if isinstance(data, list) else key
        if not isinstance(item, str) or not item.strip():
            raise ctx.error(k, f"expected a mesh file name, got {describe(item)}")
        path = Path(_normpath(Path(item) if Path(item).is_absolute() else base_dir / item))
        if not path.is_file():
            raise ctx.error(k, f"fixture mesh not found: {path}")
        from camkit.verify.obstacles import read_fixture_mesh  # trimesh: only with fixtures

        try:  # read here too, so that a bad mesh is an error of this file and line
            read_fixture_mesh(path)
        except ValueError as e:
            raise ctx.error(k, str(e)) from e
        out.append(path)
    return tuple(out)


def _passes(ctx: Ctx, d: dict) -> tuple[float, ...]:
    sec, path = "operation", "operation.passes"
    if "stepover" in d:
        if "passes" in d:
            raise ctx.error(path, "give either passes (the listed iso-parameters) or stepover "
                                  "(passes spaced for a scallop height), not both")
        return ()
    if "passes" not in d:
        raise ctx.error(path, "required key is missing (or give stepover: {scallop: h})")
    raw = ctx.required(d, sec, "passes")
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise ctx.error(path, "must be a non-empty list of numbers (the fixed parameter "
                              "of each pass)")
    if len(items) > MAX_PASSES:
        raise ctx.error(path, f"{len(items)} passes; at most {MAX_PASSES} are allowed")
    out = []
    for i, x in enumerate(items):
        key = f"{path}[{i}]" if isinstance(raw, list) else path
        if not is_number(x):
            raise ctx.error(key, f"expected a number, got {describe(x)}")
        if not math.isfinite(float(x)):
            raise ctx.error(key, f"must be a finite number, got {float(x)!r}")
        out.append(float(x))
    return tuple(out)


def _operation(ctx: Ctx, data) -> OperationSpec:
    sec = "operation"
    if data is None:
        raise ctx.error(sec, "required section is missing or empty; it needs passes")
    d = ctx.mapping(data, sec, OPERATION_KEYS)
    pos = dict(low=0.0, low_open=True)
    angle = dict(high=MAX_ANGLE_DEG, high_open=True)

    def num(key, default=None, **limits):
        return ctx.number(d, sec, key, _OP[key] if default is None else default, **limits)

    def pick(key, allowed):
        return ctx.choice(d, sec, key, _OP[key], allowed)

    tolerance = num("tolerance", **pos)
    stepover = _stepover(ctx, d)
    # with a stepover each pass keeps min(tolerance, share * h) along itself, of which the
    # machine's interpolation keeps a quarter of the gouge tolerance: at most half of it
    gouge_high = tolerance if stepover is None else \
        min(tolerance, 2.0 * FINISH_DEVIATION_SHARE * stepover)
    gouge = num("gouge_tolerance", min(_OP["gouge_tolerance"], gouge_high),
                low=0.0, low_open=True, high=tolerance)
    if gouge > gouge_high:
        raise ctx.error("operation.gouge_tolerance",
                        f"{gouge:g} is above {gouge_high:g}, half the scallop {stepover:g}: "
                        f"each pass may leave a quarter of the scallop along itself, and the "
                        f"machine's interpolation between GOTOs keeps a quarter of the gouge "
                        f"tolerance of that; give gouge_tolerance <= {gouge_high:g}")
    lead = num("lead", low=0.0, **angle)
    tilt = num("tilt", low=-MAX_ANGLE_DEG, low_open=True, **angle)
    return OperationSpec(
        strategy=pick("strategy", STRATEGIES),
        direction=pick("direction", DIRECTIONS),
        passes=_passes(ctx, d),
        cc_tolerance=num("cc_tolerance", **pos),
        tolerance=tolerance,
        gouge_tolerance=gouge,
        lead=lead,
        tilt=tilt,
        max_lead=num("max_lead", max(_OP["max_lead"], lead), low=lead, **angle),
        max_tilt=num("max_tilt", max(_OP["max_tilt"], abs(tilt)), low=abs(tilt), **angle),
        lead_step=num("lead_step", **pos),
        tilt_step=num("tilt_step", **pos),
        tool_side=pick("tool_side", TOOL_SIDES),
        orientation=pick("orientation", ORIENTATIONS),
        max_iterations=ctx.integer(d, sec, "max_iterations", _OP["max_iterations"], low=1,
                                   high=MAX_ITERATIONS),
        samples_per_segment=ctx.integer(d, sec, "samples_per_segment",
                                        _OP["samples_per_segment"],
                                        low=MIN_SAMPLES_PER_SEGMENT,
                                        high=MAX_SAMPLES_PER_SEGMENT),
        on_infeasible=pick("on_infeasible", ON_INFEASIBLE),
        end_condition=pick("end_condition", END_CONDITIONS),
        smooth_postures=ctx.boolean(d, sec, "smooth_postures", _OP["smooth_postures"]),
        verification=pick("verification", VERIFICATIONS),
        order=pick("order", ORDERS),
        workers=(None if d.get("workers") is None else
                 ctx.integer(d, sec, "workers", 1, low=1, high=MAX_WORKERS)),
        stepover=stepover, region=_region(ctx, d), patches=_patch_names(ctx, d),
        join_patches=ctx.boolean(d, sec, "join_patches", _OP["join_patches"]))


def _patch_names(ctx: Ctx, d: dict) -> tuple[str, ...]:
    key = "operation.patches"
    if "patches" not in d:
        return ()
    raw = d["patches"]
    items = raw if isinstance(raw, list) else [raw]
    if not items:
        raise ctx.error(key, "must be a non-empty list of patch names (or leave it out: "
                             "all patches)")
    out = []
    for i, x in enumerate(items):
        k = f"{key}[{i}]" if isinstance(raw, list) else key
        if not isinstance(x, str) or not x.strip():
            raise ctx.error(k, f"expected a patch name, got {describe(x)}")
        if x in out:
            raise ctx.error(k, f"patch '{x}' is listed twice")
        out.append(x)
    return tuple(out)


def _stepover(ctx: Ctx, d: dict) -> float | None:
    """The scallop height of ``stepover: {scallop: h}`` (``0 < h``; below the cutter
    radius is checked with the cutter, :func:`_build`)."""
    if "stepover" not in d:
        return None
    m = ctx.mapping(d["stepover"], "operation.stepover", ("scallop",))
    return ctx.number(m, "operation.stepover", "scallop", required=True, low=0.0, low_open=True)


def _region(ctx: Ctx, d: dict):
    """``((u0, u1), (v0, v1))`` of ``region: {u: [a, b], v: [c, d]}`` (each optional;
    inside the surface's domain is checked by the pipeline)."""
    if d.get("region") is None:
        return None
    m = ctx.mapping(d["region"], "operation.region", ("u", "v"))
    out = []
    for k in ("u", "v"):
        value = m.get(k)
        if value is None:
            out.append(None)
            continue
        path = f"operation.region.{k}"
        if not (isinstance(value, list) and len(value) == 2 and all(is_number(x) for x in value)):
            raise ctx.error(path, f"expected [low, high], two numbers, got {describe(value)}")
        lo, hi = (float(x) for x in value)
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ctx.error(path, f"expected finite numbers, got [{lo:g}, {hi:g}]")
        if not lo < hi:
            raise ctx.error(path, f"empty or inverted range [{lo:g}, {hi:g}]: low must be below high")
        out.append((lo, hi))
    return tuple(out)


def _output(ctx: Ctx, data, name: str, base_dir: Path, out_dir, units: str) -> OutputSpec:
    sec = "output"
    d = ctx.mapping(data, sec, OUTPUT_KEYS)
    if out_dir is not None:
        directory = Path(out_dir).expanduser()
        directory = directory if directory.is_absolute() else Path.cwd() / directory
        key, src = None, "argument --out"
        if "dir" in d:  # still type-check the file's value so a bad file does not pass
            ctx.string(d, sec, "dir")
    else:
        text = ctx.string(d, sec, "dir", f"{DEFAULT_OUTPUT_ROOT}/{name}")
        directory = Path(text).expanduser()
        directory = directory if directory.is_absolute() else base_dir / directory
        key, src = "output.dir", None
    directory = Path(_normpath(directory))
    if directory.exists() and not directory.is_dir():
        msg = f"output directory {str(directory)!r} exists and is not a directory"
        raise ctx.error(key, msg) if key else InputError(msg, source=src)
    pos = dict(low=0.0, low_open=True)
    return OutputSpec(
        dir=directory,
        report=ctx.boolean(d, sec, "report", _OUT["report"]),
        feedrate=ctx.number(d, sec, "feedrate", FEEDRATE_PER_UNIT[units], **pos),
        rapid_clearance=ctx.number(d, sec, "rapid_clearance", _OUT["rapid_clearance"], **pos),
        gcode=None if d.get("gcode") is None else ctx.choice(d, sec, "gcode", "", GCODE_DIALECTS),
        spindle_speed=(None if d.get("spindle_speed") is None else
                       ctx.number(d, sec, "spindle_speed", low=0.0, low_open=True)))


def _normpath(p: Path) -> str:
    return os.path.normpath(str(p))


def _surface(ctx: Ctx, d: dict, base_dir: Path) -> tuple[Path, str | None]:
    text = ctx.string(d, "", "surface", required=True)
    patch = None
    if "#" in text:
        text, patch = text.rsplit("#", 1)
        if not patch.strip():
            raise ctx.error("surface", "empty patch name after '#'; use file.json#patch_name")
    if not text.strip():
        raise ctx.error("surface", "empty file name; use file.json or file.json#patch_name")
    path = Path(text).expanduser()
    path = Path(_normpath(path if path.is_absolute() else base_dir / path))
    if not path.exists():
        raise ctx.error("surface", f"surface file not found: {path}")
    if not path.is_file():
        raise ctx.error("surface", f"surface path is not a file: {path}")
    return path, patch


def _build(data, ctx: Ctx, base_dir: Path, out_dir, stem: str,
           source: Path) -> PipelineConfig:
    if data is None:
        raise InputError(f"empty pipeline file; expected a mapping with keys "
                         f"{', '.join(TOP_KEYS)}", source=ctx.source)
    d = ctx.mapping(data, "", TOP_KEYS)
    name = ctx.string(d, "", "name", stem or "pipeline")
    units = ctx.choice(d, "", "units", _TOP["units"], UNITS, UNIT_ALIASES)
    surface, patch = _surface(ctx, d, base_dir)
    cutter = _cutter(ctx, d.get("cutter"))
    holder = _holder(ctx, d.get("holder"), cutter)
    fixtures = _fixtures(ctx, d.get("fixtures"), base_dir)
    operation = _operation(ctx, d.get("operation"))
    output = _output(ctx, d.get("output"), name, base_dir, out_dir, units)
    if operation.stepover is not None and operation.stepover >= cutter.radius:
        raise ctx.error("operation.stepover.scallop",
                        f"{operation.stepover:g} is not below the cutter radius {cutter.radius:g}")
    if operation.strategy == "isoscallop" and operation.stepover is None:
        raise ctx.error("operation.strategy", "isoscallop lays its passes for a scallop height: "
                                              "give stepover: {scallop: h} instead of passes")
    if patch is not None and operation.patches:
        raise ctx.error("operation.patches", f"give either surface: file#{patch} (one patch) "
                                             f"or operation.patches (a list), not both")
    machine = parse_machine(ctx, d.get("machine"))
    if output.gcode is None and output.spindle_speed is not None:
        raise ctx.error("output.spindle_speed", "is for output.gcode (the G-code program); "
                                                "without gcode nothing uses it")
    if output.gcode is not None and machine is None:
        raise ctx.error("output.gcode", f"gcode: {output.gcode} needs a machine section "
                                        f"(machine.kinematics: one of {', '.join(KINEMATICS)})")
    if output.gcode is not None and output.spindle_speed is None:
        raise ctx.error("output.spindle_speed", "required with output.gcode: the spindle speed "
                                                "(rev/min) the program starts with M3")
    if machine is not None and output.gcode is None:
        raise ctx.error("machine", "a machine section without output.gcode: nothing uses it "
                                   f"(add output.gcode: one of {', '.join(GCODE_DIALECTS)})")
    return PipelineConfig(name=name, surface=surface, patch=patch, cutter=cutter,
                          operation=operation, output=output, source=source,
                          units=units, machine=machine, holder=holder, fixtures=fixtures)


# ----------------------------------------------------------------------------------------
# public API
# ----------------------------------------------------------------------------------------
def load_pipeline(path, out_dir=None) -> PipelineConfig:
    """Load and validate a pipeline YAML file.

    Parameters
    ----------
    path : str or os.PathLike
        The pipeline file; relative paths inside it are relative to its directory.
    out_dir : str or os.PathLike, optional
        Overrides ``output.dir`` (the ``--out`` argument); relative to the current
        directory.

    Returns
    -------
    PipelineConfig

    Raises
    ------
    InputError
        One line naming the file, the line, the key and what is allowed.
    """
    path = Path(path)
    src = str(path)
    text = read_user_text(path, "pipeline", MAX_PIPELINE_BYTES)
    data, lines = compose(text, src)
    base_dir = Path(_normpath(path.resolve().parent))
    return _build(data, Ctx(src, lines), base_dir, out_dir, path.stem,
                  Path(os.path.abspath(path)))


def pipeline_from_dict(data, source: str = "<dict>", base_dir=None,
                       out_dir=None) -> PipelineConfig:
    """Validate an already parsed pipeline mapping (no line numbers in errors).

    Parameters
    ----------
    data : dict
        The keys of a pipeline file.
    source : str, optional
        Name used in error messages and as ``PipelineConfig.source``.
    base_dir : str or os.PathLike, optional
        Directory that relative paths are resolved against (default: current directory).
    out_dir : str or os.PathLike, optional
        Overrides ``output.dir``.

    Returns
    -------
    PipelineConfig
    """
    base = Path(base_dir) if base_dir is not None else Path.cwd()
    base = Path(_normpath(base if base.is_absolute() else Path.cwd() / base))
    source = str(source)
    stem = Path(source).stem if source and not source.startswith("<") else "pipeline"
    return _build(data, Ctx(source, {}), base, out_dir, stem, Path(source))
