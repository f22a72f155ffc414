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
from camkit.toolpath.links import per_pass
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


def program_passes(outcomes, machine: Machine, routes) -> list[GcodePass]:
    """The passes of the program with C continued: each pass's C turned by whole turns
    to start next to where the previous one ended (when the C limits allow it), and the
    waypoints of its checked approach, retract and link (``routes``, one
    :class:`~camkit.toolpath.links.PassLinks` a pass) at the rotary angles of the pass
    end they belong to (the link's approach side at the next pass's).

    Raises
    ------
    InfeasibleError
        A waypoint outside the linear limits.
    """
    out, prev_c = [], None
    joints = []
    for o in outcomes:
        j = o.machine.joints.copy()
        if prev_c is not None:
            shift = 360.0 * np.round((prev_c - j[0, 4]) / 360.0)
            if _within(j[:, 4] + shift, machine.limits.get("c")):
                j[:, 4] += shift
        joints.append(j)
        prev_c = j[-1, 4]

    def at(name, i, tips, rot):
        q = inverse(machine, np.asarray(tips, float).reshape(-1, 3),
                    np.tile(rot, (len(tips), 1)))
        for k, a in enumerate(machine.axes[:3]):
            if len(q) and not _within(q[:, k], machine.limits.get(a)):
                lo, hi = machine.limits[a]
                bad = q[np.argmax((q[:, k] < lo) | (q[:, k] > hi)), k]
                raise InfeasibleError(
                    f"machine.limits.{a}: the {name} of pass {i} needs {a} = {bad:.6g}, "
                    f"outside [{lo:g}, {hi:g}]; change output.rapid_clearance")
        return q

    for i, (o, j, link) in enumerate(zip(outcomes, joints, routes, strict=True)):
        first, last = j[0, 3:], j[-1, 3:]
        approach = at("approach", i, link.approach.tips, first)
        retract = at("retract", i, link.retract.tips, last)
        before = approach[:-1]
        if i > 0 and routes[i - 1].to_next is not None:
            prev = routes[i - 1].to_next
            # each waypoint of the link at the rotary angles of the pass end whose axis
            # it keeps (the 'safe' route rises at the previous pass's, falls at this one's)
            end_axis, start_axis = routes[i - 1].retract.axes[-1], link.approach.axes[0]
            rows = [at("link", i - 1, t[None], joints[i - 1][-1, 3:] if a @ end_axis >= a @ start_axis
                       else first) for t, a in zip(prev.tips, prev.axes, strict=True)]
            before = np.vstack(rows + [before])
        r = o.result
        f = link.retract.feed   # the lead-out: cutting blocks at the last rotary angles
        out.append(GcodePass(f"{i}: {r.direction}={r.at:g}", approach[-1],
                             np.vstack([j, retract[:f]]), retract[f],
                             before=before.reshape(-1, 5), after=retract[f + 1:].reshape(-1, 5)))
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
    """Check the rapids between passes as the machine moves them: from each retract point
    through its waypoints and the link to the next approach point, each move interpolated
    in the machine's model (the first approach and the last retract, at fixed rotary
    angles, are straight in both models and checked with the APT path's links).

    ``verifier``: one for all passes or one per pass (:func:`camkit.toolpath.links.per_pass`).

    Raises
    ------
    InfeasibleError
        Naming the rapid that would cut into the part.
    """
    worst, samples, moves = 0.0, 0, 0
    verifiers = per_pass(verifier, len(passes))
    r = verifiers[0].cutter.radius
    for i in range(len(passes) - 1):
        pair = [verifiers[i]] + ([verifiers[i + 1]] if verifiers[i + 1] is not verifiers[i] else [])
        chain = np.vstack([passes[i].retract[None], passes[i].after, passes[i + 1].before,
                           passes[i + 1].approach[None]])
        for ja, jb in zip(chain[:-1], chain[1:], strict=True):
            moves += 1
            s = _rapid_samples(machine, model, ja, jb, r)
            tips, _ = interpolate(machine, model, np.stack([ja, jb]), s)

            def pose_at(si, ja=ja, jb=jb):
                t, a = interpolate(machine, model, np.stack([ja, jb]), si)
                return pose_matrices(t, a)

            depth, at = 0.0, 0.0
            for v in pair:  # a rapid between patches: checked with both passes' verifiers
                n, d, a = v.move_intrusion(pose_at, s, tips, reach, limits)
                samples += n
                if d >= depth:
                    depth, at = d, a
            worst = max(worst, depth)
            if depth > limits.gouge:
                raise InfeasibleError(
                    f"the rapid from pass {i} to pass {i + 1} in toolpath.ngc, as the machine "
                    f"moves it ({model} interpolation), would "
                    + ("touch an obstacle (a fixture or another patch) " if np.isinf(depth)
                       else f"cut into the part by {depth:.4g} ") +
                    f"(at {100 * at:.0f}% of the move); raise output.rapid_clearance")
    return {"moves": moves, "samples": samples, "max_intrusion": worst}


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
        n_blocks += len(p.blocks) + 2 + len(p.before) + len(p.after)
        seq += [p.before, p.approach[None], p.blocks, p.retract[None], p.after]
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
