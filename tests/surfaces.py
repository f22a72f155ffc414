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
