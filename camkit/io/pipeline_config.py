"""Pipeline YAML (FORMATS.md section 4): loading and validation into frozen dataclasses.

The file is read with PyYAML's *safe* loader only, composed to a node tree first so
that every error can name the line of the offending key. Every problem raises a
one-line :class:`camkit.errors.InputError` ``"file:line, key 'k': what is wrong
(what is allowed)"``.

Keys (``*`` = required)::

    name            str, default: the pipeline file's stem
    units           mm | inch (alias in), default mm
    surface*        path relative to the pipeline file, optionally file.json#patch
    cutter:         type flat_end; radius* > 0; length* > 0
    operation:      strategy isoparametric; direction u|v; passes* (list or one number);
                    cc_tolerance, tolerance, gouge_tolerance (> 0, gouge <= tolerance);
                    lead [0, 90), tilt (-90, 90), max_lead [lead, 90),
                    max_tilt [|tilt|, 90), lead_step, tilt_step > 0 (degrees);
                    tool_side auto|+normal|-normal; orientation search|curvature;
                    max_iterations int in [1, 1000]; samples_per_segment int in
                    [4, 4096]; at most 100000 passes;
                    on_infeasible error|skip; end_condition bessel|natural;
                    smooth_postures bool; workers int in [1, 1024] (default: the
                    machine's cores; 1 plans in this process)
    output:         dir (relative to the pipeline file; default out/<name>);
                    report bool; feedrate > 0; rapid_clearance > 0 (model units)

Notes
-----
- Integers are accepted for floats; booleans are never numbers.
- Plain (unquoted) scalars such as ``1e-3`` are numbers (PyYAML alone reads them as
  strings because YAML 1.1 wants a dot in a float).
- ``gouge_tolerance`` defaults to ``min(0.001, tolerance)``; ``max_lead``/``max_tilt``
  default to 60 or the given lead/|tilt| if larger.
- Aliases and anchors work (an alias is walked once, so alias bombs are cheap).
- Duplicate keys are refused (PyYAML silently keeps the last one).
- Whether each pass lies in the surface's parameter domain is checked by the pipeline.
"""
from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import MISSING, dataclass, fields
from pathlib import Path

import yaml

from camkit.errors import InputError
from camkit.io.files import read_user_text
from camkit.options import (
    CUTTER_TYPES,
    DEFAULT_OUTPUT_ROOT,
    DEFAULT_UNITS,
    DIRECTIONS,
    END_CONDITIONS,
    ON_INFEASIBLE,
    OPERATION_DEFAULTS,
    ORIENTATIONS,
    OUTPUT_DEFAULTS,
    STRATEGIES,
    TOOL_SIDES,
    UNIT_ALIASES,
    UNITS,
)

__all__ = ["CutterSpec", "OperationSpec", "OutputSpec", "PipelineConfig",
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


TOP_KEYS = ("name", "units", "surface", "cutter", "operation", "output")
CUTTER_KEYS = ("type", "radius", "length")
OPERATION_KEYS = ("strategy", "direction", "passes", "cc_tolerance", "tolerance",
                  "gouge_tolerance", "lead", "tilt", "max_lead", "max_tilt", "lead_step",
                  "tilt_step", "tool_side", "orientation", "max_iterations",
                  "samples_per_segment", "on_infeasible", "end_condition",
                  "smooth_postures", "workers")
OUTPUT_KEYS = ("dir", "report", "feedrate", "rapid_clearance")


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
class OperationSpec:
    """The finishing operation (angles in degrees, tolerances in model units)."""

    strategy: str = OPERATION_DEFAULTS["strategy"]
    direction: str = OPERATION_DEFAULTS["direction"]
    passes: tuple[float, ...]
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
    workers: int | None = OPERATION_DEFAULTS["workers"]


@dataclass(frozen=True, kw_only=True)
class OutputSpec:
    """Where and how the results are written."""

    dir: Path
    report: bool = OUTPUT_DEFAULTS["report"]
    feedrate: float = OUTPUT_DEFAULTS["feedrate"]
    rapid_clearance: float = OUTPUT_DEFAULTS["rapid_clearance"]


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


def _defaults(cls) -> dict:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


#: Defaults of the optional keys, taken from the dataclasses (one source of truth).
_CUT = _defaults(CutterSpec)
_OP = _defaults(OperationSpec)
_OUT = _defaults(OutputSpec)
_TOP = _defaults(PipelineConfig)


# ----------------------------------------------------------------------------------------
# YAML with line numbers
# ----------------------------------------------------------------------------------------
class _Loader(yaml.SafeLoader):
    """Safe loader that also reads ``1e-3`` / ``2E5`` (no dot) as floats."""


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def _compose(text: str, src: str):
    """Parse ``text``; return ``(data, lines)`` with ``lines[key_path] = line``."""
    loader = None
    try:
        loader = _Loader(text)
        node = loader.get_single_node()
        if node is None:
            return None, {}
        lines: dict[str, int] = {}
        _collect_lines(node, "", lines, src, set())
        data = loader.construct_document(node)
    except yaml.MarkedYAMLError as e:
        mark = e.problem_mark or e.context_mark
        line = mark.line + 1 if mark is not None else None
        what = " ".join(str(x) for x in (e.context, e.problem) if x)
        raise InputError(f"not valid YAML: {what}", source=src, line=line) from None
    except yaml.YAMLError as e:
        raise InputError(f"not valid YAML: {str(e).splitlines()[0]}", source=src) from None
    finally:
        if loader is not None:
            loader.dispose()
    return data, lines


def _collect_lines(node, path: str, lines: dict, src: str, visited: set) -> None:
    """Record the line of every key path; aliased nodes are walked once (no blow-up)."""
    lines.setdefault(path, node.start_mark.line + 1)
    if id(node) in visited:
        return
    visited.add(id(node))
    if isinstance(node, yaml.MappingNode):
        seen = set()
        for knode, vnode in node.value:
            if knode.tag == "tag:yaml.org,2002:merge":
                _collect_lines(vnode, path, lines, src, visited)
                continue
            key = str(knode.value)
            sub = f"{path}.{key}" if path else key
            if key in seen:
                raise InputError("duplicate key", source=src, key=sub,
                                 line=knode.start_mark.line + 1)
            seen.add(key)
            lines[sub] = knode.start_mark.line + 1
            _collect_lines(vnode, sub, lines, src, visited)
    elif isinstance(node, yaml.SequenceNode):
        for i, item in enumerate(node.value):
            sub = f"{path}[{i}]"
            lines[sub] = item.start_mark.line + 1
            _collect_lines(item, sub, lines, src, visited)


# ----------------------------------------------------------------------------------------
# validation helpers
# ----------------------------------------------------------------------------------------
def _describe(x) -> str:
    if x is None:
        return "nothing (null)"
    if isinstance(x, bool):
        return f"boolean {x!r}"
    if isinstance(x, str):
        s = x if len(x) <= 40 else x[:37] + "..."
        return f"string {s!r}"
    if isinstance(x, dict):
        return "a mapping"
    if isinstance(x, list):
        return "a list"
    return f"{type(x).__name__} {x!r}"


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _choices(allowed) -> str:
    return ", ".join(f"'{a}'" for a in allowed)


class _Ctx:
    """Error factory bound to one source file and its line table."""

    def __init__(self, source: str, lines: dict):
        self.source = source
        self.lines = lines

    def line(self, key: str):
        k = key
        while k:  # fall back to the nearest enclosing key that has a line
            if k in self.lines:
                return self.lines[k]
            cut = max(k.rfind("."), k.rfind("["))
            k = k[:cut] if cut > 0 else ""
        return self.lines.get("")

    def error(self, key: str, message: str) -> InputError:
        return InputError(message, source=self.source, key=key or None,
                          line=self.line(key) if key else self.lines.get(""))

    # -- structure -------------------------------------------------------------------
    def mapping(self, data, key: str, allowed) -> dict:
        if data is None:
            return {}
        if not isinstance(data, dict):
            what = "the file" if not key else "section"
            raise self.error(key, f"{what} must be a mapping with keys {', '.join(allowed)}, "
                                  f"got {_describe(data)}")
        for k in data:
            if not isinstance(k, str) or k not in allowed:
                sub = f"{key}.{k}" if key else str(k)
                m = difflib.get_close_matches(str(k), list(allowed), n=1, cutoff=0.6)
                hint = f"did you mean '{m[0]}'? " if m else ""
                raise self.error(sub, f"unknown key; {hint}allowed: {', '.join(allowed)}")
        return data

    @staticmethod
    def join(section: str, key: str) -> str:
        return f"{section}.{key}" if section else key

    def required(self, data: dict, section: str, key: str):
        if key not in data or data[key] is None:
            path = self.join(section, key)
            raise self.error(path, "a value is required" if key in data
                             else "required key is missing")
        return data[key]

    # -- scalars ---------------------------------------------------------------------
    def number(self, data: dict, section: str, key: str, default=None, *, required=False,
               low=None, low_open=False, high=None, high_open=False) -> float:
        path = self.join(section, key)
        if required:
            value = self.required(data, section, key)
        else:
            value = data.get(key, default)
            if value is None:
                raise self.error(path, "a number is required, got nothing (null)")
        if not _is_number(value):
            raise self.error(path, f"expected a number, got {_describe(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(path, f"must be a finite number, got {value!r}")
        lo_ok = low is None or (value > low if low_open else value >= low)
        hi_ok = high is None or (value < high if high_open else value <= high)
        if not (lo_ok and hi_ok):
            raise self.error(path, f"{_num(value)} is out of range; allowed: "
                                   f"{_interval(low, low_open, high, high_open)}")
        return value

    def integer(self, data: dict, section: str, key: str, default: int, *, low: int,
                high: int) -> int:
        path = self.join(section, key)
        value = data.get(key, default)
        if isinstance(value, float) and value.is_integer():
            value = int(value)
        if not isinstance(value, int) or isinstance(value, bool):
            raise self.error(path, f"expected an integer, got {_describe(value)}")
        if not low <= value <= high:
            raise self.error(path, f"{value} is out of range; allowed: integers "
                                   f"{low} to {high}")
        return value

    def boolean(self, data: dict, section: str, key: str, default: bool) -> bool:
        value = data.get(key, default)
        if not isinstance(value, bool):
            raise self.error(self.join(section, key),
                             f"expected true or false, got {_describe(value)}")
        return value

    def choice(self, data: dict, section: str, key: str, default: str, allowed,
               aliases=None) -> str:
        path = self.join(section, key)
        value = data.get(key, default)
        if not isinstance(value, str):
            raise self.error(path, f"expected one of {_choices(allowed)}, "
                                   f"got {_describe(value)}")
        value = (aliases or {}).get(value, value)
        if value not in allowed:
            m = difflib.get_close_matches(value, list(allowed), n=1, cutoff=0.6)
            hint = f" (did you mean '{m[0]}'?)" if m else ""
            raise self.error(path, f"'{value}' is not allowed{hint}; allowed: "
                                   f"{_choices(allowed)}")
        return value

    def string(self, data: dict, section: str, key: str, default=None, *,
               required=False) -> str:
        path = self.join(section, key)
        value = self.required(data, section, key) if required else data.get(key, default)
        if not isinstance(value, str):
            raise self.error(path, f"expected a string, got {_describe(value)}")
        if not value.strip() or "\n" in value or "\r" in value:
            raise self.error(path, "must be a non-empty, single-line string")
        return value


def _num(x: float) -> str:
    return f"{x:g}"


def _interval(low, low_open, high, high_open) -> str:
    if high is None:
        return f"{'>' if low_open else '>='} {_num(low)}"
    if low is None:
        return f"{'<' if high_open else '<='} {_num(high)}"
    return f"{'(' if low_open else '['}{_num(low)}, {_num(high)}{')' if high_open else ']'}"


# ----------------------------------------------------------------------------------------
# sections
# ----------------------------------------------------------------------------------------
def _cutter(ctx: _Ctx, data) -> CutterSpec:
    sec = "cutter"
    if data is None:
        raise ctx.error(sec, "required section is missing or empty; it needs radius and "
                             "length")
    d = ctx.mapping(data, sec, CUTTER_KEYS)
    return CutterSpec(
        type=ctx.choice(d, sec, "type", _CUT["type"], CUTTER_TYPES),
        radius=ctx.number(d, sec, "radius", required=True, low=0.0, low_open=True),
        length=ctx.number(d, sec, "length", required=True, low=0.0, low_open=True))


def _passes(ctx: _Ctx, d: dict) -> tuple[float, ...]:
    sec, path = "operation", "operation.passes"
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
        if not _is_number(x):
            raise ctx.error(key, f"expected a number, got {_describe(x)}")
        if not math.isfinite(float(x)):
            raise ctx.error(key, f"must be a finite number, got {float(x)!r}")
        out.append(float(x))
    return tuple(out)


def _operation(ctx: _Ctx, data) -> OperationSpec:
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
    lead = num("lead", low=0.0, **angle)
    tilt = num("tilt", low=-MAX_ANGLE_DEG, low_open=True, **angle)
    return OperationSpec(
        strategy=pick("strategy", STRATEGIES),
        direction=pick("direction", DIRECTIONS),
        passes=_passes(ctx, d),
        cc_tolerance=num("cc_tolerance", **pos),
        tolerance=tolerance,
        gouge_tolerance=num("gouge_tolerance", min(_OP["gouge_tolerance"], tolerance),
                            low=0.0, low_open=True, high=tolerance),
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
        workers=(None if d.get("workers") is None else
                 ctx.integer(d, sec, "workers", 1, low=1, high=MAX_WORKERS)))


def _output(ctx: _Ctx, data, name: str, base_dir: Path, out_dir) -> OutputSpec:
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
        feedrate=ctx.number(d, sec, "feedrate", _OUT["feedrate"], **pos),
        rapid_clearance=ctx.number(d, sec, "rapid_clearance", _OUT["rapid_clearance"], **pos))


def _normpath(p: Path) -> str:
    return os.path.normpath(str(p))


def _surface(ctx: _Ctx, d: dict, base_dir: Path) -> tuple[Path, str | None]:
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


def _build(data, ctx: _Ctx, base_dir: Path, out_dir, stem: str,
           source: Path) -> PipelineConfig:
    if data is None:
        raise InputError(f"empty pipeline file; expected a mapping with keys "
                         f"{', '.join(TOP_KEYS)}", source=ctx.source)
    d = ctx.mapping(data, "", TOP_KEYS)
    name = ctx.string(d, "", "name", stem or "pipeline")
    units = ctx.choice(d, "", "units", _TOP["units"], UNITS, UNIT_ALIASES)
    surface, patch = _surface(ctx, d, base_dir)
    cutter = _cutter(ctx, d.get("cutter"))
    operation = _operation(ctx, d.get("operation"))
    output = _output(ctx, d.get("output"), name, base_dir, out_dir)
    return PipelineConfig(name=name, surface=surface, patch=patch, cutter=cutter,
                          operation=operation, output=output, source=source,
                          units=units)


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
    data, lines = _compose(text, src)
    base_dir = Path(_normpath(path.resolve().parent))
    return _build(data, _Ctx(src, lines), base_dir, out_dir, path.stem,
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
    return _build(data, _Ctx(source, {}), base, out_dir, stem, Path(source))
