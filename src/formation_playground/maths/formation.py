"""Motion of the formation frame F (section 3.2) and the time scaling of the shape.

Each motion gives rho_f(t) and R_f(t) with their first four time derivatives in closed form:
the references are built by differential flatness (reference.py), and the reference body rate
derivative needs the snap of rho_r = rho_f + R_f s(t) p_r.

- ``line``:   rho_f = origin + velocity t,  R_f = I.
- ``circle``: the centre goes round a horizontal circle, R_f = Rz(theta + pi/2 sign(Omega)) keeps
  the frame's x axis along the velocity, so omega_f = (0, 0, Omega) != 0.
- ``loop``:   a vertical loop in the inertial x-z plane, R_f = Ry(theta) pitches with the path, so
  the frame (and the formation in it) is upside down at the top.
- ``path``:   a route through waypoints, a spline with R_f yawing along it (path.py); its turn
  rate changes along the route, so omega_f' != 0.

``Model.motion_params``: line (origin, velocity, 0, 0, 0); circle and loop (center, 0, 0, 0,
radius, angular velocity, phase); path: the packed spline (path.pack).
``Model.scale_params``: breathing (amplitude, period, phase).
"""

from __future__ import annotations

import math

import numpy as np

from . import path
from .compiler import jit
from .vec3 import mat_mul, transpose, vee

LINE, CIRCLE, LOOP, PATH = 0, 1, 2, 3
ORDER = 4  # derivatives of rho_f and R_f the references need (snap)


@jit
def harmonic(theta, rate, k):
    """k-th time derivative of (cos theta, sin theta) for theta = rate t + const."""
    shifted = theta + k * np.pi / 2.0
    return rate**k * math.cos(shifted), rate**k * math.sin(shifted)


@jit
def frame_jet(motion: int, params, t: float, frame) -> None:
    """rho_f^(k) into frame.position (5, 3) and R_f^(k) into frame.rotation (5, 3, 3),
    k = 0..4 (frame: a model.Frame)."""
    if motion == PATH:  # a route through waypoints (path.py)
        path.frame_jet(params, t, frame)
        return
    position, rotation = frame.position, frame.rotation
    position[:] = 0.0
    rotation[:] = 0.0
    if motion == LINE:  # rho_f = origin + velocity t, R_f = I
        for a in range(3):
            position[0, a] = params[a] + params[3 + a] * t
            position[1, a] = params[3 + a]
            rotation[0, a, a] = 1.0
        return
    radius, rate, phase = params[6], params[7], params[8]
    theta = rate * t + phase
    if motion == CIRCLE:  # horizontal circle
        heading = theta + math.copysign(np.pi / 2.0, rate)
        for k in range(ORDER + 1):
            c, s = harmonic(theta, rate, k)
            position[k, 0], position[k, 1] = radius * c, radius * s
            ch, sh = harmonic(heading, rate, k)
            rotation[k, 0, 0], rotation[k, 0, 1] = ch, -sh
            rotation[k, 1, 0], rotation[k, 1, 1] = sh, ch
        rotation[0, 2, 2] = 1.0
    else:  # vertical loop in x-z: rho_f = center + r (sin, 0, cos), below the centre at theta = 0
        for k in range(ORDER + 1):
            c, s = harmonic(theta, rate, k)
            position[k, 0], position[k, 2] = radius * s, radius * c
            rotation[k, 0, 0], rotation[k, 0, 2] = c, s
            rotation[k, 2, 0], rotation[k, 2, 2] = -s, c
        rotation[0, 1, 1] = 1.0
    for a in range(3):
        position[0, a] += params[a]


@jit
def frame_rates(r_f, dr_f, ddr_f):
    """omega_f = vee(R_f^T R_f') and omega_f' = vee(R_f^T R_f'') (R_f'^T R_f' is symmetric)."""
    r_f_t = transpose(r_f)
    return vee(mat_mul(r_f_t, dr_f)), vee(mat_mul(r_f_t, ddr_f))


@jit
def shape_scale(params, t: float):
    """s(t) = 1 + A sin(2 pi t / T + phase) and its derivatives 1..4: p_r,i(t) = s(t) p_r,i
    (a breathing formation; A = 0 is the constant shape)."""
    amplitude, period, phase = params[0], params[1], params[2]
    rate = 2.0 * np.pi / period
    theta = rate * t + phase
    return (
        1.0 + amplitude * math.sin(theta),
        amplitude * harmonic(theta, rate, 1)[1],
        amplitude * harmonic(theta, rate, 2)[1],
        amplitude * harmonic(theta, rate, 3)[1],
        amplitude * harmonic(theta, rate, 4)[1],
    )


@jit
def shape_maps(scale_params, t: float, rotation, out) -> None:
    """M_k = sum_j C(k, j) s^(k-j) R_f^(j) into out (5, 3, 3), so that
    rho_r^(k) = rho_f^(k) + M_k p_r."""
    s = shape_scale(scale_params, t)
    binom = ((1, 0, 0, 0, 0), (1, 1, 0, 0, 0), (1, 2, 1, 0, 0), (1, 3, 3, 1, 0), (1, 4, 6, 4, 1))
    out[:] = 0.0
    for k in range(ORDER + 1):
        for j in range(k + 1):
            w = binom[k][j] * s[k - j]
            for a in range(3):
                for b in range(3):
                    out[k, a, b] += w * rotation[j, a, b]
