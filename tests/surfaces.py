"""Analytic test surfaces as FORMATS.md section 3 dictionaries."""
import numpy as np


def concave_cylinder(R=2.0, length=3.0, half_angle_deg=45.0):
    """A trough: the exact rational circle of radius ``R`` across ``u``, straight along ``v``.

    Its lowest line is ``y = 0, z = 0`` (at ``u = 0.5``); seen from ``+Z`` it is concave
    across the feed (curvature ``1/R``) and straight along it.
    """
    a = np.deg2rad(half_angle_deg)
    prof = [(-R * np.sin(a), R - R * np.cos(a)), (0.0, R - R / np.cos(a)), (R * np.sin(a), R - R * np.cos(a))]
    xs = [0.0, length]
    cp = [[[x, y, z] for x in xs] for (y, z) in prof]
    w = [[1.0, 1.0], [np.cos(a), np.cos(a)], [1.0, 1.0]]
    return {"name": "trough", "type": "nurbs", "degree": [2, 1], "control_points": cp,
            "weights": w, "knots_u": [0, 0, 0, 1, 1, 1], "knots_v": [0, 0, 1, 1]}


def saddle(scale=0.25):
    """``z = scale (x^2 - y^2)`` on ``[-1, 1]^2`` as an exact biquadratic Bezier patch."""
    b = [1.0, -1.0, 1.0]
    c = [-1.0, 0.0, 1.0]
    cp = [[[c[i], c[j], scale * (b[i] - b[j])] for j in range(3)] for i in range(3)]
    return {"name": "saddle", "type": "bezier", "degree": [2, 2], "control_points": cp}


def wavy_bspline():
    """A bicubic B-spline with non-uniform interior knots in both directions."""
    nu, nv = 7, 6
    x = np.linspace(0, 3, nu)
    y = np.linspace(0, 2.5, nv)
    cp = [[[x[i], y[j], 0.15 * np.sin(1.7 * x[i]) * np.cos(1.3 * y[j]) + 0.05 * x[i]]
           for j in range(nv)] for i in range(nu)]
    ku = [0, 0, 0, 0, 0.15, 0.45, 0.6, 1, 1, 1, 1]
    kv = [0, 0, 0, 0, 0.3, 0.7, 1, 1, 1, 1]
    return {"name": "wavy", "type": "bspline", "degree": [3, 3], "control_points": cp,
            "knots_u": ku, "knots_v": kv}


def floor_with_wall(length=2.0):
    """A flat floor (z = 0) that rises at ``x ~ 1`` into a wall leaning back over the floor."""
    prof = [(0.0, 0.0), (0.3, 0.0), (0.6, 0.0), (0.9, 0.0), (1.05, 0.0), (1.1, 0.7),
            (0.8, 1.4), (0.7, 2.0)]
    ys = [0.0, length]
    cp = [[[x, y, z] for y in ys] for (x, z) in prof]
    ku = [0, 0, 0, 0, 0.2, 0.4, 0.5, 0.7, 1, 1, 1, 1]
    return {"name": "wall", "type": "bspline", "degree": [3, 1], "control_points": cp,
            "knots_u": ku, "knots_v": [0, 0, 1, 1]}


def floor_with_rib(height=0.009, at=0.128):
    """A flat floor with a narrow rib (about 6e-3 high, 8e-3 wide) along ``v``, narrower
    than the spacing of the cutter's sample circles."""
    p = 3
    inner = np.unique(np.concatenate([np.linspace(-0.5, 0.5, 21)[1:-1], np.arange(0.100, 0.160, 0.002)]))
    inner = inner[(inner > -0.5) & (inner < 0.5)]
    ku = np.concatenate([[-0.5] * 4, inner, [0.5] * 4])
    nu = len(ku) - p - 1
    gx = np.array([ku[i + 1:i + p + 1].mean() for i in range(nu)])
    z = np.zeros(nu)
    z[np.argmin(abs(gx - at))] = height
    cp = [[[gx[i], y, z[i]] for y in (-0.8, 0.8)] for i in range(nu)]
    return {"name": "rib", "type": "bspline", "degree": [3, 1], "control_points": cp,
            "knots_u": ku.tolist(), "knots_v": [0, 0, 1, 1]}


def floor_with_far_rib(x_rib=-1.2, height=1.0, y_range=(0.6, 1.4), width=3.0, length=2.0):
    """A bicubic floor with a thin tall rib along ``y`` at ``x = x_rib``: far outside a
    pass at ``x = 0``'s band (2.5 cutter radii) but within reach of a steeply tilted
    cutter's shank."""
    p = 3
    ur = (x_rib + width / 2) / width
    inner = np.unique(np.concatenate([np.linspace(0, 1, 31)[1:-1], ur + 0.002 * np.arange(-15, 16)]))
    ku = np.concatenate([[0] * 4, inner[(inner > 0) & (inner < 1)], [1] * 4])
    kv = np.concatenate([[0] * 4, np.linspace(0, 1, 21)[1:-1], [1] * 4])
    gx = np.array([ku[i + 1:i + p + 1].mean() for i in range(len(ku) - p - 1)])
    gy = np.array([kv[j + 1:j + p + 1].mean() for j in range(len(kv) - p - 1)])
    z = np.zeros((len(gx), len(gy)))
    y = gy * length
    z[np.argmin(abs(gx - ur)), (y >= y_range[0]) & (y <= y_range[1])] = height
    cp = [[[gx[a] * width - width / 2, y[b], z[a, b]] for b in range(len(gy))] for a in range(len(gx))]
    return {"name": "far_rib", "type": "bspline", "degree": [3, 3], "control_points": cp,
            "knots_u": ku.tolist(), "knots_v": kv.tolist()}


def crowded_floor_with_rib(crowd=0.998, rib_y=1.5, rib_height=0.009, rib_x=(0.05, 0.3)):
    """A bilinear floor whose ``v`` parametrisation crowds 98 % of the length into the
    last 0.2 % of the domain, with a low cross rib there: a pass band built from points
    evenly spaced in the parameter misses it."""
    y0, length, width = 0.05, 3.0, 3.0
    ys_b = np.unique(np.round(np.concatenate([np.arange(y0, length + 1e-9, 0.05),
                                              [rib_y - 0.004, rib_y, rib_y + 0.004]]), 9))
    ys = np.concatenate([np.linspace(0, y0, 6), ys_b[1:]])
    vs = np.concatenate([np.linspace(0, crowd, 6), (crowd + (ys_b - y0) / (length - y0) * (1 - crowd))[1:]])
    xs = np.unique(np.round(np.concatenate([np.linspace(-width / 2, width / 2, 31),
                                            [rib_x[0] - 0.05, rib_x[0], rib_x[1], rib_x[1] + 0.05]]), 9))
    us = (xs + width / 2) / width
    cp = [[[float(x), float(y), rib_height if (abs(y - rib_y) < 1e-12 and rib_x[0] - 1e-12 <= x
                                               <= rib_x[1] + 1e-12) else 0.0] for y in ys] for x in xs]
    return {"name": "crowded", "type": "bspline", "degree": [1, 1], "control_points": cp,
            "knots_u": [0.0, *us.tolist(), 1.0], "knots_v": [0.0, *vs.tolist(), 1.0]}


def convex_cone(r0=0.5, r1=2.0, length=2.0, half_angle_deg=30.0):
    """The top of a cone about the x axis: exact rational circles of radius ``r0`` (at
    ``x = 0``) to ``r1`` (at ``x = length``) across ``u``, straight along ``v``.

    Seen from ``+Z`` it is convex across the feed with curvature ``1 / r(x)``, which
    changes along a pass (``r`` linear in ``x``): the iso-scallop case.
    """
    a = np.deg2rad(half_angle_deg)

    def prof(r):
        return [(-r * np.sin(a), r * np.cos(a)), (0.0, r / np.cos(a)), (r * np.sin(a), r * np.cos(a))]

    ends = [(0.0, prof(r0)), (length, prof(r1))]
    cp = [[[x, pr[i][0], pr[i][1]] for x, pr in ends] for i in range(3)]
    w = [[1.0, 1.0], [np.cos(a), np.cos(a)], [1.0, 1.0]]
    return {"name": "cone", "type": "nurbs", "degree": [2, 1], "control_points": cp,
            "weights": w, "knots_u": [0, 0, 0, 1, 1, 1], "knots_v": [0, 0, 1, 1]}
