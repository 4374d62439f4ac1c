"""Measured rates of the playground's session loop and scene, headless (no browser).

    python benchmarks/playground_rates.py [--seconds 8] [--only compare|live]
    python benchmarks/playground_rates.py --only live --uavs 200 1000 2000 5000

For n = 5 and n = 200 at speed 1x and 8x: the measured real-time factor, frames and plot
updates published per wall second, and the cost of one scene render and one draft edit.
Compare mode (``serve --compare``): the same for two fleets of the paper's five UAVs on one
clock, and the wall time of the trade-off curve (30 runs, as the page computes it), cold
(first in this process) and again.

Live: the whole playground (one tab's session, scene, plots and panel)
with n UAVs on a ring graph, and one headless tab of viser's protocol in its own process
that counts the frames moving the bodies. Per n: the real-time factor, scene updates/s the
tab received, kB/s, and where the frame's time goes: the simulation step, the snapshot and
plot history, the scene and plot calls (Python side, on the sim thread) and viser's event
loop (serialising, compressing and sending), in ms per wall second (CPU per thread).
"""

from __future__ import annotations

import argparse
import time

import _devtools  # noqa: F401  (devtools/ on sys.path)
import load_clients
import numpy as np
import viser

from formation_playground import Scenario, load_preset
from formation_playground.app.scene.scene import FormationScene
from formation_playground.app.session import edits
from formation_playground.app.session.session import Hooks, Session
from formation_playground.scenario.graph import topology


def fleet(n: int, graph: str = "chain") -> Scenario:
    base = load_preset("paper-social").model_dump(mode="json")
    uav = {**base["uavs"][0], "initial": None}
    side = int(np.ceil(np.sqrt(n)))
    base["uavs"] = [{**uav, "shape": [1.5 * (i % side), 1.5 * (i // side), 0.0]} for i in range(n)]
    base["position_edges"] = [list(e) for e in topology(graph, n)]
    return Scenario.model_validate(base)


def live(n: int, seconds: float, settle: float) -> dict[str, float]:
    """One tab of the full playground with n UAVs (ring graph); see the module docstring."""
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    import thread_cpu

    from formation_playground.app.server.playground import Playground

    pg = Playground(fleet(n, "ring"), port=0)
    try:
        from formation_playground.app.session.tradeoff import has_curve

        while has_curve(pg.scenario) and not pg.tradeoff.curve_known(pg.scenario):
            time.sleep(0.2)  # the curve's 30 background runs: measure after them
        tab = load_clients.spawn(pg.url, 1, seconds, settle)
        time.sleep(settle)
        (view,) = pg.views.values()
        session = view.session
        named = {pg.server._websock_server._server_thread: "viser event loop"}
        import hook_timer

        timers = hook_timer.instrument(session)
        g0, t0, w0 = thread_cpu.by_group(named), session.sim_time, time.monotonic()
        time.sleep(seconds)
        wall = time.monotonic() - w0
        g1, t1 = thread_cpu.by_group(named), session.sim_time
        load = thread_cpu.load_average()
        (count,) = load_clients.counts_of(tab, timeout=seconds + settle + 60)
    finally:
        pg.close()
    ms = {f"{k}_ms": 1e3 * v / wall for k, v in timers.items()}
    return {
        "rtf": (t1 - t0) / wall,
        "updates_per_s": count["scene_updates_per_s"],
        "kb_per_s": count["bytes"] / seconds / 1e3,
        "sim_thread_ms": 1e3
        * (g1.get("simulation threads", 0) - g0.get("simulation threads", 0))
        / wall,
        "event_loop_ms": 1e3
        * (g1.get("viser event loop", 0) - g0.get("viser event loop", 0))
        / wall,
        **ms,
        "load": load,
    }


def _used(before: dict[str, float], after: dict[str, float], group: str) -> float:
    return after.get(group, 0.0) - before.get(group, 0.0)


def live_report(sizes: list[int], seconds: float) -> None:
    print("live: one tab of the whole playground, ring graph (ms are per wall second)")
    for n in sizes:
        r = live(n, seconds, settle=6.0 if n < 2000 else 10.0)
        print(
            f"  n = {n}: real-time factor {r['rtf']:.3f}, {r['updates_per_s']:.1f} scene "
            f"updates/s received, {r['kb_per_s']:.0f} kB/s; sim thread {r['sim_thread_ms']:.0f} "
            f"ms/s = step {r['step_ms']:.0f} (with snapshots and history) + frame "
            f"{r['frame_ms']:.0f} + plots {r['plot_ms']:.0f} + status {r['status_ms']:.0f}; "
            f"viser event loop {r['event_loop_ms']:.0f} ms/s; load average {r['load']}",
            flush=True,
        )


def measure(
    scenario: Scenario, speed: float, seconds: float, fleets: tuple = ()
) -> dict[str, float]:
    counts = {"frames": 0, "plots": 0}
    last = {}

    def frame(snap: object) -> None:
        counts["frames"] += 1

    def plot(history: object) -> None:
        counts["plots"] += 1

    def status(s: object) -> None:
        last["status"] = s

    hooks = Hooks(on_frame=frame, on_plot=plot, on_status=status)
    session = Session(scenario, hooks=hooks, fleets=fleets or None)
    session.set_speed(speed)
    session.start()
    time.sleep(2.0)  # JIT warm-up and settling
    c0 = dict(counts)
    t0 = session.sim_time
    w0 = time.monotonic()
    time.sleep(seconds)
    wall = time.monotonic() - w0
    rtf = (session.sim_time - t0) / wall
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
    from formation_playground.app.session.snapshot import build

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


def curve_seconds() -> tuple[float, int]:
    """Wall time of one trade-off curve for paper-social, computed as the page does."""
    from formation_playground.app.session.tradeoff import TradeoffService

    service = TradeoffService()
    done: list = []
    start = time.perf_counter()
    service.request_curve(load_preset("paper-social"), object(), done.append)
    while not done:
        time.sleep(0.01)
    seconds = time.perf_counter() - start
    service.close()
    return seconds, len(done[0].points)


def compare(seconds: float) -> None:
    from formation_playground.app.session.fleets import COMPARE_FLEETS

    scenario = load_preset("paper-social")
    print("compare mode: two fleets of 5 UAVs on one clock (non-social and social)")
    for speed in (1.0, 8.0):
        r = measure(scenario, speed, seconds, fleets=COMPARE_FLEETS)
        print(
            f"  asked {speed:g}x: real-time factor {r['rtf']:.2f}, tick (both fleets) "
            f"{r['step_ms']:.2f} ms, {r['frames_per_s']:.1f} frames/s, "
            f"{r['plots_per_s']:.1f} plot updates/s"
        )
    for label in ("first", "again"):
        wall, count = curve_seconds()
        print(f"  trade-off curve ({label} in this process): {count} runs in {wall:.2f} s")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--seconds", type=float, default=8.0)
    p.add_argument("--only", choices=("compare", "live"), help="only these figures")
    p.add_argument("--uavs", type=int, nargs="+", default=[200, 1000, 2000, 5000],
                   help="fleet sizes of the live figures")  # fmt: skip
    args = p.parse_args()
    if args.only == "live":
        live_report(args.uavs, args.seconds)
        return
    compare(args.seconds)
    if args.only == "compare":
        return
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
    live_report(args.uavs, args.seconds)


if __name__ == "__main__":
    main()
