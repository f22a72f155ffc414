"""One pipeline run: surface -> CC points -> CLs -> motion -> verify/modify -> outputs.

``run(pipeline)`` is the library entry point behind ``camkit run``. It plans every
pass of the pipeline with :func:`camkit.toolpath.plan.plan_pass`, samples each verified
motion into GOTOs that a machine can interpolate linearly, checks that poly-line path
too, and writes ``motion.json``, ``toolpath.apt``, ``summary.json`` and ``cl.csv``
atomically into the output directory (all or nothing).

Tolerance budget: of ``gouge_tolerance`` (and ``tolerance``), the share
``APT_FRACTION * gouge_tolerance`` is kept for the machine's linear interpolation between
GOTOs; the exact motion is verified against the rest, so that the APT path stays within
both tolerances by the triangle inequality.
"""
from __future__ import annotations

import difflib
import json
import os
import sys
import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from camkit import __version__
from camkit.cutter import FlatEndCutter, Holder
from camkit.errors import DegenerateError, InfeasibleError, InputError
from camkit.geometry.join import join, joined_name, member_at, patch_blocks
from camkit.geometry.surface import Surface
from camkit.interrupt import worker_pool_options
from camkit.io.pipeline_config import PipelineConfig, load_pipeline, pipeline_from_dict
from camkit.io.surface_file import load_model, load_surface
from camkit.machine.post import check_rapids, machine_summary, program_passes
from camkit.machine.program import MODELS, MachinePass, machine_pass
from camkit.motion.linear import machine_samples, translated_motion
from camkit.toolpath.cc_points import curve_length
from camkit.toolpath.finish import (
    MAX_INITIAL_PASSES,
    blend_trimmed,
    fixed_parameter,
    initial_passes,
    next_scallop_curve,
    strip_scallop,
)
from camkit.toolpath.frames import AcrossCurve, PassCurve, tool_side_sign
from camkit.toolpath.interpolation import RationalInterpolation
from camkit.toolpath.links import (
    APPROACH_ROUTES,
    FINISH_ROUTES,
    PassEnds,
    cutting_run,
    escape,
    pass_ends,
    plan_links,
)
from camkit.toolpath.orientation import OrientationRules
from camkit.toolpath.plan import (
    CL_GOUGE_FRACTION,
    PassResult,
    PassSettings,
    certificate_line,
    plan_pass,
)
from camkit.verify.helper import Helper, Here
from camkit.verify.motion_check import Limits, MotionCheck
from camkit.verify.obstacles import load_fixtures, merge_obstacles, patch_obstacles
from camkit.verify.scene import CLEARANCE_MESH_FRACTION
from camkit.verify.verifier import PASS_REACH, Verifier, build_verifier

__all__ = ["run", "RunResult", "PassOutcome", "Plan", "RunContext", "plan", "run_context",
           "APT_FRACTION", "APT_CHECK_SAMPLES"]

#: Share of ``gouge_tolerance`` kept for linear interpolation between GOTOs.
APT_FRACTION = 0.25
#: Samples per GOTO interval at which the written poly-line path is checked.
APT_CHECK_SAMPLES = 2
#: Rounds of the scallop loop across passes at most, and the smallest gap (fraction of the
#: region) a pass is inserted into.
MAX_FINISH_ROUNDS = 8
MIN_PASS_GAP = 1e-6
#: A strip counts as wholly reached when the reached area is within this relative share.
AREA_REL = 1e-9
#: A pass of a region narrower than the surface along the feed runs on this many cutter
#: radii (along the surface, at the region's ends) beyond each end inside the surface.
REGION_OVERRUN = 2.0
#: Samples of the running parameter from a region's edge to the surface's over which
#: the arc length of the run-on is integrated.
RUN_ON_SAMPLES = 257
#: Samples along the region at which the gap between two passes is taken.
ALONG_GAP_SAMPLES = 65
#: A strip over its scallop is split into at most this many (an unreached strip too).
MAX_SPLIT = 4


@dataclass(frozen=True, eq=False)
class PassOutcome:
    """A planned pass and what its machine path measured.

    Attributes
    ----------
    result : PassResult
        The verified rational motion and its CLs.
    goto_x : (n,) ndarray
        Motion parameters of the GOTO points.
    tips, axes : (n, 3) ndarray
        The GOTO points.
    apt_check : MotionCheck
        The checks of the linearly interpolated GOTO path.
    fcl_swept_bottom : bool
        Whether FCL tested the swept bottom between samples (False when the gouge limit
        would need a finer mesh than the scene builds; the exact checks still run).
    machine : MachinePass or None
        The pass as the machine's blocks (``output.gcode``), verified as it moves.
    patch : str
        The name of the surface it cuts (joined patches: their names joined by ``+``).
    ends : PassEnds or None
        Its checked approach and retract (:func:`camkit.toolpath.links.pass_ends`),
        chosen where it was planned; None: none is clear (the links report it).
    members : tuple of str
        The patches its CC points lie on, in cutting order (one, unless joined).
    """

    result: PassResult
    goto_x: np.ndarray
    tips: np.ndarray
    axes: np.ndarray
    apt_check: MotionCheck
    fcl_swept_bottom: bool
    machine: MachinePass | None = None
    patch: str = ""
    ends: PassEnds | None = None
    members: tuple = ()


@dataclass(frozen=True, eq=False)
class RunResult:
    """What :func:`run` produced.

    Attributes
    ----------
    config : PipelineConfig
    surface : Surface
    passes : tuple of PassOutcome
    skipped : tuple of dict
        Passes skipped with ``on_infeasible: skip``: ``direction``, ``at``, ``reason``.
    summary : dict
        The ``summary.json`` document.
    out_dir : Path or None
        Where the outputs were written (None with ``write=False``).
    program : tuple of GcodePass
        The passes of ``toolpath.ngc`` (``output.gcode``; empty without).
    routes : tuple of PassLinks
        The checked approach, retract and link of every pass
        (:mod:`camkit.toolpath.links`).
    """

    config: PipelineConfig
    surface: Surface
    passes: tuple[PassOutcome, ...]
    skipped: tuple[dict, ...]
    summary: dict
    out_dir: Path | None
    program: tuple = ()
    routes: tuple = ()
    #: every machined patch (``surface`` is the first)
    surfaces: tuple = ()
    #: per patch: ``(uv, left)`` of the finish's measured strips (:attr:`Plan.scallop_maps`)
    scallop_maps: dict | None = None

    @property
    def motions(self):
        return [p.result.motion for p in self.passes]


class _Stages:
    """Wall-clock time per stage, for ``summary.json``'s ``timings_s``."""

    def __init__(self):
        self.t0 = time.perf_counter()
        self.times = {}

    def add(self, name, since):
        self.times[name] = self.times.get(name, 0.0) + time.perf_counter() - since

    def as_dict(self):
        out = {k: round(v, 4) for k, v in self.times.items()}
        out["total"] = round(time.perf_counter() - self.t0, 4)
        return out


def _say(progress, message):
    if progress:
        print(f"camkit: {message}", file=sys.stderr, flush=True)


def _config(pipeline, out_dir):
    if isinstance(pipeline, PipelineConfig):
        return pipeline
    if isinstance(pipeline, dict):
        return pipeline_from_dict(pipeline, out_dir=out_dir)
    return load_pipeline(pipeline, out_dir=out_dir)


def _check_output_dir(config):
    """Fail before planning if the output directory cannot be written."""
    target = Path(config.output.dir)
    key = "output.dir"
    if target.exists() and not target.is_dir():
        raise InputError(f"output directory {target} exists and is not a directory",
                         source=str(config.source), key=key)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"cannot create the output directory {target}: {e.strerror}",
                         source=str(config.source), key=key) from None
    if not os.access(target.parent, os.W_OK):
        raise InputError(f"the output directory {target} is not writable",
                         source=str(config.source), key=key)


def _check_passes(config, surface):
    op = config.operation
    (u0, u1), (v0, v1) = surface.domain
    for name, rng, (lo, hi) in zip("uv", op.region or (None, None), surface.domain, strict=True):
        if rng is not None and not (lo <= rng[0] and rng[1] <= hi):
            raise InputError(f"[{rng[0]:g}, {rng[1]:g}] is outside the surface's {name} domain "
                             f"[{lo:g}, {hi:g}]", source=str(config.source),
                             key=f"operation.region.{name}")
    lo, hi, name = (u0, u1, "u") if op.direction == "v" else (v0, v1, "v")
    for i, at in enumerate(op.passes):
        if not lo <= at <= hi:
            raise InputError(f"pass {at:g} is outside the surface's {name} domain "
                             f"[{lo:g}, {hi:g}] (direction {op.direction} fixes {name})",
                             source=str(config.source), key=f"operation.passes[{i}]")


@dataclass(frozen=True, eq=False)
class RunContext:
    """What every pass of a run shares.

    Attributes
    ----------
    config : PipelineConfig
    verifier : Verifier
        Surface, cutter, checks and the exact motion's limits.
    settings : PassSettings
    interpolation : RationalInterpolation
    apt_tol : float
        The share of ``gouge_tolerance`` kept for the machine's linear interpolation.
    patch : str, tuple or None
        What it machines: an item of :func:`machined_blocks` (a patch of a multi-patch
        file, a block of joined patches; None: the file's one surface).
    """

    config: PipelineConfig
    verifier: Verifier
    settings: PassSettings
    interpolation: RationalInterpolation
    apt_tol: float
    patch: str | tuple | None = None

    @property
    def surface(self) -> Surface:
        return self.verifier.surface


def machined_patches(config: PipelineConfig, model=None) -> list[str | None]:
    """The patches a run machines: ``operation.patches``, else the surface's ``#patch``,
    else every patch of a multi-patch file; ``[None]`` for a file of one surface
    (``model``: the file's patches if already loaded).

    Raises
    ------
    InputError
        A name the file does not have (with the nearest one).
    """
    if config.patch is not None:
        return [config.patch]
    names = [s_.name for s_ in (model or load_model(config.surface))]
    if not config.operation.patches:
        return [None] if len(names) == 1 else names
    for i, name in enumerate(config.operation.patches):
        if name not in names:
            near = difflib.get_close_matches(name, names, n=1, cutoff=0.6)
            hint = f" (did you mean '{near[0]}'?)" if near else ""
            raise InputError(f"no patch named '{name}' in {config.surface.name}{hint}; patches: "
                             + ", ".join(names), source=str(config.source),
                             key=f"operation.patches[{i}]")
    return list(config.operation.patches)


def machined_blocks(config: PipelineConfig, model=None) -> list:
    """The surfaces a run plans, in order: each a patch name of :func:`machined_patches`
    (None: the file's one surface) or, for a whole-surface finish (``stepover``, no
    ``region``, ``join_patches``), a block of patches that meet smoothly, joined into one
    surface so that passes continue across their shared edges: a tuple of rows of names,
    ``block[i][j]`` the patch over ``[i, i + 1] x [j, j + 1]`` of the joined parameters
    (:func:`camkit.geometry.join.patch_blocks`); ``model``: the file's patches if already
    loaded."""
    model = model or load_model(config.surface)
    names = machined_patches(config, model)
    op = config.operation
    if len(names) < 2 or op.stepover is None or op.region is not None or not op.join_patches:
        return names
    by_name = {s_.name: s_ for s_ in model}
    blocks = patch_blocks([by_name[n] for n in names], op.direction)
    return [b[0][0] if len(b) == 1 and len(b[0]) == 1 else tuple(tuple(r) for r in b)
            for b in blocks]


def _block_name(config: PipelineConfig, block, model) -> str:
    """A joined block's name (:func:`camkit.geometry.join.joined_name`), made unique
    among the file's patches and the run's other blocks by `` (joined k)``, ``k`` the
    block's place in :func:`machined_blocks`."""
    blocks = machined_blocks(config, model)
    names = [b if not isinstance(b, tuple) else joined_name([n for r in b for n in r])
             for b in blocks]
    k = blocks.index(block)
    name = names[k]
    taken = {s_.name for s_ in model} | {n for i, n in enumerate(names) if i != k}
    while name in taken:
        name = f"{names[k]} (joined {k})" if name == names[k] else name + " (joined)"
    return name


def _machined_surface(config: PipelineConfig, patch, model=None) -> tuple[Surface, set]:
    """The surface of a :func:`machined_blocks` item and the names of its patches
    (``model``: the file's patches if already loaded)."""
    if isinstance(patch, tuple):
        model = model or load_model(config.surface)
        by_name = {s_.name: s_ for s_ in model}
        surface = join([[by_name[n] for n in row] for row in patch])
        return (replace(surface, name=_block_name(config, patch, model)),
                {n for row in patch for n in row})
    surface = load_surface(config.surface, patch=patch or config.patch)
    return surface, {surface.name}


def _obstacles(config: PipelineConfig, surface: Surface, members: set, model,
               cutter: FlatEndCutter, gouge: float):
    """Fixtures and the part's other patches (of ``model``, not among ``members``) within
    the tool's reach of ``surface``."""
    fixtures = load_fixtures(config.fixtures, source=str(config.source))
    others = [s_ for s_ in model if s_.name not in members]
    if len(model) == 1 or not others:
        return fixtures
    coarse = CLEARANCE_MESH_FRACTION * cutter.radius
    sides = [tool_side_sign(s_, config.operation.tool_side) for s_ in others]
    return merge_obstacles(fixtures, patch_obstacles(
        others, sides, gouge, surface.tessellate(coarse).vertices, PASS_REACH * cutter.radius,
        float(np.hypot(cutter.top, cutter.max_radius)), coarse))


def run_context(config: PipelineConfig, progress: bool = False,
                stages: _Stages | None = None, patch=None) -> RunContext:
    """Load the surface (``patch``: an item of :func:`machined_blocks`) of a validated
    config and build
    its verifier (the part's other patches and the fixtures as obstacles) and pass
    settings."""
    stages = stages or _Stages()
    t = time.perf_counter()
    op = config.operation
    model = load_model(config.surface)
    surface, members = _machined_surface(config, patch, model)
    if surface.units != config.units:
        raise InputError(f"surface units '{surface.units}' differ from the pipeline's "
                         f"'{config.units}'", source=str(config.source), key="units")
    _check_passes(config, surface)
    hs = config.holder
    holder = None if hs is None else Holder(hs.radius, hs.length, hs.top_radius)
    cutter = FlatEndCutter(config.cutter.radius, config.cutter.length, holder)
    apt_tol = APT_FRACTION * op.gouge_tolerance
    limits = Limits(deviation=op.pass_tolerance - apt_tol, gouge=op.gouge_tolerance - apt_tol,
                    obstacle_margin=apt_tol)
    stages.add("load", t)
    t = time.perf_counter()
    _say(progress, "tessellating the surface and building the collision scene"
         + (f" (patch {surface.name})" if patch else ""))
    obstacles = _obstacles(config, surface, members, model, cutter, op.gouge_tolerance)
    verifier = build_verifier(surface, cutter, limits, op.tool_side, obstacles)
    stages.add("scene", t)
    settings = PassSettings(op.cc_tolerance, OrientationRules.from_operation(op),
                            op.max_iterations, op.samples_per_segment,
                            smooth=op.smooth_postures, verification=op.verification,
                            probe_blocked=op.on_infeasible == "skip")
    interpolation = RationalInterpolation(op.end_condition, goto_tolerance=apt_tol)
    return RunContext(config, verifier, settings, interpolation, apt_tol, patch)


#: A blocked pass is cut in at most this many attempts (its pieces, and theirs).
MAX_PIECE_PLANS = 12
#: A piece of a blocked pass shorter than this many cutter radii is not cut.
MIN_PIECE_RADII = 2.0
#: A blocked pass is cut up to this many cutter radii either side of each CC point
#: without a posture (a piece blocked again near its end loses as much again).
BLOCK_GAP_RADII = 0.5


def _along_region(ctx: RunContext, at, across, overrun=None):
    """The shape of a pass over the region's range along it (``operation.region``
    narrower than the surface's domain in the running parameter), run on beyond each
    end inside the surface by ``overrun`` cutter radii (default ``REGION_OVERRUN``; the
    disc trails its CC point by up to a diameter: a pass stopped on an edge inside the
    surface would leave the edge cut by CC points alone, and a tangent lead-out there may
    cut into the surface beyond): an iso-parametric pass as the piece of :class:`AcrossCurve`
    ``g = at`` over that range, a curved one with that ``span`` (a trimmed piece's kept).
    Else ``across`` as given."""
    op = ctx.config.operation
    run = 1 if op.direction == "v" else 0
    rng = None if op.region is None else op.region[run]
    full = tuple(map(float, ctx.surface.domain[run]))
    if rng is None or tuple(map(float, rng)) == full or (across is not None and
                                                          across.span is not None):
        return across
    base = across if across is not None else AcrossCurve.constant(float(at), full, 1)
    curve = PassCurve(ctx.surface, op.direction, float(at), ctx.verifier.side, across=base)
    length = (REGION_OVERRUN if overrun is None else overrun) * ctx.verifier.cutter.radius

    def run_on(edge, limit):
        """The running parameter ``length`` along the surface from ``edge`` towards
        ``limit`` (at most ``limit``): the arc length integrated on ``RUN_ON_SAMPLES``."""
        w = np.linspace(edge, limit, RUN_ON_SAMPLES)
        speed = np.linalg.norm(curve.derivatives(w)[1], axis=1)
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.abs(np.diff(w)))])
        return float(np.interp(length, arc, w)) if arc[-1] > length else float(limit)

    span = (run_on(float(rng[0]), full[0]), run_on(float(rng[1]), full[1]))
    return base.with_coefficients(base.coefficients, span)


def _plan_one(ctx: RunContext, at, progress=False, reverse=False, across=None):
    """Plan, verify and sample one pass (cut against the parameter with ``reverse``; a
    curved pass along ``across``, ``at`` its label): ``(pieces, skipped, stage times)``.

    ``pieces``: the planned :class:`PassOutcome` s in cutting order, one for a pass
    planned whole. With ``on_infeasible: skip`` a pass blocked at some CC points (no
    posture: another patch, a fixture, the machine's limits) is cut where it can be: the
    parts beyond ``BLOCK_GAP_RADII`` radii either side of each blocked CC point become
    pieces of the pass (its curve's ``span``, :func:`_pieces`), planned in turn (pieces
    shorter than ``MIN_PIECE_RADII`` radii are not cut, ``MAX_PIECE_PLANS`` attempts at
    most), each kept only if the tool can get in and out (:func:`_escape`; a piece whose
    end it cannot get to is planned again without that end, ``BLOCK_GAP_RADII`` radii
    shorter the first time and twice as much each next time); ``skipped`` has a record
    for each blocked attempt (``reason``, ``across`` with its ``span``) and for each
    piece left unplanned when the attempts run out. A pass that runs on beyond the
    region (:func:`_along_region`) and is blocked there is planned over the region alone
    (a progress line says so), and cut in pieces from there.
    """
    op, v = ctx.config.operation, ctx.verifier
    times = {"plan": 0.0, "post": 0.0}
    given, across = across, _along_region(ctx, at, across)
    run_on = across is not given  # planned over the region alone if blocked there
    # each shape with how often its own end could not be got to before (its lineage's)
    queue, pieces, skipped = [(across, 0)], [], []
    attempts = 0

    def record(shape, reason):
        skipped.append({"direction": op.direction, "at": float(at), "reverse": bool(reverse),
                        "patch": ctx.surface.name, "reason": reason,
                        "across": None if shape is None else shape.as_dict()})

    while queue and attempts < MAX_PIECE_PLANS:
        shape, escapes = queue.pop(0)
        attempts += 1
        curve = PassCurve(ctx.surface, op.direction, float(at), v.side, bool(reverse), shape)
        try:
            piece = _plan_piece(ctx, curve, progress, times)
            if shape is not across:  # a piece beside an obstacle: can the tool get in and out?
                why = _escape(ctx, piece)
                if why is not None:  # the next piece leaves out the end it cannot get to
                    ends = piece.result.cls.uv[[0, -1], 1 if op.direction == "v" else 0]
                    end = ([ends[0]] if "approach" in why and "retract" not in why else
                           [ends[1]] if "retract" in why and "approach" not in why else ends)
                    raise InfeasibleError(f"pass {curve.label}: {why}", blocked=np.sort(end),
                                          escape=True)
            pieces.append(piece)
            continue
        except InfeasibleError as e:
            if run_on and shape is across:
                _say(progress, f"pass {curve.label}: the run-on beyond the region is blocked "
                               f"({e}); planned over the region alone")
                across, run_on = _along_region(ctx, at, given, overrun=0.0), False
                queue.insert(0, (across, escapes))
                continue
            # a whole-surface finish skips a degenerate pass (a pole) with a note: the
            # strip beside it is measured with the passes around it
            if op.on_infeasible != "skip" and not (op.stepover and isinstance(e, DegenerateError)):
                raise
            _say(progress, f"skipped: {e}")
            record(shape, str(e))
            if not isinstance(e, DegenerateError):
                # an end the tool cannot get to: left out by twice as much each time
                grow = 2.0 ** escapes if e.escape else 1.0
                queue += [(c, escapes + 1 if e.escape else escapes)
                          for c in _pieces(curve, e, v.cutter.radius, grow)]
    last = skipped[-1]["reason"] if skipped else ""
    for shape, _ in queue:   # attempts used up: what is left is reported, not lost
        record(shape, f"pass {op.direction}={float(at):g}: a piece not planned, "
                      f"{MAX_PIECE_PLANS} attempts used up; the last blocked: {last}")
    run = 1 if op.direction == "v" else 0   # cutting order: along the running parameter
    return sorted(pieces, key=lambda o: o.result.cls.uv[0, run], reverse=bool(reverse)), \
        skipped, times


def _link_pass(verifier: Verifier, result: PassResult, tips, axes):
    """A pass as the links see it: GOTO tips and axes, and the tool-side unit normals at
    its first and last CC point."""
    uv = result.cls.uv[[0, -1]]
    return tips, axes, verifier.side * verifier.surface.normal(uv[:, 0], uv[:, 1])


def _link_args(ctx: RunContext):
    """``(verifier, clearance, limits, reach)`` of the links of ``ctx``'s passes."""
    op, v = ctx.config.operation, ctx.verifier
    return (v, ctx.config.output.rapid_clearance,
            Limits(deviation=op.tolerance, gouge=op.gouge_tolerance), PASS_REACH * v.cutter.radius)


def _end_routes(config: PipelineConfig):
    """The approach and retract kinds to try, in order: a whole-surface finish's passes
    end on the region's edge, which the tangent lead-out cuts (:data:`FINISH_ROUTES`)."""
    return FINISH_ROUTES if config.operation.stepover is not None else APPROACH_ROUTES


def _begin_pass_ends(ctx: RunContext, band: Verifier, result: PassResult, tips, axes):
    """The pass's checked approach and retract, begun. Once the pass's certificate is
    done, the helper takes them when it is free (a copy of the run's verifier, which
    tessellates the moves' bands and builds their BVHs as this process would, the coarse
    clearance BVH of the whole surface again) while this process checks the GOTO path;
    while the certificate still runs, or without a helper, they are done here at once,
    not queued behind it. ``result()``: the :class:`PassEnds`, or None where one has no
    clear route (:func:`camkit.toolpath.links.plan_links` then reports it, by the pass's
    place)."""
    v, clearance, limits, reach = _link_args(ctx)
    args = (_link_pass(v, result, tips, axes), replace(v, helper=None), clearance, limits,
            reach, _end_routes(ctx.config))
    cert = result.certificate
    if isinstance(cert, Future) and cert.done():
        return band.begin(_ends_or_none, *args)
    ends = _ends_or_none(*args)
    return Here(lambda: ends)


def _ends_or_none(link, verifier, clearance, limits, reach, routes) -> PassEnds | None:
    """:func:`camkit.toolpath.links.pass_ends`, or None where an end has no clear route
    (module level: the helper process may compute it)."""
    try:
        return pass_ends(link, verifier, clearance, limits, reach, routes=routes)
    except InfeasibleError:
        return None


def _escape(ctx: RunContext, o: PassOutcome):
    """Why the tool cannot get from the safe plane into the pass ``o`` and back
    (:func:`camkit.toolpath.links.escape`), or None."""
    return escape(_link_pass(ctx.verifier, o.result, o.tips, o.axes), *_link_args(ctx),
                  ends=o.ends, routes=_end_routes(ctx.config))


def _pieces(curve: PassCurve, e: InfeasibleError, radius, grow=1.0):
    """The shapes (:class:`AcrossCurve` with a ``span``) of the parts of a blocked pass
    that may still be cut: the pass without ``grow * BLOCK_GAP_RADII`` radii either side
    of each blocked CC point, each part at least ``MIN_PIECE_RADII`` radii long."""
    lo, hi = sorted(map(float, curve.surface_parameter(np.array(curve.domain))))
    blocked = e.blocked if e.blocked is not None else ([] if e.at_s is None else [e.at_s])
    if len(blocked) == 0:
        return []
    sb = np.sort(np.asarray(blocked, dtype=float))
    w = curve.surface_parameter(sb)   # the map s <-> w is its own inverse
    speed = np.linalg.norm(curve.derivatives(np.clip(w, *curve.domain), order=1)[1], axis=1)
    gap = grow * BLOCK_GAP_RADII * radius / np.maximum(speed, np.finfo(float).tiny)
    starts = np.concatenate([[lo], sb + gap])
    ends = np.concatenate([sb - gap, [hi]])
    base = curve.across or AcrossCurve.constant(curve.at, curve.surface_domain, 1)
    out = []
    for a, b in zip(starts, ends, strict=True):
        a, b = max(float(a), lo), min(float(b), hi)
        if b <= a:
            continue
        piece = base.with_coefficients(base.coefficients, (a, b))
        if curve_length(replace(curve, reverse=False, across=piece)) >= MIN_PIECE_RADII * radius:
            out.append(piece)
    return out


def _plan_piece(ctx: RunContext, curve: PassCurve, progress, times) -> PassOutcome:
    """Plan, verify and sample the pass ``curve`` (adds to ``times``); raises
    :class:`InfeasibleError`."""
    op = ctx.config.operation
    t = time.perf_counter()
    band = ctx.verifier.for_pass(curve)
    apt_limits = Limits(deviation=op.pass_tolerance, gouge=op.gouge_tolerance)

    def goto_path(motion, check):
        """The motion's GOTOs and their path's checks, begun: its fitness offered to the
        helper (taken once it is idle, beside the motion's checks between samples), its
        pose checks done here when due."""
        x = (check.goto_x if check.goto_x is not None
             else machine_samples(motion, band.cutter.radius, ctx.apt_tol))
        tips, axes = motion.tip_axis(x)
        axes = axes / np.linalg.norm(axes, axis=1, keepdims=True)
        # the checks' frames turned as the motion's (x to the CC point), where FCL tests first
        spins = motion.matrices(x)[:, :3, 0]
        return motion, x, tips, axes, band.begin_polyline(
            tips, axes, curve, APT_CHECK_SAMPLES, len(check.fit_w) - 1, apt_limits,
            ctx.apt_tol, spins)

    early = []  # the GOTO path of the last motion whose samples passed

    def ahead(motion, check):  # plan_pass withdraws the offer if the motion is not the result
        early[:] = [goto_path(motion, check)]
        return early[0][-1]
    helped = band.helper is not None
    try:
        res = plan_pass(curve, band, ctx.settings, ctx.interpolation,
                        progress=(lambda m: _say(progress, m)) if progress else None,
                        certify=band.certify_in if helped else None,
                        ahead=ahead if helped else None)
    except BaseException:
        _drop_begun(band, early)
        raise
    times["plan"] += time.perf_counter() - t
    t = time.perf_counter()
    if not (early and early[0][0] is res.motion):  # not begun (no helper, or a poly-line)
        ahead(res.motion, res.check)
    _, x, tips, axes, offer = early[0]
    ends = _begin_pass_ends(ctx, band, res, tips, axes)
    try:
        # its blocks are the motion's poses at its GOTOs (goto_path took x from the
        # check), which the motion's check measured (None where it did not)
        apt_check = offer.result(res.check.goto_checks)
        if not apt_check.ok:
            missed = int(np.count_nonzero(~np.isfinite(apt_check.fit_h)))
            unreached = f", {missed} design points not reached by the bottom face" if missed else ""
            raise InfeasibleError(
                f"pass {curve.label}: the GOTO poly-line a machine follows breaks "
                f"the tolerances (gouge {apt_check.max_gouge:.3g}, collision "
                f"{apt_check.max_collision:.3g}, obstacle contact {apt_check.max_obstacle:.3g}, "
                f"deviation {apt_check.max_deviation:.3g}{unreached}) "
                f"although the motion's own checks passed; lower gouge_tolerance or report this case")
        mp = None
        if ctx.config.output.gcode is not None:
            mp = machine_pass(ctx.config.machine, ctx.config.output.gcode, res.motion, x, band,
                              curve, ctx.apt_tol, apt_limits, APT_CHECK_SAMPLES,
                              len(res.check.fit_w) - 1, label=f"pass {curve.label}")
    except BaseException as e:  # the GOTO path's check or the machine's program fails
        # the ends first, so that a helper given nothing else is not stopped for them:
        # withdrawn, or, taken (they are once the certificate is done), waited for
        ends.cancel(wait=isinstance(e, Exception))
        _drop_begun(band, early)  # nor waited for with this piece's certificate
        raise
    ends = ends.result()
    if isinstance(res.certificate, Future):  # computed by the helper meanwhile
        try:
            cert = res.certificate.result()
        except Exception:  # noqa: BLE001 - the worker failed: here (or the same error)
            cert = band.certify(res.motion)
        res = replace(res, certificate=cert)
        _say(progress, f"pass {curve.label}: " + certificate_line(res.certificate))
    times["post"] += time.perf_counter() - t
    members = ((ctx.surface.name,) if not isinstance(ctx.patch, tuple) else
               tuple(member_at(ctx.patch, res.cls.uv)))
    return PassOutcome(res, x, tips, axes, apt_check, band.fcl_swept_bottom, mp,
                       ctx.surface.name, ends, members)


def _drop_begun(band, early):
    """A pass piece that fails: its offers are withdrawn, and a helper still busy with its
    work (a certificate, a taken offer) is stopped (:meth:`Helper.abandon`), the rest of
    the run then done in this process, rather than the next piece's work queueing behind
    work nobody will use (a skipped piece's certificate can take tens of seconds)."""
    for *_, offer in early:
        offer.cancel()
    if band.helper is not None and not band.helper.idle():
        band.helper.abandon()


#: Per worker process: the contexts of the config it planned last, by patch (FCL objects
#: cannot be pickled, so each worker builds its own scene once per config and patch).
_WORKER_CONTEXT = {}


def _plan_job(config, at, reverse=False, patch=None, across=None):
    """One pass in a worker process (executor / Dask task)."""
    if _WORKER_CONTEXT.get("config") != config:
        _WORKER_CONTEXT.clear()
        _WORKER_CONTEXT["config"] = config
    ctx = _WORKER_CONTEXT.get(patch)
    if ctx is None:
        ctx = _WORKER_CONTEXT[patch] = run_context(config, patch=patch)
    return _plan_one(ctx, at, reverse=reverse, across=across)


@dataclass(frozen=True, eq=False)
class Plan:
    """The planned and verified passes of a run, before anything is written.

    Attributes
    ----------
    surface : Surface
    outcomes : tuple of PassOutcome
    skipped : tuple of dict
        As :attr:`RunResult.skipped`.
    stages : _Stages
        Wall-clock time per stage.
    links : dict
        The checks of the non-cutting moves (:func:`camkit.toolpath.links.plan_links`).
    program : tuple of GcodePass
        The machine program's passes (``output.gcode``; empty without).
    machine : dict or None
        Its ``summary.json`` record (:func:`camkit.machine.post.machine_summary`).
    finish : dict or None
        With ``stepover``: the measured scallop across the passes (:func:`_finish`).
    surfaces : tuple of Surface
        Every machined patch (``surface`` is the first).
    """

    surface: Surface
    outcomes: tuple[PassOutcome, ...]
    skipped: tuple[dict, ...]
    stages: _Stages
    links: dict
    program: tuple = ()
    machine: dict | None = None
    finish: dict | None = None
    #: The chosen non-cutting routes, one :class:`~camkit.toolpath.links.PassLinks` a pass.
    routes: tuple = ()
    surfaces: tuple = ()
    #: per patch name: ``(uv (k, 2), left (k,))`` of the measured strips (``stepover``)
    scallop_maps: dict | None = None


def plan(config: PipelineConfig, progress: bool = False, executor=None) -> Plan:
    """Plan and verify every pass of a validated config (no files written).

    Parameters
    ----------
    config : PipelineConfig
    progress : bool
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Plans the passes as tasks (``executor.submit``), each worker building its own
        scene; default: a local process pool of ``operation.workers`` processes (the
        machine's cores unless set) when there is more than one pass, else in this
        process. The results are the same either way.

    Returns
    -------
    Plan
    """
    stages = _Stages()
    patches = machined_blocks(config)
    op = config.operation
    jobs = len(op.passes) * len(patches)
    workers = min(op.workers or os.cpu_count() or 1, max(jobs, 2 if op.stepover else 1))
    if (executor is None and workers == 1 and (op.workers or os.cpu_count() or 1) > 1
            and op.verification == "sampled"):
        # one pass in this process: a second core computes its certificate meanwhile; the
        # helper starts before the scenes are built, so that it holds none of their memory
        with ProcessPoolExecutor(max_workers=1, **worker_pool_options()) as pool:
            helper = Helper(pool, pool.submit(os.getpid).result())
            try:
                ctxs = [run_context(config, progress, stages, patch=n) for n in patches]
                ctxs = [replace(c, verifier=replace(c.verifier, helper=helper)) for c in ctxs]
                return _plan_with(ctxs, None, progress, stages)
            except BaseException:
                helper.abandon()  # not waiting for certificates the failed run cannot use
                raise
    ctxs = [run_context(config, progress, stages, patch=n) for n in patches]
    if executor is None and workers > 1:
        # forked workers start with the contexts (no scene rebuilt)
        _WORKER_CONTEXT.clear()
        _WORKER_CONTEXT["config"] = config
        _WORKER_CONTEXT.update({c.patch: c for c in ctxs})
        with ProcessPoolExecutor(max_workers=workers, **worker_pool_options()) as pool:
            return _plan_with(ctxs, pool, progress, stages)
    return _plan_with(ctxs, executor, progress, stages)


def _plan_passes(ctx: RunContext, executor, progress, stages: _Stages, passes, shapes=None):
    """Plan the passes ``passes`` (``(at, reverse)`` each; ``shapes[at]`` the
    :class:`AcrossCurve` of a curved one): ``(outcomes, skipped)`` in their order."""
    config, op = ctx.config, ctx.config.operation
    where = f"patch {ctx.surface.name}, " if ctx.patch else ""
    shapes = shapes or {}

    def across(at):
        c = shapes.get(at)
        return c if isinstance(c, AcrossCurve) else None

    if executor is None:
        results = [_plan_one(ctx, at, progress, rev, across(at)) for at, rev in passes]
    else:
        futures = [executor.submit(_plan_job, config, float(at), bool(rev), ctx.patch, across(at))
                   for at, rev in passes]
        results = []
        for i, f in enumerate(futures):
            results.append(f.result())
            mark = "~" if across(passes[i][0]) is not None else "="
            _say(progress, f"pass {i + 1}/{len(futures)} ({where}{op.direction}{mark}"
                           f"{passes[i][0]:g}) planned")
    outcomes, skipped = [], []
    for pieces, sk, times in results:
        for k, v in times.items():
            stages.times[k] = stages.times.get(k, 0.0) + v
        outcomes += pieces
        skipped += sk
    return outcomes, skipped


def _in_order(ats, order):
    """``(at, reverse)`` of passes ``ats`` cut in this order: with ``zigzag`` every
    second one back."""
    return [(float(a), order == "zigzag" and i % 2 == 1) for i, a in enumerate(ats)]


def _region(config, surface):
    op = config.operation
    return tuple(r if r is not None else d for r, d in
                 zip(op.region or (None, None), surface.domain, strict=True))


def _label(shape) -> float:
    """The ``at`` of a pass: its fixed parameter, or a curved pass's mean control value
    (strictly between those of the passes on either side: they never cross)."""
    return float(np.mean(shape.coefficients)) if isinstance(shape, AcrossCurve) else float(shape)


def _gap(a, b, s) -> float:
    """Largest parameter distance between two passes' shapes at running parameters ``s``."""
    return float(np.max(fixed_parameter(b, s) - fixed_parameter(a, s)))


def _scallop_sequence(ctx: RunContext, executor, progress, stages: _Stages, region):
    """``strategy: isoscallop``: from the region's first edge, each next pass the curve at
    constant scallop from the previous one as planned
    (:func:`~camkit.toolpath.finish.next_scallop_curve`), planned in turn, until one
    reaches the far edge, which gets its own pass. Returns ``(shapes by at, planned by
    (at, reverse): its pieces, skipped)``."""
    op, v = ctx.config.operation, ctx.verifier
    lo, hi = region[0 if op.direction == "v" else 1]
    span = hi - lo
    shapes, planned, skipped = {float(lo): float(lo)}, {}, []
    prev = float(lo)
    while True:
        k = len(shapes) - 1
        key = (_label(prev), op.order == "zigzag" and k % 2 == 1)
        new, sk = _plan_passes(ctx, executor, progress, stages, [key], shapes)
        planned[key] = new
        skipped += sk
        if prev == float(hi):
            return shapes, planned, skipped
        if len(shapes) > MAX_INITIAL_PASSES:
            raise InfeasibleError(f"more than {MAX_INITIAL_PASSES} iso-scallop passes for "
                                  f"scallop {op.stepover:g}")
        nxt = next_scallop_curve(ctx.surface, op.direction, region, op.stepover,
                                 v.cutter.radius, v.side, prev, [o.result for o in new],
                                 op.lead, op.tilt)
        if nxt is None or float(nxt.coefficients.min()) >= hi - MIN_PASS_GAP * span:
            nxt = float(hi)  # the far edge: an iso-parametric pass on it
        shapes[_label(nxt)] = nxt
        prev = nxt


def _strip_passes(ka, kb, klast, planned, shapes):
    """The passes whose cuts a strip between the passes ``ka`` and ``kb`` (keys
    ``(at, reverse)``) is measured on: all their pieces, and the region's last pass's
    where either is trimmed at the far edge (beyond the trim the strip reaches that edge,
    whose pass cuts it)."""
    keys = [ka, kb]
    if klast not in keys and any(isinstance(shapes[k[0]], AcrossCurve) and
                                 shapes[k[0]].span is not None for k in keys):
        keys.append(klast)
    return [o for k in keys for o in planned[k]]


def _lead_flags(o: PassOutcome) -> tuple[bool, bool]:
    """Whether ``o`` is led in (its approach is the tangent route) and led out (its
    retract leaves at feed), in cutting order."""
    if o.ends is None:
        return False, False
    return o.ends.approach.kind == "tangent", bool(o.ends.retract.feed)


def _leads(o: PassOutcome) -> tuple:
    """The straight feed moves of ``o`` along the surface, as exact motions
    (:func:`~camkit.motion.linear.translated_motion`): its tangent lead-in (the plunge
    from the lead point to the first CL) and its lead-out (the retract's feed waypoint);
    each only where its route is ``tangent``."""
    lead_in, lead_out = _lead_flags(o)
    motion, out = o.result.motion, []
    lo, hi = motion.domain
    if lead_in:
        tip, _ = motion.tip_axis(lo)
        d = tip - o.ends.approach.tips[-1]
        start = translated_motion(motion.poses(lo), -d).poses(1.0)
        out.append(translated_motion(start, d))
    if lead_out:
        tip, _ = motion.tip_axis(hi)
        out.append(translated_motion(motion.poses(hi), o.ends.retract.tips[0] - tip))
    return tuple(out)


def _led_ends(o: PassOutcome, run: int) -> tuple[bool, bool]:
    """Whether the ends of ``o`` at its low and high running parameter (index ``run`` of
    its CC parameters) have their feed lead: the tangent lead-in where it starts, the
    lead-out where it ends (a pass cut against the parameter starts at the high end)."""
    lead_in, lead_out = _lead_flags(o)
    ws = o.result.cls.uv[:, run]
    return (lead_in, lead_out) if ws[0] <= ws[-1] else (lead_out, lead_in)


def _strip_args(ctx: RunContext, pa, pb, outcomes):
    """The arguments of :func:`~camkit.toolpath.finish.strip_scallop` for the strip
    between the passes' fixed parameters ``pa``, ``pb`` measured on ``outcomes``."""
    op, v = ctx.config.operation, ctx.verifier
    run = 1 if op.direction == "v" else 0
    return (ctx.surface, op.direction, v.side, v.cutter.radius, pa, pb,
            [_Cut(o.result.cls, o.result.motion) for o in outcomes],
            [_leads(o) for o in outcomes], _region(ctx.config, ctx.surface)[run],
            [_led_ends(o, run) for o in outcomes])


@dataclass(frozen=True)
class _Cut:
    """What a strip's measure needs of a planned pass (less to send to a worker)."""

    cls: object
    motion: object


def _measure_strips(ctx: RunContext, executor, pairs, cuts, shapes):
    """:func:`~camkit.toolpath.finish.strip_scallop` of each pair ``(ka, kb)`` of pass
    keys with the passes ``cuts`` of each, as tasks of ``executor`` when there is one
    and more than one strip (in this process the workers would wait meanwhile)."""
    args = [_strip_args(ctx, shapes[ka[0]], shapes[kb[0]], c)
            for (ka, kb), c in zip(pairs, cuts, strict=True)]
    if executor is None or len(args) < 2:
        return [strip_scallop(*a) for a in args]
    return [f.result() for f in [executor.submit(strip_scallop, *a) for a in args]]


def _finish(ctx: RunContext, executor, progress, stages: _Stages):
    """Passes for ``stepover: {scallop: h}``: the first guess of
    :func:`camkit.toolpath.finish.initial_passes` (``isoparametric``) or the iso-scallop
    sequence of :func:`_scallop_sequence`, planned; then, while the scallop measured
    between two neighbours exceeds ``h`` (:func:`~camkit.toolpath.finish.strip_scallop`),
    ``ceil(sqrt(scallop / h))`` strips in its place (the scallop grows as the square of
    the spacing; at least two, at most ``MAX_SPLIT``; between curved passes the blends of
    their curves), their passes planned and measured in turn (a verify-and-modify loop
    across passes). With ``order: zigzag`` every second pass (in the order across the
    region) is cut the other way; a pass whose place in that order changes is planned
    again in its new direction (each position at most once each way), and the strips
    beside it are measured again. Returns ``(outcomes, skipped, finish record, measured
    strips)``."""
    config, op = ctx.config, ctx.config.operation
    v = ctx.verifier
    region = _region(config, ctx.surface)
    h = op.stepover
    lo, hi = region[0 if op.direction == "v" else 1]
    span = hi - lo
    along = np.linspace(*region[1 if op.direction == "v" else 0], ALONG_GAP_SAMPLES)
    where = f" on patch {ctx.surface.name}" if ctx.patch else ""
    if op.strategy == "isoscallop":
        shapes, planned, skipped = _scallop_sequence(ctx, executor, progress, stages, region)
        _say(progress, f"stepover{where}: {len(shapes)} iso-scallop passes for scallop {h:g}")
    else:
        first = initial_passes(ctx.surface, op.direction, region, h, v.cutter.radius, op.lead,
                               op.tilt, v.side, op.max_lead, op.smooth_postures)
        shapes, planned, skipped = {float(a): float(a) for a in first}, {}, []
        _say(progress, f"stepover{where}: {len(first)} passes for scallop {h:g} (first guess)")
    n_first = len(shapes)
    ats, measured = sorted(shapes), {}
    dead = {k[0] for k, g in planned.items() if not g}
    blocked = {s_["at"] for s_ in skipped}   # positions with a blocked attempt
    no_split = set()                          # inserted beside a blocked pass: not again
    plans = len(planned)
    for _ in range(MAX_FINISH_ROUNDS):
        while True:  # every live position planned in the direction its place asks for
            wanted = _in_order([a for a in ats if a not in dead], op.order)
            todo = [k for k in wanted if k not in planned]
            if not todo:
                break
            new, sk = _plan_passes(ctx, executor, progress, stages, todo, shapes)
            plans += len(todo)
            for k in todo:  # a pass's pieces (none: skipped whole, its position dead)
                planned[k] = [o for o in new if (o.result.at, o.result.reverse) == k]
                if not planned[k]:
                    dead.add(k[0])
            skipped += sk
            blocked.update(s_["at"] for s_ in sk)
        inserts = []
        pairs = list(zip(wanted[:-1], wanted[1:], strict=True))
        new_pairs = [pr for pr in pairs if pr not in measured]
        measured.update(zip(new_pairs, _measure_strips(ctx, executor, new_pairs, [
            _strip_passes(ka, kb, wanted[-1], planned, shapes) for ka, kb in new_pairs],
            shapes), strict=True))
        for ka, kb in pairs:
            sa, sb = shapes[ka[0]], shapes[kb[0]]
            wide = _gap(sa, sb, along) > MIN_PASS_GAP * span
            st = measured[ka, kb]
            whole = st.reached >= st.points * (1.0 - AREA_REL)
            # beside a blocked pass what no pass reaches is the obstacle's doing: such a
            # strip is split for its reached scallop only, and once
            near_block = ka[0] in blocked or kb[0] in blocked
            again = near_block and (ka[0] in no_split or kb[0] in no_split)
            if (st.scallop > h or not (whole or near_block)) and wide and not again:
                # the scallop grows as the square of the spacing: k strips of a k-th each
                # (a strip not wholly reached as if its scallop were MAX_SPLIT^2 h)
                got = st.scallop if whole or near_block else np.inf
                k = int(np.ceil(np.sqrt(min(got, MAX_SPLIT ** 2 * h) / h)))
                k = max(2, k)
                new_passes = [c for c in (blend_trimmed(sa, sb, j / k, (lo, hi), along[[0, -1]],
                                                        v.cutter.radius, ctx.surface,
                                                        op.direction)
                                          for j in range(1, k)) if c is not None]
                if near_block:
                    no_split.update(_label(c) for c in new_passes)
                inserts += new_passes
        if not inserts:
            break
        _say(progress, f"stepover: {len(inserts)} passes inserted where the scallop exceeds {h:g}")
        shapes.update({_label(x): x for x in inserts})
        ats = sorted(shapes)
    strips = [measured[ka, kb] for ka, kb in zip(wanted[:-1], wanted[1:], strict=True)
              if (ka, kb) in measured]
    outcomes = [o for k in wanted for o in planned[k]]
    # where the first or last pass could not be cut on the region's edge (skipped): the
    # strip from the edge to the nearest pass that was, measured against that pass alone
    if wanted and _gap(lo, shapes[wanted[0][0]], along) > MIN_PASS_GAP * span:
        strips.append(strip_scallop(*_strip_args(ctx, lo, shapes[wanted[0][0]],
                                                 planned[wanted[0]])))
    if wanted and _gap(shapes[wanted[-1][0]], hi, along) > MIN_PASS_GAP * span:
        strips.append(strip_scallop(*_strip_args(ctx, shapes[wanted[-1][0]], hi,
                                                 planned[wanted[-1]])))
    worst = max(strips, key=lambda s_: s_.scallop) if strips else None
    reached, total = sum(s_.reached for s_ in strips), sum(s_.points for s_ in strips)
    missed = np.concatenate([s_.missed_uv for s_ in strips]) if strips else np.zeros((0, 2))

    unled = sum(2 - sum(_lead_flags(o)) for o in outcomes)
    unmeasured = max((s_.end_trim for s_ in strips), default=0.0)
    if unmeasured > 0:
        _say(progress, f"stepover: {unled} pass ends without a tangent lead-in/out (its route "
                       f"is not clear): the last {unmeasured:.4g} of the running parameter at "
                       f"the ends of their strips is not measured (the simulation shows it)")
    # the feed path: each pass's plunge, GOTOs and lead-out (chosen where it was planned)
    length = float(sum(np.linalg.norm(np.diff(cutting_run(o.tips, o.axes, o.ends)[0],
                                              axis=0), axis=1).sum() for o in outcomes))
    return outcomes, skipped, {
        "max_scallop": worst.scallop if worst else 0.0, "scallop_limit": h,
        "strategy": op.strategy,
        "covered_fraction": (reached / total if total else 1.0) if outcomes else 0.0,
        "unreached": (_unreached(missed, skipped) if outcomes else  # every pass skipped
                      {"grid_points": None, "u": list(region[0]), "v": list(region[1]),
                       "because": [s_["reason"] for s_ in skipped]}),
        "pass_ends_not_measured": float(unmeasured), "ends_without_lead": int(unled),
        "passes": len(outcomes), "first_guess_passes": int(n_first), "plans": plans,
        "order": op.order,
        "path_length": length, "cutting_time_s": 60.0 * length / config.output.feedrate,
        "worst_uv": list(worst.worst_uv) if worst and worst.worst_uv else None,
        "patch": ctx.surface.name, "area": float(total)}, strips


def _scallop_map(strips):
    """``(uv (k, 2), left (k,))``: every measured grid point of a finish (``inf``:
    reached by no pass), for the report's material-left map."""
    if not strips:
        return np.zeros((0, 2)), np.zeros(0)
    return np.concatenate([s_.uv for s_ in strips]), np.concatenate([s_.left for s_ in strips])


def _unreached(missed, skipped):
    """Where a finish leaves grid points no pass reaches: their count and ``(u, v)``
    bounding box, and why (the skipped passes' reasons)."""
    if len(missed) == 0:
        return None
    return {"grid_points": int(len(missed)),
            "u": [float(missed[:, 0].min()), float(missed[:, 0].max())],
            "v": [float(missed[:, 1].min()), float(missed[:, 1].max())],
            "because": [s_["reason"] for s_ in skipped]}


def _merge_finish(records):
    """The ``surface_finish`` record of several patches: sums and worst values, and each
    patch's own record under ``patches``."""
    if len(records) == 1:
        return records[0]
    out = dict(records[0])
    worst = max(records, key=lambda r: r["max_scallop"])
    reached = sum(r["covered_fraction"] * r["area"] for r in records)
    total = sum(r["area"] for r in records)
    out.update({k: sum(r[k] for r in records) for k in
                ("passes", "first_guess_passes", "plans", "path_length", "cutting_time_s",
                 "area")})
    out["pass_ends_not_measured"] = max(r["pass_ends_not_measured"] for r in records)
    out["ends_without_lead"] = sum(r["ends_without_lead"] for r in records)
    covered = reached / total if total else 0.0
    out.update(max_scallop=worst["max_scallop"], worst_uv=worst["worst_uv"],
               worst_patch=worst["patch"], covered_fraction=covered,
               unreached=[dict(r["unreached"], patch=r["patch"]) for r in records
                          if r["unreached"]] or None, patches=records)
    return out


def _plan_with(ctxs, executor, progress, stages: _Stages) -> Plan:
    config, op = ctxs[0].config, ctxs[0].config.operation
    outcomes, skipped, finishes, verifiers, scallop_maps = [], [], [], [], {}
    for ctx in ctxs:
        if op.stepover is not None:
            done, sk, fin, strips = _finish(ctx, executor, progress, stages)
            finishes.append(fin)
            scallop_maps[ctx.surface.name] = _scallop_map(strips)
        else:
            done, sk = _plan_passes(ctx, executor, progress, stages, _in_order(op.passes, op.order))
        outcomes += done
        skipped += sk
        verifiers += [ctx.verifier] * len(done)
    finish = _merge_finish(finishes) if finishes else None
    surfaces = tuple(c.surface for c in ctxs)
    if outcomes:
        t = time.perf_counter()
        limits = Limits(deviation=op.tolerance, gouge=op.gouge_tolerance)
        routes, links = _links(verifiers, outcomes, config.output.rapid_clearance, limits,
                               _end_routes(config))
        program, machine = (), None
        if config.output.gcode is not None:
            m, dialect = config.machine, config.output.gcode
            program = tuple(program_passes(outcomes, m, routes))
            rapids = check_rapids(program, m, MODELS[dialect], verifiers, limits,
                                  PASS_REACH * config.cutter.radius)
            machine = machine_summary(program, outcomes, m, dialect, config.output.feedrate, rapids)
        stages.add("post", t)
        return Plan(surfaces[0], tuple(outcomes), tuple(skipped), stages, links, program, machine,
                    finish, tuple(routes), surfaces, scallop_maps)
    links = {"moves": 0, "samples": 0, "max_intrusion": 0.0, "routes": []}
    return Plan(surfaces[0], tuple(outcomes), tuple(skipped), stages, links, finish=finish,
                surfaces=surfaces, scallop_maps=scallop_maps)


def _links(verifiers, outcomes, clearance, limits: Limits, routes=APPROACH_ROUTES):
    """The checked non-cutting routes of the program (:func:`camkit.toolpath.links.plan_links`),
    each pass's with the verifier of its patch."""
    passes = [_link_pass(v, o.result, o.tips, o.axes) for v, o in zip(verifiers, outcomes, strict=True)]
    return plan_links(passes, list(verifiers), clearance, limits,
                      PASS_REACH * verifiers[0].cutter.radius, ends=[o.ends for o in outcomes],
                      routes=routes)


def _pass_summary(o: PassOutcome):
    r, c, a = o.result, o.result.check, o.apt_check
    cls = r.cls
    return {
        "patch": o.patch, "patches": list(o.members), "direction": r.direction, "at": r.at,
        "reverse": bool(r.reverse),
        "across": None if r.across is None else r.across.as_dict(),
        "n_cl": int(len(cls)),
        "n_modifications": r.n_modifications, "max_gouge": c.max_gouge,
        "max_deviation": c.max_deviation, "collisions": c.collisions,
        "max_collision_depth": c.max_collision,
        "max_obstacle_contact": c.max_obstacle,
        "lead_deg": [float(cls.lead.min()), float(cls.lead.max())],
        "tilt_deg": [float(cls.tilt.min()), float(cls.tilt.max())],
        "samples_checked": int(len(c.x)),
        "fcl_swept_bottom": bool(o.fcl_swept_bottom),
        "initial": {"n_cl": int(len(r.initial_w)),
                    "default_posture_gouging_cl": int(np.count_nonzero(
                        r.initial_default_gouge > CL_GOUGE_FRACTION * c.limits.gouge))},
        "rounds": [dict(rd.__dict__) for rd in r.rounds],
        "apt": {"n_goto": int(len(o.tips)), "max_gouge": a.max_gouge,
                "max_deviation": a.max_deviation, "collisions": a.collisions,
                "samples_checked": int(len(a.x))},
        "certificate": None if r.certificate is None else r.certificate.as_dict(),
    }


def summarise(config: PipelineConfig, outcomes, skipped, stages: _Stages, links: dict,
              machine: dict | None = None, finish: dict | None = None) -> dict:
    """The ``summary.json`` document (FORMATS.md section 7; ``machine`` with
    ``output.gcode``)."""
    op = config.operation
    doc = {
        "format": "camkit.summary/1",
        "name": config.name,
        "camkit_version": __version__,
        "tolerances": {"tolerance": op.tolerance, "pass_tolerance": op.pass_tolerance,
                       "gouge_tolerance": op.gouge_tolerance,
                       "apt_share": APT_FRACTION * op.gouge_tolerance,
                       "cc_tolerance": op.cc_tolerance},
        "tool": {"radius": config.cutter.radius, "length": config.cutter.length,
                 "holder": None if config.holder is None else dict(config.holder.__dict__),
                 "fixtures": [p.name for p in config.fixtures]},
        "passes": [_pass_summary(o) for o in outcomes],
        "skipped": list(skipped),
        "links": links,
        "timings_s": stages.as_dict(),
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
    if machine is not None:
        doc["machine"] = machine
    if finish is not None:
        doc["surface_finish"] = finish
    return doc


def _cl_csv(outcomes):
    rows = ["pass,index,knot,cc_u,cc_v,cc_x,cc_y,cc_z,tip_x,tip_y,tip_z,axis_i,axis_j,axis_k,"
            "lead_deg,tilt_deg"]
    for p, o in enumerate(outcomes):
        r, c = o.result, o.result.cls
        tips, axes = r.motion.tip_axis(r.motion.knots)
        for k in range(len(c)):
            vals = [r.motion.knots[k], *c.uv[k], *c.cc[k], *tips[k], *axes[k], c.lead[k], c.tilt[k]]
            rows.append(f"{p},{k}," + ",".join(repr(float(v)) for v in vals))
    return "\n".join(rows) + "\n"


def _gcode_header(config: PipelineConfig, apt_share: float) -> list[str]:
    m, op, c = config.machine, config.operation, config.cutter
    geo = (f"pivot_length {m.pivot_length:g}" if m.kinematics == "5axiskins" else
           f"rot_point {' '.join(f'{v:g}' for v in m.rot_point)}, offset "
           f"{' '.join(f'{v:g}' for v in m.offset)}")
    coords = ("joint coordinates for a controller without TCP" if config.output.gcode == "linuxcnc"
              else "work coordinates of the tool tip, TCP on")
    return [f"camkit {__version__}, G-code {config.output.gcode}",
            f"machine: {m.kinematics}, {geo}, max rotary speed {m.max_rotary_speed:g} deg/min",
            f"{coords}; the controlled point is the tool tip",
            f"tool: T1 flat-end cutter, radius {c.radius:g}, length {c.length:g} {config.units}; "
            f"its length offset is the controller's (H1)",
            f"tolerances: surface {op.pass_tolerance:g}, gouge {op.gouge_tolerance:g}, "
            f"interpolation share {apt_share:g} {config.units}; feed {config.output.feedrate:g} "
            f"{config.units}/min, G93 inverse time on cutting moves",
            "the first rapid starts where the machine stands: start above the part"]


def write_outputs(config, outcomes, summary, out_dir, extra=None, program=(), routes=None):
    """Write all outputs of a run atomically into ``out_dir``.

    ``extra(tmp_dir)``, if given, writes more files (the report) into the same temporary
    directory, so that they are published with the rest or not at all.
    """
    # the writers (and the report's simulation) only where outputs are written
    from camkit.io.atomic import atomic_output_dir
    from camkit.io.motion_file import CutterLocation, PassRecord, write_motion
    from camkit.post.apt import write_apt
    from camkit.post.gcode import write_gcode

    records = []
    for o in outcomes:
        r, c = o.result, o.result.cls
        tips, axes = r.motion.tip_axis(r.motion.knots)
        cls = tuple(CutterLocation(tips[k], axes[k], c.cc[k], c.uv[k], float(c.lead[k]),
                                   float(c.tilt[k])) for k in range(len(c)))
        records.append(PassRecord(r.direction, r.at, r.motion, cls))
    with atomic_output_dir(out_dir) as tmp:
        write_motion(tmp / "motion.json", records, config.cutter, config.units, nurbs=True)
        write_apt(tmp / "toolpath.apt", config.name, config.units, config.cutter.diameter,
                  [(o.tips, o.axes) for o in outcomes], config.output.feedrate,
                  config.output.rapid_clearance, links=routes)
        (tmp / "cl.csv").write_text(_cl_csv(outcomes))
        if program:
            header = _gcode_header(config, APT_FRACTION * config.operation.gouge_tolerance)
            write_gcode(tmp / "toolpath.ngc", config.output.gcode, config.name, config.units,
                        config.machine, header, program, config.output.feedrate,
                        config.output.spindle_speed)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
        if extra is not None:
            extra(tmp)


def run(pipeline, out_dir=None, progress=False, write=True, executor=None):
    """Run a pipeline: plan, verify, and write its outputs.

    Parameters
    ----------
    pipeline : str, Path, dict or PipelineConfig
        A pipeline YAML file, its contents as a dict, or a validated config.
    out_dir : str or Path, optional
        Overrides ``output.dir``.
    progress : bool
        Progress lines on stderr.
    write : bool
        ``False`` plans and verifies without writing any file.
    executor : concurrent.futures.Executor or dask.distributed.Client, optional
        Runs the passes as parallel tasks (see :func:`plan`); results are the same.

    Returns
    -------
    RunResult
    """
    config = _config(pipeline, out_dir)
    if write:
        _check_output_dir(config)
    planned = plan(config, progress=progress, executor=executor)
    outcomes = planned.outcomes
    if not outcomes:
        raise InfeasibleError("no pass could be machined safely: "
                              + "; ".join(s["reason"] for s in planned.skipped))
    target = Path(config.output.dir)
    summary = summarise(config, outcomes, planned.skipped, planned.stages, planned.links,
                        planned.machine, planned.finish)
    result = RunResult(config, planned.surface, outcomes, planned.skipped, summary,
                       target if write else None, planned.program, planned.routes,
                       planned.surfaces, planned.scallop_maps)
    if write:
        report = None
        if config.output.report:
            def report(tmp):
                from camkit.report.verify_apt import report_run

                _say(progress, "simulating material removal and writing the report")
                report_run(result, out_dir=tmp, progress=progress)

        write_outputs(config, outcomes, summary, target, extra=report, program=planned.program,
                      routes=planned.routes)
    return result
