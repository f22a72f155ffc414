"""Pass curves, local frames at CC points and the cutter frame of Eq. (10).

Local frame (paper Fig. 3, FORMATS.md section 1): ``X_L`` the unit tangent of the
cutting direction, ``Z_L`` the unit surface normal on the tool side,
``Y_L = Z_L x X_L``. The cutter frame is the local frame rotated by the lead ``lambda``
about ``Y_L``, then by the tilt ``omega`` about ``Z_L``, then translated by ``-r`` along
its own x axis (Eq. 10), so that the CC point is the cutter-frame rim point ``(r, 0, 0)``
and, for ``omega = 0``, the tool axis is ``sin(lambda) X_L + cos(lambda) Z_L``.

Both rotations are about axes of the *local* frame (the tilt turns the leaning cutter
about the surface normal through the CC point), so the rotation is
``R_Z(omega) R_Y(lambda)`` and the dual-quaternion product reads::

    q^ = q^_trLG . q^_r(omega) . q^_r(lambda) . q^_t(-r)

The paper prints the middle factors as ``q^_r(lambda) . q^_r(omega)``; read with the
usual product (right factor applied first) that would spin the cutter about its own axis
and, for ``omega != 0``, put the lowest rim point ``r sin(lambda) (1 - cos(omega))``
below the CC point, gouging even a plane. The order above keeps the CC point the lowest
point of the bottom for every ``omega`` and gives the effective cutting radius
``r cos^2(omega) / sin(lambda)`` of MOTION_MATH.md section 5 (both tested).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from camkit import options
from camkit.geometry import dualquat as dqm
from camkit.geometry.surface import Surface

__all__ = ["PassCurve", "AcrossCurve", "tool_side_sign", "local_frames", "cutter_poses",
           "TOOL_SIDES", "ACROSS_DEGREE"]

#: Re-exported from :mod:`camkit.options`.
TOOL_SIDES = options.TOOL_SIDES

#: Samples per direction of the grid that decides ``tool_side: auto``.
AUTO_SIDE_GRID = 21


def tool_side_sign(surface, tool_side=options.OPERATION_DEFAULTS["tool_side"]):
    """``+1`` if the tool is on the side of ``Su x Sv``, ``-1`` if on the other side.

    ``auto``: the side the normals face when turned toward ``+Z`` on average
    (FORMATS.md section 4), taken over a ``AUTO_SIDE_GRID`` square grid of the domain.
    """
    if tool_side == "+normal":
        return 1.0
    if tool_side == "-normal":
        return -1.0
    (u0, u1), (v0, v1) = surface.domain
    u, v = np.meshgrid(np.linspace(u0, u1, AUTO_SIDE_GRID), np.linspace(v0, v1, AUTO_SIDE_GRID),
                       indexing="ij")
    return 1.0 if np.mean(surface.normal(u, v)[..., 2]) >= 0 else -1.0


#: Degree of the B-spline of an iso-scallop pass (:class:`AcrossCurve`).
ACROSS_DEGREE = 3


@dataclass(frozen=True, eq=False)
class AcrossCurve:
    """The fixed parameter of a curved pass as a function of the running surface
    parameter: ``p = g(s)``, a B-spline of degree ``ACROSS_DEGREE``; the pass is the
    curve ``(u, v) = (g(s), s)`` (direction ``v``) or ``(s, g(s))`` (direction ``u``) in
    the parameter plane, itself a B-spline curve there.

    Attributes
    ----------
    knots : (n + degree + 1,) ndarray
        Clamped knot vector over the running parameter's domain.
    coefficients : (n,) ndarray
        Control values of ``g``.
    span : (float, float) or None
        The running range the pass is cut over (None: the whole domain); a pass trimmed
        where it runs onto the region's far edge, which a pass of its own cuts.
    """

    knots: np.ndarray
    coefficients: np.ndarray
    span: tuple[float, float] | None = None

    @classmethod
    def constant(cls, value, domain, spans):
        """``g = value`` on ``domain`` with ``spans`` equal knot spans."""
        lo, hi = domain
        k = ACROSS_DEGREE
        inner = np.linspace(lo, hi, spans + 1)
        knots = np.concatenate([np.full(k, lo), inner, np.full(k, hi)])
        return cls(knots, np.full(spans + k, float(value)))

    def __call__(self, s, nu=0):
        """``g`` (or its ``nu``-th derivative) at running parameters ``s (...)``."""
        from scipy.interpolate import BSpline  # lazy: scipy only where passes are curved
        s = np.asarray(s, dtype=float)
        spline = BSpline(self.knots, self.coefficients, ACROSS_DEGREE, extrapolate=False)
        lo, hi = self.knots[0], self.knots[-1]
        return spline(np.clip(s, lo, hi), nu=nu)

    def with_coefficients(self, c, span=None) -> AcrossCurve:
        return AcrossCurve(self.knots, np.asarray(c, dtype=float), span)

    @property
    def is_constant(self) -> bool:
        return bool(np.ptp(self.coefficients) == 0.0)

    def as_dict(self) -> dict:
        """``{degree, knots, coefficients}`` (``summary.json``)."""
        return {"degree": ACROSS_DEGREE, "knots": [float(x) for x in self.knots],
                "coefficients": [float(x) for x in self.coefficients],
                "span": None if self.span is None else [float(x) for x in self.span]}


@dataclass(frozen=True, eq=False)
class PassCurve:
    """The iso-parametric pass ``S(at, w)`` (direction ``v``) or ``S(w, at)`` (direction
    ``u``); with ``across`` the curved pass ``S(g(w), w)`` or ``S(w, g(w))`` (an
    iso-scallop pass, :class:`AcrossCurve`; ``at`` then only its label, the mean control
    value), or a piece of either over the ``span`` of its ``across``.

    ``w`` is the running parameter; the cutting direction is increasing ``w``. With
    ``reverse`` the pass is cut the other way: the running parameter ``w`` stands for
    the surface parameter ``lo + hi - w`` (``(lo, hi)`` its domain), so that everything
    downstream (CC points, frames, the lead in the feed direction) still runs with
    increasing ``w``.
    """

    surface: Surface
    direction: str
    at: float
    side: float
    reverse: bool = False
    across: AcrossCurve | None = None

    @property
    def label(self) -> str:
        """``v=0.3`` (iso-parametric) or ``v~0.3`` (curved; ``at`` its label), with the
        running range of a piece: ``v=0.3 [0.1, 0.6]``."""
        curved = self.across is not None and not self.across.is_constant
        piece = ("" if self.across is None or self.across.span is None else
                 f" [{self.across.span[0]:.4g}, {self.across.span[1]:.4g}]")
        return f"{self.direction}{'~' if curved else '='}{self.at:g}{piece}"

    @property
    def surface_domain(self) -> tuple[float, float]:
        """The surface's whole domain along the pass."""
        (u0, u1), (v0, v1) = self.surface.domain
        return (v0, v1) if self.direction == "v" else (u0, u1)

    @property
    def domain(self) -> tuple[float, float]:
        """The running range cut: the ``span`` of a piece, else :attr:`surface_domain`."""
        if self.across is not None and self.across.span is not None:
            return self.across.span
        return self.surface_domain

    def surface_parameter(self, w):
        """The surface parameter along the pass of running parameters ``w (...)``."""
        w = np.asarray(w, dtype=float)
        if self.reverse:
            lo, hi = self.domain
            return (lo + hi) - w
        return w

    def uv(self, w):
        """Surface parameters ``(..., 2)`` of running parameters ``w (...)``."""
        w = self.surface_parameter(w)
        fixed = np.full_like(w, self.at) if self.across is None else self.across(w)
        return np.stack([fixed, w] if self.direction == "v" else [w, fixed], axis=-1)

    def derivatives(self, w, order=2):
        """Point, first and second derivative along ``w`` and the tool-side unit normal.

        Returns
        -------
        point, dw, dww, normal : (..., 3) ndarray
        """
        uv = self.uv(w)
        d = self.surface.derivatives(uv[..., 0], uv[..., 1], order=max(order, 1))
        if self.across is None:
            if self.direction == "v":
                dw, dww = d.sv, d.svv
            else:
                dw, dww = d.su, d.suu
        else:  # the chain rule on S(g(s), s) (or S(s, g(s))), s the surface parameter
            s = self.surface_parameter(w)
            g1, g2 = self.across(s, 1)[..., None], self.across(s, 2)[..., None]
            if self.direction == "v":
                s_p, s_w, s_pp, s_ww = d.su, d.sv, d.suu, d.svv
            else:
                s_p, s_w, s_pp, s_ww = d.sv, d.su, d.svv, d.suu
            dw = s_w + g1 * s_p
            dww = (s_ww + 2.0 * g1 * d.suv + g1 * g1 * s_pp + g2 * s_p) if order >= 2 else None
        if self.reverse:  # d/dw of S(lo + hi - w): the first derivative turns, the second not
            dw = -dw
        normal = self.side * self.surface.normal(uv[..., 0], uv[..., 1])
        return d.point, dw, dww, normal

    def points(self, w):
        uv = self.uv(w)
        return self.surface.evaluate(uv[..., 0], uv[..., 1])

    def feed_curvature(self, w):
        """Normal curvature along the feed, signed toward the tool side: ``(...)``.

        ``kappa_n = (S_ww . n) / |S_w|^2``, positive where the surface is concave as seen
        from the tool (it bends toward the cutter).
        """
        _, dw, dww, n = self.derivatives(w)
        return np.sum(dww * n, axis=-1) / np.sum(dw * dw, axis=-1)

    def closest_parameter(self, points, w_seed):
        """Running parameter of the curve point nearest each of ``points (n, 3)``.

        Newton on ``f(w) = (C(w) - p) . C'(w)`` from the seeds ``w_seed (n,)``, clamped to
        the domain; ``NEWTON_STEPS`` iterations are plenty from a seed on the same span.
        """
        w = np.clip(np.asarray(w_seed, dtype=float), *self.domain)
        p = np.asarray(points, dtype=float)
        for _ in range(NEWTON_STEPS):
            c, dw, dww, _ = self.derivatives(w)
            f = np.sum((c - p) * dw, axis=-1)
            df = np.sum(dw * dw, axis=-1) + np.sum((c - p) * dww, axis=-1)
            step = np.where(df > 0, f / np.where(df > 0, df, 1.0), 0.0)
            w = np.clip(w - step, *self.domain)
        return w


#: Newton iterations of :meth:`PassCurve.closest_parameter`.
NEWTON_STEPS = 12


def local_frames(curve: PassCurve, w):
    """Local frames at the CC points ``C(w)``.

    Returns
    -------
    origin : (..., 3) ndarray
        The CC points.
    rotation : (..., 3, 3) ndarray
        Columns ``X_L, Y_L, Z_L``.
    """
    point, dw, _, n = curve.derivatives(w, order=1)
    x = dw - np.sum(dw * n, axis=-1, keepdims=True) * n
    x = x / np.linalg.norm(x, axis=-1, keepdims=True)
    y = np.cross(n, x)
    return point, np.stack([x, y, n], axis=-1)


def cutter_poses(origin, rotation, lead_deg, tilt_deg, radius):
    """Cutter poses of Eq. (10) as unit dual quaternions.

    Parameters
    ----------
    origin : (..., 3) array_like
        CC points.
    rotation : (..., 3, 3) array_like
        Local frames (columns ``X_L, Y_L, Z_L``).
    lead_deg, tilt_deg : (...) array_like
        ``lambda`` about ``Y_L`` and ``omega`` about ``Z_L``, degrees.
    radius : float
        Cutter radius ``r``.

    Returns
    -------
    (..., 8) ndarray
        ``q^_trLG . q^_r(omega) . q^_r(lambda) . q^_t(-r)`` (module docstring).
    """
    origin = np.asarray(origin, dtype=float)
    shape = np.broadcast_shapes(origin.shape[:-1], np.shape(lead_deg), np.shape(tilt_deg))
    q_lg = dqm.dq_from_rotation_translation(dqm.quat_from_matrix(rotation), origin)
    lam = np.deg2rad(np.broadcast_to(lead_deg, shape))
    om = np.deg2rad(np.broadcast_to(tilt_deg, shape))
    zeros = np.zeros(shape + (3,))
    q_lam = dqm.dq_from_rotation_translation(dqm.quat_from_axis_angle([0.0, 1.0, 0.0], lam), zeros)
    q_om = dqm.dq_from_rotation_translation(dqm.quat_from_axis_angle([0.0, 0.0, 1.0], om), zeros)
    q_tr = dqm.dq_from_rotation_translation(np.array([0.0, 0.0, 0.0, 1.0]), [-radius, 0.0, 0.0])
    return dqm.dq_normalize(dqm.dq_mul(dqm.dq_mul(dqm.dq_mul(q_lg, q_om), q_lam), q_tr))
