"""How long a gain slider takes to reach the controller, through a real playground.

    python benchmarks/slider_latency.py [--n 5 1000] [--ticks 100]

A headless tab (viser's WebSocket protocol, as the browser speaks it) moves a slider; the
latency is the wall time from sending the slider's new value to the running simulation's
controller using it (the sim's Model holds the new α, K_ω or σ). Printed per n and slider:
the median, the 99th percentile and the largest over ``--ticks`` moves, at a user's pace (one
move every 0.1 s).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from collections.abc import Callable
from typing import Any

import _devtools  # noqa: F401  (devtools/ on sys.path)
import numpy as np
from playground_rates import fleet
from protocol_client import ProtocolClient

from formation_playground.app.server.playground import Playground, freeze_long_lived_objects


def wait_for(condition: Callable[[], bool], timeout: float = 30.0) -> float:
    """Seconds until ``condition()`` holds (polled every 0.5 ms)."""
    t0 = time.perf_counter()
    while not condition():
        if time.perf_counter() - t0 > timeout:
            raise TimeoutError("the change never reached the controller")
        time.sleep(0.0005)
    return time.perf_counter() - t0


def sliders(panel: Any) -> dict[str, tuple[Any, Callable[[Any, float], bool], list[float]]]:
    """Slider, the test that the running Model holds value v, and the values to move it to."""

    def alpha(model: Any, v: float) -> bool:
        return bool(np.all(model.alpha == v))

    def k_omega(model: Any, v: float) -> bool:
        return bool(np.all(model.K_omega[:, 0, 0] == v))

    def sigma_kinf(model: Any, v: float) -> bool:
        k0 = model.sigma_p.k0[0]
        return bool(np.allclose(model.sigma_p.c, (k0 / v) ** 2, rtol=1e-12))

    return {
        "alpha (all UAVs)": (panel.gains.alpha_all, alpha, [0.5, 2.0]),
        "K_omega": (panel.gains.K_omega, k_omega, [1.5, 2.5]),
        "sigma kinf": (panel.gains.sigma_kinf, sigma_kinf, [1.5, 3.0]),
    }


def measure(n: int, ticks: int) -> dict[str, list[float]]:
    pg = Playground(fleet(n), port=0)
    freeze_long_lived_objects()  # as serve does
    try:
        client = ProtocolClient(pg.url)
        wait_for(lambda: len(pg.views) == 1, 60)
        view = next(iter(pg.views.values()))
        session = view.session
        wait_for(lambda: session.status.t > 0.5, 300)  # compiled and running

        def model() -> Any:
            return session.fleets[0].sim.model  # the Model the controller reads

        out: dict[str, list[float]] = {}
        for name, (handle, holds, values) in sliders(view.panel).items():
            seconds = []
            for tick in range(ticks):
                v = values[tick % 2] + 1e-3 * tick  # a new value each tick
                t0 = time.perf_counter()
                client.set_value(handle, v)
                wait_for(lambda v=v, holds=holds: holds(model(), v))
                seconds.append(time.perf_counter() - t0)
                time.sleep(0.1)  # a user's pace: one tick at a time
            out[name] = seconds
        client.close()
        return out
    finally:
        pg.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, nargs="+", default=[5, 1000])
    parser.add_argument("--ticks", type=int, default=100)
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    print(f"{'n':>5}  {'slider':<18} {'median ms':>10} {'p99 ms':>8} {'max ms':>8}")
    for n in args.n:
        for name, seconds in measure(n, args.ticks).items():
            ms = sorted(1e3 * s for s in seconds)
            p99 = ms[min(len(ms) - 1, int(np.ceil(0.99 * len(ms))) - 1)]
            print(f"{n:>5}  {name:<18} {statistics.median(ms):>10.1f} {p99:>8.1f} {max(ms):>8.1f}")


if __name__ == "__main__":
    main()
