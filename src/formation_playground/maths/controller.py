"""The decentralised formation controller: virtual input (14), thrust (16)-(17), attitude (18)-(20).

:func:`control` evaluates it for all UAVs in the order of the working notes; each step is a pure
function of one UAV's values, named as the step:

1.  p_e, v_e (7);  2. u_e (14);  3. w, f (16), f_d (17a);  4. the actual virtual input u_bar (13);
5.  p_e', v_e' (12);  6. u_e' by differentiating (14) with the neighbours' p_e', v_e';
7.  w', f', f_d';  8. u_bar' (uses omega, never omega', so there is no algebraic loop with tau);
9.  p_e'', v_e'';  10. u_e'' (information from two hops away: f_j' needs u_e,j');
11. w'', f_d'';  12. R_d (17b), omega_d (18) and omega_d';  13. R~, omega~ (19) and tau (20).

Steps 2, 6 and 10 are sums over the edges of the graphs, O(|E|); the others are sweeps over the
UAVs, O(n). All derivatives are exact (jets); nothing here uses finite differences.
"""

from __future__ import annotations

import math

from . import tilt
from .compiler import inline, inner, jit, per_literal
from .links import add_link_sums
from .model import Control, Model, Reference, Sigma
from .saturation import sigma, sigma_acceleration, sigma_rate
from .vec3 import (
    E3,
    add,
    cross,
    dot,
    hat,
    mat_add,
    mat_mul,
    mat_scale,
    mat_t_vec,
    mat_vec,
    matrix,
    neg,
    scale,
    store_matrix,
    store_vector,
    sub,
    third_column,
    transpose,
    vector,
)


# ---- steps 2, 6, 10: the virtual input (14) and its derivatives ---------------------------------
@inline
def sigma_jet(order: int, x0, x1, x2, i: int, j: int, k0: float, c: float):
    """Derivative ``order`` of sigma(x_i - x_j) (j < 0: of sigma(x_i))."""
    d0 = vector(x0, i) if j < 0 else sub(vector(x0, i), vector(x0, j))
    if order == 0:
        return sigma(d0, k0, c)
    d1 = vector(x1, i) if j < 0 else sub(vector(x1, i), vector(x1, j))
    if order == 1:
        return sigma_rate(d0, d1, k0, c)
    d2 = vector(x2, i) if j < 0 else sub(vector(x2, i), vector(x2, j))
    return sigma_acceleration(d0, d1, d2, k0, c)


@per_literal  # orders apart: a step at n = 5 is 16-18 % slower with the order a variable
@jit
def add_edge_sums(order: int, x0, x1, x2, edges, s: Sigma, out) -> None:
    """Add sum_j sigma_ij(x_i - x_j) (derivative ``order``) to out: edge (i, j) adds
    sigma(x_i - x_j) to UAV i and, sigma being odd, its negative to UAV j (graph.py)."""
    for e in range(len(edges)):
        i, j = edges[e, 0], edges[e, 1]
        term = sigma_jet(order, x0, x1, x2, i, j, s.k0[e], s.c[e])
        for a in range(3):
            out[i, a] += term[a]
            out[j, a] -= term[a]


@inline
def own_terms(model: Model, order: int, p0, p1, p2, v0, v1, v2, out) -> None:
    """out_i <- -(out_i + alpha_i s_pi(p_e,i) + beta_i s_vi(v_e,i)), derivative ``order``: (14)
    from its neighbour sums."""
    sp, sv = model.sigma_p, model.sigma_v
    for i in range(len(out)):
        own_p = sigma_jet(order, p0, p1, p2, i, -1, sp.k0[i], sp.c[i])
        own_v = sigma_jet(order, v0, v1, v2, i, -1, sv.k0[i], sv.c[i])
        for a in range(3):
            out[i, a] = -(out[i, a] + model.alpha[i] * own_p[a] + model.beta[i] * own_v[a])


@per_literal
@inner
def virtual_input(model: Model, order: int, p0, p1, p2, v0, v1, v2, out) -> None:
    """Derivative ``order`` of u_e (14) into out (n, 3), from the jets of p_e and v_e:
    u_e,i = -sum_j [a_ij s_pij(p_e,i - p_e,j) + b_ij s_vij(v_e,i - v_e,j)]
            - alpha_i s_pi(p_e,i) - beta_i s_vi(v_e,i)."""
    out[:] = 0.0
    add_edge_sums(order, p0, p1, p2, model.position_edges, model.sigma_pe, out)
    add_edge_sums(order, v0, v1, v2, model.velocity_edges, model.sigma_ve, out)
    own_terms(model, order, p0, p1, p2, v0, v1, v2, out)


@inner
def received_input(model: Model, rx, order: int, w_f, dw_f, p0, p1, p2, v0, v1, v2, out) -> None:
    """Derivative ``order`` of u_e (14) where each UAV reads its received messages (links.py)
    for its neighbours' values."""
    out[:] = 0.0
    add_link_sums(model, rx, order, w_f, dw_f, p0, p1, p2, v0, v1, v2, out)
    own_terms(model, order, p0, p1, p2, v0, v1, v2, out)


# ---- the per-UAV steps --------------------------------------------------------------------------
@inline
def tracking_errors(r_f, rho_r, drho_r, rho, drho):
    """1. (7) in the formation frame: p_e = R_f^T (rho_r - rho), v_e = R_f^T (rho_r' - rho')."""
    return mat_t_vec(r_f, sub(rho_r, rho)), mat_t_vec(r_f, sub(drho_r, drho))


@inline
def thrust(m, f_r, m_rf, u_e):
    """3. (16), (17a): w = f_r e3 + m M u_e with M = R_r^T R_f; f = |w|, f_d = w / f."""
    w = add(scale(f_r, E3), scale(m, mat_vec(m_rf, u_e)))
    f = math.sqrt(dot(w, w))
    return w, f, scale(1.0 / f, w)


@inline
def actual_virtual_input(m, r_f, f, r, f_r, r_r):
    """4. (13) with the actual attitude R: u_bar = R_f^T (f R e3 - f_r R_r e3) / m."""
    return mat_t_vec(
        r_f, scale(1.0 / m, sub(scale(f, third_column(r)), scale(f_r, third_column(r_r))))
    )


@inline
def error_rates(w_f, p_e, v_e, u_bar):
    """5. (12): p_e' = -S(omega_f) p_e + v_e, v_e' = -S(omega_f) v_e + u_bar."""
    return add(neg(cross(w_f, p_e)), v_e), add(neg(cross(w_f, v_e)), u_bar)


@inline
def thrust_rates(m, df_r, m_rf, w_r, w_f, u_e, du_e, f, f_d):
    """7. M' = -S(omega_r) M + M S(omega_f); w' = f_r' e3 + m (M' u_e + M u_e');
    f' = f_d^T w', f_d' = (w' - f' f_d) / f."""
    dm = mat_add(mat_scale(-1.0, mat_mul(hat(w_r), m_rf)), mat_mul(m_rf, hat(w_f)))
    dw = add(scale(df_r, E3), scale(m, add(mat_vec(dm, u_e), mat_vec(m_rf, du_e))))
    df = dot(f_d, dw)
    return dm, dw, df, scale(1.0 / f, sub(dw, scale(df, f_d)))


@inline
def actual_virtual_input_rate(m, r_f, w_f, u_bar, f, df, r, omega, f_r, df_r, r_r, w_r):
    """8. u_bar' = -S(omega_f) u_bar
    + R_f^T (f' R e3 + f R S(omega) e3 - f_r' R_r e3 - f_r R_r S(omega_r) e3) / m."""
    inertial = sub(
        add(scale(df, third_column(r)), scale(f, mat_vec(r, cross(omega, E3)))),
        add(scale(df_r, third_column(r_r)), scale(f_r, mat_vec(r_r, cross(w_r, E3)))),
    )
    return add(neg(cross(w_f, u_bar)), mat_t_vec(r_f, scale(1.0 / m, inertial)))


@inline
def error_accelerations(w_f, dw_f, p_e, dp_e, v_e, dv_e, du_bar):
    """9. p_e'' = -S(omega_f') p_e - S(omega_f) p_e' + v_e';  likewise v_e'' with u_bar'."""
    ddp_e = add(neg(add(cross(dw_f, p_e), cross(w_f, dp_e))), dv_e)
    ddv_e = add(neg(add(cross(dw_f, v_e), cross(w_f, dv_e))), du_bar)
    return ddp_e, ddv_e


@inline
def thrust_direction_acceleration(
    m, ddf_r, m_rf, dm, w_r, dw_r, w_f, dw_f, u0, u1, u2, f, df, f_d, df_d, dw
):
    """11. M'' = -S(omega_r') M - S(omega_r) M' + M' S(omega_f) + M S(omega_f');
    w'' = f_r'' e3 + m (M'' u_e + 2 M' u_e' + M u_e''); f_d'' from f f_d = w, differentiated
    twice."""
    ddm = mat_add(
        mat_add(mat_scale(-1.0, mat_mul(hat(dw_r), m_rf)), mat_scale(-1.0, mat_mul(hat(w_r), dm))),
        mat_add(mat_mul(dm, hat(w_f)), mat_mul(m_rf, hat(dw_f))),
    )
    ddw = add(
        scale(ddf_r, E3),
        scale(m, add(add(mat_vec(ddm, u0), scale(2.0, mat_vec(dm, u1))), mat_vec(m_rf, u2))),
    )
    ddf = dot(df_d, dw) + dot(f_d, ddw)
    return scale(1.0 / f, sub(sub(ddw, scale(2.0 * df, df_d)), scale(ddf, f_d)))


@inline
def torque(j, k_omega, k, r, omega, r_r, w_r, dw_r, r_d, omega_d, domega_d):
    """13. (19): R~ = R_d^T R_r^T R, omega~ = omega - R^T R_r omega_r - R~^T omega_d; and (20):
    tau = -(J omega) x omega + J R^T R_r omega_r' - J (omega~ x (omega - omega~)) - K_omega omega~
          - J R~^T (omega_d x R_d^T omega_r - omega_d') + sum_a k_a e_a x R~^T e_a."""
    rt_rr = mat_mul(transpose(r), r_r)
    r_tilde = mat_mul(transpose(r_d), mat_mul(transpose(r_r), r))
    omega_tilde = sub(sub(omega, mat_vec(rt_rr, w_r)), mat_t_vec(r_tilde, omega_d))
    feedforward = mat_vec(j, mat_vec(rt_rr, dw_r))
    coupling = mat_vec(j, cross(omega_tilde, sub(omega, omega_tilde)))
    desired = mat_vec(j, mat_t_vec(r_tilde, sub(cross(omega_d, mat_t_vec(r_d, w_r)), domega_d)))
    # sum_a k_a e_a x R~^T e_a, where R~^T e_a is row a of R~
    restoring = (
        k[1] * r_tilde[1][2] - k[2] * r_tilde[2][1],
        k[2] * r_tilde[2][0] - k[0] * r_tilde[0][2],
        k[0] * r_tilde[0][1] - k[1] * r_tilde[1][0],
    )
    j_omega = mat_vec(j, omega)
    tau = add(
        sub(
            sub(add(neg(cross(j_omega, omega)), feedforward), coupling),
            add(mat_vec(k_omega, omega_tilde), desired),
        ),
        restoring,
    )
    return r_tilde, omega_tilde, tau


# ---- the 13 steps for every UAV -----------------------------------------------------------------
@inline
def control(
    model: Model, r_f, w_f, dw_f, ref: Reference, pos, vel, att, omg, c: Control, rx=None
) -> None:
    """The controller at the state (rho, rho', R, omega) = (pos, vel, att, omg), into c; each
    UAV reads its neighbours' exact values (rx None) or its received messages (links.Received).
    """
    n = len(model.mass)
    for i in range(n):  # 1.
        p_e, v_e = tracking_errors(
            r_f, vector(ref.position, i), vector(ref.velocity, i), vector(pos, i), vector(vel, i)
        )
        store_vector(c.p_e, i, p_e)
        store_vector(c.v_e, i, v_e)
    # 2. (rx None: the exact controller; numba prunes the other branch)
    if rx is None:
        virtual_input(model, 0, c.p_e, c.p_e, c.p_e, c.v_e, c.v_e, c.v_e, c.u_e)
    else:
        received_input(model, rx, 0, w_f, dw_f, c.p_e, c.p_e, c.p_e, c.v_e, c.v_e, c.v_e, c.u_e)
    for i in range(n):
        m, f_r, r_r = model.mass[i], ref.thrust[i], matrix(ref.attitude, i)
        m_rf = mat_mul(transpose(r_r), r_f)
        w, f, f_d = thrust(m, f_r, m_rf, vector(c.u_e, i))  # 3.
        u_bar = actual_virtual_input(m, r_f, f, matrix(att, i), f_r, r_r)  # 4.
        dp_e, dv_e = error_rates(w_f, vector(c.p_e, i), vector(c.v_e, i), u_bar)  # 5.
        store_matrix(c.m_rf, i, m_rf)
        store_vector(c.w, i, w)
        c.thrust[i] = f
        store_vector(c.thrust_direction, i, f_d)
        store_vector(c.u_bar, i, u_bar)
        store_vector(c.p_e_rate, i, dp_e)
        store_vector(c.v_e_rate, i, dv_e)
    if rx is None:  # 6.
        virtual_input(model, 1, c.p_e, c.p_e_rate, c.p_e, c.v_e, c.v_e_rate, c.v_e, c.u_e_rate)
    else:
        received_input(
            model, rx, 1, w_f, dw_f, c.p_e, c.p_e_rate, c.p_e, c.v_e, c.v_e_rate, c.v_e,
            c.u_e_rate,
        )  # fmt: skip
    for i in range(n):
        m, f, f_d = model.mass[i], c.thrust[i], vector(c.thrust_direction, i)
        f_r, df_r = ref.thrust[i], ref.thrust_rate[i]
        r_r, w_r = matrix(ref.attitude, i), vector(ref.angular_velocity, i)
        m_rf = matrix(c.m_rf, i)
        dm, dw, df, df_d = thrust_rates(  # 7.
            m, df_r, m_rf, w_r, w_f, vector(c.u_e, i), vector(c.u_e_rate, i), f, f_d
        )
        du_bar = actual_virtual_input_rate(  # 8.
            m, r_f, w_f, vector(c.u_bar, i), f, df, matrix(att, i), vector(omg, i), f_r, df_r,
            r_r, w_r,
        )  # fmt: skip
        ddp_e, ddv_e = error_accelerations(  # 9.
            w_f, dw_f, vector(c.p_e, i), vector(c.p_e_rate, i), vector(c.v_e, i),
            vector(c.v_e_rate, i), du_bar,
        )  # fmt: skip
        store_matrix(c.m_rf_rate, i, dm)
        store_vector(c.w_rate, i, dw)
        c.thrust_rate[i] = df
        store_vector(c.thrust_direction_rate, i, df_d)
        store_vector(c.u_bar_rate, i, du_bar)
        store_vector(c.p_e_acceleration, i, ddp_e)
        store_vector(c.v_e_acceleration, i, ddv_e)
    # 10. (information from two hops away, or relayed in messages)
    if rx is None:
        virtual_input(
            model, 2, c.p_e, c.p_e_rate, c.p_e_acceleration, c.v_e, c.v_e_rate,
            c.v_e_acceleration, c.u_e_acceleration,
        )  # fmt: skip
    else:
        received_input(
            model, rx, 2, w_f, dw_f, c.p_e, c.p_e_rate, c.p_e_acceleration, c.v_e, c.v_e_rate,
            c.v_e_acceleration, c.u_e_acceleration,
        )  # fmt: skip
    for i in range(n):
        f_d, df_d = vector(c.thrust_direction, i), vector(c.thrust_direction_rate, i)
        r_r = matrix(ref.attitude, i)
        w_r, dw_r = vector(ref.angular_velocity, i), vector(ref.angular_acceleration, i)
        ddf_d = thrust_direction_acceleration(  # 11.
            model.mass[i], ref.thrust_acceleration[i], matrix(c.m_rf, i), matrix(c.m_rf_rate, i),
            w_r, dw_r, w_f, dw_f, vector(c.u_e, i), vector(c.u_e_rate, i),
            vector(c.u_e_acceleration, i), c.thrust[i], c.thrust_rate[i], f_d, df_d,
            vector(c.w_rate, i),
        )  # fmt: skip
        r_d = tilt.rotation(f_d)  # 12. (17b), (18)
        omega_d = tilt.body_rate(f_d, df_d)
        domega_d = tilt.body_rate_derivative(f_d, df_d, ddf_d)
        r_tilde, omega_tilde, tau = torque(  # 13. (19), (20)
            matrix(model.inertia, i), matrix(model.K_omega, i), vector(model.k, i),
            matrix(att, i), vector(omg, i), r_r, w_r, dw_r, r_d, omega_d, domega_d,
        )  # fmt: skip
        store_vector(c.thrust_direction_acceleration, i, ddf_d)
        store_matrix(c.desired_rotation, i, r_d)
        store_vector(c.omega_d, i, omega_d)
        store_vector(c.omega_d_dot, i, domega_d)
        store_matrix(c.attitude_error, i, r_tilde)
        store_vector(c.omega_error, i, omega_tilde)
        store_vector(c.torque, i, tau)
