"""Machine kinematics (LinuxCNC conventions) and the joint solver."""
from __future__ import annotations

import numpy as np
import pytest

from camkit.errors import InfeasibleError
from camkit.machine.joints import solve_joints
from camkit.machine.kinematics import Machine, forward, inverse, rotary_angles, tool_axis

MACHINES = [
    Machine("xyzac-trt", rot_point=(1.5, -2.0, 3.0), offset=(0.0, 20.0, 10.0)),
    Machine("xyzbc-trt", rot_point=(-4.0, 2.5, 1.0), offset=(15.0, 0.0, 10.0)),
    Machine("5axiskins", pivot_length=120.0),
]


def _random_joints(rng, n):
    return np.column_stack([rng.uniform(-100, 100, (n, 3)), rng.uniform(-89, 89, n),
                            rng.uniform(-400, 400, n)])


def test_xyzac_matches_linuxcnc_sim_data_point():
    """LinuxCNC's own switchkins test (xyzac-trt sim, y-offset 20, z-offset 10): joints
    X10 Y0 Z2 A0 C90 are the work point (0, -10, 2)."""
    m = Machine("xyzac-trt", offset=(0.0, 20.0, 10.0))
    tip, axis = forward(m, [[10.0, 0.0, 2.0, 0.0, 90.0]])
    assert np.allclose(tip, [[0.0, -10.0, 2.0]], atol=1e-12)
    assert np.allclose(axis, [[0.0, 0.0, 1.0]], atol=1e-15)


@pytest.mark.parametrize("m", MACHINES, ids=lambda m: m.kinematics)
def test_forward_is_rigid_and_axis_is_the_spindle(m):
    """Independent route to the axis: for fixed rotary angles the forward map is a rigid
    motion of (X, Y, Z); on the table machines the tool axis is its image of machine +Z,
    on the head the direction from the tip to the pivot."""
    rng = np.random.default_rng(1)
    j = _random_joints(rng, 40)
    tip, axis = forward(m, j)
    h = 1e-3
    for col in range(3):
        jj = j.copy()
        jj[:, col] += h
        d = (forward(m, jj)[0] - tip) / h
        assert np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-9)   # rigid: unit columns
        if m.kinematics != "5axiskins" and col == 2:
            assert np.allclose(d, axis, atol=1e-9)
    if m.kinematics == "5axiskins":
        pivot = j[:, :3] + [0.0, 0.0, m.pivot_length]
        assert np.allclose((pivot - tip) / m.pivot_length, axis, atol=1e-12)
    assert np.allclose(np.linalg.norm(axis, axis=1), 1.0)


@pytest.mark.parametrize("m", MACHINES, ids=lambda m: m.kinematics)
def test_inverse_both_branches_round_trip(m):
    rng = np.random.default_rng(2)
    tip, axis = forward(m, _random_joints(rng, 200))
    for br in rotary_angles(m, axis):
        assert np.allclose(tool_axis(m, br[:, 0], br[:, 1]), axis, atol=1e-12)
        t2, a2 = forward(m, inverse(m, tip, br))
        assert np.abs(t2 - tip).max() < 1e-10 and np.abs(a2 - axis).max() < 1e-12


def _circling(n, turns, tilt_deg, m):
    """Axes circling the C axis ``turns`` times at ``tilt_deg``, tips on a line."""
    phi = np.linspace(0.0, 2 * np.pi * turns, n)
    st, ct = np.sin(np.radians(tilt_deg)), np.cos(np.radians(tilt_deg))
    axes = np.column_stack([st * np.cos(phi), st * np.sin(phi), np.full(n, ct)])
    tips = np.column_stack([np.linspace(0, 10, n), np.zeros(n), np.zeros(n)])
    return tips, axes


@pytest.mark.parametrize("m", MACHINES, ids=lambda m: m.kinematics)
def test_c_is_unwound_and_follows_the_axis(m):
    tips, axes = _circling(361, 3, 30.0, m)
    j = solve_joints(m, tips, axes)
    t2, a2 = forward(m, j)
    assert np.abs(t2 - tips).max() < 1e-9 and np.abs(a2 - axes).max() < 1e-12
    dc = np.diff(j[:, 4])
    assert np.abs(dc).max() < 5.0                      # no 360-degree jumps
    assert abs(j[-1, 4] - j[0, 4]) == pytest.approx(3 * 360.0, abs=1e-6)
    assert np.all(np.abs(j[:, 3]) == pytest.approx(30.0))


def test_branch_is_chosen_by_the_limits():
    free = Machine("xyzac-trt")
    tips, axes = _circling(50, 0.25, 40.0, free)
    for lim, sign in (((-5.0, 95.0), 1.0), ((-95.0, 5.0), -1.0)):
        m = Machine("xyzac-trt", limits={"a": lim})
        j = solve_joints(m, tips, axes)
        assert np.all(np.sign(j[:, 3]) == sign)
        assert np.abs(forward(m, j)[1] - axes).max() < 1e-12


def test_pole_holds_c():
    m = Machine("xyzac-trt")
    n = 41
    s = np.linspace(-1.0, 1.0, n)
    axes = np.column_stack([np.zeros(n), 0.3 * s, np.ones(n)])   # passes through +Z
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    tips = np.column_stack([s, np.zeros(n), np.zeros(n)])
    j = solve_joints(m, tips, axes)
    assert np.all(np.isfinite(j))
    k = n // 2
    assert j[k, 3] == pytest.approx(0.0, abs=1e-12) and j[k, 4] == j[k - 1, 4]
    t2, a2 = forward(m, j)
    assert np.abs(t2 - tips).max() < 1e-9 and np.abs(a2 - axes).max() < 1e-12


def test_unreachable_pose_names_the_axis():
    m = Machine("xyzac-trt", limits={"a": (-5.0, 20.0)})
    tips, axes = _circling(10, 0.1, 40.0, m)
    with pytest.raises(InfeasibleError, match=r"machine\.limits\.a: pass 3 GOTO 0 .* a = 40 outside"):
        solve_joints(m, tips, axes, label="pass 3 GOTO")
    m = Machine("xyzac-trt", limits={"x": (-1.0, 1.0)})
    with pytest.raises(InfeasibleError, match=r"machine\.limits\.x: pose \d+"):
        solve_joints(m, tips * 10, axes)


def test_c_limits_are_not_met_by_a_jump():
    """A path whose C would leave its limits mid-way is out of reach (C may not turn a
    whole revolution back between two blocks)."""
    m = Machine("xyzac-trt", limits={"c": (-200.0, 200.0)})
    tips, axes = _circling(200, 1.5, 30.0, m)          # C runs over 540 degrees
    with pytest.raises(InfeasibleError, match=r"machine\.limits\.c: pose \d+ .*outside \[-200, 200\]"):
        solve_joints(m, tips, axes)
    j = solve_joints(Machine("xyzac-trt", limits={"c": (-200.0, 400.0)}), tips[:120], axes[:120])
    assert np.abs(np.diff(j[:, 4])).max() < 5.0
