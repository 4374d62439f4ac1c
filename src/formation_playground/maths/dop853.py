"""DOP853 (order 8, adaptive, dense output of order 7), compiled: a transcription of
``scipy.integrate.DOP853`` (same tableau, initial step, error norm and step-size control, so the
two take the same steps; ``tests/test_integrate.py`` runs scipy's as the check).

R is integrated in R^{3x3} by (5c) R' = R S(omega); sampled attitudes are projected onto SO(3)
(the orthogonal polar factor, by Newton's iteration) and the closed loop is evaluated at each
sample. Runs are chunked by the caller (a range of samples per call) so that Python can report
progress between chunks; the solver state lives in arrays that persist across calls.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from .closed_loop import BUDGET, OK, STEP_TOO_SMALL, STOPPED, divergence, evaluate_into
from .compiler import inline, inner, jit, separate
from .jets import Array
from .model import Evaluation, Model, Recording, record
from .vec3 import (
    add,
    copy_into,
    cross,
    hat,
    mat_mul,
    matrix,
    scale,
    store_matrix,
    transpose,
    vector,
)


class Tableau(NamedTuple):
    """dop853_tableau.py as arrays."""

    A: Array  # (16, 16)
    B: Array  # (12,)
    C: Array  # (16,)
    ERROR3: Array  # (13,) the error estimators
    ERROR5: Array  # (13,)
    D: Array  # (4, 16)


class Solver(NamedTuple):
    """Solver state between calls. ``scalars``: t, h_abs (nan until :func:`run` starts), t_old
    (nan before the first step), h_previous, steps, evaluations, max_drift, dense_ready."""

    y: Array  # (N,) = (rho, rho', R, omega) flattened
    f: Array
    y_old: Array
    K: Array  # (16, N)
    F: Array  # (7, N) dense output
    y_new: Array
    sample: Array
    tol: Array  # (N,) start's work: atol + |y0| rtol
    y1: Array  # (N,) start's work: the trial state and the difference of the rates
    scalars: Array  # (8,)


T, H_ABS, T_OLD, H_PREV, STEPS, EVALS, DRIFT, DENSE = range(8)
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 8.0  # error estimator of order 7


def solver(size: int) -> Solver:
    e = np.empty
    scalars = np.full(8, np.nan)  # H_ABS stays nan until run() starts the solver
    return Solver(
        e(size), e(size), e(size), e((16, size)), e((7, size)), e(size), e(size), e(size),
        e(size), scalars,
    )  # fmt: skip


@inner
def split(y, n: int):
    """Views (rho, rho', R, omega) of a flat state."""
    return (
        y[: 3 * n].reshape((n, 3)),
        y[3 * n : 6 * n].reshape((n, 3)),
        y[6 * n : 15 * n].reshape((n, 3, 3)),
        y[15 * n :].reshape((n, 3)),
    )


@separate
@inner
def rhs(model: Model, t: float, y, out, ev: Evaluation):
    """y' = (rho', rho'', R S(omega) (5c), omega'). Compiled once and called, not inlined in
    its five places: each inlined copy would be compiled again (about 1 s of a first start; a
    run is 1 % slower as a call)."""
    n = len(model.mass)
    pos, vel, att, omg = split(y, n)
    evaluate_into(model, t, pos, vel, att, omg, ev)
    d_pos, d_vel, d_att, d_omg = split(out, n)
    copy_into(d_pos, vel)
    copy_into(d_vel, ev.rate.acceleration)
    copy_into(d_omg, ev.rate.angular_acceleration)
    for i in range(n):
        store_matrix(d_att, i, mat_mul(matrix(att, i), hat(vector(omg, i))))


@jit
def rms(x, scale_: Array) -> float:
    acc = 0.0
    for a in range(len(x)):
        acc += (x[a] / scale_[a]) ** 2
    return math.sqrt(acc) / math.sqrt(len(x))


@inline
def start(
    model: Model, ev: Evaluation, sol: Solver, t0: float, t_bound: float, rtol: float, atol: float
) -> None:
    """f(t0, y0) and scipy's select_initial_step; sol.y must hold y0. (Loops over the
    elements, not numpy's array expressions: the same operations, and array expressions cost
    numba seconds of compile, a slice assignment another 2 s of building its error message.)"""
    sc = sol.scalars
    y, f, size = sol.y, sol.f, len(sol.y)
    rhs(model, t0, y, f, ev)
    tol, y1 = sol.tol, sol.y1
    for a in range(size):
        tol[a] = atol + abs(y[a]) * rtol
    d0, d1 = rms(y, tol), rms(f, tol)
    interval = abs(t_bound - t0)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, interval)
    for a in range(size):
        y1[a] = y[a] + h0 * f[a]
    rhs(model, t0 + h0, y1, sol.y_new, ev)
    for a in range(size):
        y1[a] = sol.y_new[a] - f[a]
    d2 = rms(y1, tol) / h0
    if d1 <= 1e-15 and d2 <= 1e-15:
        h1 = max(1e-6, h0 * 1e-3)
    else:
        h1 = (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    sc[T], sc[H_ABS] = t0, min(100.0 * h0, h1, interval)
    sc[T_OLD], sc[H_PREV] = np.nan, np.nan
    sc[STEPS], sc[EVALS], sc[DRIFT], sc[DENSE] = 0.0, 2.0, 0.0, 0.0


@separate
@inner
def stage(sol: Solver, tab: Tableau, s: int, h: float, y, out) -> None:
    """out = y + h sum_{j<s} A[s, j] K[j]."""
    for a in range(len(y)):
        acc = 0.0
        for j in range(s):
            acc += tab.A[s, j] * sol.K[j, a]
        out[a] = y[a] + h * acc


@inline
def step(
    model: Model, ev: Evaluation, sol: Solver, tab: Tableau, t_bound: float, rtol: float,
    atol: float,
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
        copy_into(sol.K[0], sol.f)
        for s in range(1, 12):
            stage(sol, tab, s, h, y, sol.y_new)
            rhs(model, t + tab.C[s] * h, sol.y_new, sol.K[s], ev)
        for a in range(size):
            acc = 0.0
            for j in range(12):
                acc += tab.B[j] * sol.K[j, a]
            sol.y_new[a] = y[a] + h * acc
        rhs(model, t + h, sol.y_new, sol.K[12], ev)
        sc[EVALS] += 12.0
        # error norm with the 5th- and 3rd-order estimators
        e5, e3 = 0.0, 0.0
        for a in range(size):
            tol = atol + max(abs(y[a]), abs(sol.y_new[a])) * rtol
            x5, x3 = 0.0, 0.0
            for j in range(13):
                x5 += sol.K[j, a] * tab.ERROR5[j]
                x3 += sol.K[j, a] * tab.ERROR3[j]
            e5 += (x5 / tol) ** 2
            e3 += (x3 / tol) ** 2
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
    copy_into(sol.y_old, y)
    copy_into(y, sol.y_new)
    copy_into(sol.f, sol.K[12])
    sc[STEPS] += 1.0
    sc[DENSE] = 0.0
    return True


@inline
def dense_output(model: Model, ev: Evaluation, sol: Solver, tab: Tableau) -> None:
    """The interpolant of the last step (scipy's DOP853._dense_output_impl): 3 more stages."""
    sc = sol.scalars
    h, t_old = sc[H_PREV], sc[T_OLD]
    for s in range(13, 16):
        stage(sol, tab, s, h, sol.y_old, sol.y_new)
        rhs(model, t_old + tab.C[s] * h, sol.y_new, sol.K[s], ev)
    sc[EVALS] += 3.0
    for a in range(len(sol.y)):  # element by element, as in start()
        dy = sol.y[a] - sol.y_old[a]
        sol.F[0, a] = dy
        sol.F[1, a] = h * sol.K[0, a] - dy
        sol.F[2, a] = 2.0 * dy - h * (sol.f[a] + sol.K[0, a])
    for r in range(4):
        for a in range(len(sol.y)):
            acc = 0.0
            for j in range(16):
                acc += tab.D[r, j] * sol.K[j, a]
            sol.F[3 + r, a] = h * acc
    sc[DENSE] = 1.0


@separate
@jit
def project(att) -> float:
    """Replace each R by its orthogonal polar factor (the nearest rotation) and return the
    largest max |R^T R - I| before. Newton's iteration X <- (X + X^{-T}) / 2 converges
    quadratically; from the drift of an integrator three iterations reach rounding."""
    drift = 0.0
    for i in range(len(att)):
        x = matrix(att, i)
        xtx = mat_mul(transpose(x), x)
        for a in range(3):
            for b in range(3):
                drift = max(drift, abs(xtx[a][b] - (1.0 if a == b else 0.0)))
        for _ in range(3):
            c0, c1, c2 = cross(x[1], x[2]), cross(x[2], x[0]), cross(x[0], x[1])  # rows of cof
            det = x[0][0] * c0[0] + x[0][1] * c0[1] + x[0][2] * c0[2]
            inv_t = (scale(1.0 / det, c0), scale(1.0 / det, c1), scale(1.0 / det, c2))  # X^{-T}
            x = (
                scale(0.5, add(x[0], inv_t[0])),
                scale(0.5, add(x[1], inv_t[1])),
                scale(0.5, add(x[2], inv_t[2])),
            )
        store_matrix(att, i, x)
    return drift


@jit
def run(
    model: Model, ev: Evaluation, sol: Solver, tab: Tableau, times, i0: int, i1: int,
    rtol: float, atol: float, rec: Recording, max_steps: int,
) -> tuple[int, int, float, int, float]:  # fmt: skip
    """Samples i0 <= i < i1: step until each sample time is covered, interpolate, project R,
    evaluate, check and record. Returns (code, next sample, t, uav, f_d3). After ``max_steps``
    accepted steps it returns BUDGET, so that the caller can check for Ctrl-C and its step
    limit between calls (the solver state carries over)."""
    sc = sol.scalars
    n = len(model.mass)
    t_bound = times[-1]
    index = i0
    taken = 0
    if np.isnan(sc[H_ABS]):  # first call: y holds y0 and T the initial time
        start(model, ev, sol, sc[T], t_bound, rtol, atol)
    while True:
        while index < i1 and times[index] <= sc[T]:
            ts = times[index]
            if np.isnan(sc[T_OLD]):
                copy_into(sol.sample, sol.y)
            else:
                if sc[DENSE] == 0.0:
                    dense_output(model, ev, sol, tab)
                x = (ts - sc[T_OLD]) / sc[H_PREV]
                for a in range(len(sol.sample)):
                    acc = 0.0
                    for r in range(6, -1, -1):  # Horner in x and 1 - x, as scipy
                        acc += sol.F[r, a]
                        acc *= x if (6 - r) % 2 == 0 else 1.0 - x
                    sol.sample[a] = acc + sol.y_old[a]
            pos, vel, att, omg = split(sol.sample, n)
            sc[DRIFT] = max(sc[DRIFT], project(att))
            evaluate_into(model, ts, pos, vel, att, omg, ev)
            code, uav, value = divergence(pos, vel, att, omg, ev)
            if code != OK:
                return code, index, ts, uav, value
            record(rec, index, ts, pos, vel, att, omg, ev)
            index += 1
        if index == i1:
            return OK, index, sc[T], -1, 0.0
        if sc[T] >= t_bound:
            return STOPPED, index, sc[T], -1, 0.0
        if taken >= max_steps:
            return BUDGET, index, sc[T], -1, 0.0
        taken += 1
        if not step(model, ev, sol, tab, t_bound, rtol, atol):
            return STEP_TOO_SMALL, index, sc[T], -1, 0.0
        # every accepted step is checked, the thrust direction too: the step's last stage was
        # evaluated at the new state, so ev holds its controller signals
        pos, vel, att, omg = split(sol.y, n)
        code, uav, value = divergence(pos, vel, att, omg, ev)
        if code != OK:
            return code, index, sc[T], uav, value
