"""Between the numpy objects of the core (Model, State, Evaluation) and the numba kernels.

``pack(model)`` turns a Model into the kernels' plain arrays once (cached per Model object);
the functions here have the signatures of their numpy counterparts in closed_loop.py,
integrate.py, simulation.py and scenario.py, which call them when the numba backend is active.
"""

from __future__ import annotations

import threading
import weakref
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import kernel as k
from . import kernel as ks
from .closed_loop import STEP_TOO_SMALL_REASON, DivergenceError, Evaluation, Model
from .controller import Control
from .dynamics import StateRate
from .errors import StepLimitError
from .formation import Circle, FrameJet, Line, Loop
from .jets import Array
from .reference import Reference, ReferenceModel
from .state import State


def pack_reference(ref: ReferenceModel) -> k.KernelReference:
    m = ref.motion
    params = np.zeros(9)
    if isinstance(m, Line):
        code = k.LINE
        params[:3], params[3:6] = m.origin, m.velocity
    elif isinstance(m, Circle | Loop):
        code = k.CIRCLE if isinstance(m, Circle) else k.LOOP
        params[:3] = m.center
        params[6:] = m.radius, m.angular_velocity, m.phase
    else:  # pragma: no cover - every FrameMotion is handled above
        raise TypeError(f"the numba backend has no frame motion {type(m).__name__}")
    h = ref.heading
    return k.KernelReference(
        motion=code,
        motion_params=params,
        scale_params=np.array([ref.scale.amplitude, ref.scale.period, ref.scale.phase], float),
        heading=k.TILT if h.kind == "tilt" else k.PIN,
        body_axis=k.AXIS_X if h.body_axis == "x" else k.AXIS_Y,
        direction=np.ascontiguousarray(h.direction, dtype=float),
        shape=np.ascontiguousarray(ref.shape, dtype=float),
        mass=np.ascontiguousarray(ref.mass, dtype=float),
        gravity=float(ref.gravity),
    )


def _c(x: object, dtype: type = float) -> Array:
    return np.ascontiguousarray(x, dtype=dtype)


def pack_loop(model: Model) -> k.KernelLoop:
    p, g = model.plant, model.gains
    return k.KernelLoop(
        mass=_c(p.mass),
        inertia=_c(p.inertia),
        inertia_inv=_c(p.inertia_inv),
        gravity=float(p.gravity),
        alpha=_c(g.alpha),
        beta=_c(g.beta),
        sp_k0=_c(g.sigma_p.k0),
        sp_c=_c(g.sigma_p.c),
        sv_k0=_c(g.sigma_v.k0),
        sv_c=_c(g.sigma_v.c),
        pe_edges=_c(g.position_graph.edges.reshape(-1, 2), np.int64),
        pe_k0=_c(g.sigma_pe.k0),
        pe_c=_c(g.sigma_pe.c),
        ve_edges=_c(g.velocity_graph.edges.reshape(-1, 2), np.int64),
        ve_k0=_c(g.sigma_ve.k0),
        ve_c=_c(g.sigma_ve.c),
        K_omega=_c(g.K_omega),
        k=_c(g.k),
    )


@dataclass
class Packed:
    ref: k.KernelReference
    loop: k.KernelLoop
    ws: k.Workspace  # scratch for evaluate() and step(); copied out before it is returned
    lock: threading.Lock  # the kernels release the GIL: one thread at a time uses ws


_PACKED: dict[int, Packed] = {}


def pack(model: Model) -> Packed:
    """The kernel form of ``model``, computed once per Model object (models are immutable)."""
    key = id(model)
    packed = _PACKED.get(key)
    if packed is None:
        ref, loop = pack_reference(model.reference), pack_loop(model)
        packed = Packed(ref, loop, k.workspace(model.n), threading.Lock())
        _PACKED[key] = packed
        weakref.finalize(model, _PACKED.pop, key, None)
    return packed


def _state_arrays(s: State) -> tuple[Array, Array, Array, Array]:
    return (_c(s.position), _c(s.velocity), _c(s.attitude), _c(s.angular_velocity))


def evaluation_from(ws: k.Workspace, s: State) -> Evaluation:
    """An Evaluation holding copies of the signals in ``ws`` (evaluated at ``s``)."""
    ws = k.Workspace(*(np.array(a) for a in ws))
    frame = FrameJet(tuple(ws.frame_position), tuple(ws.frame_rotation))
    ref = Reference(
        position=ws.ref_position[0],
        velocity=ws.ref_position[1],
        acceleration=ws.ref_position[2],
        attitude=ws.ref_attitude,
        angular_velocity=ws.ref_omega,
        angular_acceleration=ws.ref_omega_dot,
        thrust=ws.ref_thrust[0],
        thrust_rate=ws.ref_thrust[1],
        thrust_acceleration=ws.ref_thrust[2],
        heading_clearance=ws.ref_clearance,
    )
    ctrl = Control(
        thrust=ws.thrust[0],
        torque=ws.torque,
        p_e=ws.p_e[0],
        v_e=ws.v_e[0],
        u_e=ws.u_e[0],
        u_bar=ws.u_bar[0],
        thrust_direction=ws.f_d[0],
        desired_rotation=ws.r_d,
        omega_d=ws.omega_d,
        omega_d_dot=ws.omega_d_dot,
        attitude_error=ws.r_tilde,
        omega_error=ws.omega_tilde,
    )
    rate = StateRate(s.velocity, ws.acceleration, s.angular_velocity, ws.angular_acceleration)
    return Evaluation(frame, ref, ctrl, rate)


def evaluate(model: Model, state: State) -> Evaluation:
    """closed_loop.evaluate on the kernel."""
    p = pack(model)
    with p.lock:
        k.closed_loop(p.ref, p.loop, float(state.t), *_state_arrays(state), p.ws)
        return evaluation_from(p.ws, state)


def raise_divergence(code: int, t: float, uav: int, value: float) -> None:
    """Turn a kernel's divergence code into the exception closed_loop.check raises."""
    if code == ks.STATE_NOT_FINITE:
        raise DivergenceError(t, uav, "state is not finite")
    if code == ks.THRUST_DIRECTION:
        raise DivergenceError(
            t, uav, f"thrust direction left the half-space f_d3 > 0 (f_d3 = {value:.3g})"
        )
    if code == ks.STEP_TOO_SMALL:
        raise DivergenceError(t, -1, STEP_TOO_SMALL_REASON)
    if code == ks.STOPPED:
        raise RuntimeError(f"DOP853 stopped at t = {t:.4f} s before the end")


def rkmk4_step(model: Model, state: State, dt: float) -> State:
    """integrate.rkmk4_step on the kernel (one step, no divergence check)."""
    p = pack(model)
    pos, vel, att, omg = (np.array(a, dtype=float) for a in _state_arrays(state))
    st, ws = ks.stages(model.n), k.workspace(model.n)
    ks.rkmk4_step(p.ref, p.loop, float(state.t), float(dt), pos, vel, att, omg, st, ws)
    return State(state.t + dt, pos, vel, att, omg)


def step(model: Model, state: State, dt: float, steps: int) -> State:
    """``steps`` RKMK4 steps with the checks of Simulation.step; raises DivergenceError with the
    last good state attached as ``exc.state``."""
    p = pack(model)
    pos, vel, att, omg = (np.array(a, dtype=float) for a in _state_arrays(state))
    with p.lock:
        code, t, t_fail, uav, value = ks.rkmk4_steps(
            p.ref, p.loop, float(state.t), float(dt), int(steps), pos, vel, att, omg, p.ws
        )
    good = State(t, pos, vel, att, omg)
    if code:
        try:
            raise_divergence(code, t_fail, uav, value)
        except DivergenceError as exc:
            exc.state = good  # type: ignore[attr-defined]
            raise
    return good


def reference_extrema(ref: ReferenceModel, times: Array) -> tuple[Array, Array, Array]:
    """scenario.reference_thrust_per_mass on the kernel."""
    return k.reference_extrema(pack_reference(ref), _c(times))


def _tableau() -> ks.Tableau:
    from . import kernel_dop853 as c

    return ks.Tableau(_c(c.A), _c(c.B), _c(c.C), _c(c.E3), _c(c.E5), _c(c.D))


CHUNK = 500  # samples or steps per kernel call at most: progress is reported between calls
#: UAV-steps of RKMK4 per kernel call (about 0.5 s on this machine's 2.5 us per UAV-step): a
#: kernel call cannot be interrupted, so Ctrl-C takes effect within about that long whatever n.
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
) -> tuple[ks.Recording, dict[str, float], Exception | None]:
    """integrate.adaptive on the kernel: the recorded samples, the stats and the error that
    stopped the run early (None if it ran to the end; the recording then holds every sample).
    More than ``max_steps`` accepted steps stop the run with a StepLimitError."""
    p, ws = pack(model), k.workspace(model.n)
    times = _c(sample_times)
    sol = ks.dop853(18 * model.n)
    sol.y[:] = np.concatenate([a.ravel() for a in _state_arrays(state)])
    sol.scalars[ks.T] = float(state.t)  # dop853_run starts the solver on its first call
    rec = ks.recording(len(times), model.n)
    tab = _tableau()
    index, error = 0, None
    budget = steps_per_call(model.n, cost=3)
    samples = max(1, min(CHUNK, 4 * WORK_PER_CALL // max(1, model.n)))
    while index < len(times):
        end = min(index + samples, len(times))
        code, index, t, uav, value = ks.dop853_run(
            p.ref, p.loop, ws, sol, tab, times, index, end, rtol, atol, rec, budget
        )
        if code in (ks.OK, ks.BUDGET):
            if max_steps is not None and sol.scalars[ks.STEPS] > max_steps:
                error = StepLimitError(
                    f"DOP853 took more than {max_steps} steps and reached only t = {t:.4g} s of "
                    f"{times[-1]:g} s: integrator.rtol = {rtol:g} / atol = {atol:g} are too "
                    "tight for this run (or it is blowing up); loosen them, use method rk4, or "
                    "raise the limit (--max-steps)"
                )
                break
            if code == ks.BUDGET:
                if progress is not None:
                    progress(float(sol.scalars[ks.T]))
                continue
        if code:
            try:
                raise_divergence(code, t, uav, value)
            except (DivergenceError, RuntimeError) as exc:
                error = exc
            break
        if progress is not None:
            progress(float(sol.scalars[ks.T]))
    sc = sol.scalars
    stats = {
        "steps": int(sc[ks.STEPS]),
        "evaluations": int(sc[ks.EVALS]),
        "max_drift": float(sc[ks.DRIFT]),
    }
    return ks.Recording(*(a[:index] for a in rec)), stats, error


def run_fixed(
    model: Model,
    state: State,
    dt: float,
    steps: int,
    every: int,
    progress: Callable[[float], None] | None = None,
) -> ks.Recording:
    """integrate.fixed_step on the kernel, recording every ``every``-th state."""
    p, ws = pack(model), k.workspace(model.n)
    pos, vel, att, omg = (np.array(a, dtype=float) for a in _state_arrays(state))
    rec = ks.recording(steps // every + 1, model.n)
    t = float(state.t)
    chunk = steps_per_call(model.n)
    for k0 in range(0, steps + 1, chunk):
        k1 = min(k0 + chunk, steps + 1)
        code, t, uav, value = ks.rk4_run(
            p.ref, p.loop, t, float(dt), k0, k1, steps, every, pos, vel, att, omg, ws, rec
        )
        if code:
            raise_divergence(code, t, uav, value)
        if progress is not None:
            progress(t)
    return rec
