"""The closed loop at one state: references (6), controller (14)-(20) and dynamics (5).

:func:`evaluate_into` writes every signal into an :class:`~.model.Evaluation`; the integrators
(rkmk4.py, dop853.py) call it at each stage, and :func:`divergence` checks each state.
"""

from __future__ import annotations

import numpy as np

from .compiler import inline, inner, jit, separate
from .controller import control
from .dynamics import acceleration, angular_acceleration
from .formation import frame_rates
from .links import STATE, Received, hold
from .model import Evaluation, Model
from .reference import references
from .vec3 import copy_into, matrix, store_vector, vector

# Codes the compiled runs return (closed_loop.raise_divergence turns them into exceptions).
OK, STATE_NOT_FINITE, THRUST_DIRECTION, STEP_TOO_SMALL, STOPPED = 0, 1, 2, 3, 4
BUDGET = 5  # dop853.run took its step budget for this call: call again (not an error)


@separate
@jit
def evaluate_into(model: Model, t: float, pos, vel, att, omg, out: Evaluation, rx=None) -> None:
    """One closed-loop evaluation at (t, rho, rho', R, omega): the exact controller (rx left
    out), or each UAV computing from its received messages (rx: links.Received; see
    :func:`evaluate_received`). numba compiles one version per case, so the exact controller's
    code has no trace of the messages."""
    frame, ref, c, rate = out.frame, out.reference, out.control, out.rate
    references(model, t, frame, ref)
    r_f = matrix(frame.rotation, 0)
    w_f, dw_f = frame_rates(r_f, matrix(frame.rotation, 1), matrix(frame.rotation, 2))
    control(model, r_f, w_f, dw_f, ref, pos, vel, att, omg, c, rx)
    copy_into(rate.velocity, vel)
    copy_into(rate.body_rate, omg)
    for i in range(len(model.mass)):
        store_vector(
            rate.acceleration, i,
            acceleration(model.gravity, model.mass[i], c.thrust[i], matrix(att, i)),
        )  # fmt: skip
        store_vector(
            rate.angular_acceleration, i,
            angular_acceleration(
                matrix(model.inertia, i), matrix(model.inertia_inv, i), vector(omg, i),
                vector(c.torque, i),
            ),
        )  # fmt: skip


@inline
def evaluate_received(model: Model, rx: Received, t: float, pos, vel, att, omg, out) -> None:
    """One closed-loop evaluation where each UAV computes from its received messages
    (links.py): the held messages at t first, then the closed loop."""
    net = rx.net
    if net.mode == STATE and net.continuous == 0:
        hold(net, rx.inbox, t)
    evaluate_into(model, t, pos, vel, att, omg, out, rx)


@separate
@inner
def divergence(pos, vel, att, omg, ev: Evaluation | None) -> tuple[int, int, float]:
    """(OK, -1, 0) if fine; (STATE_NOT_FINITE, uav, 0) for a non-finite state;
    (THRUST_DIRECTION, uav, f_d3) for a thrust direction with f_d3 <= 0 or a non-finite torque
    (needs the evaluation at the state). Proposition 15's saturation bound keeps f_d3 > 0;
    without it (a linear sigma, say) the desired thrust can point upwards relative to the
    reference, where (17b) is no longer the controller of the paper and soon singular."""
    for i in range(len(pos)):
        ok = True
        for a in range(3):
            ok = ok and np.isfinite(pos[i, a]) and np.isfinite(vel[i, a]) and np.isfinite(omg[i, a])
            for b in range(3):
                ok = ok and np.isfinite(att[i, a, b])
        if not ok:
            return STATE_NOT_FINITE, i, 0.0
    if ev is not None:
        c = ev.control
        for i in range(len(pos)):
            f3 = c.thrust_direction[i, 2]
            ok = np.isfinite(f3) and f3 > 0.0
            for a in range(3):
                ok = ok and np.isfinite(c.torque[i, a])
            if not ok:
                return THRUST_DIRECTION, i, f3
    return OK, -1, 0.0
