"""The linear-σ baseline as time series: one initial condition flown twice, with the
scenario's (saturated) σ and with every σ linear, up to the end or to the divergence.

``simulate`` returns nothing for a diverging run, so this steps a :class:`Simulation` and keeps
the signals up to the last good state: the thrust f_i, the vertical component f_d3 of the
desired thrust direction (17a) (the controller needs f_d3 > 0), and |u_e,i| against the
capacity f_r,i^min / m_i that keeps the thrust positive.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DivergenceError
from ..scenario.scenario import Scenario, reference_thrust_per_mass
from ..simulation import Simulation


@dataclass(frozen=True)
class Trace:
    label: str
    t: np.ndarray  # (T,)
    thrust: np.ndarray  # f_i (T, n)
    fd3: np.ndarray  # f_d,i3 (T, n)
    u_e: np.ndarray  # |u_e,i| (T, n)
    capacity: np.ndarray  # f_r,i^min / m_i (n,)
    failure: DivergenceError | None


def trace(scenario: Scenario, label: str, dt: float = 0.005, every: int = 4) -> Trace:
    """Step ``scenario`` with RKMK4 of step ``dt``, sampling every ``every`` steps."""
    sim = Simulation(scenario, dt=dt)
    t, thrust, fd3, ue = [], [], [], []
    failure = None
    steps = round(scenario.duration / dt)
    for k in range(steps + 1):
        if k % every == 0 or k == steps:
            c = sim.evaluation.control
            t.append(sim.t)
            thrust.append(c.thrust.copy())
            fd3.append(c.thrust_direction[:, 2].copy())
            ue.append(np.linalg.norm(c.u_e, axis=-1))
        if k == steps:
            break
        try:
            sim.step()
        except DivergenceError as exc:
            failure = exc
            c = sim.evaluation.control
            t.append(sim.t)
            thrust.append(c.thrust.copy())
            fd3.append(c.thrust_direction[:, 2].copy())
            ue.append(np.linalg.norm(c.u_e, axis=-1))
            break
    return Trace(
        label=label,
        t=np.array(t),
        thrust=np.array(thrust),
        fd3=np.array(fd3),
        u_e=np.array(ue),
        capacity=reference_thrust_per_mass(scenario)[0],
        failure=failure,
    )
