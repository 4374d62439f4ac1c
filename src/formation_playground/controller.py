"""The decentralised formation controller: virtual input (14), thrust (16)-(17), attitude (18)-(20).

One call evaluates the closed loop for all UAVs at once, in the order of the working notes:

1.  p_e, v_e (7);  2. u_e (14);  3. w, f (16), f_d (17a);  4. the actual virtual input u_bar (13);
5.  p_e', v_e' (12);  6. u_e' by differentiating (14) with the neighbours' p_e', v_e';
7.  w', f', f_d';  8. u_bar' (uses omega, never omega', so there is no algebraic loop with tau);
9.  p_e'', v_e'';  10. u_e'' (information from two hops away: f_j' needs u_e,j');
11. w'', f_d'';  12. R_d (17b), omega_d (18) and omega_d';  13. R~, omega~ (19) and tau (20).

All derivatives are exact (jets); nothing here uses finite differences.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import tilt
from .formation import FrameJet
from .graph import Graph
from .jets import Array, Jet
from .reference import Reference
from .saturation import sigma_jet
from .so3 import E3, cross, hat
from .state import Plant, State


@dataclass(frozen=True)
class Sigma:
    """Parameters of one family of sigma functions, one entry per row (UAV or edge)."""

    k0: Array
    c: Array  # (k0/kinf)^2, 0 for linear
    kinf: Array  # the bound M_sigma (inf for linear)


@dataclass(frozen=True)
class Gains:
    """Controller parameters: weights alpha_i, beta_i, the graphs A and B, the sigma functions of
    every term of (14), and the attitude gains K_omega,i and k_i = (k_1i, k_2i, k_3i) of (20)."""

    alpha: Array  # (n,)
    beta: Array  # (n,)
    position_graph: Graph  # a_ij
    velocity_graph: Graph  # b_ij
    sigma_p: Sigma  # sigma_p,i (rows: UAVs)
    sigma_v: Sigma  # sigma_v,i (rows: UAVs)
    sigma_pe: Sigma  # sigma_p,ij (rows: position edges; symmetric by construction)
    sigma_ve: Sigma  # sigma_v,ij (rows: velocity edges)
    K_omega: Array  # (n, 3, 3)
    k: Array  # (n, 3)
    epsilon: Array  # (n,) thrust margin eps_i of Proposition 15, N


@dataclass(frozen=True)
class Control:
    """Inputs and every intermediate signal of one closed-loop evaluation (rows are UAVs)."""

    thrust: Array  # f (16) (n,)
    torque: Array  # tau (20) (n, 3)
    p_e: Array  # (7a) (n, 3)
    v_e: Array  # (7b) (n, 3)
    u_e: Array  # desired virtual input (14)
    u_bar: Array  # actual virtual input (13)
    thrust_direction: Array  # f_d (17a)
    desired_rotation: Array  # R_d (17b)
    omega_d: Array  # (18)
    omega_d_dot: Array
    attitude_error: Array  # R~ (19) (n, 3, 3)
    omega_error: Array  # omega~ (19)


def virtual_input(p_e: Jet, v_e: Jet, gains: Gains) -> Jet:
    """Jet of u_e (14):
    u_e,i = -sum_j [a_ij s_pij(p_e,i - p_e,j) + b_ij s_vij(v_e,i - v_e,j)]
            - alpha_i s_pi(p_e,i) - beta_i s_vi(v_e,i).
    """
    ga, gb = gains.position_graph, gains.velocity_graph
    sp = sigma_jet(tuple(ga.differences(x) for x in p_e), gains.sigma_pe.k0, gains.sigma_pe.c)
    sv = sigma_jet(tuple(gb.differences(x) for x in v_e), gains.sigma_ve.k0, gains.sigma_ve.c)
    own_p = sigma_jet(p_e, gains.sigma_p.k0, gains.sigma_p.c)
    own_v = sigma_jet(v_e, gains.sigma_v.k0, gains.sigma_v.c)
    a, b = gains.alpha[:, None], gains.beta[:, None]
    return tuple(
        -(ga.accumulate(sp[k]) + gb.accumulate(sv[k]) + a * own_p[k] + b * own_v[k])
        for k in range(len(p_e))
    )


def _mv(m: Array, v: Array) -> Array:
    return np.einsum("nij,nj->ni", m, v)


def _to_frame(x: Array, r_f: Array) -> Array:
    """R_f^T x for rows x."""
    return x @ r_f


def control(state: State, ref: Reference, frame: FrameJet, plant: Plant, gains: Gains) -> Control:
    r, omega = state.attitude, state.angular_velocity
    m = plant.mass[:, None]
    r_f, w_f, dw_f = frame.rotation[0], frame.omega, frame.omega_dot
    r_r, w_r, dw_r = ref.attitude, ref.angular_velocity, ref.angular_acceleration
    f_r, df_r, ddf_r = (
        ref.thrust[:, None],
        ref.thrust_rate[:, None],
        ref.thrust_acceleration[:, None],
    )

    # 1. (7)
    p_e = _to_frame(ref.position - state.position, r_f)
    v_e = _to_frame(ref.velocity - state.velocity, r_f)
    # 2. (14)
    (u_e,) = virtual_input((p_e,), (v_e,), gains)
    # 3. (16), (17a) with M = R_r^T R_f
    big_m = np.swapaxes(r_r, -1, -2) @ r_f
    w = f_r * E3 + m * _mv(big_m, u_e)
    f = np.linalg.norm(w, axis=-1)[:, None]
    f_d = w / f
    # 4. (13) with the actual attitude: u_bar = R_f^T (f R e3 - f_r R_r e3) / m
    r_e3, rr_e3 = r[:, :, 2], r_r[:, :, 2]
    u_bar = _to_frame((f * r_e3 - f_r * rr_e3) / m, r_f)
    # 5. (12)
    dp_e = -cross(w_f, p_e) + v_e
    dv_e = -cross(w_f, v_e) + u_bar
    # 6. u_e'
    du_e = virtual_input((p_e, dp_e), (v_e, dv_e), gains)[1]
    # 7. M' = -S(w_r) M + M S(w_f);  w' = f_r' e3 + m (M' u_e + M u_e')
    s_wr, s_wf = hat(w_r), hat(w_f)
    dm = -s_wr @ big_m + big_m @ s_wf
    dw = df_r * E3 + m * (_mv(dm, u_e) + _mv(big_m, du_e))
    df = np.sum(f_d * dw, axis=-1, keepdims=True)
    df_d = (dw - f_d * df) / f
    # 8. u_bar' = -S(w_f) u_bar + R_f^T (f' R e3 + f R S(w) e3 - f_r' R_r e3 - f_r R_r S(w_r) e3)/m
    r_we3 = _mv(r, cross(omega, E3))
    rr_we3 = _mv(r_r, cross(w_r, E3))
    du_bar = -cross(w_f, u_bar) + _to_frame(
        (df * r_e3 + f * r_we3 - df_r * rr_e3 - f_r * rr_we3) / m, r_f
    )
    # 9. second derivatives of the errors
    ddp_e = -cross(dw_f, p_e) - cross(w_f, dp_e) + dv_e
    ddv_e = -cross(dw_f, v_e) - cross(w_f, dv_e) + du_bar
    # 10. u_e''
    ddu_e = virtual_input((p_e, dp_e, ddp_e), (v_e, dv_e, ddv_e), gains)[2]
    # 11. M'' and w'', then f_d'' from f f_d = w differentiated twice
    ddm = -hat(dw_r) @ big_m - s_wr @ dm + dm @ s_wf + big_m @ hat(dw_f)
    ddw = ddf_r * E3 + m * (_mv(ddm, u_e) + 2.0 * _mv(dm, du_e) + _mv(big_m, ddu_e))
    ddf = np.sum(df_d * dw + f_d * ddw, axis=-1, keepdims=True)
    ddf_d = (ddw - 2.0 * df_d * df - f_d * ddf) / f
    # 12. (17b), (18)
    r_d = tilt.rotation(f_d)
    omega_d = tilt.body_rate(f_d, df_d)
    domega_d = tilt.body_rate_derivative(f_d, df_d, ddf_d)
    # 13. (19), (20)
    r_t = np.swapaxes(r, -1, -2)
    r_tilde = np.swapaxes(r_d, -1, -2) @ np.swapaxes(r_r, -1, -2) @ r
    r_tilde_t = np.swapaxes(r_tilde, -1, -2)
    omega_ref = _mv(r_t @ r_r, w_r)  # R^T R_r omega_r
    omega_tilde = omega - omega_ref - _mv(r_tilde_t, omega_d)
    j = plant.inertia
    j_omega = _mv(j, omega)
    feedforward = _mv(j, _mv(r_t @ r_r, dw_r))
    coupling = _mv(j, cross(omega_tilde, omega - omega_tilde))
    desired = _mv(
        j,
        _mv(r_tilde_t, cross(omega_d, _mv(np.swapaxes(r_d, -1, -2), w_r)) - domega_d),
    )
    restoring = sum(
        gains.k[:, a, None] * cross(np.eye(3)[a], r_tilde[:, a, :]) for a in range(3)
    )  # sum_j k_j e_j x R~^T e_j; R~^T e_j is row j of R~
    torque = (
        -cross(j_omega, omega)
        + feedforward
        - coupling
        - _mv(gains.K_omega, omega_tilde)
        - desired
        + restoring
    )
    return Control(
        thrust=f[:, 0],
        torque=torque,
        p_e=p_e,
        v_e=v_e,
        u_e=u_e,
        u_bar=u_bar,
        thrust_direction=f_d,
        desired_rotation=r_d,
        omega_d=omega_d,
        omega_d_dot=domega_d,
        attitude_error=r_tilde,
        omega_error=omega_tilde,
    )


def attitude_lyapunov(ctrl: Control, gains: Gains, plant: Plant) -> Array:
    """V_i = sum_j k_ji (1 - e_j^T R~_i e_j) + 1/2 omega~_i^T J_i omega~_i (Theorem 6), per UAV."""
    diag = np.diagonal(ctrl.attitude_error, axis1=-2, axis2=-1)
    w = ctrl.omega_error
    return np.sum(gains.k * (1.0 - diag), axis=-1) + 0.5 * np.sum(w * _mv(plant.inertia, w), -1)
