"""Measured rates of the playground's session loop and scene, headless (no browser).

    python benchmarks/playground_rates.py [--seconds 8]

For n = 5 and n = 200 at speed 1x and 8x: the measured real-time factor, frames and plot
updates published per wall second, and the cost of one scene render and one draft edit.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import viser

from formation_playground import Scenario, load_preset
from formation_playground.app import edits
from formation_playground.app.scene import FormationScene
from formation_playground.app.session import Hooks, Session
from formation_playground.graph import topology


def fleet(n: int) -> Scenario:
    base = load_preset("paper-social").model_dump(mode="json")
    uav = {**base["uavs"][0], "initial": None}
    side = int(np.ceil(np.sqrt(n)))
    base["uavs"] = [{**uav, "shape": [1.5 * (i % side), 1.5 * (i // side), 0.0]} for i in range(n)]
    base["position_edges"] = [list(e) for e in topology("chain", n)]
    return Scenario.model_validate(base)


def measure(scenario: Scenario, speed: float, seconds: float) -> dict[str, float]:
    counts = {"frames": 0, "plots": 0}
    last = {}

    def frame(snap: object) -> None:
        counts["frames"] += 1

    def plot(history: object) -> None:
        counts["plots"] += 1

    def status(s: object) -> None:
        last["status"] = s

    session = Session(scenario, hooks=Hooks(on_frame=frame, on_plot=plot, on_status=status))
    session.set_speed(speed)
    session.start()
    time.sleep(2.0)  # JIT warm-up and settling
    c0 = dict(counts)
    t0 = session.status.t
    w0 = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - w0
    rtf = (session.status.t - t0) / wall
    out = {
        "rtf": rtf,
        "frames_per_s": (counts["frames"] - c0["frames"]) / wall,
        "plots_per_s": (counts["plots"] - c0["plots"]) / wall,
        "step_ms": session.status.step_cost * 1e3,
    }
    session.close()
    return out


def render_cost(scenario: Scenario, repeats: int = 100) -> float:
    from formation_playground import Simulation
    from formation_playground.app.snapshot import build

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    scene = FormationScene(server.scene, atomic=server.atomic)
    sim = Simulation(scenario, dt=0.02)
    snap = build(scenario, sim.state, sim.evaluation)
    scene.render(snap)
    t = time.perf_counter()
    for _ in range(repeats):
        scene.render(snap)
    cost = (time.perf_counter() - t) / repeats
    server.stop()
    return cost


def edit_cost(scenario: Scenario, repeats: int = 200) -> float:
    draft = scenario.model_dump(mode="json")
    t = time.perf_counter()
    for _ in range(repeats):
        edits.set_uav_field(draft, None, "alpha", 2.0)
    return (time.perf_counter() - t) / repeats


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=8.0)
    args = p.parse_args()
    for n in (5, 200):
        scenario = load_preset("paper-social") if n == 5 else fleet(n)
        print(f"n = {n}: render {render_cost(scenario) * 1e3:.2f} ms, "
              f"draft edit {edit_cost(scenario) * 1e6:.0f} us")  # fmt: skip
        for speed in (1.0, 8.0):
            r = measure(scenario, speed, args.seconds)
            print(
                f"  asked {speed:g}x: real-time factor {r['rtf']:.2f}, step {r['step_ms']:.2f} ms, "
                f"{r['frames_per_s']:.1f} frames/s, {r['plots_per_s']:.1f} plot updates/s"
            )


if __name__ == "__main__":
    main()
