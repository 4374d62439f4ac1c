"""RKMK4: a fixed-step Runge-Kutta-Munthe-Kaas method of order 4 (the real-time path).

Positions, velocities and body rates take classical RK4 stages; the attitude is advanced as
R0 exp(S(Theta)) in exponential coordinates, so R stays on SO(3) to rounding error with no
re-projection. In body coordinates Theta' = dexp^{-1}_{-Theta}(omega)
= omega + Theta x omega / 2 + Theta x (Theta x omega) / 12 + O(|Theta|^3), enough for order 4.

Whole runs are compiled: :func:`advance` (Simulation.step) and :func:`run` (simulate with
``rk4``, recording every ``every``-th state) work on chunks of steps, so Python can report
progress between calls.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .closed_loop import OK, divergence, evaluate_into
from .compiler import inline, inner, jit, jit_holding_gil, separate
from .jets import Array
from .model import Evaluation, Model, Recording, record
from .vec3 import (
    add,
    copy_into,
    cross,
    exp_so3,
    mat_mul,
    matrix,
    scale,
    store_matrix,
    store_vector,
    vector,
)


class Stages(NamedTuple):
    """The work arrays of a step (the compiled maths allocates nothing): stage states and
    rates, k_* holding (rho', rho'', omega, omega') per stage, d the dexp^{-1}-corrected body
    rates, and next_* the step :func:`advance` takes before it checks it."""

    pos: Array
    vel: Array
    att: Array
    omg: Array
    k_vel: Array  # (4, n, 3)
    k_acc: Array
    k_omg: Array
    k_dom: Array
    d: Array
    next_pos: Array  # (n, 3)
    next_vel: Array
    next_att: Array  # (n, 3, 3)
    next_omg: Array


def stages(n: int) -> Stages:
    """Work arrays for steps of n UAVs (contents undefined)."""
    e = np.empty
    v, m, k = (n, 3), (n, 3, 3), (4, n, 3)
    return Stages(e(v), e(v), e(m), e(v), e(k), e(k), e(k), e(k), e(k), e(v), e(v), e(m), e(v))


@jit
def dexpinv(theta, omega):
    """dexp^{-1}_{-Theta}(omega) = omega + Theta x omega / 2 + Theta x (Theta x omega) / 12."""
    tw = cross(theta, omega)
    return add(add(omega, scale(0.5, tw)), scale(1.0 / 12.0, cross(theta, tw)))


@inline
def keep_rates(s: int, vel, omg, ev: Evaluation, st: Stages) -> None:
    copy_into(st.k_vel[s], vel)
    copy_into(st.k_acc[s], ev.rate.acceleration)
    copy_into(st.k_omg[s], omg)
    copy_into(st.k_dom[s], ev.rate.angular_acceleration)


@inner
def stage_state(h: float, s: int, pos, vel, att, omg, st: Stages) -> None:
    """The state advanced by h with the rates of stage s and Theta = h d_s."""
    for i in range(len(pos)):
        for a in range(3):
            st.pos[i, a] = pos[i, a] + h * st.k_vel[s, i, a]
            st.vel[i, a] = vel[i, a] + h * st.k_acc[s, i, a]
            st.omg[i, a] = omg[i, a] + h * st.k_dom[s, i, a]
        store_matrix(st.att, i, mat_mul(matrix(att, i), exp_so3(scale(h, vector(st.d[s], i)))))


@jit
def rk4_mean(k, i: int, a: int) -> float:
    """The RK4 weights (k1 + 2 k2 + 2 k3 + k4) / 6."""
    return (k[0, i, a] + 2.0 * k[1, i, a] + 2.0 * k[2, i, a] + k[3, i, a]) / 6.0


@inner
def stage_rotation(s: int, h: float, st: Stages) -> None:
    """d_s = dexp^-1_{h d_(s-1)}(omega of stage s): the Lie-algebra rate of stage s."""
    for i in range(len(st.d[s])):
        store_vector(st.d[s], i, dexpinv(scale(h, vector(st.d[s - 1], i)), vector(st.k_omg[s], i)))


@inner
def combine(dt: float, pos, vel, att, omg, st: Stages) -> None:
    """The step from the four stages: RK4 weights on the vector parts, R <- R exp(dt d)."""
    for i in range(len(pos)):
        for a in range(3):
            pos[i, a] += dt * rk4_mean(st.k_vel, i, a)
            vel[i, a] += dt * rk4_mean(st.k_acc, i, a)
            omg[i, a] += dt * rk4_mean(st.k_dom, i, a)
        theta = (dt * rk4_mean(st.d, i, 0), dt * rk4_mean(st.d, i, 1), dt * rk4_mean(st.d, i, 2))
        store_matrix(att, i, mat_mul(matrix(att, i), exp_so3(theta)))


@separate
@inner
def step(model: Model, t: float, dt: float, pos, vel, att, omg, st: Stages, ev: Evaluation) -> None:
    """One step in place; ev must hold the evaluation at the state (stage 1). Compiled once
    and called by advance and run, not inlined in both (see compiler.inline, separate)."""
    keep_rates(0, vel, omg, ev, st)
    copy_into(st.d[0], omg)
    for s, h in ((1, 0.5 * dt), (2, 0.5 * dt), (3, dt)):
        stage_state(h, s - 1, pos, vel, att, omg, st)
        evaluate_into(model, t + h, st.pos, st.vel, st.att, st.omg, ev)
        keep_rates(s, st.vel, st.omg, ev, st)
        stage_rotation(s, h, st)
    combine(dt, pos, vel, att, omg, st)


@jit_holding_gil
def advance(
    model: Model, t: float, dt: float, steps: int, pos, vel, att, omg, st: Stages,
    ev: Evaluation, rec: Recording, phase: int, every: int,
) -> tuple[int, float, float, int, float, int]:  # fmt: skip
    """``steps`` steps in place with Simulation.step's checks: each state and its evaluation
    before a step, each new state after it. With ``every`` > 0 the state after step j
    (1 <= j <= steps) is recorded with its evaluation in the next row of ``rec`` when
    (phase + j) % every == 0 (the playground's plot samples, in the same call). Returns
    (code, t of the state kept, t of the failure, uav, f_d3, rows recorded); on failure the
    arrays hold the last good state."""
    new = (st.next_pos, st.next_vel, st.next_att, st.next_omg)
    rows = np.int64(0)  # not the literal 0: numba would compile record() once more for it
    for j in range(steps):
        evaluate_into(model, t, pos, vel, att, omg, ev)
        code, uav, value = divergence(pos, vel, att, omg, ev)
        if code != OK:
            return code, t, t, uav, value, rows
        if j > 0 and every > 0 and (phase + j) % every == 0:
            record(rec, rows, t, pos, vel, att, omg, ev)
            rows += 1
        copy_into(new[0], pos)
        copy_into(new[1], vel)
        copy_into(new[2], att)
        copy_into(new[3], omg)
        step(model, t, dt, new[0], new[1], new[2], new[3], st, ev)
        code, uav, value = divergence(new[0], new[1], new[2], new[3], None)
        if code != OK:
            return code, t, t + dt, uav, value, rows
        copy_into(pos, new[0])
        copy_into(vel, new[1])
        copy_into(att, new[2])
        copy_into(omg, new[3])
        t = t + dt
    if steps > 0 and every > 0 and (phase + steps) % every == 0:
        evaluate_into(model, t, pos, vel, att, omg, ev)
        record(rec, rows, t, pos, vel, att, omg, ev)
        rows += 1
    return OK, t, t, -1, 0.0, rows


@jit
def run(
    model: Model, t: float, dt: float, k0: int, k1: int, steps: int, every: int, pos, vel, att,
    omg, st: Stages, ev: Evaluation, rec: Recording,
) -> tuple[int, float, int, float]:  # fmt: skip
    """simulate() with rk4, for step indices k0 <= k < k1 (k = steps is the final state): check
    and, when k % every == 0, record each state, then step. Returns (code, t, uav, f_d3)."""
    for k in range(k0, k1):
        evaluate_into(model, t, pos, vel, att, omg, ev)
        code, uav, value = divergence(pos, vel, att, omg, ev)
        if code != OK:
            return code, t, uav, value
        if k % every == 0:
            record(rec, k // every, t, pos, vel, att, omg, ev)
        if k < steps:
            step(model, t, dt, pos, vel, att, omg, st, ev)
            t = t + dt
    return OK, t, -1, 0.0
