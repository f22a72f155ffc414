"""The ``camkit`` command line.

::

    camkit --version
    camkit run PIPELINE.yaml [--out DIR] [--quiet]
    camkit verify --surface S.json --apt FILE.apt --radius R --length L
                  [--stock box|offset|FILE.stl] [--margin M] [--gouge-tolerance G]
                  [--tolerance T] [--band B] [--out DIR] [--quiet]

Exit status
-----------
0   success
2   invalid input (a file, key or argument; :class:`camkit.errors.InputError`),
    also for command-line usage errors
3   the part cannot be machined safely / degenerate motion
    (:class:`~camkit.errors.InfeasibleError`, :class:`~camkit.errors.MotionError`)
4   internal error (a bug): the traceback goes to ``camkit-error.log`` in the output
    directory if it is known, else in the system temporary directory
130 interrupted (Ctrl-C)

Every error is one line on stderr. This module imports nothing heavy at the top so
that ``camkit --help`` stays instant; numpy and the pipeline load inside ``run``.
"""
from __future__ import annotations

import argparse
import gc
import signal
import sys
import tempfile
import traceback
from pathlib import Path

from camkit import __version__, interrupt
from camkit.errors import CamkitError
from camkit.options import BAND_GOUGES, BAND_RADIUS_DIVISOR, BAND_TOLERANCES, OPERATION_DEFAULTS, TOOL_SIDES

__all__ = ["main", "build_parser", "EXIT_OK", "EXIT_INTERNAL", "EXIT_INTERRUPTED",
           "ERROR_LOG_NAME"]

EXIT_OK = 0
EXIT_USAGE = 2
#: ``camkit certify``: a bound beyond the limit (as for a part that cannot be machined).
EXIT_NOT_CERTIFIED = 3
EXIT_INTERNAL = 4
EXIT_INTERRUPTED = 130
ERROR_LOG_NAME = "camkit-error.log"
PROG = "camkit"


class _OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line (``camkit run: error: ... (see --help)``), exit 2."""

    def error(self, message):
        self.exit(EXIT_USAGE,
                  f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (exposed for documentation tools and tests)."""
    parser = _OneLineParser(
        prog=PROG,
        description="5-axis finishing tool paths for a flat-end cutter as exact rational "
                    "Bezier motions, verified gouge- and collision-free.",
        epilog="exit status: 0 ok, 2 invalid input, 3 not machinable, 4 internal error, "
               "130 interrupted")
    parser.add_argument("--version", action="version", version=f"{PROG} {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True,
                                parser_class=_OneLineParser)
    run = sub.add_parser("run", help="run a pipeline file",
                         description="Run a pipeline YAML file and write toolpath.apt, "
                                     "motion.json and summary.json into its output "
                                     "directory (replaced atomically, file by file).")
    run.add_argument("pipeline", metavar="PIPELINE.yaml", help="the pipeline file")
    run.add_argument("--out", metavar="DIR", default=None,
                     help="output directory (overrides output.dir of the pipeline; "
                          "relative to the current directory)")
    run.add_argument("--quiet", action="store_true",
                     help="no progress output and no summary line (errors still go to "
                          "stderr)")
    ver = sub.add_parser(
        "verify", help="simulate an APT program and compare the machined stock with the "
                       "design surface",
        description="Cut a stock with the flat-end cutter along the GOTOs of an APT file "
                    "(from any CAM system), compare the machined stock with the design "
                    "surface along its normal, and write report.html, verify.json, "
                    "machined.stl and deviation.ply into the output directory.")
    ver.add_argument("--surface", required=True, metavar="S.json", help="the surface file")
    ver.add_argument("--apt", required=True, metavar="FILE.apt", help="the APT program")
    ver.add_argument("--radius", required=True, type=float, metavar="R",
                     help="cutter radius")
    ver.add_argument("--length", required=True, type=float, metavar="L",
                     help="cutter length")
    ver.add_argument("--cutter", default="flat_end", choices=("flat_end", "ball"),
                     help="cutter shape (default flat_end; ball: the GOTO point is the "
                          "ball's lowest point, as 3-axis CAM such as OpenCAMLib writes it)")
    ver.add_argument("--stock", default="offset", metavar="box|offset|FILE.stl",
                     help="stock: the part offset by --margin (default), the surface's "
                          "bounding box grown by --margin, or a closed STL solid")
    ver.add_argument("--margin", type=float, default=None, metavar="M",
                     help="offset thickness (default R/6) or box margin (default R)")
    gouge, tol = OPERATION_DEFAULTS["gouge_tolerance"], OPERATION_DEFAULTS["tolerance"]
    ver.add_argument("--gouge-tolerance", type=float, default=gouge, metavar="G",
                     help=f"gouge limit (default {gouge:g})")
    ver.add_argument("--tolerance", type=float, default=tol, metavar="T",
                     help=f"material-left limit (default {tol:g})")
    ver.add_argument("--band", type=float, default=None, metavar="B",
                     help=f"half-width of the comparison band (default max({BAND_TOLERANCES:g} T, "
                          f"{BAND_GOUGES:g} G), at most R/{BAND_RADIUS_DIVISOR:g})")
    ver.add_argument("--out", metavar="DIR", default="verify_out",
                     help="output directory (default ./verify_out)")
    ver.add_argument("--quiet", action="store_true", help="no progress and no summary line")
    cert = sub.add_parser(
        "certify", help="bound the gouge and collision of a motion.json over its whole "
                        "continuous motion",
        description="Certify every pass of a motion.json (camkit's exact rational motion) "
                    "against a surface: an upper bound on the depth of the bottom (gouge) "
                    "and of the side and top (collision) in the part over the whole "
                    "motion, not at samples. Exit 0 if every bound is within the gouge "
                    "tolerance, 3 if not (with a witness point beyond it when one was found).")
    cert.add_argument("--surface", required=True, metavar="S.json", help="the surface file")
    cert.add_argument("--motion", required=True, metavar="motion.json", help="the motion file")
    cert.add_argument("--radius", required=True, type=float, metavar="R", help="cutter radius")
    cert.add_argument("--length", required=True, type=float, metavar="L", help="cutter length")
    cert.add_argument("--gouge-tolerance", type=float, default=gouge, metavar="G",
                      help=f"the limit of both bounds (default {gouge:g})")
    cert.add_argument("--tool-side", default=OPERATION_DEFAULTS["tool_side"],
                      choices=TOOL_SIDES, help="which side of the surface the tool is on "
                                               "(default auto: the side facing +Z)")
    cert.add_argument("--json", action="store_true",
                      help="print the certificate object (JSON) to stdout instead of lines")
    return parser


class _State:
    """What the error handler may need to know about the run so far."""

    out_dir: Path | None = None


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def _summary_line(name: str, result) -> str:
    summary = getattr(result, "summary", None) or {}
    passes = summary.get("passes", []) or []
    n_cl = sum(int(p.get("n_cl", 0) or 0) for p in passes)

    def worst(key):
        vals = [p.get(key) for p in passes if isinstance(p.get(key), (int, float))]
        return max(vals) if vals else None

    parts = [f"{len(passes)} pass{'es' if len(passes) != 1 else ''}", f"{n_cl} CL points"]
    for key, label in (("max_deviation", "max deviation"), ("max_gouge", "max gouge")):
        v = worst(key)
        if v is not None:
            parts.append(f"{label} {v:.3g}")
    collisions = sum(int(p.get("collisions", 0) or 0) for p in passes)
    parts.append(f"{collisions} collision{'s' if collisions != 1 else ''}")
    total = (summary.get("timings_s") or {}).get("total")
    out = getattr(result, "out_dir", None)
    tail = f" -> {out}" if out is not None else ""
    if isinstance(total, (int, float)):
        tail += f" ({total:.2f} s)"
    return f"{PROG}: {name}: " + ", ".join(parts) + tail


def _cmd_run(args, state: _State) -> int:
    from camkit.io.pipeline_config import load_pipeline

    config = load_pipeline(args.pipeline, out_dir=args.out)  # fast, early validation
    state.out_dir = config.output.dir
    from camkit.pipeline import run

    result = run(args.pipeline, out_dir=args.out, progress=not args.quiet)
    state.out_dir = Path(getattr(result, "out_dir", None) or state.out_dir)
    if not args.quiet:
        print(_summary_line(config.name, result), flush=True)
    return EXIT_OK


def _cmd_verify(args, state: _State) -> int:
    state.out_dir = Path(args.out)
    from camkit.report.verify_apt import verify_apt

    res = verify_apt(args.surface, args.apt, args.radius, args.length, stock=args.stock,
                     out_dir=args.out, gouge_tolerance=args.gouge_tolerance,
                     tolerance=args.tolerance, margin=args.margin, band=args.band,
                     progress=not args.quiet, shape=args.cutter)
    if not args.quiet:
        worst = res.get("worst")
        where = (f", deepest {worst['depth']:.4g} at "
                 f"({', '.join(f'{x:.4f}' for x in worst['point'])})" if worst else "")
        print(f"{PROG}: verify {Path(args.apt).name}: max gouge {res['max_gouge']:.4g}, "
              f"{res['gouge_points']} points gouged beyond {args.gouge_tolerance:g}{where} "
              f"-> {args.out} ({res['timings_s']['total']:.2f} s)", flush=True)
    return EXIT_OK


def _cmd_certify(args) -> int:
    import json

    from camkit.verify.certify_files import certify_files

    res = certify_files(args.surface, args.motion, args.radius, args.length,
                        gouge_tolerance=args.gouge_tolerance, tool_side=args.tool_side)
    if args.json:
        print(json.dumps(res, indent=1), flush=True)
    else:
        for p in res["passes"]:
            w = p["witness"]
            tail = (f"; witness {w['depth']:.4g} deep at x={w['x']:.6g}, point "
                    f"({', '.join(f'{c:.4f}' for c in w['point'])})" if w else "")
            print(f"{PROG}: certify pass {p['direction']}={p['at']:g}: "
                  f"{'certified' if p['certified'] else 'NOT certified'}, gouge <= "
                  f"{p['gouge_bound']:.4g}, collision <= {p['collision_bound']:.4g} (limit "
                  f"{p['limit']:g}, {p['pieces']} pairs, {p['seconds']:.2f} s){tail}", flush=True)
    return EXIT_OK if res["certified"] else EXIT_NOT_CERTIFIED


def _write_log(state: _State, text: str) -> Path | None:
    candidates = []
    if state.out_dir is not None:
        candidates.append(Path(state.out_dir))
    candidates.append(Path(tempfile.gettempdir()))
    for directory in candidates:
        try:
            directory.mkdir(parents=True, exist_ok=True)
            path = directory / ERROR_LOG_NAME
            path.write_text(text, encoding="utf-8")
            return path
        except OSError:
            continue
    return None


def _eprint(text: str) -> None:
    try:
        print(text, file=sys.stderr, flush=True)
    except (OSError, ValueError):
        pass


def main(argv=None) -> int:
    """Run the command line; return the exit status (never raises SystemExit).

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name (default: ``sys.argv[1:]``).
    """
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version, usage errors
        return e.code if isinstance(e.code, int) else (0 if e.code is None else 2)
    state = _State()
    previous = _trap_stop_signals()
    interrupt.arm()
    try:
        if args.command == "run":
            return _cmd_run(args, state)
        if args.command == "verify":
            return _cmd_verify(args, state)
        if args.command == "certify":
            return _cmd_certify(args)
        parser.error(f"unknown command {args.command!r}")  # pragma: no cover
    except CamkitError as e:
        _eprint(f"{PROG}: error: {_one_line(e)}")
        return int(e.exit_code)
    except KeyboardInterrupt:
        _eprint(f"{PROG}: interrupted")
        return EXIT_INTERRUPTED
    except Exception as e:  # noqa: BLE001 - the last line of defence
        log = _write_log(state, f"{PROG} {__version__}\nargv: {sys.argv if argv is None else argv}"
                                f"\n\n{traceback.format_exc()}")
        where = f" (traceback in {log})" if log else ""
        _eprint(f"{PROG}: internal error: {type(e).__name__}: {_one_line(e)}{where}")
        return EXIT_INTERNAL
    finally:
        interrupt.disarm()
        if argv is not None:  # called as a library: give the caller its handlers back;
            _restore_signals(previous)  # as the program, keep them to the exit (a late
            # stop then finds the run complete instead of killing the process)
        else:
            # as the program, everything is written and closed (the helper pool shut
            # down): the interpreter's cyclic collections at shutdown would only walk
            # numpy's, scipy's and the run's objects once more, 0.07-0.15 s of the
            # paper example's 2 s (measured); frozen, they are left to the exit
            gc.freeze()
    return EXIT_OK  # pragma: no cover


def _trap_stop_signals():
    """Route SIGINT and SIGTERM (Ctrl-C, a scheduler's or ``kill``'s stop) through
    :mod:`camkit.interrupt`, so that the run cleans up its temporary output directory or
    publishes everything; returns the previous handlers (None off the main thread)."""
    try:
        return {s: signal.signal(s, interrupt.handler) for s in interrupt.STOP_SIGNALS}
    except ValueError:  # not the main thread: leave signals alone
        return None


def _restore_signals(previous):
    if previous is not None:
        for s, h in previous.items():
            signal.signal(s, h)
