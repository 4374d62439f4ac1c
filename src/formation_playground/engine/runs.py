"""The closed loop from Python: evaluations, stepping and whole runs on the maths (compiled or
plain, as ``execution.kernels`` says), with their divergence checks and the work per call."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from ..errors import DivergenceError, StepLimitError
from ..maths import closed_loop, dop853, dop853_tableau, hybrid, links, rkmk4
from ..maths.jets import Array
from ..maths.model import Evaluation, Frame, Model, Recording, Reference, evaluation, recording
from .execution import kernels
from .state import State

#: The reason given when DOP853's step falls below the spacing of floating-point numbers (as
#: scipy's message says): the solution is blowing up or the tolerances cannot be met.
STEP_TOO_SMALL_REASON = (
    "DOP853's step fell below the spacing of floating-point numbers (the run is blowing up, "
    "or rtol/atol cannot be met: loosen integrator.rtol/atol or use method rk4)"
)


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
    if code == closed_loop.STATE_NOT_FINITE:
        raise DivergenceError(t, uav, "state is not finite")
    if code == closed_loop.THRUST_DIRECTION:
        raise DivergenceError(
            t, uav, f"thrust direction left the half-space f_d3 > 0 (f_d3 = {value:.3g})"
        )
    if code == closed_loop.STEP_TOO_SMALL:
        raise DivergenceError(t, -1, STEP_TOO_SMALL_REASON)
    if code == closed_loop.STOPPED:
        raise RuntimeError(f"DOP853 stopped at t = {t:.4f} s before the end")


def step(
    model: Model, state: State, dt: float, steps: int, scratch: Evaluation | None = None
) -> State:
    """``steps`` RKMK4 steps with their checks; raises DivergenceError with the last good state
    attached as ``exc.state``. ``scratch``: an ``evaluation(model.n)`` to work in (a caller
    that steps often keeps one: allocating its arrays costs as much as a step at n = 5)."""
    return step_sampled(model, state, dt, steps, 0, 0, scratch)[0]


#: What rkmk4.advance records into when nothing is sampled (its shape does not matter).
_NO_SAMPLES = recording(0, 0)


def step_sampled(
    model: Model,
    state: State,
    dt: float,
    steps: int,
    phase: int,
    every: int,
    scratch: Evaluation | None = None,
) -> tuple[State, Recording]:
    """``steps`` RKMK4 steps as :func:`step`, in one compiled call, and the samples taken on
    the way: the state after step j (1 <= j <= steps) with its evaluation whenever
    (phase + j) % every == 0 (``every`` = 0: none). A DivergenceError carries the samples
    taken before it as ``exc.samples``."""
    pos, vel, att, omg = _arrays(state)
    work = scratch if scratch is not None else evaluation(model.n)
    due = 0 if every <= 0 else (phase % every + steps) // every
    rec = recording(due, model.n) if due else _NO_SAMPLES
    with np.errstate(all="ignore"):
        code, t, t_fail, uav, value, rows = kernels().rkmk4_advance(
            model, float(state.t), float(dt), int(steps), pos, vel, att, omg,
            rkmk4.stages(model.n), work, rec, int(phase), int(every),
        )  # fmt: skip
    good = State(t, pos, vel, att, omg)
    samples = Recording(*(a[:rows] for a in rec))
    if code:
        try:
            raise_divergence(code, t_fail, uav, value)
        except DivergenceError as exc:
            exc.state = good  # type: ignore[attr-defined]
            exc.samples = samples  # type: ignore[attr-defined]
            raise
    return good, samples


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
        if code in (closed_loop.OK, closed_loop.BUDGET):
            if max_steps is not None and sol.scalars[dop853.STEPS] > max_steps:
                error = StepLimitError(
                    f"DOP853 took more than {max_steps} steps and reached only t = {t:.4g} s of "
                    f"{times[-1]:g} s: integrator.rtol = {rtol:g} / atol = {atol:g} are too "
                    "tight for this run (or it is blowing up); loosen them, use method rk4, or "
                    "raise the limit (--max-steps)"
                )
                break
            if code == closed_loop.BUDGET:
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
    st = rkmk4.stages(model.n)
    run, t = kernels().rkmk4_run, float(state.t)
    chunk = steps_per_call(model.n)
    for k0 in range(0, steps + 1, chunk):
        k1 = min(k0 + chunk, steps + 1)
        with np.errstate(all="ignore"):
            code, t, uav, value = run(
                model, t, float(dt), k0, k1, steps, every, pos, vel, att, omg, st, ev, rec
            )
        if code:
            raise_divergence(code, t, uav, value)
        if progress is not None:
            progress(t)
    return rec


# ---- messages over links (links.py, hybrid.py) -----------------------------------------------
class Breakpoints(NamedTuple):
    """The times where the hybrid run stops: events and output samples, merged."""

    times: Array  # (B,) s, increasing
    kinds: Array  # (B,) bits hybrid.BROADCAST | ARRIVAL | OUTPUT
    index: Array  # (B, 3): broadcast k, arrival k, output sample (-1 where not that kind)


def breakpoints(net: links.Network, sample_times: Array) -> Breakpoints:
    """Broadcasts k / rate, arrivals k / rate + delay and the sample times up to the last sample,
    merged where they coincide (to 1e-9 s relative)."""
    end = float(sample_times[-1])
    parts = [(np.asarray(sample_times, dtype=float), hybrid.OUTPUT)]
    if not net.continuous:
        k = np.arange(int(np.floor(end / net.period + 1e-9)) + 1)
        parts.append((k * net.period, hybrid.BROADCAST))
        arrivals = k * net.period + net.delay
        parts.append((arrivals[arrivals <= end * (1 + 1e-12) + 1e-12], hybrid.ARRIVAL))
    times = np.concatenate([t for t, _ in parts])
    kinds = np.concatenate([np.full(len(t), kind) for t, kind in parts])
    numbers = np.concatenate([np.arange(len(t)) for t, _ in parts])
    order = np.lexsort((kinds, times))
    times, kinds, numbers = times[order], kinds[order], numbers[order]
    new = np.ones(len(times), dtype=bool)
    new[1:] = np.diff(times) > 1e-9 * np.maximum(1.0, np.abs(times[1:]))
    group = np.cumsum(new) - 1
    out_t = times[new].copy()
    out_kind = np.zeros(len(out_t), dtype=np.int64)
    index = np.full((len(out_t), 3), -1, dtype=np.int64)
    column = {hybrid.BROADCAST: 0, hybrid.ARRIVAL: 1, hybrid.OUTPUT: 2}
    for kind, col in column.items():
        mask = kinds == kind
        out_kind[group[mask]] |= kind
        index[group[mask], col] = numbers[mask]
    # a sample time is kept exactly (the recording's t), an event merged into it moves onto it
    sample = index[:, 2] >= 0
    out_t[sample] = np.asarray(sample_times, dtype=float)[index[sample, 2]]
    return Breakpoints(out_t, out_kind, index)


def hybrid_steps(times: Array, dt: float) -> int:
    """The steps hybrid.run takes over breakpoints ``times``: each span between two of them in
    equal steps of at most dt, at least one (scenario/budget.py counts a run's with it)."""
    spans = np.diff(times)
    return int(np.maximum(1, np.ceil(spans / dt - 1e-9)).sum())


def run_hybrid(
    model: Model,
    net: links.Network,
    state: State,
    sample_times: Array,
    dt: float,
    progress: Callable[[float], None] | None = None,
) -> tuple[Recording, dict[str, float], links.Inbox]:
    """The closed loop with messages (hybrid.run) over ``sample_times`` (the first is state.t),
    RKMK4 steps of at most ``dt`` aligned with every event: the recorded samples, the stats
    (steps, messages sent / delivered / lost / out of range) and the final inbox (its ``log``
    holds the range switches). Raises DivergenceError."""
    pos, vel, att, omg = _arrays(state)
    times = np.ascontiguousarray(sample_times, dtype=float)
    bp = breakpoints(net, times)
    ev, rec = evaluation(model.n), recording(len(times), model.n)
    st = rkmk4.stages(model.n)
    box = start_inbox(model, net, state)
    k = kernels()
    per_break = max(1.0, float(np.ceil(np.max(np.diff(bp.times), initial=0.0) / dt)))
    chunk = max(1, int(steps_per_call(model.n, cost=2) / per_break))
    steps = 0
    for b0 in range(0, len(bp.times), chunk):
        b1 = min(b0 + chunk, len(bp.times))
        with np.errstate(all="ignore"):
            code, t, uav, value = k.hybrid_run(
                model, net, box, bp.times, bp.kinds, bp.index, b0, b1, float(dt),
                pos, vel, att, omg, st, ev, rec,
            )  # fmt: skip
        if code:
            raise_divergence(code, t, uav, value)
        if progress is not None:
            progress(t)
    steps = hybrid_steps(bp.times, dt)
    c = box.counters
    stats = {
        "steps": steps,
        # per step 3 stages and its start (at a breakpoint: the one after its events), plus one
        # per broadcast (before its arrivals) and the last breakpoint's
        "evaluations": 4 * steps + int(((bp.kinds & hybrid.BROADCAST) > 0).sum()) + 1,
        "dt": float(dt),
        "breakpoints": len(bp.times),
        "messages_sent": int(c[links.SENT]),
        "messages_delivered": int(c[links.DELIVERED]),
        "messages_lost": int(c[links.LOST]),
        "messages_out_of_range": int(c[links.OUT_OF_RANGE]),
        "range_switches": int(box.log_count[0]),
    }
    return rec, stats, box


def window_breakpoints(net: links.Network, t0: float, t1: float) -> Breakpoints:
    """The events in [t0, t1) and t1 itself (no output): one call of ``advance_hybrid``. An
    event within 1e-9 s below a bound counts as at it, so consecutive windows share none."""
    times, kinds, index = [np.array([t0, t1])], [np.zeros(2, dtype=np.int64)], []
    index.append(np.full((2, 3), -1, dtype=np.int64))
    if not net.continuous:
        eps = 1e-9
        for kind, col, offset in ((hybrid.BROADCAST, 0, 0.0), (hybrid.ARRIVAL, 1, net.delay)):
            first = int(np.ceil((t0 - offset - eps) / net.period))
            k = np.arange(max(first, 0), int(np.ceil((t1 - offset - eps) / net.period)))
            at = k * net.period + offset
            k, at = k[at >= t0 - eps], at[at >= t0 - eps]
            times.append(np.maximum(at, t0))
            kinds.append(np.full(len(k), kind, dtype=np.int64))
            rows = np.full((len(k), 3), -1, dtype=np.int64)
            rows[:, col] = k
            index.append(rows)
    t, kind, idx = np.concatenate(times), np.concatenate(kinds), np.concatenate(index)
    order = np.lexsort((kind, t))
    t, kind, idx = t[order], kind[order], idx[order]
    # merge equal times: one breakpoint with the union of the kinds
    keep = np.r_[True, np.diff(t) > 1e-12]
    group = np.cumsum(keep) - 1
    out_kind = np.zeros(keep.sum(), dtype=np.int64)
    out_idx = np.full((keep.sum(), 3), -1, dtype=np.int64)
    np.bitwise_or.at(out_kind, group, kind)
    for col in range(3):
        has = idx[:, col] >= 0
        out_idx[group[has], col] = idx[has, col]
    return Breakpoints(t[keep].copy(), out_kind, out_idx)


def advance_hybrid(
    model: Model, net: links.Network, box: links.Inbox, state: State, dt: float, steps: int
) -> State:
    """``steps`` steps of ``dt`` of the closed loop with messages, from ``state`` with the inbox
    ``box`` (changed in place), events in between handled as hybrid.run does; the stepping
    API's counterpart of rkmk4.advance. Raises DivergenceError with the state at the start of
    the call attached as ``exc.state``."""
    if steps <= 0:  # as rkmk4.advance: no steps, no change
        return state
    pos, vel, att, omg = _arrays(state)
    t0 = float(state.t)
    t1 = t0 + steps * dt
    bp = window_breakpoints(net, t0, t1)
    with np.errstate(all="ignore"):
        code, t, uav, value = kernels().hybrid_run(
            model, net, box, bp.times, bp.kinds, bp.index, 0, len(bp.times) - 1, float(dt),
            pos, vel, att, omg, rkmk4.stages(model.n), evaluation(model.n), recording(1, model.n),
        )  # fmt: skip
    if code:
        try:
            raise_divergence(code, t, uav, value)
        except DivergenceError as exc:
            exc.state = state  # type: ignore[attr-defined]
            raise
    return State(t1, pos, vel, att, omg)


def start_inbox(model: Model, net: links.Network, state: State) -> links.Inbox:
    """An empty inbox for a run from ``state`` (observers at the neighbours' p_e,j)."""
    box = links.inbox(net, model.n)
    with np.errstate(all="ignore"):
        kernels().hybrid_start_observer(net, box, evaluate(model, state).control.p_e)
    return box


def evaluate_received(model: Model, net: links.Network, box: links.Inbox, state: State):
    """Every signal of the closed loop at ``state`` where each UAV computes from ``box``."""
    out = evaluation(model.n)
    with np.errstate(all="ignore"):
        kernels().hybrid_evaluate(model, net, box, float(state.t), *_arrays(state), out)
    return out


#: Link states for drawing (per pair): messages fresh, messages older than 2 / rate (or none
#: yet), out of range.
LIVE, STALE, DROPPED = 0, 1, 2


def link_states(net: links.Network, box: links.Inbox, t: float) -> Array:
    """Per pair of net.pairs: LIVE, STALE (the older of its two messages is above 2 / rate,
    or one end holds nothing) or DROPPED (out of range). Continuous links are always live."""
    states = np.full(len(net.pairs), LIVE, dtype=np.int64)
    if net.continuous:
        return states
    age = t - box.stamp.reshape(-1, 2)  # nan where nothing is held
    with np.errstate(invalid="ignore"):
        stale = ~(np.nan_to_num(age, nan=np.inf) <= 2.0 * net.period).all(axis=1)
    states[stale] = STALE
    states[box.up == 0] = DROPPED
    return states
