"""Time integration of the closed loop.

- :func:`rkmk4_step`: a fixed-step Runge-Kutta-Munthe-Kaas method of order 4 (the real-time
  path). Positions, velocities and body rates take classical RK4 stages; the attitude is advanced
  as R0 exp(S(Theta)) in exponential coordinates, so R stays on SO(3) to rounding error with no
  re-projection. In body coordinates Theta' = dexp^{-1}_{-Theta}(omega)
  = omega + Theta x omega / 2 + Theta x (Theta x omega) / 12 + O(|Theta|^3), enough for order 4.
- :func:`adaptive`: scipy's DOP853 (order 8, dense output) on R in R^{3x3}; the drift of R off
  SO(3) stays at the tolerance level, is measured, and sampled attitudes are projected back.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from . import backend
from .closed_loop import Evaluation, Model, check, evaluate
from .dynamics import StateRate
from .jets import Array
from .so3 import cross, exp, hat, orthogonality_error, project
from .state import State


def _dexpinv(theta: Array, omega: Array) -> Array:
    tw = cross(theta, omega)
    return omega + 0.5 * tw + cross(theta, tw) / 12.0


def _advance(s: State, r0: Array, dt: float, k: StateRate, theta: Array) -> State:
    return State(
        t=s.t + dt,
        position=s.position + dt * k.velocity,
        velocity=s.velocity + dt * k.acceleration,
        attitude=r0 @ exp(theta),
        angular_velocity=s.angular_velocity + dt * k.angular_acceleration,
    )


def rkmk4_step(model: Model, state: State, dt: float, first: Evaluation | None = None) -> State:
    """One RKMK4 step of length dt; ``first`` may pass the evaluation at ``state`` if known."""
    if backend.fast():
        from . import kernel_bridge

        return kernel_bridge.rkmk4_step(model, state, dt)
    r0 = state.attitude
    k1 = (first or evaluate(model, state)).rate
    d1 = k1.body_rate
    k2 = evaluate(model, _advance(state, r0, 0.5 * dt, k1, 0.5 * dt * d1)).rate
    d2 = _dexpinv(0.5 * dt * d1, k2.body_rate)
    k3 = evaluate(model, _advance(state, r0, 0.5 * dt, k2, 0.5 * dt * d2)).rate
    d3 = _dexpinv(0.5 * dt * d2, k3.body_rate)
    k4 = evaluate(model, _advance(state, r0, dt, k3, dt * d3)).rate
    d4 = _dexpinv(dt * d3, k4.body_rate)
    mean = StateRate(
        *(
            (a + 2.0 * b + 2.0 * c + d) / 6.0
            for a, b, c, d in zip(
                (k1.velocity, k1.acceleration, k1.body_rate, k1.angular_acceleration),
                (k2.velocity, k2.acceleration, k2.body_rate, k2.angular_acceleration),
                (k3.velocity, k3.acceleration, k3.body_rate, k3.angular_acceleration),
                (k4.velocity, k4.acceleration, k4.body_rate, k4.angular_acceleration),
                strict=True,
            )
        )
    )
    theta = dt * (d1 + 2.0 * d2 + 2.0 * d3 + d4) / 6.0
    return _advance(state, r0, dt, mean, theta)


def fixed_step(
    model: Model, state: State, dt: float, steps: int
) -> Iterator[tuple[State, Evaluation]]:
    """Yield (state, evaluation at that state) before each of ``steps`` RKMK4 steps and once at
    the end, checking every accepted state for divergence."""
    for _ in range(steps):
        ev = evaluate(model, state)
        check(state, ev.control)
        yield state, ev
        state = rkmk4_step(model, state, dt, ev)
    ev = evaluate(model, state)
    check(state, ev.control)
    yield state, ev


def pack(s: State) -> Array:
    return np.concatenate(
        [s.position.ravel(), s.velocity.ravel(), s.attitude.ravel(), s.angular_velocity.ravel()]
    )


def unpack(t: float, y: Array, n: int) -> State:
    p, v, r, w = np.split(y, [3 * n, 6 * n, 15 * n])
    return State(t, p.reshape(n, 3), v.reshape(n, 3), r.reshape(n, 3, 3), w.reshape(n, 3))


@dataclass
class Stats:
    """Cost and quality figures of one integration."""

    steps: int = 0
    evaluations: int = 0
    max_drift: float = 0.0  # max |R^T R - I| before projection


def adaptive(
    model: Model,
    state: State,
    sample_times: Array,
    rtol: float,
    atol: float,
    progress: Callable[[float], None] | None = None,
    stats: Stats | None = None,
) -> Iterator[tuple[State, Evaluation]]:
    """DOP853 from ``state`` over ``sample_times`` (the first is state.t); yields the state,
    with R projected onto SO(3), and its evaluation at each sample time. Every accepted step is
    checked for divergence."""
    n = model.n
    stats = Stats() if stats is None else stats
    if backend.fast():
        yield from _adaptive_kernel(model, state, sample_times, rtol, atol, progress, stats)
        return

    def fun(t: float, y: Array) -> Array:
        s = unpack(t, y, n)
        k = evaluate(model, s).rate
        stats.evaluations += 1
        dr = s.attitude @ hat(k.body_rate)  # (5c)
        return np.concatenate(
            [k.velocity.ravel(), k.acceleration.ravel(), dr.ravel(), k.angular_acceleration.ravel()]
        )

    from scipy.integrate import DOP853  # here, not at the top: it is slow to import

    solver = DOP853(fun, state.t, pack(state), float(sample_times[-1]), rtol=rtol, atol=atol)
    index = 0
    while True:
        interp = solver.dense_output() if solver.t_old is not None else None
        while index < len(sample_times) and sample_times[index] <= solver.t:
            ts = float(sample_times[index])
            y = solver.y if interp is None else interp(ts)
            s = unpack(ts, y, n)
            stats.max_drift = max(stats.max_drift, float(orthogonality_error(s.attitude).max()))
            s = s.replace(attitude=project(s.attitude))
            ev = evaluate(model, s)
            check(s, ev.control)
            yield s, ev
            index += 1
        if index == len(sample_times):
            return
        if solver.status != "running":
            raise RuntimeError(f"DOP853 stopped at t = {solver.t:.4f} s before the end")
        message = solver.step()
        stats.steps += 1
        if solver.status == "failed":
            from .closed_loop import STEP_TOO_SMALL_REASON, DivergenceError

            reason = STEP_TOO_SMALL_REASON if "step size" in str(message) else str(message)
            raise DivergenceError(solver.t, -1, reason)
        # Every accepted step, not only the samples: a run that crosses f_d3 = 0 between two
        # samples would otherwise stall in ever smaller steps near the singularity of (17b).
        s = unpack(solver.t, solver.y, n)
        check(s, None)
        check(s, evaluate(model, s).control)
        if progress is not None:
            progress(solver.t)


def _adaptive_kernel(
    model: Model,
    state: State,
    sample_times: Array,
    rtol: float,
    atol: float,
    progress: Callable[[float], None] | None,
    stats: Stats,
) -> Iterator[tuple[State, Evaluation]]:
    """:func:`adaptive` on the numba kernel: the whole run is compiled, then replayed."""
    from . import kernel_bridge

    rec, st, error = kernel_bridge.run_adaptive(model, state, sample_times, rtol, atol, progress)
    stats.steps, stats.evaluations, stats.max_drift = (
        st["steps"],
        st["evaluations"],
        st["max_drift"],
    )
    for i in range(len(rec.t)):
        s = State(float(rec.t[i]), rec.position[i], rec.velocity[i], rec.attitude[i],
                  rec.angular_velocity[i])  # fmt: skip
        yield s, evaluate(model, s)
    if error is not None:
        raise error
