"""The closed loop compiled with numba: references (6), controller (14)-(20), dynamics (5).

This is the same mathematics as ``formation.py``, ``reference.py``, ``tilt.py``,
``saturation.py``, ``controller.py`` and ``dynamics.py``, written UAV by UAV so that numba
compiles it into one loop with no temporaries. The numpy modules stay the readable reference;
``tests/test_kernel.py`` checks that both agree to rounding error on every scenario option.

Conventions: 3-vectors are tuples ``(x, y, z)`` and 3x3 matrices tuples of rows, so that they
live in registers; arrays hold the per-UAV and per-edge data. Every function is compiled with
``cache=True``, so the JIT cost is paid once per machine, not once per process.

The module has two parts: the closed loop (one evaluation at one state) and, below it, the
integrators that run whole steps and whole runs in compiled code. They are one module on
purpose: numba's cache tracks the source file of each function, not of the functions it calls.

One evaluation runs the 13 steps of the notes (controller.py) as seven sweeps: three over the
UAVs and, between them, one over the edges of each graph for u_e, u_e' and u_e'' (14). Every
sweep is O(n + |E|).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np
from numpy.typing import NDArray

F64 = NDArray[np.float64]
I64 = NDArray[np.int64]

jit = numba.njit(cache=True, nogil=True, error_model="numpy")
# Small functions that take the tuples of arrays are inlined where they are called: passing a
# tuple of arrays to a compiled call costs a reference-count update per array.
inline = numba.njit(cache=True, nogil=True, error_model="numpy", inline="always")

# Frame motions (formation.py) and heading rules (reference.py) as integer codes.
LINE, CIRCLE, LOOP = 0, 1, 2
TILT, PIN = 0, 1
AXIS_X, AXIS_Y = 0, 1


class KernelReference(NamedTuple):
    """The reference model (reference.ReferenceModel) as plain arrays.

    ``motion_params``: line (origin, velocity, 0, 0, 0); circle and loop (center, 0, 0, 0,
    radius, angular velocity, phase). ``scale_params``: breathing (amplitude, period, phase).
    """

    motion: int
    motion_params: F64  # (9,)
    scale_params: F64  # (3,)
    heading: int
    body_axis: int
    direction: F64  # (3,), in frame F
    shape: F64  # p_r,i (n, 3)
    mass: F64  # (n,)
    gravity: float


class KernelLoop(NamedTuple):
    """Plant and gains (state.Plant, controller.Gains) as plain arrays."""

    mass: F64  # (n,)
    inertia: F64  # (n, 3, 3)
    inertia_inv: F64  # (n, 3, 3)
    gravity: float
    alpha: F64
    beta: F64
    sp_k0: F64  # sigma_p,i
    sp_c: F64
    sv_k0: F64  # sigma_v,i
    sv_c: F64
    pe_edges: I64  # (E_a, 2) a_ij
    pe_k0: F64  # sigma_p,ij
    pe_c: F64
    ve_edges: I64  # (E_b, 2) b_ij
    ve_k0: F64  # sigma_v,ij
    ve_c: F64
    K_omega: F64  # (n, 3, 3)
    k: F64  # (n, 3)


class Workspace(NamedTuple):
    """Every signal of one evaluation, one row per UAV; the outputs of :func:`closed_loop`."""

    frame_position: F64  # rho_f^(k), (5, 3)
    frame_rotation: F64  # R_f^(k), (5, 3, 3)
    ref_position: F64  # rho_r^(k) for k = 0, 1, 2: (3, n, 3)
    ref_attitude: F64  # R_r (n, 3, 3)
    ref_omega: F64  # omega_r (n, 3)
    ref_omega_dot: F64
    ref_thrust: F64  # f_r, f_r', f_r'' (3, n)
    ref_clearance: F64  # (n,)
    p_e: F64  # p_e, p_e', p_e'' (3, n, 3)
    v_e: F64  # v_e, v_e', v_e'' (3, n, 3)
    u_e: F64  # u_e, u_e', u_e'' (3, n, 3)
    u_bar: F64  # u_bar, u_bar' (2, n, 3)
    w: F64  # w, w' (2, n, 3)
    thrust: F64  # f, f' (2, n)
    f_d: F64  # f_d, f_d', f_d'' (3, n, 3)
    big_m: F64  # M = R_r^T R_f and M' (2, n, 3, 3)
    r_d: F64  # (17b) (n, 3, 3)
    omega_d: F64  # (18) (n, 3)
    omega_d_dot: F64
    r_tilde: F64  # (19) (n, 3, 3)
    omega_tilde: F64
    torque: F64  # (20) (n, 3)
    acceleration: F64  # rho'' (5b) (n, 3)
    angular_acceleration: F64  # omega' (5d) (n, 3)


def workspace(n: int) -> Workspace:
    e = np.empty
    return Workspace(
        e((5, 3)), e((5, 3, 3)), e((3, n, 3)), e((n, 3, 3)), e((n, 3)), e((n, 3)), e((3, n)),
        e(n), e((3, n, 3)), e((3, n, 3)), e((3, n, 3)), e((2, n, 3)), e((2, n, 3)), e((2, n)),
        e((3, n, 3)), e((2, n, 3, 3)), e((n, 3, 3)), e((n, 3)), e((n, 3)), e((n, 3, 3)),
        e((n, 3)), e((n, 3)), e((n, 3)), e((n, 3)),
    )  # fmt: skip


# ---- 3-vectors and 3x3 matrices as tuples ------------------------------------------------------
@jit
def add(a, b):
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


@jit
def sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


@jit
def scl(s, a):
    return (s * a[0], s * a[1], s * a[2])


@jit
def dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


@jit
def cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@jit
def mv(m, v):
    """M v."""
    return (dot(m[0], v), dot(m[1], v), dot(m[2], v))


@jit
def mtv(m, v):
    """M^T v."""
    return (
        m[0][0] * v[0] + m[1][0] * v[1] + m[2][0] * v[2],
        m[0][1] * v[0] + m[1][1] * v[1] + m[2][1] * v[2],
        m[0][2] * v[0] + m[1][2] * v[1] + m[2][2] * v[2],
    )


@jit
def transpose(m):
    return (
        (m[0][0], m[1][0], m[2][0]),
        (m[0][1], m[1][1], m[2][1]),
        (m[0][2], m[1][2], m[2][2]),
    )


@jit
def mm(a, b):
    """A B."""
    bt = transpose(b)
    return (
        (dot(a[0], bt[0]), dot(a[0], bt[1]), dot(a[0], bt[2])),
        (dot(a[1], bt[0]), dot(a[1], bt[1]), dot(a[1], bt[2])),
        (dot(a[2], bt[0]), dot(a[2], bt[1]), dot(a[2], bt[2])),
    )


@jit
def madd(a, b):
    return (add(a[0], b[0]), add(a[1], b[1]), add(a[2], b[2]))


@jit
def msub(a, b):
    return (sub(a[0], b[0]), sub(a[1], b[1]), sub(a[2], b[2]))


@jit
def mscl(s, a):
    return (scl(s, a[0]), scl(s, a[1]), scl(s, a[2]))


@jit
def hat(a):
    """S(a) of eq. (2)."""
    return ((0.0, -a[2], a[1]), (a[2], 0.0, -a[0]), (-a[1], a[0], 0.0))


@jit
def vee(m):
    """Inverse of hat on the skew-symmetric part of m."""
    return (
        0.5 * (m[2][1] - m[1][2]),
        0.5 * (m[0][2] - m[2][0]),
        0.5 * (m[1][0] - m[0][1]),
    )


@jit
def columns(x, y, z):
    """The matrix [x y z] with the given columns."""
    return ((x[0], y[0], z[0]), (x[1], y[1], z[1]), (x[2], y[2], z[2]))


@jit
def vec(a, i):
    return (a[i, 0], a[i, 1], a[i, 2])


@jit
def mat(a, i):
    return (
        (a[i, 0, 0], a[i, 0, 1], a[i, 0, 2]),
        (a[i, 1, 0], a[i, 1, 1], a[i, 1, 2]),
        (a[i, 2, 0], a[i, 2, 1], a[i, 2, 2]),
    )


@jit
def vec3(a, k, i):
    return (a[k, i, 0], a[k, i, 1], a[k, i, 2])


@jit
def mat3(a, k, i):
    return (
        (a[k, i, 0, 0], a[k, i, 0, 1], a[k, i, 0, 2]),
        (a[k, i, 1, 0], a[k, i, 1, 1], a[k, i, 1, 2]),
        (a[k, i, 2, 0], a[k, i, 2, 1], a[k, i, 2, 2]),
    )


@jit
def put3(a, k, i, v):
    a[k, i, 0], a[k, i, 1], a[k, i, 2] = v[0], v[1], v[2]


@jit
def putm3(a, k, i, m):
    for r in range(3):
        a[k, i, r, 0], a[k, i, r, 1], a[k, i, r, 2] = m[r][0], m[r][1], m[r][2]


@jit
def put(a, i, v):
    a[i, 0], a[i, 1], a[i, 2] = v[0], v[1], v[2]


@jit
def putm(a, i, m):
    for r in range(3):
        a[i, r, 0], a[i, r, 1], a[i, r, 2] = m[r][0], m[r][1], m[r][2]


@jit
def so3_exp(theta):
    """exp(S(theta)) by Rodrigues' formula, Taylor series for small angles (so3.exp)."""
    angle2 = dot(theta, theta)
    if angle2 < 1e-8:
        a = 1.0 - angle2 / 6.0 + angle2**2 / 120.0
        b = 0.5 - angle2 / 24.0 + angle2**2 / 720.0
    else:
        angle = math.sqrt(angle2)
        a = math.sin(angle) / angle
        b = (1.0 - math.cos(angle)) / angle2
    k = hat(theta)
    kk = mm(k, k)
    eye = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    return madd(eye, madd(mscl(a, k), mscl(b, kk)))


# ---- frame motion and time scaling (formation.py) ---------------------------------------------
@jit
def harmonic(theta, rate, k):
    """k-th time derivative of (cos theta, sin theta) for theta = rate t + const."""
    shifted = theta + k * np.pi / 2.0
    return rate**k * math.cos(shifted), rate**k * math.sin(shifted)


@jit
def frame_jet(ref: KernelReference, t: float, pos: F64, rot: F64) -> None:
    """rho_f^(k) into pos (5, 3) and R_f^(k) into rot (5, 3, 3), k = 0..4."""
    p = ref.motion_params
    pos[:] = 0.0
    rot[:] = 0.0
    if ref.motion == LINE:  # rho_f = origin + velocity t, R_f = I
        for a in range(3):
            pos[0, a] = p[a] + p[3 + a] * t
            pos[1, a] = p[3 + a]
            rot[0, a, a] = 1.0
        return
    radius, rate, phase = p[6], p[7], p[8]
    theta = rate * t + phase
    if ref.motion == CIRCLE:  # horizontal circle, R_f = Rz(theta + pi/2 sign(Omega))
        heading = theta + math.copysign(np.pi / 2.0, rate)
        for k in range(5):
            c, s = harmonic(theta, rate, k)
            pos[k, 0], pos[k, 1] = radius * c, radius * s
            ch, sh = harmonic(heading, rate, k)
            rot[k, 0, 0], rot[k, 0, 1], rot[k, 1, 0], rot[k, 1, 1] = ch, -sh, sh, ch
        rot[0, 2, 2] = 1.0
    else:  # vertical loop in x-z: rho_f = center + r (sin, 0, cos), R_f = Ry(theta)
        for k in range(5):
            c, s = harmonic(theta, rate, k)
            pos[k, 0], pos[k, 2] = radius * s, radius * c
            rot[k, 0, 0], rot[k, 0, 2], rot[k, 2, 0], rot[k, 2, 2] = c, s, -s, c
        rot[0, 1, 1] = 1.0
    for a in range(3):
        pos[0, a] += p[a]


@jit
def shape_scale(ref: KernelReference, t: float):
    """s(t) = 1 + A sin(2 pi t / T + phase) and its derivatives 1..4 (ShapeScale)."""
    amp, period, phase = ref.scale_params[0], ref.scale_params[1], ref.scale_params[2]
    rate = 2.0 * np.pi / period
    theta = rate * t + phase
    return (
        1.0 + amp * math.sin(theta),
        amp * harmonic(theta, rate, 1)[1],
        amp * harmonic(theta, rate, 2)[1],
        amp * harmonic(theta, rate, 3)[1],
        amp * harmonic(theta, rate, 4)[1],
    )


@jit
def shape_maps(ref: KernelReference, t: float, rot: F64) -> F64:
    """M_k = sum_j C(k, j) s^(k-j) R_f^(j), so that rho_r^(k) = rho_f^(k) + M_k p_r (5, 3, 3)."""
    s = shape_scale(ref, t)
    binom = ((1, 0, 0, 0, 0), (1, 1, 0, 0, 0), (1, 2, 1, 0, 0), (1, 3, 3, 1, 0), (1, 4, 6, 4, 1))
    out = np.zeros((5, 3, 3))
    for k in range(5):
        for j in range(k + 1):
            w = binom[k][j] * s[k - j]
            for a in range(3):
                for b in range(3):
                    out[k, a, b] += w * rot[j, a, b]
    return out


# ---- minimal tilt (tilt.py): eq. (17b), (18) and the derivative of (18) -------------------------
@jit
def tilt_rotation(f):
    """R(f) of (17b): the rotation about e3 x f taking e3 to f (f_3 > -1)."""
    f1, f2, f3 = f
    c = 1.0 + f3
    return (
        (1.0 - f1 * f1 / c, -f1 * f2 / c, f1),
        (-f1 * f2 / c, 1.0 - f2 * f2 / c, f2),
        (-f1, -f2, f3),
    )


@jit
def tilt_rate(f, df):
    """omega_d of (18): R(f)^T dR(f)/dt = S(omega_d)."""
    f1, f2, f3 = f
    d1, d2, d3 = df
    c = 1.0 + f3
    return (-d2 + f2 * d3 / c, d1 - f1 * d3 / c, (f2 * d1 - f1 * d2) / c)


@jit
def tilt_rate_derivative(f, df, ddf):
    """d omega_d/dt: (18) differentiated once more."""
    f1, f2, f3 = f
    d1, d2, d3 = df
    a1, a2, a3 = ddf
    c = 1.0 + f3
    c2 = c * c
    return (
        -a2 + (d2 * d3 + f2 * a3) / c - f2 * d3 * d3 / c2,
        a1 - (d1 * d3 + f1 * a3) / c + f1 * d3 * d3 / c2,
        (f2 * a1 - f1 * a2) / c - (f2 * d1 - f1 * d2) * d3 / c2,
    )


# ---- jets of order 2 (jets.py) -------------------------------------------------------------------
@jit
def normalize2(v0, v1, v2):
    """(v/|v|, |v|) with derivatives 0..2 (jets.normalize)."""
    n0 = math.sqrt(dot(v0, v0))
    n1 = dot(v0, v1) / n0
    n2 = (dot(v1, v1) + dot(v0, v2) - n1 * n1) / n0
    r0 = 1.0 / n0
    r1 = -n1 * r0 * r0
    r2 = -n2 * r0 * r0 + 2.0 * n1 * n1 * r0**3
    u0 = scl(r0, v0)
    u1 = add(scl(r0, v1), scl(r1, v0))
    u2 = add(add(scl(r0, v2), scl(2.0 * r1, v1)), scl(r2, v0))
    return u0, u1, u2, n0, n1, n2


@jit
def cross2(a0, a1, a2, b0, b1, b2):
    """Jet of a x b (Leibniz)."""
    return (
        cross(a0, b0),
        add(cross(a0, b1), cross(a1, b0)),
        add(add(cross(a0, b2), scl(2.0, cross(a1, b1))), cross(a2, b0)),
    )


# ---- the references (6) by differential flatness (reference.py) --------------------------------
@jit
def reference_uav(
    p, gravity: float, heading: int, body_axis: int, frame_pos: F64, maps: F64, h: F64
):
    """One UAV's reference for shape p: rho_r, rho_r', rho_r''; f_r R_r e3 = m (g e3 - rho_r'')
    (6b) gives |g e3 - rho_r''| and its derivatives and z_r; the heading rule completes R_r;
    omega_r and omega_r'. (Arguments are plain values: no arrays are passed per UAV.)"""
    rho0 = add(vec(frame_pos, 0), mv(mat(maps, 0), p))
    rho1 = add(vec(frame_pos, 1), mv(mat(maps, 1), p))
    rho2 = add(vec(frame_pos, 2), mv(mat(maps, 2), p))
    a0 = (-rho2[0], -rho2[1], gravity - rho2[2])  # g e3 - rho_r''
    a1 = scl(-1.0, add(vec(frame_pos, 3), mv(mat(maps, 3), p)))  # -jerk
    a2 = scl(-1.0, add(vec(frame_pos, 4), mv(mat(maps, 4), p)))  # -snap
    z0, z1, z2, n0, n1, n2 = normalize2(a0, a1, a2)
    if heading == TILT:  # the paper's minimal tilt (17b)
        r_r = tilt_rotation(z0)
        w_r = tilt_rate(z0, z1)
        dw_r = tilt_rate_derivative(z0, z1, z2)
        clearance = 0.5 * (1.0 + z0[2])
    else:  # a body axis pinned to h = R_f d, made orthogonal to z: u = h - (h.z) z
        h0, h1, h2 = vec(h, 0), vec(h, 1), vec(h, 2)
        hz0 = dot(h0, z0)
        hz1 = dot(h0, z1) + dot(h1, z0)
        hz2 = dot(h0, z2) + 2.0 * dot(h1, z1) + dot(h2, z0)
        u0 = sub(h0, scl(hz0, z0))
        u1 = sub(h1, add(scl(hz0, z1), scl(hz1, z0)))
        u2 = sub(h2, add(add(scl(hz0, z2), scl(2.0 * hz1, z1)), scl(hz2, z0)))
        b0, b1, b2, u_norm, _, _ = normalize2(u0, u1, u2)
        if body_axis == AXIS_X:
            x0, x1, x2 = b0, b1, b2
            y0, y1, y2 = cross2(z0, z1, z2, b0, b1, b2)
        else:
            y0, y1, y2 = b0, b1, b2
            x0, x1, x2 = cross2(b0, b1, b2, z0, z1, z2)
        r_r = columns(x0, y0, z0)
        rt = transpose(r_r)
        w_r = vee(mm(rt, columns(x1, y1, z1)))  # R^T R' = S(omega)
        dw_r = vee(mm(rt, columns(x2, y2, z2)))  # R^T R'' + R'^T R' = S(omega')
        clearance = u_norm / math.sqrt(dot(vec(h, 3), vec(h, 3)))
    return rho0, rho1, rho2, r_r, w_r, dw_r, (n0, n1, n2), clearance


@jit
def heading_jet(ref: KernelReference, rot: F64) -> F64:
    """Rows 0..2: h^(k) = R_f^(k) d for the pin heading; row 3: d itself."""
    h = np.zeros((4, 3))
    d = (ref.direction[0], ref.direction[1], ref.direction[2])
    for k in range(3):
        put(h, k, mv(mat(rot, k), d))
    put(h, 3, d)
    return h


@jit
def references(ref: KernelReference, t: float, ws: Workspace) -> None:
    """Frame jet and every UAV's reference at time t (ReferenceModel.at)."""
    frame_jet(ref, t, ws.frame_position, ws.frame_rotation)
    maps = shape_maps(ref, t, ws.frame_rotation)
    h = heading_jet(ref, ws.frame_rotation)
    for i in range(len(ref.mass)):
        rho0, rho1, rho2, r_r, w_r, dw_r, a_norm, clearance = reference_uav(
            vec(ref.shape, i), ref.gravity, ref.heading, ref.body_axis, ws.frame_position, maps, h
        )
        put3(ws.ref_position, 0, i, rho0)
        put3(ws.ref_position, 1, i, rho1)
        put3(ws.ref_position, 2, i, rho2)
        putm(ws.ref_attitude, i, r_r)
        put(ws.ref_omega, i, w_r)
        put(ws.ref_omega_dot, i, dw_r)
        m = ref.mass[i]  # f_r = m |g e3 - rho_r''| and its derivatives
        ws.ref_thrust[0, i], ws.ref_thrust[1, i] = m * a_norm[0], m * a_norm[1]
        ws.ref_thrust[2, i] = m * a_norm[2]
        ws.ref_clearance[i] = clearance


# ---- sigma functions (saturation.py): sigma(e) = s(e^T e) e, s(q) = k0 / sqrt(1 + c q) ---------
@jit
def sigma0(e, k0, c):
    return scl(k0 / math.sqrt(1.0 + c * dot(e, e)), e)


@jit
def sigma1(e, de, k0, c):
    """sigma' = s e' + s'(q) q' e with q' = 2 e^T e'."""
    base = 1.0 / math.sqrt(1.0 + c * dot(e, e))
    s = k0 * base
    ds = -0.5 * k0 * c * base**3
    dq = 2.0 * dot(e, de)
    return add(scl(s, de), scl(ds * dq, e))


@jit
def sigma2(e, de, dde, k0, c):
    """sigma'' = s e'' + 2 s' q' e' + (s'' q'^2 + s' q'') e with q'' = 2 (e'^T e' + e^T e'')."""
    base = 1.0 / math.sqrt(1.0 + c * dot(e, e))
    s = k0 * base
    ds = -0.5 * k0 * c * base**3
    dds = 0.75 * k0 * c * c * base**5
    dq = 2.0 * dot(e, de)
    ddq = 2.0 * (dot(de, de) + dot(e, dde))
    return add(add(scl(s, dde), scl(2.0 * ds * dq, de)), scl(dds * dq * dq + ds * ddq, e))


@jit
def edge_sums(order: int, x: F64, edges: I64, k0: F64, c: F64, out: F64) -> None:
    """Add sum_j sigma_ij(x_i - x_j) (derivative ``order``) to out: edge (i, j) adds
    sigma(x_i - x_j) to UAV i and, sigma being odd, its negative to UAV j (graph.py)."""
    for e in range(len(edges)):
        i, j = edges[e, 0], edges[e, 1]
        d0 = sub(vec3(x, 0, i), vec3(x, 0, j))
        if order == 0:
            s = sigma0(d0, k0[e], c[e])
        else:
            d1 = sub(vec3(x, 1, i), vec3(x, 1, j))
            if order == 1:
                s = sigma1(d0, d1, k0[e], c[e])
            else:
                s = sigma2(d0, d1, sub(vec3(x, 2, i), vec3(x, 2, j)), k0[e], c[e])
        for a in range(3):
            out[i, a] += s[a]
            out[j, a] -= s[a]


@jit
def virtual_input(loop: KernelLoop, order: int, p: F64, v: F64, out: F64) -> None:
    """Derivative ``order`` of u_e (14) into out (n, 3), from the jets p = p_e^(k), v = v_e^(k):
    u_e,i = -sum_j [a_ij s_pij(p_e,i - p_e,j) + b_ij s_vij(v_e,i - v_e,j)]
            - alpha_i s_pi(p_e,i) - beta_i s_vi(v_e,i)."""
    out[:] = 0.0
    edge_sums(order, p, loop.pe_edges, loop.pe_k0, loop.pe_c, out)
    edge_sums(order, v, loop.ve_edges, loop.ve_k0, loop.ve_c, out)
    for i in range(len(out)):
        if order == 0:
            sp = sigma0(vec3(p, 0, i), loop.sp_k0[i], loop.sp_c[i])
            sv = sigma0(vec3(v, 0, i), loop.sv_k0[i], loop.sv_c[i])
        elif order == 1:
            sp = sigma1(vec3(p, 0, i), vec3(p, 1, i), loop.sp_k0[i], loop.sp_c[i])
            sv = sigma1(vec3(v, 0, i), vec3(v, 1, i), loop.sv_k0[i], loop.sv_c[i])
        else:
            sp = sigma2(vec3(p, 0, i), vec3(p, 1, i), vec3(p, 2, i), loop.sp_k0[i], loop.sp_c[i])
            sv = sigma2(vec3(v, 0, i), vec3(v, 1, i), vec3(v, 2, i), loop.sv_k0[i], loop.sv_c[i])
        for a in range(3):
            out[i, a] = -(out[i, a] + loop.alpha[i] * sp[a] + loop.beta[i] * sv[a])


# ---- the controller (14)-(20) and the dynamics (5) (controller.py, dynamics.py) ----------------
E3 = (0.0, 0.0, 1.0)


@jit
def closed_loop(
    ref: KernelReference, loop: KernelLoop, t: float, pos: F64, vel: F64, att: F64, omg: F64,
    ws: Workspace,
) -> None:  # fmt: skip
    """One closed-loop evaluation at (t, rho, rho', R, omega); every output goes into ws."""
    references(ref, t, ws)
    rot = ws.frame_rotation
    r_f = mat(rot, 0)
    w_f = vee(mm(transpose(r_f), mat(rot, 1)))  # R_f^T R_f' = S(omega_f)
    dw_f = vee(mm(transpose(r_f), mat(rot, 2)))  # omega_f' = vee(R_f^T R_f'')
    n = len(loop.mass)
    # 1. p_e, v_e (7), in the formation frame
    for i in range(n):
        put3(ws.p_e, 0, i, mtv(r_f, sub(vec3(ws.ref_position, 0, i), vec(pos, i))))
        put3(ws.v_e, 0, i, mtv(r_f, sub(vec3(ws.ref_position, 1, i), vec(vel, i))))
    # 2. u_e (14)
    virtual_input(loop, 0, ws.p_e, ws.v_e, ws.u_e[0])
    # 3.-5. per UAV
    for i in range(n):
        m = loop.mass[i]
        f_r = ws.ref_thrust[0, i]
        r, r_r = mat(att, i), mat(ws.ref_attitude, i)
        big_m = mm(transpose(r_r), r_f)  # M = R_r^T R_f
        # 3. (16), (17a): w = f_r e3 + m M u_e, f = |w|, f_d = w / f
        w = add(scl(f_r, E3), scl(m, mv(big_m, vec3(ws.u_e, 0, i))))
        f = math.sqrt(dot(w, w))
        # 4. (13) with the actual attitude: u_bar = R_f^T (f R e3 - f_r R_r e3) / m
        r_e3 = (r[0][2], r[1][2], r[2][2])
        rr_e3 = (r_r[0][2], r_r[1][2], r_r[2][2])
        u_bar = mtv(r_f, scl(1.0 / m, sub(scl(f, r_e3), scl(f_r, rr_e3))))
        # 5. (12)
        p_e, v_e = vec3(ws.p_e, 0, i), vec3(ws.v_e, 0, i)
        put3(ws.p_e, 1, i, add(scl(-1.0, cross(w_f, p_e)), v_e))
        put3(ws.v_e, 1, i, add(scl(-1.0, cross(w_f, v_e)), u_bar))
        putm3(ws.big_m, 0, i, big_m)
        put3(ws.w, 0, i, w)
        ws.thrust[0, i] = f
        put3(ws.f_d, 0, i, scl(1.0 / f, w))
        put3(ws.u_bar, 0, i, u_bar)
    # 6. u_e'
    virtual_input(loop, 1, ws.p_e, ws.v_e, ws.u_e[1])
    s_wf = hat(w_f)
    for i in range(n):
        m, f = loop.mass[i], ws.thrust[0, i]
        f_r, df_r = ws.ref_thrust[0, i], ws.ref_thrust[1, i]
        r, r_r, big_m = mat(att, i), mat(ws.ref_attitude, i), mat3(ws.big_m, 0, i)
        w_r, omega = vec(ws.ref_omega, i), vec(omg, i)
        f_d = vec3(ws.f_d, 0, i)
        # 7. M' = -S(w_r) M + M S(w_f);  w' = f_r' e3 + m (M' u_e + M u_e')
        dm = madd(mscl(-1.0, mm(hat(w_r), big_m)), mm(big_m, s_wf))
        dw = add(
            scl(df_r, E3),
            scl(m, add(mv(dm, vec3(ws.u_e, 0, i)), mv(big_m, vec3(ws.u_e, 1, i)))),
        )
        df = dot(f_d, dw)
        df_d = scl(1.0 / f, sub(dw, scl(df, f_d)))
        # 8. u_bar' = -S(w_f) u_bar + R_f^T (f' R e3 + f R S(w) e3 - f_r' R_r e3
        #                                     - f_r R_r S(w_r) e3) / m
        r_e3 = (r[0][2], r[1][2], r[2][2])
        rr_e3 = (r_r[0][2], r_r[1][2], r_r[2][2])
        inertial = sub(
            add(scl(df, r_e3), scl(f, mv(r, cross(omega, E3)))),
            add(scl(df_r, rr_e3), scl(f_r, mv(r_r, cross(w_r, E3)))),
        )
        u_bar = vec3(ws.u_bar, 0, i)
        du_bar = add(scl(-1.0, cross(w_f, u_bar)), mtv(r_f, scl(1.0 / m, inertial)))
        # 9. p_e'', v_e''
        p_e, dp_e = vec3(ws.p_e, 0, i), vec3(ws.p_e, 1, i)
        v_e, dv_e = vec3(ws.v_e, 0, i), vec3(ws.v_e, 1, i)
        put3(ws.p_e, 2, i, add(scl(-1.0, add(cross(dw_f, p_e), cross(w_f, dp_e))), dv_e))
        put3(ws.v_e, 2, i, add(scl(-1.0, add(cross(dw_f, v_e), cross(w_f, dv_e))), du_bar))
        putm3(ws.big_m, 1, i, dm)
        put3(ws.w, 1, i, dw)
        ws.thrust[1, i] = df
        put3(ws.f_d, 1, i, df_d)
        put3(ws.u_bar, 1, i, du_bar)
    # 10. u_e'' (information from two hops away)
    virtual_input(loop, 2, ws.p_e, ws.v_e, ws.u_e[2])
    s_dwf = hat(dw_f)
    for i in range(n):
        m, f, df = loop.mass[i], ws.thrust[0, i], ws.thrust[1, i]
        r, r_r = mat(att, i), mat(ws.ref_attitude, i)
        big_m, dm = mat3(ws.big_m, 0, i), mat3(ws.big_m, 1, i)
        w_r, dw_r, omega = vec(ws.ref_omega, i), vec(ws.ref_omega_dot, i), vec(omg, i)
        f_d, df_d, dw = vec3(ws.f_d, 0, i), vec3(ws.f_d, 1, i), vec3(ws.w, 1, i)
        # 11. M'' = -S(w_r') M - S(w_r) M' + M' S(w_f) + M S(w_f');  w'' and f_d''
        ddm = madd(
            madd(mscl(-1.0, mm(hat(dw_r), big_m)), mscl(-1.0, mm(hat(w_r), dm))),
            madd(mm(dm, s_wf), mm(big_m, s_dwf)),
        )
        u0, u1, u2 = vec3(ws.u_e, 0, i), vec3(ws.u_e, 1, i), vec3(ws.u_e, 2, i)
        ddw = add(
            scl(ws.ref_thrust[2, i], E3),
            scl(m, add(add(mv(ddm, u0), scl(2.0, mv(dm, u1))), mv(big_m, u2))),
        )
        ddf = dot(df_d, dw) + dot(f_d, ddw)
        ddf_d = scl(1.0 / f, sub(sub(ddw, scl(2.0 * df, df_d)), scl(ddf, f_d)))
        put3(ws.f_d, 2, i, ddf_d)
        # 12. R_d (17b), omega_d (18), omega_d'
        r_d = tilt_rotation(f_d)
        omega_d = tilt_rate(f_d, df_d)
        domega_d = tilt_rate_derivative(f_d, df_d, ddf_d)
        # 13. (19): R~ = R_d^T R_r^T R, omega~ = omega - R^T R_r omega_r - R~^T omega_d; tau (20)
        rt_rr = mm(transpose(r), r_r)
        r_tilde = mm(transpose(r_d), mm(transpose(r_r), r))
        omega_tilde = sub(sub(omega, mv(rt_rr, w_r)), mtv(r_tilde, omega_d))
        j = mat(loop.inertia, i)
        feedforward = mv(j, mv(rt_rr, dw_r))
        coupling = mv(j, cross(omega_tilde, sub(omega, omega_tilde)))
        desired = mv(j, mtv(r_tilde, sub(cross(omega_d, mtv(r_d, w_r)), domega_d)))
        # sum_a k_a e_a x R~^T e_a, where R~^T e_a is row a of R~
        ka = (loop.k[i, 0], loop.k[i, 1], loop.k[i, 2])
        restoring = (
            ka[1] * r_tilde[1][2] - ka[2] * r_tilde[2][1],
            ka[2] * r_tilde[2][0] - ka[0] * r_tilde[0][2],
            ka[0] * r_tilde[0][1] - ka[1] * r_tilde[1][0],
        )
        j_omega = mv(j, omega)
        torque = add(
            sub(
                sub(add(scl(-1.0, cross(j_omega, omega)), feedforward), coupling),
                add(mv(mat(loop.K_omega, i), omega_tilde), desired),
            ),
            restoring,
        )
        putm(ws.r_d, i, r_d)
        put(ws.omega_d, i, omega_d)
        put(ws.omega_d_dot, i, domega_d)
        putm(ws.r_tilde, i, r_tilde)
        put(ws.omega_tilde, i, omega_tilde)
        put(ws.torque, i, torque)
        # (5b) rho'' = g e3 - (f/m) R e3;  (5d) J omega' = (J omega) x omega + tau
        put(ws.acceleration, i, sub(scl(loop.gravity, E3), scl(f / m, (r[0][2], r[1][2], r[2][2]))))
        put(
            ws.angular_acceleration,
            i,
            mv(mat(loop.inertia_inv, i), add(cross(j_omega, omega), torque)),
        )


@inline
def divergence(
    pos: F64, vel: F64, att: F64, omg: F64, ws: Workspace | None
) -> tuple[int, int, float]:
    """closed_loop.check: (0, -1, 0) if fine; (1, uav, 0) for a non-finite state; (2, uav, f_d3)
    for a thrust direction with f_d3 <= 0 or a non-finite torque (needs the evaluation ws)."""
    for i in range(len(pos)):
        ok = True
        for a in range(3):
            ok = ok and np.isfinite(pos[i, a]) and np.isfinite(vel[i, a]) and np.isfinite(omg[i, a])
            for b in range(3):
                ok = ok and np.isfinite(att[i, a, b])
        if not ok:
            return 1, i, 0.0
    if ws is not None:
        for i in range(len(pos)):
            f3 = ws.f_d[0, i, 2]
            ok = np.isfinite(f3) and f3 > 0.0
            for a in range(3):
                ok = ok and np.isfinite(ws.torque[i, a])
            if not ok:
                return 2, i, f3
    return 0, -1, 0.0


@jit
def reference_extrema(ref: KernelReference, times: F64) -> tuple[F64, F64, F64]:
    """scenario.reference_thrust_per_mass: per UAV, min over ``times`` of f_r / m, its time, and
    the smallest heading clearance."""
    n = len(ref.mass)
    ws = workspace_nb(n)
    best = np.full(n, np.inf)
    when = np.zeros(n)
    clearance = np.full(n, np.inf)
    for t in times:
        references(ref, t, ws)
        for i in range(n):
            per_mass = ws.ref_thrust[0, i] / ref.mass[i]
            if per_mass < best[i]:
                best[i], when[i] = per_mass, t
            clearance[i] = min(clearance[i], ws.ref_clearance[i])
    return best, when, clearance


workspace_nb = jit(workspace)


# ======================================================================================
# Integrators
# ======================================================================================
# Time integration on the numba kernel: RKMK4 (integrate.rkmk4_step) and DOP853 with dense
# output (scipy's algorithm, integrate.adaptive), whole runs compiled, samples recorded in place.
#
# - RKMK4 is the same Lie-group Runge-Kutta method as integrate.py: classical RK4 stages for
#   rho, rho', omega, and R advanced as R0 exp(S(Theta)) with Theta' = dexp^{-1}_{-Theta}(omega).
# - DOP853 is a transcription of ``scipy.integrate.DOP853`` (same tableau, passed in from scipy's
#   ``dop853_coefficients``; same initial step, error norm and step-size control), so that both
#   backends take the same steps. R is integrated in R^{3x3} by (5c) R' = R S(omega); sampled
#   attitudes are projected onto SO(3) (the orthogonal polar factor, by Newton's iteration, equal
#   to the SVD projection of so3.project) and the closed loop is evaluated at each sample.
#
# Runs are chunked by the caller (a range of steps or samples per call) so that Python can report
# progress between chunks; all solver state lives in arrays that persist across calls.


# Codes returned by the kernels (kernel_bridge.raise_divergence turns them into exceptions).
OK, STATE_NOT_FINITE, THRUST_DIRECTION, STEP_TOO_SMALL, STOPPED = 0, 1, 2, 3, 4
BUDGET = 5  # dop853_run took its step budget for this call: call again (not an error)


class Stages(NamedTuple):
    """RKMK4 stage states and rates: k_* hold (velocity, acceleration, omega, omega') per stage,
    d the dexp^{-1}-corrected body rates."""

    pos: F64
    vel: F64
    att: F64
    omg: F64
    k_vel: F64  # (4, n, 3)
    k_acc: F64
    k_omg: F64
    k_dom: F64
    d: F64


def stages(n: int) -> Stages:
    e = np.empty
    v, k = (n, 3), (4, n, 3)
    return Stages(e(v), e(v), e((n, 3, 3)), e(v), e(k), e(k), e(k), e(k), e(k))


class Recording(NamedTuple):
    """Samples of a run; the names and shapes are those of simulation.ARRAYS."""

    t: F64  # (T,)
    position: F64  # (T, n, 3)
    velocity: F64
    attitude: F64  # (T, n, 3, 3)
    angular_velocity: F64
    attitude_error: F64  # (T, n, 3, 3)
    thrust: F64  # (T, n)
    torque: F64
    p_e: F64
    v_e: F64
    reference_position: F64
    reference_attitude: F64  # (T, n, 3, 3)
    formation_position: F64  # (T, 3)
    formation_attitude: F64  # (T, 3, 3)


def recording(samples: int, n: int) -> Recording:
    e = np.empty
    v, m = (samples, n, 3), (samples, n, 3, 3)
    return Recording(
        e(samples), e(v), e(v), e(m), e(v), e(m), e((samples, n)), e(v), e(v), e(v), e(v), e(m),
        e((samples, 3)), e((samples, 3, 3)),
    )  # fmt: skip


@inline
def record(rec: Recording, row: int, t: float, pos, vel, att, omg, ws: Workspace) -> None:
    rec.t[row] = t
    rec.position[row] = pos
    rec.velocity[row] = vel
    rec.attitude[row] = att
    rec.angular_velocity[row] = omg
    rec.attitude_error[row] = ws.r_tilde
    rec.thrust[row] = ws.thrust[0]
    rec.torque[row] = ws.torque
    rec.p_e[row] = ws.p_e[0]
    rec.v_e[row] = ws.v_e[0]
    rec.reference_position[row] = ws.ref_position[0]
    rec.reference_attitude[row] = ws.ref_attitude
    rec.formation_position[row] = ws.frame_position[0]
    rec.formation_attitude[row] = ws.frame_rotation[0]


# ---- RKMK4 --------------------------------------------------------------------------------------
@jit
def dexpinv(theta, omega):
    """dexp^{-1}_{-Theta}(omega) = omega + Theta x omega / 2 + Theta x (Theta x omega) / 12."""
    tw = cross(theta, omega)
    return add(add(omega, scl(0.5, tw)), scl(1.0 / 12.0, cross(theta, tw)))


@jit
def _keep_rates(s: int, vel: F64, omg: F64, ws: Workspace, st: Stages) -> None:
    st.k_vel[s] = vel
    st.k_acc[s] = ws.acceleration
    st.k_omg[s] = omg
    st.k_dom[s] = ws.angular_acceleration


@jit
def _stage_state(h: float, s: int, pos, vel, att, omg, st: Stages) -> None:
    """The state advanced by h with the rates of stage s and Theta = h d_s (integrate._advance)."""
    for i in range(len(pos)):
        for a in range(3):
            st.pos[i, a] = pos[i, a] + h * st.k_vel[s, i, a]
            st.vel[i, a] = vel[i, a] + h * st.k_acc[s, i, a]
            st.omg[i, a] = omg[i, a] + h * st.k_dom[s, i, a]
        putm(st.att, i, mm(mat(att, i), so3_exp(scl(h, vec(st.d[s], i)))))


@jit
def _mean(k: F64, i: int, a: int) -> float:
    """The RK4 weights (k1 + 2 k2 + 2 k3 + k4) / 6."""
    return (k[0, i, a] + 2.0 * k[1, i, a] + 2.0 * k[2, i, a] + k[3, i, a]) / 6.0


@jit
def rkmk4_step(
    ref: KernelReference, loop: KernelLoop, t: float, dt: float, pos, vel, att, omg, st: Stages,
    ws: Workspace, first_done: bool = False,
) -> None:  # fmt: skip
    """One RKMK4 step, in place. With ``first_done`` ws already holds the evaluation at the
    state (stage 1)."""
    n = len(pos)
    if not first_done:
        closed_loop(ref, loop, t, pos, vel, att, omg, ws)
    _keep_rates(0, vel, omg, ws, st)
    st.d[0] = omg
    for s, h in ((1, 0.5 * dt), (2, 0.5 * dt), (3, dt)):
        _stage_state(h, s - 1, pos, vel, att, omg, st)
        closed_loop(ref, loop, t + h, st.pos, st.vel, st.att, st.omg, ws)
        _keep_rates(s, st.vel, st.omg, ws, st)
        for i in range(n):
            put(st.d[s], i, dexpinv(scl(h, vec(st.d[s - 1], i)), vec(st.k_omg[s], i)))
    for i in range(n):
        for a in range(3):
            pos[i, a] += dt * _mean(st.k_vel, i, a)
            vel[i, a] += dt * _mean(st.k_acc, i, a)
            omg[i, a] += dt * _mean(st.k_dom, i, a)
        theta = (dt * _mean(st.d, i, 0), dt * _mean(st.d, i, 1), dt * _mean(st.d, i, 2))
        putm(att, i, mm(mat(att, i), so3_exp(theta)))


@jit
def rkmk4_steps(
    ref: KernelReference, loop: KernelLoop, t: float, dt: float, steps: int, pos, vel, att, omg,
    ws: Workspace,
) -> tuple[int, float, float, int, float]:  # fmt: skip
    """``steps`` steps in place with Simulation.step's checks: each state and its evaluation
    before a step, each new state after it. Returns (code, t of the state kept, t of the
    failure, uav, f_d3); on failure the arrays hold the last good state."""
    st = stages_nb(len(pos))
    new = (pos.copy(), vel.copy(), att.copy(), omg.copy())
    for _ in range(steps):
        closed_loop(ref, loop, t, pos, vel, att, omg, ws)
        code, uav, value = divergence(pos, vel, att, omg, ws)
        if code != OK:
            return code, t, t, uav, value
        new[0][:], new[1][:], new[2][:], new[3][:] = pos, vel, att, omg
        rkmk4_step(ref, loop, t, dt, new[0], new[1], new[2], new[3], st, ws, True)
        code, uav, value = divergence(new[0], new[1], new[2], new[3], None)
        if code != OK:
            return code, t, t + dt, uav, value
        pos[:], vel[:], att[:], omg[:] = new[0], new[1], new[2], new[3]
        t = t + dt
    return OK, t, t, -1, 0.0


@jit
def rk4_run(
    ref: KernelReference, loop: KernelLoop, t: float, dt: float, k0: int, k1: int, steps: int,
    every: int, pos, vel, att, omg, ws: Workspace, rec: Recording,
) -> tuple[int, float, int, float]:  # fmt: skip
    """integrate.fixed_step for step indices k0 <= k < k1 (k = steps is the final state): check
    and, when k % every == 0, record each state, then step. Returns (code, t, uav, f_d3)."""
    st = stages_nb(len(pos))
    for k in range(k0, k1):
        closed_loop(ref, loop, t, pos, vel, att, omg, ws)
        code, uav, value = divergence(pos, vel, att, omg, ws)
        if code != OK:
            return code, t, uav, value
        if k % every == 0:
            record(rec, k // every, t, pos, vel, att, omg, ws)
        if k < steps:
            rkmk4_step(ref, loop, t, dt, pos, vel, att, omg, st, ws, True)
            t = t + dt
    return OK, t, -1, 0.0


# ---- DOP853 -------------------------------------------------------------------------------------
class Tableau(NamedTuple):
    """scipy.integrate._ivp.dop853_coefficients."""

    A: F64  # (16, 16): rows 1..11 the stages, 13..15 the extra stages of the dense output
    B: F64  # (12,)
    C: F64  # (16,)
    E3: F64  # (13,)
    E5: F64  # (13,)
    D: F64  # (4, 16)


class Dop853(NamedTuple):
    """Solver state between calls. ``scalars``: t, h_abs (nan until dop853_run starts), t_old
    (nan before the first step), h_previous, steps, evaluations, max_drift, dense_ready."""

    y: F64  # (N,) = (rho, rho', R, omega) flattened as integrate.pack
    f: F64
    y_old: F64
    K: F64  # (16, N)
    F: F64  # (7, N) dense output
    y_new: F64
    sample: F64
    scalars: F64  # (8,)


T, H_ABS, T_OLD, H_PREV, STEPS, EVALS, DRIFT, DENSE = range(8)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 8.0  # error estimator of order 7


def dop853(size: int) -> Dop853:
    e = np.empty
    scalars = np.full(8, np.nan)  # H_ABS stays nan until dop853_run starts the solver
    return Dop853(e(size), e(size), e(size), e((16, size)), e((7, size)), e(size), e(size), scalars)


@jit
def split(y: F64, n: int):
    """Views (rho, rho', R, omega) of a flat state (integrate.unpack)."""
    return (
        y[: 3 * n].reshape((n, 3)),
        y[3 * n : 6 * n].reshape((n, 3)),
        y[6 * n : 15 * n].reshape((n, 3, 3)),
        y[15 * n :].reshape((n, 3)),
    )


@inline
def rhs(ref: KernelReference, loop: KernelLoop, t: float, y: F64, out: F64, ws: Workspace):
    """y' for DOP853: (rho', rho'', R S(omega) (5c), omega')."""
    n = len(loop.mass)
    pos, vel, att, omg = split(y, n)
    closed_loop(ref, loop, t, pos, vel, att, omg, ws)
    d_pos, d_vel, d_att, d_omg = split(out, n)
    d_pos[:] = vel
    d_vel[:] = ws.acceleration
    d_omg[:] = ws.angular_acceleration
    for i in range(n):
        putm(d_att, i, mm(mat(att, i), hat(vec(omg, i))))


@jit
def _rms(x: F64, scale: F64) -> float:
    acc = 0.0
    for a in range(len(x)):
        acc += (x[a] / scale[a]) ** 2
    return math.sqrt(acc) / math.sqrt(len(x))


@jit
def dop853_start(
    ref: KernelReference, loop: KernelLoop, ws: Workspace, sol: Dop853, t0: float,
    t_bound: float, rtol: float, atol: float,
) -> None:  # fmt: skip
    """f(t0, y0) and scipy's select_initial_step; sol.y must hold y0."""
    sc = sol.scalars
    rhs(ref, loop, t0, sol.y, sol.f, ws)
    scale = atol + np.abs(sol.y) * rtol
    d0, d1 = _rms(sol.y, scale), _rms(sol.f, scale)
    interval = abs(t_bound - t0)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    y1 = sol.y + h0 * sol.f
    rhs(ref, loop, t0 + h0, y1, sol.y_new, ws)
    d2 = _rms(sol.y_new - sol.f, scale) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    sc[T], sc[H_ABS] = t0, min(100.0 * h0, h1, interval)
    sc[T_OLD], sc[H_PREV] = np.nan, np.nan
    sc[STEPS], sc[EVALS], sc[DRIFT], sc[DENSE] = 0.0, 2.0, 0.0, 0.0


@jit
def _stage(sol: Dop853, tab: Tableau, s: int, h: float, y: F64, out: F64) -> None:
    """out = y + h sum_{j<s} A[s, j] K[j]."""
    for a in range(len(y)):
        acc = 0.0
        for j in range(s):
            acc += tab.A[s, j] * sol.K[j, a]
        out[a] = y[a] + h * acc


@jit
def dop853_step(
    ref: KernelReference, loop: KernelLoop, ws: Workspace, sol: Dop853, tab: Tableau,
    t_bound: float, rtol: float, atol: float,
) -> bool:  # fmt: skip
    """One accepted step (scipy's RungeKutta._step_impl); False if the step became too small."""
    sc = sol.scalars
    t = sc[T]
    y = sol.y
    size = len(y)
    min_step = 10.0 * abs(np.nextafter(t, np.inf) - t)
    h_abs = max(sc[H_ABS], min_step)
    rejected = False
    while True:
        if h_abs < min_step:
            return False
        t_new = min(t + h_abs, t_bound)
        h = t_new - t
        h_abs = abs(h)
        sol.K[0] = sol.f
        for s in range(1, 12):
            _stage(sol, tab, s, h, y, sol.y_new)
            rhs(ref, loop, t + tab.C[s] * h, sol.y_new, sol.K[s], ws)
        for a in range(size):
            acc = 0.0
            for j in range(12):
                acc += tab.B[j] * sol.K[j, a]
            sol.y_new[a] = y[a] + h * acc
        rhs(ref, loop, t + h, sol.y_new, sol.K[12], ws)
        sc[EVALS] += 12.0
        # error norm with the 5th- and 3rd-order estimators
        e5, e3 = 0.0, 0.0
        for a in range(size):
            scale = atol + max(abs(y[a]), abs(sol.y_new[a])) * rtol
            x5, x3 = 0.0, 0.0
            for j in range(13):
                x5 += sol.K[j, a] * tab.E5[j]
                x3 += sol.K[j, a] * tab.E3[j]
            e5 += (x5 / scale) ** 2
            e3 += (x3 / scale) ** 2
        if e5 == 0.0 and e3 == 0.0:
            error = 0.0
        else:
            error = h_abs * e5 / math.sqrt((e5 + 0.01 * e3) * size)
        if error < 1.0:
            factor = MAX_FACTOR if error == 0.0 else min(MAX_FACTOR, SAFETY * error**ERROR_EXPONENT)
            if rejected:
                factor = min(1.0, factor)
            h_abs *= factor
            break
        h_abs *= max(MIN_FACTOR, SAFETY * error**ERROR_EXPONENT)
        rejected = True
    sc[H_PREV], sc[T_OLD], sc[T], sc[H_ABS] = h, t, t_new, h_abs
    sol.y_old[:] = y
    y[:] = sol.y_new
    sol.f[:] = sol.K[12]
    sc[STEPS] += 1.0
    sc[DENSE] = 0.0
    return True


@jit
def dop853_dense(ref: KernelReference, loop: KernelLoop, ws: Workspace, sol: Dop853, tab: Tableau):
    """The interpolant of the last step (scipy's DOP853._dense_output_impl): 3 more stages."""
    sc = sol.scalars
    h, t_old = sc[H_PREV], sc[T_OLD]
    for s in range(13, 16):
        _stage(sol, tab, s, h, sol.y_old, sol.y_new)
        rhs(ref, loop, t_old + tab.C[s] * h, sol.y_new, sol.K[s], ws)
    sc[EVALS] += 3.0
    dy = sol.y - sol.y_old
    sol.F[0] = dy
    sol.F[1] = h * sol.K[0] - dy
    sol.F[2] = 2.0 * dy - h * (sol.f + sol.K[0])
    for r in range(4):
        for a in range(len(dy)):
            acc = 0.0
            for j in range(16):
                acc += tab.D[r, j] * sol.K[j, a]
            sol.F[3 + r, a] = h * acc
    sc[DENSE] = 1.0


@jit
def project(att: F64) -> float:
    """Replace each R by its orthogonal polar factor (the nearest rotation, so3.project) and
    return the largest max |R^T R - I| before. Newton's iteration X <- (X + X^{-T}) / 2
    converges quadratically; from the drift of an integrator three iterations reach rounding."""
    drift = 0.0
    for i in range(len(att)):
        x = mat(att, i)
        xtx = mm((
            (x[0][0], x[1][0], x[2][0]), (x[0][1], x[1][1], x[2][1]), (x[0][2], x[1][2], x[2][2])
        ), x)  # fmt: skip
        for a in range(3):
            for b in range(3):
                drift = max(drift, abs(xtx[a][b] - (1.0 if a == b else 0.0)))
        for _ in range(3):
            c0, c1, c2 = cross(x[1], x[2]), cross(x[2], x[0]), cross(x[0], x[1])  # rows of cof
            det = x[0][0] * c0[0] + x[0][1] * c0[1] + x[0][2] * c0[2]
            inv_t = (scl(1.0 / det, c0), scl(1.0 / det, c1), scl(1.0 / det, c2))  # X^{-T}
            x = (
                scl(0.5, add(x[0], inv_t[0])),
                scl(0.5, add(x[1], inv_t[1])),
                scl(0.5, add(x[2], inv_t[2])),
            )
        putm(att, i, x)
    return drift


@jit
def dop853_run(
    ref: KernelReference, loop: KernelLoop, ws: Workspace, sol: Dop853, tab: Tableau,
    times: F64, i0: int, i1: int, rtol: float, atol: float, rec: Recording, max_steps: int,
) -> tuple[int, int, float, int, float]:  # fmt: skip
    """integrate.adaptive for samples i0 <= i < i1: step until each sample time is covered,
    interpolate, project R, evaluate, check and record. Returns (code, next sample, t, uav,
    f_d3). After ``max_steps`` accepted steps it returns BUDGET, so that the caller can check
    for Ctrl-C and its step limit between calls (the solver state carries over)."""
    sc = sol.scalars
    n = len(loop.mass)
    t_bound = times[-1]
    index = i0
    taken = 0
    if np.isnan(sc[H_ABS]):  # first call: y holds y0 and T the initial time
        dop853_start(ref, loop, ws, sol, sc[T], t_bound, rtol, atol)
    while True:
        while index < i1 and times[index] <= sc[T]:
            ts = times[index]
            if np.isnan(sc[T_OLD]):
                sol.sample[:] = sol.y
            else:
                if sc[DENSE] == 0.0:
                    dop853_dense(ref, loop, ws, sol, tab)
                x = (ts - sc[T_OLD]) / sc[H_PREV]
                for a in range(len(sol.sample)):
                    acc = 0.0
                    for r in range(6, -1, -1):  # Horner in x and 1 - x, as scipy
                        acc += sol.F[r, a]
                        acc *= x if (6 - r) % 2 == 0 else 1.0 - x
                    sol.sample[a] = acc + sol.y_old[a]
            pos, vel, att, omg = split(sol.sample, n)
            sc[DRIFT] = max(sc[DRIFT], project(att))
            closed_loop(ref, loop, ts, pos, vel, att, omg, ws)
            code, uav, value = divergence(pos, vel, att, omg, ws)
            if code != OK:
                return code, index, ts, uav, value
            record(rec, index, ts, pos, vel, att, omg, ws)
            index += 1
        if index == i1:
            return OK, index, sc[T], -1, 0.0
        if sc[T] >= t_bound:
            return STOPPED, index, sc[T], -1, 0.0
        if taken >= max_steps:
            return BUDGET, index, sc[T], -1, 0.0
        taken += 1
        if not dop853_step(ref, loop, ws, sol, tab, t_bound, rtol, atol):
            return STEP_TOO_SMALL, index, sc[T], -1, 0.0
        # every accepted step is checked, the thrust direction too: the step's last stage was
        # evaluated at the new state, so ws holds its controller signals (integrate.adaptive)
        pos, vel, att, omg = split(sol.y, n)
        code, uav, value = divergence(pos, vel, att, omg, ws)
        if code != OK:
            return code, index, sc[T], uav, value


stages_nb = jit(stages)
