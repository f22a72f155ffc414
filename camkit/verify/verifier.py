"""The verification context: one object that knows how to check a cutter against a part.

A :class:`Verifier` holds everything a check needs, in one place and one order: the
surface and the tool side, the cutter, the exact narrow phase
(:class:`~camkit.verify.interference.InterferenceChecker` on the NURBS), the FCL scene
(:class:`~camkit.verify.scene.CollisionScene`, the conservative broad phase) and the
limits the motion must meet. The planner (:mod:`camkit.toolpath`), the pipeline and the
benchmarks use only its methods:

- :meth:`Verifier.check_postures`: postures (lead, tilt) at CC points, exactly;
- :meth:`Verifier.check_poses`: poses along any path, FCL between samples, exact at them;
- :meth:`Verifier.verify_motion`: a rational motion of one pass, with its fitness (and
  at the parameters it is written at, its GOTOs);
- :meth:`Verifier.verify_polyline`: a machine's GOTO path, with its fitness;
- :meth:`Verifier.certify`: a bound over the whole continuous motion, not samples.

It is built by :func:`build_verifier`. Whatever else the cutter must not touch (a
holder, fixtures, other patches of a part) joins here: in the scene and the exact
checker, so every caller gets it without changing.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from camkit.cutter import FlatEndCutter
from camkit.geometry import dualquat as dqm
from camkit.geometry.surface import Surface
from camkit.motion.rational_motion import RationalMotion
from camkit.options import OPERATION_DEFAULTS
from camkit.toolpath.frames import PassCurve, cutter_poses, local_frames, tool_side_sign
from camkit.verify import motion_check as mc
from camkit.verify.distance import SurfaceDistance
from camkit.verify.helper import Helper, Here
from camkit.verify.interference import InterferenceChecker, PoseChecks
from camkit.verify.motion_check import Limits, MotionCheck
from camkit.verify.obstacles import Obstacles
from camkit.verify.scene import CLEARANCE_MESH_FRACTION, CollisionScene

__all__ = ["Verifier", "build_verifier", "pass_points", "Limits", "PASS_REACH",
           "PASS_BAND_POINTS", "PASS_BAND_SPACING"]

#: Reach of a pass's gouge mesh around its pass curve, in cutter radii: the bottom disc
#: (radius 1) tilted by any admissible posture stays well inside it.
PASS_REACH = 2.5
#: Points of the pass curve that define that band: at least this many, evenly in the
#: parameter, then refined until consecutive points are at most PASS_BAND_SPACING radii
#: apart, so that every point of the curve is within half that of one of them and the
#: band holds the bottom disc (2 radii from its CC point) with room to spare.
PASS_BAND_POINTS = 400
PASS_BAND_SPACING = 0.25
#: Refinements of :func:`pass_points` at most (each halves the too-long intervals).
PASS_POINTS_MAX_HALVINGS = 30
#: :meth:`Verifier.clear_of_part` grows the cutter by this many times the clearance
#: mesh's tolerance: twice covers the surface-to-mesh distance (chordal error plus the
#: offset), the third is slack for the offset's interpolated normals.
CLEAR_MARGIN = 3.0


@dataclass(frozen=True, eq=False)
class Verifier:
    """Cutter, part and limits, with the checks the planner needs.

    Attributes
    ----------
    surface : Surface
        The design surface.
    side : float
        ``+1`` / ``-1``: the tool is on the side of ``+-Su x Sv``.
    cutter : FlatEndCutter
    limits : Limits
        What a verified motion must meet (the exact motion's share of the tolerances).
    checker : InterferenceChecker
        The exact narrow phase.
    scene : CollisionScene
        The FCL broad phase (the whole surface, or a pass's band of it).
    obstacles : Obstacles or None
        Meshes the whole tool must never touch: fixtures, and the other patches of the
        part moved into the material by the gouge limit (:mod:`camkit.verify.obstacles`).
    helper : Helper or None
        A second process for a one-pass run (:mod:`camkit.verify.helper`): it computes
        the certificate beside the work that follows (:meth:`certify_in`) and, while
        idle, half of each large batch of exact checks and intrusion tests
        (:meth:`exact`, :meth:`intrusion`), a GOTO path's fitness and a pass's approach
        and retract (:meth:`begin`). None: all here.
    """

    surface: Surface
    side: float
    cutter: FlatEndCutter
    limits: Limits
    checker: InterferenceChecker
    scene: CollisionScene
    obstacles: Obstacles | None = None
    helper: Helper | None = None

    # ------------------------------------------------------------------ derived contexts
    def near(self, points, reach) -> Verifier:
        """The verifier for cutting near ``points`` (``(k, 3)``): the FCL gouge mesh
        tessellated at the gouge limit's density only where the surface comes within
        ``reach`` of them (:meth:`CollisionScene.band`)."""
        return replace(self, scene=self.scene.band(self.surface, self.side, points, reach))

    def for_pass(self, curve: PassCurve) -> Verifier:
        """The verifier of one pass: the gouge mesh of the band the pass can touch
        (``PASS_REACH`` radii around points of the pass curve at most
        ``PASS_BAND_SPACING`` radii apart, :func:`pass_points`)."""
        r = self.cutter.radius
        return self.near(pass_points(curve, PASS_BAND_SPACING * r), PASS_REACH * r)

    @property
    def fcl_swept_bottom(self) -> bool:
        """Whether FCL tests the swept bottom between samples (False when the gouge limit
        would need a finer mesh than the scene builds; the exact checks still run)."""
        return self.scene.has_gouge_mesh

    # -------------------------------------------------------------------------- checks
    def clear_of_part(self, matrices) -> np.ndarray:
        """Poses at which the whole cutter is provably clear of the part: ``(n,)`` bool.

        The FCL clearance mesh lies on the air side of the surface, within
        ``2 * CLEARANCE_MESH_FRACTION * r`` of it (its chordal error, then the same offset);
        a cylinder grown by ``CLEAR_MARGIN`` times that on every side that does not meet the
        mesh contains no surface point. With its tip on the tool side of the surface (a
        finite positive signed distance: not beyond a patch edge) the whole cutter is then
        in air, so its exact gouge and collision are 0.
        """
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        c = self.cutter
        grow = CLEAR_MARGIN * CLEARANCE_MESH_FRACTION * c.radius
        clear = ~self.scene.shank_hits(m, c.radius + grow, -grow, c.length + grow, c.holder, grow)
        if clear.any():
            sd, _ = self.checker.distance(m[clear, :3, 3])
            clear[clear] = np.isfinite(sd) & (sd > 0.0)
        return clear

    def exact(self, matrices, side_mask) -> PoseChecks:
        """The exact narrow phase at poses ``(n, 4, 4)``, the side measured where
        ``side_mask (n,)`` is set (:meth:`InterferenceChecker.check`); half of a large
        batch in the :attr:`helper` process when it is idle (the same numbers)."""
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        mask = np.asarray(side_mask, dtype=bool)
        if self.helper is None:
            return self.checker.check(m, side_mask=mask)
        near, far = self.helper.split(self.checker, "check", {"matrices": m, "side_mask": mask})
        return near if far is None else PoseChecks.concatenate([near, far])

    def begin(self, fn, *args, here: bool = False):
        """``fn(*args)`` for the :attr:`helper` process to take as soon as it is idle,
        beside what this process does next, else done here when the result is due
        (:meth:`Helper.offer`; with ``here`` or no helper: here, then): an object whose
        ``result()`` returns it. For work whose inputs pickle (a poly-line's fitness; a
        pass's approach and retract, with a copy of a verifier whose FCL objects the
        worker builds again)."""
        if self.helper is None or here:
            return Here(lambda: fn(*args))
        return self.helper.offer(fn, *args)

    def intrusion(self, matrices, shank) -> PoseChecks:
        """How deep the scene's surface points lie inside the cutter at poses
        ``(n, 4, 4)`` (the whole tool where ``shank (n,)``, else its bottom slab;
        :meth:`CollisionScene.intrusion`), as checks; split with the :attr:`helper` as
        :meth:`exact` is."""
        m = np.asarray(matrices, dtype=float).reshape(-1, 4, 4)
        shank = np.asarray(shank, dtype=bool)
        c = self.cutter
        if self.helper is None:
            return PoseChecks(*self.scene.intrusion(m, c.radius, c.length, shank, c.holder))
        near, far = self.helper.split(self.scene.samples, "intrusion",
                                      {"matrices": m, "shank": shank}, radius=c.radius,
                                      length=c.length, holder=c.holder)
        parts = [near] if far is None else [near, far]
        return PoseChecks(*(np.concatenate(f) for f in zip(*parts, strict=True)))

    def check_matrices(self, matrices) -> PoseChecks:
        """Exact gouge and collision at poses ``(n, 4, 4)``, the side measured where the
        FCL clearance mesh touches the shank."""
        c = self.cutter
        side = self.scene.shank_hits(matrices, c.radius, self.checker.side_z_min, c.length,
                                     c.holder)
        out = self.exact(matrices, side)
        if self.obstacles is not None:
            out = out.with_obstacle(self.obstacles.depth(matrices, c, self.limits.obstacle_margin)[0])
        return out

    def check_postures(self, curve: PassCurve, w, lead, tilt):
        """Poses (Eq. 10) and exact gouge / collision depths of postures at CC points ``C(w)``.

        Parameters
        ----------
        curve : PassCurve
        w : (m,) array_like
            Running parameters of the CC points.
        lead, tilt : (m,) or scalar, degrees

        Returns
        -------
        poses : (m, 8) ndarray
            Unit dual quaternions.
        gouge, collision : (m,) ndarray
            Depths in model units (0 where clear); ``collision`` is ``inf`` where the tool
            touches an obstacle (never admissible).
        """
        origin, rot = local_frames(curve, np.atleast_1d(np.asarray(w, dtype=float)))
        poses = cutter_poses(origin, rot, lead, tilt, self.cutter.radius)
        res = self.check_matrices(dqm.dq_to_matrix(poses))
        return poses, res.gouge, np.where(res.obstacle > 0.0, np.inf, res.collision)

    def check_poses(self, pose_at, x, limits: Limits | None = None, prove_clear: bool = False,
                    between: bool = True, known: PoseChecks | None = None):
        """Gouge and collision along a path, refined where FCL flags
        (:func:`camkit.verify.motion_check.check_poses`); ``limits`` default: the
        verifier's; ``prove_clear`` for moves away from the surface; ``between=False`` for
        the samples only, whose checks ``known`` passes on to the full check."""
        return mc.check_poses(self, pose_at, x, limits or self.limits, prove_clear, between, known)

    def move_intrusion(self, pose_at, s, tips, reach: float, limits: Limits | None = None):
        """How deep a non-cutting move (approach, retract, rapid) puts the cutter into the
        part: the poses ``pose_at(s)`` checked on the band of the points ``tips (k, 3)``
        along it (:meth:`near`), proven clear by FCL where they are (``prove_clear``).

        Returns
        -------
        samples : int
            Poses checked (refinements included).
        depth : float
            Deepest gouge or collision; ``inf`` where the tool touches an obstacle.
        at : float
            Move parameter of the deepest pose.
        """
        x, checks, _ = self.near(tips, reach).check_poses(pose_at, s, limits, prove_clear=True)
        depth = np.maximum(checks.gouge, checks.collision)
        depth = np.where(checks.obstacle > 0.0, np.inf, depth)  # an obstacle: never admissible
        k = int(np.argmax(depth))
        return len(x), float(depth[k]), float(x[k])

    def verify_motion(self, motion: RationalMotion, curve: PassCurve, w_knots,
                      samples_per_segment: int, limits: Limits | None = None,
                      ahead=None, goto_tolerance: float = 0.0) -> MotionCheck:
        """Check a rational motion of one pass along its whole length
        (:func:`camkit.verify.motion_check.verify_motion`; ``ahead(motion, check)`` once
        its samples pass; with ``goto_tolerance`` also at the parameters it is written at,
        its GOTOs for that tolerance and their midpoints)."""
        return mc.verify_motion(self, motion, curve, w_knots, limits or self.limits,
                                samples_per_segment, ahead, goto_tolerance)

    def verify_polyline(self, tips, axes, curve: PassCurve, samples_per_move: int,
                        fitness_samples: int, limits: Limits | None = None,
                        rim_grow: float = 0.0, spins=None) -> MotionCheck:
        """Check a machine's GOTO path (:func:`camkit.verify.motion_check.verify_polyline`;
        ``spins``: where the cutter frame's ``x`` points at the GOTOs)."""
        return mc.verify_polyline(self, tips, axes, curve, limits or self.limits,
                                  samples_per_move, fitness_samples, rim_grow, spins)

    def begin_polyline(self, tips, axes, curve: PassCurve, samples_per_move: int,
                       fitness_samples: int, limits: Limits | None = None,
                       rim_grow: float = 0.0, spins=None):
        """:meth:`verify_polyline` begun before it is due: its fitness offered to the
        :attr:`helper` process (:func:`~camkit.verify.motion_check.begin_polyline`); the
        result's ``result()`` is the check (its pose checks done here then, splitting
        their batches with the worker while it is idle)."""
        return mc.begin_polyline(self, tips, axes, curve, limits or self.limits,
                                 samples_per_move, fitness_samples, rim_grow, spins)

    def verify_path(self, pose_at, tips, curve: PassCurve, samples_per_move: int,
                    fitness_samples: int, limits: Limits | None = None,
                    rim_grow: float = 0.0) -> MotionCheck:
        """Check a machine's path of moves between blocks as it interpolates them
        (:func:`camkit.verify.motion_check.verify_path`)."""
        return mc.verify_path(self, pose_at, tips, curve, limits or self.limits,
                              samples_per_move, fitness_samples, rim_grow)

    def certify(self, motion: RationalMotion, resolution: float | None = None):
        """A guaranteed bound on the gouge and collision of ``motion`` over its whole
        continuous course, against the limit ``limits.gouge``
        (:func:`camkit.verify.certificate.certify_motion`).

        Returns
        -------
        Certificate
        """
        from camkit.verify.certificate import certify_motion

        return certify_motion(motion, self.surface, self.cutter, self.side, self.limits.gouge,
                              z_split=self.checker.side_z_min, resolution=resolution,
                              distance=self.checker.distance)

    def certify_in(self, motion: RationalMotion, resolution: float | None = None):
        """:meth:`certify` as a task of the :attr:`helper` process: a
        ``concurrent.futures.Future`` of the same :class:`Certificate` (the certificate
        itself when the pool is broken: computed here). The task gets this
        verifier without its FCL objects (they cannot be pickled; the certificate needs
        none of them) and without the helper."""
        try:
            return self.helper.submit(_certify, replace(self, scene=None, obstacles=None,
                                                        helper=None), motion, resolution)
        except Exception:  # noqa: BLE001 - a broken pool: here, at once
            return self.certify(motion, resolution)


def _certify(verifier: Verifier, motion, resolution):
    """:meth:`Verifier.certify` in a worker process (:meth:`Verifier.certify_in`)."""
    return verifier.certify(motion, resolution)


def pass_points(curve: PassCurve, spacing: float) -> np.ndarray:
    """Points of ``curve`` no farther apart than ``spacing`` (model units): ``(k, 3)``.

    Starts from ``PASS_BAND_POINTS`` points evenly in the parameter and halves every
    interval whose chord is longer than ``spacing`` (a strongly non-uniform
    parametrisation crowds most of the length into a few intervals).
    """
    w = np.linspace(*curve.domain, PASS_BAND_POINTS)
    pts = curve.points(w)
    for _ in range(PASS_POINTS_MAX_HALVINGS):
        long = np.flatnonzero(np.linalg.norm(np.diff(pts, axis=0), axis=1) > spacing)
        if long.size == 0:
            break
        mid = 0.5 * (w[long] + w[long + 1])
        w = np.insert(w, long + 1, mid)
        pts = np.insert(pts, long + 1, curve.points(mid), axis=0)
    return pts


def build_verifier(surface: Surface, cutter: FlatEndCutter, limits: Limits,
                   tool_side: str = OPERATION_DEFAULTS["tool_side"],
                   obstacles: Obstacles | None = None) -> Verifier:
    """The verifier of a surface, a cutter and limits: the FCL clearance scene of the
    whole surface and the exact checker with rim samples fine enough for ``limits.gouge``.
    The fine gouge mesh is tessellated per band (:meth:`Verifier.near`,
    :meth:`Verifier.for_pass`), only where a pass or move can reach.

    Parameters
    ----------
    surface : Surface
    cutter : FlatEndCutter
    limits : Limits
    tool_side : str
        One of :data:`camkit.options.TOOL_SIDES`.
    obstacles : Obstacles, optional
        Meshes the tool (cutter and holder, ``cutter.holder``) must never touch.

    Returns
    -------
    Verifier
    """
    side = tool_side_sign(surface, tool_side)
    scene = CollisionScene.build(surface, side, limits.gouge, cutter.radius, fine=False)
    checker = InterferenceChecker(SurfaceDistance(surface, side), cutter,
                                  InterferenceChecker.rim_points_for(cutter.radius, limits.gouge))
    return Verifier(surface, side, cutter, limits, checker, scene, obstacles)
