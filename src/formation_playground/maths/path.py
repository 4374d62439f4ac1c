"""A formation frame that follows a route through waypoints (``formation.kind = "path"``).

rho_f(t) is scipy's interpolating spline of degree 7 through the waypoints
(``make_interp_spline``): C^6, because the references need rho_f up to its fifth derivative
(below) and their snap must be continuous (reference.py, ω_r' of (6)). A closed route is a
periodic spline, C^6 at the seam too; an open one starts and ends at its cruise velocity with
zero acceleration and jerk.

R_f turns with the horizontal velocity: its x axis is u = v_xy / |v_xy|, its z axis stays e3
(down) and y = e3 x u, so the formation yaws along the route and ω_f, ω_f' are not constant.
R_f^(k) for k <= 4 needs u^(k), hence rho_f^(k+1): truncated Taylor series (the coefficients
x^(k)/k!, multiplied by Cauchy products, raised to -1/2 by the power-rule recurrence) give
them exactly, with no finite difference.

Everything the compiled maths needs is packed into ``Model.motion_params`` by :func:`pack`:
``[period, m, breaks (m + 1), coefficients ((DEGREE + 1) x m x 3)]``; period 0 is an open route.
"""

from __future__ import annotations

import math

import numpy as np

from .compiler import jit

DEGREE = 7  # C^6: rho_f^(5) continuous, so the references' snap is continuous too
ORDER = 4  # derivatives of R_f the references need (formation.ORDER)
_HEADER = 2  # period, number of pieces


def knot_times(
    waypoints: np.ndarray, times: np.ndarray | None, speed: float | None, closed: bool
) -> np.ndarray:
    """The time at each waypoint (and, closed, back at the first): given, or by chord length
    at the cruise ``speed``."""
    points = np.vstack([waypoints, waypoints[:1]]) if closed else waypoints
    if times is not None:
        return np.asarray(times, dtype=float)
    assert speed is not None
    chords = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(chords) / speed])


def fit(waypoints: np.ndarray, knots: np.ndarray, closed: bool) -> np.ndarray:
    """The route as packed parameters (see the module docstring)."""
    from scipy.interpolate import make_interp_spline

    points = np.asarray(waypoints, dtype=float)
    if closed:
        points = np.vstack([points, points[:1]])
        spline = make_interp_spline(knots, points, k=DEGREE, bc_type="periodic")
    else:
        # start and end at the chord velocity, with no acceleration and no jerk
        v0 = (points[1] - points[0]) / (knots[1] - knots[0])
        v1 = (points[-1] - points[-2]) / (knots[-1] - knots[-2])
        zero = np.zeros(3)
        bc = ([(1, v0), (2, zero), (3, zero)], [(1, v1), (2, zero), (3, zero)])
        spline = make_interp_spline(knots, points, k=DEGREE, bc_type=bc)
    # Each piece as its Taylor polynomial at its left end (exact for a polynomial piece):
    # c[j] = p^(DEGREE - j)(x_i) / (DEGREE - j)!, highest power first, as scipy's PPoly.
    breaks = np.asarray(knots, dtype=float)
    left = breaks[:-1]
    coefficients = np.stack(
        [spline(left, nu=DEGREE - j) / math.factorial(DEGREE - j) for j in range(DEGREE + 1)]
    )  # (DEGREE + 1, m, 3)
    period = float(knots[-1] - knots[0]) if closed else 0.0
    return pack(period, breaks, coefficients)


def pack(period: float, breaks: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    m = len(breaks) - 1
    return np.concatenate([[period, float(m)], breaks, np.ravel(coefficients)])


@jit
def position_jet(params, t: float, out) -> None:
    """rho_f^(k)(t), k = 0..5, into out (6, 3)."""
    period, m = params[0], int(params[1])
    breaks = params[_HEADER : _HEADER + m + 1]
    c = params[_HEADER + m + 1 :].reshape((DEGREE + 1, m, 3))
    if period > 0.0:  # a closed route repeats
        t = breaks[0] + (t - breaks[0]) % period
    i = np.searchsorted(breaks, t, side="right") - 1
    i = min(max(i, 0), m - 1)  # an open route extrapolates its end pieces
    x = t - breaks[i]
    out[:] = 0.0
    for k in range(6):
        for j in range(DEGREE + 1 - k):
            power = DEGREE - j  # c[j] multiplies x**power
            falling = 1.0
            for f in range(k):
                falling *= power - f
            w = falling * x ** (power - k)
            for a in range(3):
                out[k, a] += w * c[j, i, a]


@jit
def tangent_jet(velocity, out, series) -> None:
    """u = v_xy / |v_xy| and its derivatives 1..4 into out (5, 3), from v^(k), k = 0..4, in
    velocity (5, 3): Taylor coefficients w[k] = v_xy^(k) / k!, q = w . w (Cauchy product),
    r = q^(-1/2) by k q[0] r[k] = sum_j (-j/2 - (k - j)) q[j] r[k - j], then u = w r.
    ``series`` (4, 5) holds w_x, w_y, q and r."""
    w_x, w_y, q, r = series[0], series[1], series[2], series[3]
    factorial = 1.0
    for k in range(ORDER + 1):
        if k > 0:
            factorial *= k
        w_x[k] = velocity[k, 0] / factorial
        w_y[k] = velocity[k, 1] / factorial
    for k in range(ORDER + 1):
        q[k] = 0.0
        for j in range(k + 1):
            q[k] += w_x[j] * w_x[k - j] + w_y[j] * w_y[k - j]
    r[0] = 1.0 / math.sqrt(q[0])
    for k in range(1, ORDER + 1):
        total = 0.0
        for j in range(1, k + 1):
            total += (-0.5 * j - (k - j)) * q[j] * r[k - j]
        r[k] = total / (k * q[0])
    out[:] = 0.0
    factorial = 1.0
    for k in range(ORDER + 1):
        if k > 0:
            factorial *= k
        for j in range(k + 1):
            out[k, 0] += w_x[j] * r[k - j]
            out[k, 1] += w_y[j] * r[k - j]
        out[k, 0] *= factorial
        out[k, 1] *= factorial


@jit
def frame_jet(params, t: float, frame) -> None:
    """rho_f^(k) into frame.position (5, 3) and R_f^(k) = [u^(k), (e3 x u)^(k), e3 δ_k0]
    (columns) into frame.rotation (5, 3, 3), k = 0..4 (frame: a model.Frame)."""
    jet, u, rotation = frame.route_position, frame.route_tangent, frame.rotation
    position_jet(params, t, jet)
    tangent_jet(jet[1:], u, frame.route_series)
    rotation[:] = 0.0
    for k in range(ORDER + 1):
        for a in range(3):
            frame.position[k, a] = jet[k, a]
        rotation[k, 0, 0], rotation[k, 1, 0] = u[k, 0], u[k, 1]  # x axis: u
        rotation[k, 0, 1], rotation[k, 1, 1] = -u[k, 1], u[k, 0]  # y axis: e3 x u
    rotation[0, 2, 2] = 1.0  # z axis: e3, constant


def horizontal_speed(params: np.ndarray, times: np.ndarray) -> np.ndarray:
    """|v_xy| of the route at ``times`` (the heading is defined only where it is positive)."""
    jet = np.zeros((6, 3))
    out = np.empty(len(times))
    for k, t in enumerate(times):
        position_jet(params, float(t), jet)
        out[k] = math.hypot(jet[1, 0], jet[1, 1])
    return out
