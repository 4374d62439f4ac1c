"""The cost of the communication layer per UAV-step, against ideal links.

    .venv/bin/python benchmarks/communication.py           # about 2 minutes
    .venv/bin/python benchmarks/communication.py --n 200   # another fleet size

The fleet is benchmarks/run.py's ``swarm`` (a ring, UAV 0 off its reference), dt = 0.01 s,
10 s of flight, output every 0.1 s. Each setting is timed as the least CPU time of several
repeats of a whole run (compiled, JIT excluded by a warm-up run), divided by n x steps:

- ideal: the existing path (runs.run_fixed, edge sums with Lemma 3's antisymmetry);
- the message layer with continuous state links (what ideal costs through the messages);
- sampled state links at 50 Hz (zero-order and Taylor), with 0.05 s delay and 20 % loss,
  with a 20 m range; position-only messages with the observer (continuous, and at 50 Hz).

Target: at most 1.5x the ideal cost at n = 1000.

Whole runs depend on the flight (the swarm flies differently with other links); the second
table times one closed-loop evaluation at the same state (the initial one, every held message
delivered at t = 0), in a compiled loop, which isolates the layer's own cost.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from run import best, machine, swarm

from formation_playground.engine import runs
from formation_playground.maths import closed_loop, hybrid, links
from formation_playground.maths.model import evaluation
from formation_playground.scenario.scenario import Scenario

DT, DURATION, OUTPUT_DT = 0.01, 10.0, 0.1

SETTINGS = {
    "ideal (existing path)": None,
    "messages, continuous state links": {},
    "50 Hz, zero-order hold": {"rate": 50},
    "50 Hz, Taylor hold": {"rate": 50, "hold": "taylor"},
    "50 Hz, delay 0.05 s, 20 % loss": {"rate": 50, "delay": 0.05,
                                        "loss": {"kind": "bernoulli", "p": 0.2}},
    "50 Hz, range 20 m": {"rate": 50, "range": {"radius": 20.0, "hysteresis": 1.0}},
    "position-only + observer, continuous": {"messages": "position"},
    "position-only + observer, 50 Hz": {"messages": "position", "rate": 50},
}  # fmt: skip


def scenario(n: int, communication: dict | None) -> Scenario:
    data = swarm(n).model_dump()
    data.update(duration=DURATION, output_dt=OUTPUT_DT, communication=communication)
    data["integrator"] = {"method": "rk4", "dt": DT}
    return Scenario.model_validate(data)


def timer(s: Scenario):
    model, state = s.model(), s.initial_state()
    times = np.linspace(0.0, DURATION, round(DURATION / OUTPUT_DT) + 1)
    steps = round(DURATION / DT)
    if s.communication is None:
        per = round(OUTPUT_DT / DT)
        return steps, lambda: runs.run_fixed(model, state, DT, steps, per)
    net = s.network(model)
    return steps, lambda: runs.run_hybrid(model, net, state, times, DT)


@numba.njit
def _ideal_evaluations(model, pos, vel, att, omg, ev, count):
    for _ in range(count):
        closed_loop.evaluate_into(model, 0.1, pos, vel, att, omg, ev)


@numba.njit
def _message_evaluations(model, net, box, pos, vel, att, omg, ev, count):
    for _ in range(count):
        hybrid.evaluate_now(model, net, box, 0.1, pos, vel, att, omg, ev)


def evaluation_cost(s: Scenario, repeats: int, count: int = 200) -> float:
    """Seconds per UAV of one closed-loop evaluation at the initial state."""
    model, state = s.model(), s.initial_state()
    pos, vel, att, omg = runs._arrays(state)
    ev = evaluation(model.n)
    if s.communication is None:
        run = lambda: _ideal_evaluations(model, pos, vel, att, omg, ev, count)  # noqa: E731
    else:
        net = s.network(model)
        box = runs.start_inbox(model, net, state)
        if not net.continuous:  # one broadcast at t = 0, delivered: every link holds a message
            closed_loop.evaluate_into(model, 0.0, pos, vel, att, omg, ev)
            # compiled callers only (compiler.inner): once, as plain Python
            links.broadcast.py_func(net, box, 0, 0.0, pos, ev.control)
            links.deliver.py_func(net, box, 0)
        run = lambda: _message_evaluations(model, net, box, pos, vel, att, omg, ev, count)  # noqa: E731
    run()
    return best(run, repeats) / (count * model.n)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=1000)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    info = machine()
    print("machine:", ", ".join(f"{k} {v}" for k, v in info.items()))
    print(f"load average: {os.getloadavg()[0]:.1f}")
    print(f"n = {args.n} (ring), dt = {DT} s, {DURATION:g} s of flight, best of {args.repeats}")
    print()
    print(f"{'setting':<40} {'us per UAV-step':>16} {'vs ideal':>9}")
    ideal = None
    for name, comm in SETTINGS.items():
        steps, run = timer(scenario(args.n, comm))
        run()  # warm-up: compile or load the cache
        cost = best(run, args.repeats) / (args.n * steps)
        ideal = cost if ideal is None else ideal
        print(f"{name:<40} {cost * 1e6:>16.2f} {cost / ideal:>8.2f}x", flush=True)
    print()
    print(f"{'one evaluation at the same state':<40} {'ns per UAV':>16} {'vs ideal':>9}")
    ideal = None
    for name, comm in SETTINGS.items():
        cost = evaluation_cost(scenario(args.n, comm), args.repeats)
        ideal = cost if ideal is None else ideal
        print(f"{name:<40} {cost * 1e9:>16.0f} {cost / ideal:>8.2f}x", flush=True)


if __name__ == "__main__":
    main()
