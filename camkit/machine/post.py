"""From verified machine passes to a whole G-code program: C continued from pass to
pass, the approach and retract points, the rapids between passes checked as the machine
moves them, and the figures of ``summary.json``'s ``machine`` record."""
from __future__ import annotations

import numpy as np

from camkit.errors import InfeasibleError
from camkit.machine.joints import LIMIT_SLACK
from camkit.machine.kinematics import Machine, inverse
from camkit.machine.program import interpolate
from camkit.motion.linear import pose_matrices
from camkit.post.gcode import GcodePass, block_times
from camkit.verify.motion_check import Limits

__all__ = ["program_passes", "check_rapids", "machine_summary", "RAPID_SPACING",
           "RAPID_TURN_DEG", "RAPID_PRESAMPLES"]

#: Largest tip travel between the checked samples of a rapid, in cutter radii.
RAPID_SPACING = 0.25
#: Largest turn of the tool axis (degrees) between the checked samples of a rapid.
RAPID_TURN_DEG = 1.0
#: Samples of a rapid used to measure its tip path and turn before it is sampled.
RAPID_PRESAMPLES = 256


def _within(values, lim):
    return lim is None or bool(np.all((values >= lim[0] - LIMIT_SLACK) & (values <= lim[1] + LIMIT_SLACK)))


def program_passes(outcomes, machine: Machine, clearance: float) -> list[GcodePass]:
    """The passes of the program with C continued: each pass's C turned by whole turns
    to start next to where the previous one ended (when the C limits allow it), and the
    approach / retract points ``clearance`` up the first / last tool axis.

    Raises
    ------
    InfeasibleError
        An approach or retract point outside the linear limits.
    """
    out, prev_c = [], None
    for i, o in enumerate(outcomes):
        mp = o.machine
        j = mp.joints.copy()
        if prev_c is not None:
            shift = 360.0 * np.round((prev_c - j[0, 4]) / 360.0)
            if _within(j[:, 4] + shift, machine.limits.get("c")):
                j[:, 4] += shift
        ends = []
        for name, tip, axis, rot in (("approach", mp.tips[0], mp.axes[0], j[0, 3:]),
                                     ("retract", mp.tips[-1], mp.axes[-1], j[-1, 3:])):
            q = inverse(machine, (tip + clearance * axis)[None], rot[None])[0]
            for k, a in enumerate(machine.axes[:3]):
                if not _within(q[k], machine.limits.get(a)):
                    lo, hi = machine.limits[a]
                    raise InfeasibleError(
                        f"machine.limits.{a}: the {name} point of pass {i} needs {a} = {q[k]:.6g}, "
                        f"outside [{lo:g}, {hi:g}]; change output.rapid_clearance")
            ends.append(q)
        r = o.result
        out.append(GcodePass(f"{i}: {r.direction}={r.at:g}", ends[0], j, ends[1]))
        prev_c = j[-1, 4]
    return out


def _rapid_samples(machine, model, ja, jb, radius):
    """Parameters in ``[0, 1]`` of a rapid's checked samples: tip travel and axis turn
    between consecutive samples at most ``RAPID_SPACING r`` and ``RAPID_TURN_DEG``."""
    s = np.linspace(0.0, 1.0, RAPID_PRESAMPLES + 1)
    tips, axes = interpolate(machine, model, np.stack([ja, jb]), s)
    travel = np.linalg.norm(np.diff(tips, axis=0), axis=1).sum()
    turn = np.degrees(np.arccos(np.clip(np.sum(axes[1:] * axes[:-1], axis=1), -1, 1))).sum()
    n = int(np.ceil(max(travel / (RAPID_SPACING * radius), turn / RAPID_TURN_DEG, 1.0)))
    return np.linspace(0.0, 1.0, n + 1)


def check_rapids(passes, machine: Machine, model: str, verifier, limits: Limits,
                 reach: float) -> dict:
    """Check the rapids between passes as the machine moves them (the approach and
    retract, along the tool axis at fixed rotary angles, are straight in both models and
    checked with the APT path's links).

    Raises
    ------
    InfeasibleError
        Naming the rapid that would cut into the part.
    """
    worst, samples = 0.0, 0
    r = verifier.cutter.radius
    for i in range(len(passes) - 1):
        ja, jb = passes[i].retract, passes[i + 1].approach
        s = _rapid_samples(machine, model, ja, jb, r)
        tips, _ = interpolate(machine, model, np.stack([ja, jb]), s)

        def pose_at(si, ja=ja, jb=jb):
            t, a = interpolate(machine, model, np.stack([ja, jb]), si)
            return pose_matrices(t, a)

        n, depth, at = verifier.move_intrusion(pose_at, s, tips, reach, limits)
        samples += n
        worst = max(worst, depth)
        if depth > limits.gouge:
            raise InfeasibleError(
                f"the rapid from pass {i} to pass {i + 1} in toolpath.ngc, as the machine "
                f"moves it ({model} interpolation), would cut into the part by {depth:.4g} "
                f"(at {100 * at:.0f}% of the move); raise output.rapid_clearance")
    return {"moves": max(0, len(passes) - 1), "samples": samples, "max_intrusion": worst}


def machine_summary(passes, outcomes, machine: Machine, dialect: str, feedrate: float,
                    rapids: dict) -> dict:
    """The ``machine`` record of ``summary.json``, measured on the program's blocks.

    ``machining_time_s`` is the time of the feed moves (plunge and cutting) at the G93
    feeds written; rapids are left out (their speed is the machine's). Rotary travel
    sums ``|d angle|`` over every move of the program, rapids included.
    """
    t_total, limited, demanded, n_blocks = 0.0, 0, 0.0, 0
    seq = []
    for p in passes:
        feed_seq = np.vstack([p.approach[None], p.blocks])
        t, lim, dem = block_times(machine, feed_seq, feedrate)
        t_total += float(t.sum())
        limited += int(np.count_nonzero(lim))
        demanded = max(demanded, float(dem.max(initial=0.0)))
        n_blocks += len(p.blocks) + 2
        seq += [p.approach[None], p.blocks, p.retract[None]]
    j = np.vstack(seq)
    travel = np.abs(np.diff(j[:, 3:], axis=0)).sum(axis=0)
    tilt, c = machine.axes[3], machine.axes[4]
    return {
        "kinematics": machine.kinematics, "gcode": dialect, "blocks": n_blocks,
        "machining_time_s": 60.0 * t_total,
        "rotary_travel_deg": {tilt: float(travel[0]), c: float(travel[1])},
        "max_rotary_speed_demanded_deg_min": demanded,
        "max_rotary_speed_deg_min": machine.max_rotary_speed,
        "feed_limited_blocks": limited,
        "rapids": rapids,
        "passes": [{
            "blocks": int(len(o.machine.joints)), "added_blocks": int(o.machine.added),
            "interpolation_deviation": o.machine.deviation,
            "interpolation_deviation_unsubdivided": o.machine.deviation_unsubdivided,
            "max_gouge": o.machine.check.max_gouge,
            "max_deviation": o.machine.check.max_deviation,
            "collisions": o.machine.check.collisions,
            "samples_checked": int(len(o.machine.check.x)),
            "joint_range": {a: [float(o.machine.joints[:, k].min()), float(o.machine.joints[:, k].max())]
                            for k, a in enumerate(machine.axes)},
        } for o in outcomes],
    }
