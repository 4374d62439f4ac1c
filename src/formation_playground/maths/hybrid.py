"""The closed loop with messages is hybrid: it flows between events and jumps at them.

Events are the broadcast times t_k = k / rate (every UAV captures its jet, the range states move,
each link decides whether it will deliver) and the arrival times t_k + delay (the inbox
changes). Between two events the received messages are fixed and the held signals smooth in t,
so the closed loop is a smooth ODE there; at an event the inbox, hence u_e and R_d, jump.

:func:`run` integrates it with RKMK4 steps aligned with the events: every event and every output
time is a breakpoint, and the interval between two breakpoints is cut into equal steps of at
most dt. No step straddles an event, so RKMK4 keeps its order 4 on each smooth piece and the
only error left is that of the pieces (tests/integration/test_communication.py measures the
order in dt). The observer's state (links.py, POSITION messages) takes RK4 stages with the
plant. Broadcasts use the state at t_k and the inbox before any arrival at t_k (so with zero
delay, the message of t_k is used from t_k on, and it was computed from the messages of
t_(k-1)).
"""

from __future__ import annotations

import math

from .closed_loop import OK, divergence, evaluate_received
from .compiler import inline, jit, separate
from .links import POSITION, Inbox, Network, Received, broadcast, deliver
from .model import Evaluation, Model, Recording, record
from .rkmk4 import Stages, combine, keep_rates, stage_rotation, stage_state
from .vec3 import copy_into

# the kinds of a breakpoint (bits)
BROADCAST, ARRIVAL, OUTPUT = 1, 2, 4


@inline
def step(
    model: Model, net: Network, inbox: Inbox, t: float, dt: float, pos, vel, att, omg,
    st: Stages, ev: Evaluation,
) -> None:  # fmt: skip
    """One RKMK4 step in place, the observer's state (inbox.observer) with RK4 alongside;
    ev and inbox.observer_rate must hold the evaluation at the state (stage 1)."""
    observer, obs_st, obs_k = inbox.observer, inbox.observer_stage, inbox.observer_rates
    keep_rates(0, vel, omg, ev, st)
    copy_into(obs_k[0], inbox.observer_rate)
    copy_into(st.d[0], omg)
    for s, h in ((1, 0.5 * dt), (2, 0.5 * dt), (3, dt)):
        stage_state(h, s - 1, pos, vel, att, omg, st)
        for link in range(len(observer)):
            for a in range(6):
                obs_st[link, a] = observer[link, a] + h * obs_k[s - 1, link, a]
        rx = Received(net, inbox, obs_st, inbox.observer_rate)
        evaluate_received(model, rx, t + h, st.pos, st.vel, st.att, st.omg, ev)
        keep_rates(s, st.vel, st.omg, ev, st)
        copy_into(obs_k[s], inbox.observer_rate)
        stage_rotation(s, h, st)
    combine(dt, pos, vel, att, omg, st)
    for link in range(len(observer)):
        for a in range(6):
            observer[link, a] += dt * (
                obs_k[0, link, a] + 2.0 * obs_k[1, link, a] + 2.0 * obs_k[2, link, a]
                + obs_k[3, link, a]
            ) / 6.0  # fmt: skip


@separate
@jit
def evaluate_now(model: Model, net: Network, inbox: Inbox, t: float, pos, vel, att, omg, ev):
    """The evaluation at the state with the inbox as it is (and the observer's rate)."""
    rx = Received(net, inbox, inbox.observer, inbox.observer_rate)
    evaluate_received(model, rx, t, pos, vel, att, omg, ev)


@jit
def run(
    model: Model, net: Network, inbox: Inbox, times, kinds, index, b0: int, b1: int,
    dt: float, pos, vel, att, omg, st: Stages, ev: Evaluation, rec: Recording,
) -> tuple[int, float, int, float]:  # fmt: skip
    """Breakpoints b0 <= b < b1 (``times``, ``kinds`` bits, ``index``: (B, 3) the broadcast,
    arrival and output numbers): at each, broadcast, deliver, evaluate, check, record, then
    step to the next breakpoint in equal steps of at most dt. The state arrays hold the state
    at times[b0] on entry and at times[b1] (or the last good state) on return.
    Returns (code, t, uav, f_d3)."""
    last = len(times) - 1
    for b in range(b0, b1):
        t = times[b]
        kind = kinds[b]
        if kind & BROADCAST:
            evaluate_now(model, net, inbox, t, pos, vel, att, omg, ev)
            broadcast(net, inbox, index[b, 0], t, pos, ev.control)
        if kind & ARRIVAL:
            deliver(net, inbox, index[b, 1])
        evaluate_now(model, net, inbox, t, pos, vel, att, omg, ev)
        code, uav, value = divergence(pos, vel, att, omg, ev)
        if code != OK:
            return code, t, uav, value
        if kind & OUTPUT:
            record(rec, index[b, 2], t, pos, vel, att, omg, ev)
        if b == last:
            return OK, t, -1, 0.0
        span = times[b + 1] - t
        steps = max(1, math.ceil(span / dt - 1e-9))
        h = span / steps
        for s in range(steps):
            if s > 0:
                evaluate_now(model, net, inbox, t + s * h, pos, vel, att, omg, ev)
                code, uav, value = divergence(pos, vel, att, omg, ev)
                if code != OK:
                    return code, t + s * h, uav, value
            step(model, net, inbox, t + s * h, h, pos, vel, att, omg, st, ev)
    return OK, times[b1] if b1 <= last else times[last], -1, 0.0


@jit
def start_observer(net: Network, inbox: Inbox, p_e) -> None:
    """POSITION messages: each observer starts at its neighbour's p_e,j(0), v^ = 0."""
    if net.mode != POSITION:
        return
    for link in range(len(inbox.observer)):
        j = net.pairs[link // 2, 1 - link % 2]
        for a in range(3):
            inbox.observer[link, a] = p_e[j, a]
            inbox.observer[link, 3 + a] = 0.0
