"""The data of the closed loop: the parameters (:class:`Model`) and every signal of one
evaluation (:class:`Evaluation`), as named tuples of arrays that the compiled code reads and
writes directly. Rows are UAVs (n) or edges (E); units are SI."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from .compiler import inner, separate
from .jets import Array
from .vec3 import copy_into

I64 = NDArray[np.int64]

TILT, PIN = 0, 1  # heading rules of the references (reference.py)
AXIS_X, AXIS_Y = 0, 1  # the body axis a pinned heading keeps


class Sigma(NamedTuple):
    """One sigma function per row: s(q) = k0 / sqrt(1 + c q), c = (k0/kinf)^2 (saturation.py)."""

    k0: Array
    c: Array


class Model(NamedTuple):
    """Everything that does not change along a run: references, plant and gains."""

    # the references (6): frame motion (formation.py), breathing, heading, shape p_r,i
    motion: int  # formation.LINE, CIRCLE or LOOP
    motion_params: Array  # (9,), see formation.py
    scale_params: Array  # breathing (amplitude, period s, phase rad)
    heading: int  # TILT or PIN
    body_axis: int  # AXIS_X or AXIS_Y (pin)
    direction: Array  # (3,) the pinned direction, in frame F
    shape: Array  # p_r,i (n, 3), m
    # the plant (5)
    mass: Array  # m_i (n,), kg
    inertia: Array  # J_i (n, 3, 3), kg m^2
    inertia_inv: Array  # J_i^-1
    gravity: float  # g, m/s^2
    # the gains of (14) and (20)
    alpha: Array  # (n,)
    beta: Array  # (n,)
    sigma_p: Sigma  # sigma_p,i (rows: UAVs)
    sigma_v: Sigma  # sigma_v,i (rows: UAVs)
    position_edges: I64  # (E_a, 2): a_ij = 1
    sigma_pe: Sigma  # sigma_p,ij (rows: position edges)
    velocity_edges: I64  # (E_b, 2): b_ij = 1
    sigma_ve: Sigma  # sigma_v,ij (rows: velocity edges)
    K_omega: Array  # (n, 3, 3)
    k: Array  # (k_1i, k_2i, k_3i) (n, 3)

    @property
    def n(self) -> int:
        return len(self.mass)


class Frame(NamedTuple):
    """The formation frame's jet at one instant, and what the references build from it (the
    compiled maths allocates nothing: its work arrays are here)."""

    position: Array  # rho_f^(k), k = 0..4 (5, 3)
    rotation: Array  # R_f^(k) (5, 3, 3)
    maps: Array  # M_k (5, 3, 3): rho_r^(k) = rho_f^(k) + M_k p_r (formation.shape_maps)
    heading: Array  # h^(k) = R_f^(k) d, k = 0..2, and d (4, 3) (reference.heading_jet)
    route_position: Array  # a route's rho_f^(k), k = 0..5 (6, 3) (path.frame_jet)
    route_tangent: Array  # u^(k), k = 0..4 (5, 3)
    route_series: Array  # Taylor coefficients of v_x, v_y, q and r (4, 5) (path.tangent_jet)


class Reference(NamedTuple):
    """Reference state and input (6) of every UAV at one instant."""

    position: Array  # rho_r (n, 3)
    velocity: Array  # rho_r', inertial
    acceleration: Array  # rho_r''
    attitude: Array  # R_r (n, 3, 3)
    angular_velocity: Array  # omega_r, body (n, 3)
    angular_acceleration: Array  # omega_r'
    thrust: Array  # f_r (n,)
    thrust_rate: Array  # f_r'
    thrust_acceleration: Array  # f_r''
    heading_clearance: Array  # distance from the heading rule's singularity, in [0, 1] (n,)


class Control(NamedTuple):
    """The inputs and every intermediate signal of the controller, in the notes' 13 steps."""

    p_e: Array  # (7a) (n, 3) and its derivatives
    p_e_rate: Array
    p_e_acceleration: Array
    v_e: Array  # (7b)
    v_e_rate: Array
    v_e_acceleration: Array
    u_e: Array  # desired virtual input (14)
    u_e_rate: Array
    u_e_acceleration: Array
    u_bar: Array  # actual virtual input (13)
    u_bar_rate: Array
    w: Array  # f_r e3 + m M u_e (16)
    w_rate: Array
    thrust: Array  # f (16) (n,)
    thrust_rate: Array
    thrust_direction: Array  # f_d (17a) (n, 3)
    thrust_direction_rate: Array
    thrust_direction_acceleration: Array
    m_rf: Array  # M = R_r^T R_f (n, 3, 3)
    m_rf_rate: Array
    desired_rotation: Array  # R_d (17b) (n, 3, 3)
    omega_d: Array  # (18) (n, 3)
    omega_d_dot: Array
    attitude_error: Array  # R~ (19) (n, 3, 3)
    omega_error: Array  # omega~ (19) (n, 3)
    torque: Array  # tau (20) (n, 3)


class Rates(NamedTuple):
    """The time derivative of the state (5): R' = R S(body_rate)."""

    velocity: Array  # rho' (n, 3)
    acceleration: Array  # rho'' (5b)
    body_rate: Array  # omega
    angular_acceleration: Array  # omega' (5d)


class Evaluation(NamedTuple):
    """Every signal of one closed-loop evaluation at one state."""

    frame: Frame
    reference: Reference
    control: Control
    rate: Rates


def evaluation(n: int) -> Evaluation:
    """Arrays for one evaluation of n UAVs (contents undefined until evaluated; the frame's
    work arrays that its motion does not use stay 0)."""
    e, z = np.empty, np.zeros
    v, m, s = (n, 3), (n, 3, 3), (n,)
    return Evaluation(
        Frame(z((5, 3)), z((5, 3, 3)), z((5, 3, 3)), z((4, 3)), z((6, 3)), z((5, 3)), z((4, 5))),
        Reference(e(v), e(v), e(v), e(m), e(v), e(v), e(s), e(s), e(s), e(s)),
        Control(*(e(s) if f.startswith("thrust") and "direction" not in f else
                  e(m) if f in ("m_rf", "m_rf_rate", "desired_rotation", "attitude_error") else
                  e(v) for f in Control._fields)),
        Rates(e(v), e(v), e(v), e(v)),
    )  # fmt: skip


class Recording(NamedTuple):
    """Samples of a run; the names and shapes are those of simulation.ARRAYS (T samples)."""

    t: Array  # (T,)
    position: Array  # (T, n, 3)
    velocity: Array
    attitude: Array  # (T, n, 3, 3)
    angular_velocity: Array
    attitude_error: Array  # (T, n, 3, 3)
    thrust: Array  # (T, n)
    torque: Array
    p_e: Array
    v_e: Array
    reference_position: Array
    reference_attitude: Array  # (T, n, 3, 3)
    formation_position: Array  # (T, 3)
    formation_attitude: Array  # (T, 3, 3)


def recording(samples: int, n: int) -> Recording:
    e = np.empty
    v, m = (samples, n, 3), (samples, n, 3, 3)
    return Recording(
        e(samples), e(v), e(v), e(m), e(v), e(m), e((samples, n)), e(v), e(v), e(v), e(v), e(m),
        e((samples, 3)), e((samples, 3, 3)),
    )  # fmt: skip


@separate
@inner
def record(rec: Recording, row: int, t: float, pos, vel, att, omg, ev: Evaluation) -> None:
    """Write the state and its evaluation as sample ``row``."""
    c, ref = ev.control, ev.reference
    rec.t[row] = t
    copy_into(rec.position[row], pos)
    copy_into(rec.velocity[row], vel)
    copy_into(rec.attitude[row], att)
    copy_into(rec.angular_velocity[row], omg)
    copy_into(rec.attitude_error[row], c.attitude_error)
    copy_into(rec.thrust[row], c.thrust)
    copy_into(rec.torque[row], c.torque)
    copy_into(rec.p_e[row], c.p_e)
    copy_into(rec.v_e[row], c.v_e)
    copy_into(rec.reference_position[row], ref.position)
    copy_into(rec.reference_attitude[row], ref.attitude)
    copy_into(rec.formation_position[row], ev.frame.position[0])
    copy_into(rec.formation_attitude[row], ev.frame.rotation[0])
