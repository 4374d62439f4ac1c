"""Feasible reference trajectories (6) by differential flatness.

Each UAV's reference position is rho_r,i = rho_f + R_f s(t) p_r,i (section 3.2). Its thrust and
attitude follow from (6b) written in the inertial frame, f_r R_r e3 = m (g e3 - rho_r''):

- f_r = m |g e3 - rho_r''|, and the body z axis z_r = R_r e3 is its direction;
- the heading fixes the rest of R_r:
  * ``tilt``: the minimal tilt from e3 (eq. (17b)), the paper's choice; singular upside down;
  * ``pin``: a body axis (x or y) is kept as close as possible to a direction fixed in the
    formation frame; smooth through inverted flight (loops), singular only when that direction
    is parallel to the thrust;
- omega_r needs the jerk, d omega_r/dt the snap of rho_r; all derivatives are exact jets.
"""

from __future__ import annotations

import math

import numpy as np

from . import tilt
from .compiler import inline, jit
from .formation import frame_jet, shape_maps
from .jets import cross_jet, dot_jet, normalize, scale_jet
from .model import AXIS_X, TILT, Frame, Model, Reference
from .vec3 import (
    add,
    columns,
    mat_mul,
    mat_vec,
    matrix,
    neg,
    store_matrix,
    store_vector,
    sub,
    transpose,
    vector,
    vee,
)


@jit
def position_jet(p, frame_position, maps, k: int):
    """rho_r^(k) = rho_f^(k) + M_k p for shape p."""
    return add(vector(frame_position, k), mat_vec(matrix(maps, k), p))


@jit
def pinned_attitude(z0, z1, z2, h, body_axis: int):
    """R_r = [x y z] with one body axis along u = h - (h.z) z, the part of the pinned direction
    h = R_f d orthogonal to the thrust axis z; omega_r and omega_r' from R^T R' = S(omega) and
    R^T R'' + R'^T R' = S(omega') (the second term is symmetric). Also the clearance |u| / |d|."""
    h0, h1, h2 = vector(h, 0), vector(h, 1), vector(h, 2)
    hz0, hz1, hz2 = dot_jet(h0, h1, h2, z0, z1, z2)
    proj0, proj1, proj2 = scale_jet(hz0, hz1, hz2, z0, z1, z2)
    b0, b1, b2, u_norm, _, _ = normalize(sub(h0, proj0), sub(h1, proj1), sub(h2, proj2))
    if body_axis == AXIS_X:
        x0, x1, x2 = b0, b1, b2
        y0, y1, y2 = cross_jet(z0, z1, z2, b0, b1, b2)
    else:
        y0, y1, y2 = b0, b1, b2
        x0, x1, x2 = cross_jet(b0, b1, b2, z0, z1, z2)
    r_r = columns(x0, y0, z0)
    r_r_t = transpose(r_r)
    omega = vee(mat_mul(r_r_t, columns(x1, y1, z1)))
    omega_dot = vee(mat_mul(r_r_t, columns(x2, y2, z2)))
    d = vector(h, 3)
    return r_r, omega, omega_dot, u_norm / math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])


@jit
def heading_jet(direction, rotation, h) -> None:
    """Into h (4, 3): rows 0..2 h^(k) = R_f^(k) d for the pinned heading; row 3 d itself."""
    d = (direction[0], direction[1], direction[2])
    for k in range(3):
        store_vector(h, k, mat_vec(matrix(rotation, k), d))
    store_vector(h, 3, d)


@jit
def reference_of_uav(p, gravity: float, heading: int, body_axis: int, frame_position, maps, h):
    """The reference (6) for shape p: rho_r, rho_r', rho_r'', R_r, omega_r, omega_r', the jet of
    |g e3 - rho_r''| (= f_r / m) and the heading clearance."""
    rho2 = position_jet(p, frame_position, maps, 2)
    # (6b): f_r z_r = m a with a = g e3 - rho_r''; the jet of a needs the jerk and the snap
    a0 = (-rho2[0], -rho2[1], gravity - rho2[2])
    a1 = neg(position_jet(p, frame_position, maps, 3))
    a2 = neg(position_jet(p, frame_position, maps, 4))
    z0, z1, z2, a_norm0, a_norm1, a_norm2 = normalize(a0, a1, a2)
    if heading == TILT:  # the paper's minimal tilt (17b), (18)
        r_r = tilt.rotation(z0)
        omega = tilt.body_rate(z0, z1)
        omega_dot = tilt.body_rate_derivative(z0, z1, z2)
        clearance = 0.5 * (1.0 + z0[2])
    else:
        r_r, omega, omega_dot, clearance = pinned_attitude(z0, z1, z2, h, body_axis)
    rho0 = position_jet(p, frame_position, maps, 0)
    rho1 = position_jet(p, frame_position, maps, 1)
    return rho0, rho1, rho2, r_r, omega, omega_dot, (a_norm0, a_norm1, a_norm2), clearance


@inline
def references(model: Model, t: float, frame: Frame, out: Reference) -> None:
    """The frame jet and every UAV's reference at time t."""
    frame_jet(model.motion, model.motion_params, t, frame)
    shape_maps(model.scale_params, t, frame.rotation, frame.maps)
    heading_jet(model.direction, frame.rotation, frame.heading)
    for i in range(len(model.mass)):
        rho0, rho1, rho2, r_r, omega, omega_dot, a_norm, clearance = reference_of_uav(
            vector(model.shape, i), model.gravity, model.heading, model.body_axis,
            frame.position, frame.maps, frame.heading,
        )  # fmt: skip
        store_vector(out.position, i, rho0)
        store_vector(out.velocity, i, rho1)
        store_vector(out.acceleration, i, rho2)
        store_matrix(out.attitude, i, r_r)
        store_vector(out.angular_velocity, i, omega)
        store_vector(out.angular_acceleration, i, omega_dot)
        m = model.mass[i]  # f_r = m |g e3 - rho_r''|
        out.thrust[i] = m * a_norm[0]
        out.thrust_rate[i] = m * a_norm[1]
        out.thrust_acceleration[i] = m * a_norm[2]
        out.heading_clearance[i] = clearance


@jit
def reference_extrema(model: Model, times, frame: Frame, ref: Reference, best, when, clearance):
    """Per UAV over ``times``: min of f_r / m (into best, its time into when) and the smallest
    heading clearance (scenario.reference_thrust_per_mass)."""
    best[:] = np.inf
    when[:] = 0.0
    clearance[:] = np.inf
    for t in times:
        references(model, t, frame, ref)
        for i in range(len(model.mass)):
            per_mass = ref.thrust[i] / model.mass[i]
            if per_mass < best[i]:
                best[i], when[i] = per_mass, t
            clearance[i] = min(clearance[i], ref.heading_clearance[i])
