"""The closed loop from Python: evaluations, stepping and whole runs on the compiled maths.

The maths (loop.py and the modules it calls) is compiled by numba on first use and cached on
disk. Until then it can run as plain Python (compiler.plain_python): the same functions, the
same operations, slower. ``warm_up.compile_in_background`` makes a process use the plain
execution while a child process compiles and caches the maths, then load it: the playground
moves at once after a fresh install. Everything else compiles on first use (once per machine).
"""

from __future__ import annotations

import contextlib
import functools
import sys
import threading
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import numpy as np

from . import dop853, dop853_tableau, loop, reference, rkmk4
from .compiler import MODULES, plain_python
from .errors import StepLimitError
from .jets import Array
from .model import Evaluation, Frame, Model, Recording, Reference, evaluation, recording
from .state import State

#: The reason given when DOP853's step falls below the spacing of floating-point numbers (as
#: scipy's message says): the solution is blowing up or the tolerances cannot be met.
STEP_TOO_SMALL_REASON = (
    "DOP853's step fell below the spacing of floating-point numbers (the run is blowing up, "
    "or rtol/atol cannot be met: loosen integrator.rtol/atol or use method rk4)"
)


class DivergenceError(RuntimeError):
    """The run left the region where the controller is defined; it was stopped, not returned."""

    def __init__(self, t: float, uav: int, reason: str) -> None:
        # ``uav`` is the 0-based index (-1: not one UAV's fault); the message says "UAV k",
        # 1-based, as the GUI and the paper count.
        self.t, self.uav, self.reason = t, uav, reason
        who = f", UAV {uav + 1}" if uav >= 0 else ""
        super().__init__(f"run diverged at t = {t:.4f} s{who}: {reason}")


class Kernels(NamedTuple):
    """The entry points into the maths, compiled or plain."""

    evaluate_into: Callable[..., Any]
    references: Callable[..., Any]
    reference_extrema: Callable[..., Any]
    rkmk4_step: Callable[..., Any]
    rkmk4_advance: Callable[..., Any]
    rkmk4_run: Callable[..., Any]
    dop853_run: Callable[..., Any]


COMPILED = Kernels(
    loop.evaluate_into,
    reference.references,
    reference.reference_extrema,
    rkmk4.step,
    rkmk4.advance,
    rkmk4.run,
    dop853.run,
)


@functools.cache
def plain() -> Kernels:
    """The same entry points executed as plain Python (no compile)."""
    modules = [sys.modules[f"{__package__}.{name}"] for name in MODULES]
    f = plain_python(modules)
    return Kernels(
        f["loop.evaluate_into"],
        f["reference.references"],
        f["reference.reference_extrema"],
        f["rkmk4.step"],
        f["rkmk4.advance"],
        f["rkmk4.run"],
        f["dop853.run"],
    )


_compiling: threading.Event | None = None  # while set and not done: the plain execution
_this_thread = threading.local()  # .kernels: an execution forced for one thread


def kernels() -> Kernels:
    """The compiled entry points, or the plain ones until ``plain_until``'s event is set
    (with the stepping path compiled from ``compiled_for_stepping`` on)."""
    forced = getattr(_this_thread, "kernels", None)
    if forced is not None:
        return forced
    waiting = _compiling
    if waiting is None or waiting.is_set():
        return COMPILED
    return plain() if _stepping is None else _stepping


#: What the playground steps (evaluations, references, RKMK4 steps) compiled, whole runs still
#: plain: what a first start uses from the moment the compile has got that far.
_stepping: Kernels | None = None


def compiled_for_stepping() -> None:
    """Use the compiled evaluations, references and RKMK4 steps from now on (the whole-run
    integrators stay plain until ``plain_until``'s event is set)."""
    global _stepping
    _stepping = COMPILED._replace(rkmk4_run=plain().rkmk4_run, dop853_run=plain().dop853_run)


@contextlib.contextmanager
def compiled_in_this_thread() -> Iterator[None]:
    """Run the body on the compiled maths in this thread, whatever the others use."""
    _this_thread.kernels = COMPILED
    try:
        yield
    finally:
        _this_thread.kernels = None


def plain_until(done: threading.Event | None) -> None:
    """Use the plain-Python execution until ``done`` is set (None: compiled from now on)."""
    global _compiling, _stepping
    _compiling, _stepping = done, None


def wait_until_compiled(timeout: float | None = None) -> bool:
    """Wait (at most ``timeout`` s) until the compiled maths is in use; True once it is.

    For background work that would be a hundred times slower as plain Python and would only
    take the CPU from the live simulation during a first start (the playground's trade-off
    curve)."""
    waiting = _compiling
    return True if waiting is None else waiting.wait(timeout)


# ---- calls --------------------------------------------------------------------------------------
def _arrays(s: State) -> tuple[Array, Array, Array, Array]:
    """Fresh contiguous copies of the state arrays (the compiled code works in place)."""
    return tuple(  # type: ignore[return-value]
        np.array(a, dtype=float, order="C")
        for a in (s.position, s.velocity, s.attitude, s.angular_velocity)
    )


def evaluate(model: Model, state: State) -> Evaluation:
    """Every signal of the closed loop at ``state`` (fresh arrays)."""
    out = evaluation(model.n)
    with np.errstate(all="ignore"):  # outside the domain (f_d3 -> -1): inf/nan, checked later
        kernels().evaluate_into(model, float(state.t), *_arrays(state), out)
    return out


def reference_at(model: Model, t: float) -> tuple[Frame, Reference]:
    """The frame jet and every UAV's reference (6) at time t."""
    ev = evaluation(model.n)
    kernels().references(model, float(t), ev.frame, ev.reference)
    return ev.frame, ev.reference


def reference_extrema(model: Model, times: Array) -> tuple[Array, Array, Array]:
    """Per UAV over ``times``: min f_r / m, its time, and the smallest heading clearance."""
    ev, n = evaluation(model.n), model.n
    best, when, clearance = np.empty(n), np.empty(n), np.empty(n)
    times = np.ascontiguousarray(times, dtype=float)
    kernels().reference_extrema(model, times, ev.frame, ev.reference, best, when, clearance)
    return best, when, clearance


def raise_divergence(code: int, t: float, uav: int, value: float) -> None:
    """Turn a compiled run's return code into the exception it stands for."""
    if code == loop.STATE_NOT_FINITE:
        raise DivergenceError(t, uav, "state is not finite")
    if code == loop.THRUST_DIRECTION:
        raise DivergenceError(
            t, uav, f"thrust direction left the half-space f_d3 > 0 (f_d3 = {value:.3g})"
        )
    if code == loop.STEP_TOO_SMALL:
        raise DivergenceError(t, -1, STEP_TOO_SMALL_REASON)
    if code == loop.STOPPED:
        raise RuntimeError(f"DOP853 stopped at t = {t:.4f} s before the end")


def rkmk4_step(model: Model, state: State, dt: float) -> State:
    """One RKMK4 step from ``state`` (no divergence check)."""
    pos, vel, att, omg = _arrays(state)
    ev, k = evaluation(model.n), kernels()
    with np.errstate(all="ignore"):
        k.evaluate_into(model, float(state.t), pos, vel, att, omg, ev)
        k.rkmk4_step(model, float(state.t), float(dt), pos, vel, att, omg,
                     rkmk4.stages(model.n), ev)  # fmt: skip
    return State(state.t + dt, pos, vel, att, omg)


def step(model: Model, state: State, dt: float, steps: int) -> State:
    """``steps`` RKMK4 steps with their checks; raises DivergenceError with the last good state
    attached as ``exc.state``."""
    pos, vel, att, omg = _arrays(state)
    with np.errstate(all="ignore"):
        code, t, t_fail, uav, value = kernels().rkmk4_advance(
            model, float(state.t), float(dt), int(steps), pos, vel, att, omg, evaluation(model.n)
        )
    good = State(t, pos, vel, att, omg)
    if code:
        try:
            raise_divergence(code, t_fail, uav, value)
        except DivergenceError as exc:
            exc.state = good  # type: ignore[attr-defined]
            raise
    return good


TABLEAU = dop853.Tableau(*(np.ascontiguousarray(getattr(dop853_tableau, name), dtype=float)
                           for name in dop853.Tableau._fields))  # fmt: skip
CHUNK = 500  # samples or steps per compiled call at most: progress is reported between calls
#: UAV-steps of RKMK4 per compiled call (about 0.5 s on this machine at ~2.5 us per UAV-step): a
#: compiled call cannot be interrupted, so Ctrl-C takes effect within about that long whatever n.
WORK_PER_CALL = 200_000


def steps_per_call(n: int, cost: int = 1) -> int:
    """Steps of ``cost`` RKMK4 steps each (a DOP853 step is about 3) that fit WORK_PER_CALL."""
    return max(1, min(CHUNK, WORK_PER_CALL // max(1, n * cost)))


def run_adaptive(
    model: Model,
    state: State,
    sample_times: Array,
    rtol: float,
    atol: float,
    progress: Callable[[float], None] | None = None,
    max_steps: int | None = None,
) -> tuple[Recording, dict[str, float], Exception | None]:
    """DOP853 over ``sample_times`` (the first is state.t): the recorded samples, the stats and
    the error that stopped the run early (None if it ran to the end). More than ``max_steps``
    accepted steps stop the run with a StepLimitError."""
    times = np.ascontiguousarray(sample_times, dtype=float)
    ev, sol = evaluation(model.n), dop853.solver(18 * model.n)
    sol.y[:] = np.concatenate([a.ravel() for a in _arrays(state)])
    sol.scalars[dop853.T] = float(state.t)  # dop853.run starts the solver on its first call
    rec = recording(len(times), model.n)
    run, index, error = kernels().dop853_run, 0, None
    budget = steps_per_call(model.n, cost=3)
    samples = max(1, min(CHUNK, 4 * WORK_PER_CALL // max(1, model.n)))
    while index < len(times):
        end = min(index + samples, len(times))
        with np.errstate(all="ignore"):
            code, index, t, uav, value = run(
                model, ev, sol, TABLEAU, times, index, end, rtol, atol, rec, budget
            )
        if code in (loop.OK, loop.BUDGET):
            if max_steps is not None and sol.scalars[dop853.STEPS] > max_steps:
                error = StepLimitError(
                    f"DOP853 took more than {max_steps} steps and reached only t = {t:.4g} s of "
                    f"{times[-1]:g} s: integrator.rtol = {rtol:g} / atol = {atol:g} are too "
                    "tight for this run (or it is blowing up); loosen them, use method rk4, or "
                    "raise the limit (--max-steps)"
                )
                break
            if code == loop.BUDGET:
                if progress is not None:
                    progress(float(sol.scalars[dop853.T]))
                continue
        if code:
            try:
                raise_divergence(code, t, uav, value)
            except (DivergenceError, RuntimeError) as exc:
                error = exc
            break
        if progress is not None:
            progress(float(sol.scalars[dop853.T]))
    sc = sol.scalars
    stats = {
        "steps": int(sc[dop853.STEPS]),
        "evaluations": int(sc[dop853.EVALS]),
        "max_drift": float(sc[dop853.DRIFT]),
    }
    return Recording(*(a[:index] for a in rec)), stats, error


def run_fixed(
    model: Model,
    state: State,
    dt: float,
    steps: int,
    every: int,
    progress: Callable[[float], None] | None = None,
) -> Recording:
    """``steps`` RKMK4 steps recording every ``every``-th state; raises DivergenceError."""
    pos, vel, att, omg = _arrays(state)
    ev, rec = evaluation(model.n), recording(steps // every + 1, model.n)
    run, t = kernels().rkmk4_run, float(state.t)
    chunk = steps_per_call(model.n)
    for k0 in range(0, steps + 1, chunk):
        k1 = min(k0 + chunk, steps + 1)
        with np.errstate(all="ignore"):
            code, t, uav, value = run(
                model, t, float(dt), k0, k1, steps, every, pos, vel, att, omg, ev, rec
            )
        if code:
            raise_divergence(code, t, uav, value)
        if progress is not None:
            progress(t)
    return rec
