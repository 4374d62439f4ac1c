"""The first start after a fresh install, from an empty numba cache.

    .venv/bin/python benchmarks/first_start.py [--page [--browser]]

Points NUMBA_CACHE_DIR at a new temporary folder and does what `formation-playground serve` does:
``warm_up.compile_in_background`` (two child processes compile every entry point of the maths
into the cache; this process runs the same functions as plain Python meanwhile, then loads the
compiled code, stage by stage). Meanwhile it steps paper-social at dt = 0.02 s as fast as it
can and prints the real-time factor it reaches in each wall-clock second (what the playground
can run: it needs 1.0), the time until the compiled maths is in use, and the factor after.
Last, the compile alone in one process (no plain execution beside it), for comparison.

``--page`` measures what a new user gets instead: the default ``serve`` (compare mode, two fleets
of paper-social, scene and plots at their rates) from an empty cache, one headless tab open
(viser's WebSocket protocol), and the simulation's real-time factor in each wall-clock second
from the moment the URL exists until the compiled maths is in use and 5 s after.

``--page --browser`` opens that tab in Debian's headless chromium instead, in its own process:
the worst case for a machine with no GPU, where the page's WebGL is drawn in software on the
same 2 cores as the compile.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

import _devtools  # noqa: F401  (devtools/ on sys.path)
from chromium import CHROMIUM, CHROMIUM_ARGS

CHILD = "child"
PAGE = "page"
TAB = "tab"
#: The entry points whose stages the console does not name (RK4's runs, the links).
SILENT_STAGES = ("rkmk4_run", "hybrid_run")
#: Every stage one after the other, in one process.
EVERY_ENTRY_POINT = [
    sys.executable, "-c", "from formation_playground.warm_up import warm_up; warm_up()"
]  # fmt: skip


def tab(url: str) -> None:
    """A headless chromium tab on ``url`` (1600 x 1000) until standard input closes."""
    from playwright.sync_api import sync_playwright

    with tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS,
            viewport={"width": 1600, "height": 1000},
        )  # fmt: skip
        (ctx.pages[0] if ctx.pages else ctx.new_page()).goto(url)
        sys.stdin.read()
        ctx.close()


def page(cache: str, browser: bool) -> None:
    os.environ["NUMBA_CACHE_DIR"] = cache
    t0 = time.perf_counter()
    from protocol_client import ProtocolClient

    from formation_playground import load_preset
    from formation_playground.app.server.playground import Playground, freeze_long_lived_objects
    from formation_playground.engine import execution
    from formation_playground.warm_up import compile_in_background

    ready: list[tuple[float, str]] = []  # each stage: when, and what the console says
    compile_in_background(lambda message: ready.append((time.perf_counter(), message)))
    pg = Playground(load_preset("paper-social"), port=0, compare=True)
    freeze_long_lived_objects()  # as serve does
    url_at = time.perf_counter()
    print(f"URL after {url_at - t0:.1f} s (imports, plain-Python set-up, server)")
    if browser:
        chromium = subprocess.Popen([sys.executable, __file__, TAB, pg.url], stdin=subprocess.PIPE)
    else:
        client = ProtocolClient(pg.url)
    while not pg.views:
        time.sleep(0.01)
    session = next(iter(pg.views.values())).session
    session.set_stop_at_end(False)  # keep flying past the preset's 30 s
    plain, compiled = [], []
    curve_at = None
    entry_at: dict[str, float] = {}  # the stages the console does not name: when they switched
    t_prev, w_prev = session.sim_time, time.perf_counter()
    while (len(compiled) < 5 or len(ready) < 3 or curve_at is None) and (
        time.perf_counter() - url_at < 600
    ):
        time.sleep(1.0)
        t_now, w_now = session.sim_time, time.perf_counter()
        factor = (t_now - t_prev) / (w_now - w_prev)
        t_prev, w_prev = t_now, w_now
        k = execution.kernels()
        on = "plain" if k is execution.plain() else "compiled"  # the stepping path at least
        (compiled if on == "compiled" else plain).append(factor)
        print(f"t = {w_now - url_at:6.1f} s after the URL  {on:8s} real-time factor {factor:5.2f}")
        for name in SILENT_STAGES:
            if name not in entry_at and getattr(k, name) is getattr(execution.COMPILED, name):
                entry_at[name] = w_now
        if curve_at is None and pg.tradeoff.curve_known(session.scenario):
            curve_at = w_now
    for at, message in ready:
        print(f"{at - url_at:5.1f} s after the URL: {message}")
    for name, at in entry_at.items():
        print(f"{at - url_at:5.1f} s after the URL: {name} compiled (1 s steps)")
    if curve_at is not None:
        print(f"{curve_at - url_at:5.1f} s after the URL: the trade-off curve is drawn (1 s steps)")
    slow = sum(f < 0.95 for f in plain)
    print(
        f"plain Python until the stepping path: median {statistics.median(plain):.2f}x real time "
        f"(min {min(plain):.2f}x, {slow} of {len(plain)} one-second windows below 0.95x); "
        f"compiled: median {statistics.median(compiled):.2f}x"
    )
    if browser:
        chromium.communicate(timeout=60)  # its standard input closes: it closes the tab
    else:
        client.close()
    pg.close()


def stepping(cache: str) -> None:
    os.environ["NUMBA_CACHE_DIR"] = cache
    t0 = time.perf_counter()
    from formation_playground import Simulation, load_preset
    from formation_playground.engine import execution
    from formation_playground.warm_up import compile_in_background

    ready: list[tuple[float, str]] = []
    compile_in_background(lambda message: ready.append((time.perf_counter() - t0, message)))
    scenario = load_preset("paper-social")
    sim = Simulation(scenario, dt=0.02)
    print(f"import + plain-Python set-up + load_preset: {time.perf_counter() - t0:.2f} s")
    plain, compiled = [], []
    while len(compiled) < 5:
        w0 = time.perf_counter()
        simulated = 0.0
        while time.perf_counter() - w0 < 1.0:
            sim.step(5)
            simulated += 5 * sim.dt
        factor = simulated / (time.perf_counter() - w0)
        k = execution.kernels()
        on = "compiled" if k.rkmk4_advance is execution.COMPILED.rkmk4_advance else "plain"
        (compiled if on == "compiled" else plain).append(factor)
        print(f"t = {time.perf_counter() - t0:6.1f} s  {on:8s} real-time factor {factor:8.2f}")
    while len(ready) < 3:
        time.sleep(0.2)
    for at, message in ready:
        print(f"{at:5.1f} s after start: {message}")
    print(
        f"plain Python until the stepping path: median {statistics.median(plain):.2f}x real "
        f"time (min {min(plain):.2f}x, {len(plain)} one-second windows); compiled: median "
        f"{statistics.median(compiled):.0f}x"
    )


def main() -> None:
    if len(sys.argv) > 2 and sys.argv[1] == CHILD:
        stepping(sys.argv[2])
        return
    if len(sys.argv) > 2 and sys.argv[1] == PAGE:
        page(sys.argv[2], browser=sys.argv[3:] == ["--browser"])
        return
    if len(sys.argv) > 2 and sys.argv[1] == TAB:
        tab(sys.argv[2])
        return
    load = " ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# first start from an empty numba cache ({os.cpu_count()} cores, load {load})")
    if sys.argv[1:2] == ["--page"]:
        with tempfile.TemporaryDirectory() as cache:
            subprocess.run([sys.executable, __file__, PAGE, cache, *sys.argv[2:]], check=True)
        return
    with tempfile.TemporaryDirectory() as cache:
        subprocess.run([sys.executable, __file__, CHILD, cache], check=True)
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        t0 = time.perf_counter()
        before = os.times()
        subprocess.run(EVERY_ENTRY_POINT, check=True, env=env)
        after = os.times()
        cpu = after.children_user + after.children_system
        cpu -= before.children_user + before.children_system
        print(
            f"compile of every entry point alone, empty cache: {time.perf_counter() - t0:.1f} s "
            f"wall, {cpu:.1f} s CPU"
        )
        t0 = time.perf_counter()
        subprocess.run(EVERY_ENTRY_POINT, check=True, env=env)
        print(f"the same from the warm cache (import + load): {time.perf_counter() - t0:.1f} s")


if __name__ == "__main__":
    main()
