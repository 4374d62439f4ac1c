"""The first start: compile the maths into numba's cache, in a child process if asked.

:func:`warm_up` calls every entry point once on a small scenario, which compiles them into the
cache (or loads them from it). :func:`compile_in_background` does that in child processes
(``python -m formation_playground.warm_up``: the first two stages; with ``rest``: the last),
which use the other core and do not hold this process's GIL, while this process runs the same
functions as plain Python; then it loads the compiled code here.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from collections.abc import Callable

import numpy as np

from . import closed_loop
from .presets import load_preset

#: The lines the compiling child prints when the stepping path, then the whole runs, are in
#: the cache.
STEPPING_READY = "stepping path compiled"
RUNS_READY = "adaptive runs compiled"
#: The argument that makes ``python -m formation_playground.warm_up`` compile the last stage.
REST = "rest"


def _small() -> tuple:
    scenario = load_preset("paper-social")
    model = scenario.model()
    return model, scenario.initial_state(model)


def warm_up_stepping() -> None:
    """What the playground steps: evaluations, references and RKMK4 steps (about 40 % of the
    compile; a first start switches to it as soon as it is ready)."""
    model, state = _small()
    closed_loop.evaluate(model, state)
    closed_loop.reference_extrema(model, np.array([0.0, 0.01]))
    closed_loop.step(model, state, 0.01, 2)


def warm_up_runs() -> None:
    """DOP853's whole runs (simulate's default integrator, sweeps, the trade-off curve)."""
    model, state = _small()
    closed_loop.run_adaptive(model, state, np.array([0.0, 0.01]), 1e-6, 1e-8)


def warm_up_rest() -> None:
    """RKMK4's whole runs, and the closed loop with messages (links.py, hybrid.py): a run, the
    stepping API's windows and an evaluation from the inbox (one set of types whatever the
    links' settings)."""
    model, state = _small()
    closed_loop.run_fixed(model, state, 0.01, 2, 1)
    scenario = load_preset("range-wander")
    model = scenario.model()
    state = scenario.initial_state(model)
    net = scenario.network(model)
    closed_loop.run_hybrid(model, net, state, np.array([0.0, 0.05]), 0.01)
    box = closed_loop.start_inbox(model, net, state)
    closed_loop.advance_hybrid(model, net, box, state, 0.01, 2)
    closed_loop.evaluate_received(model, net, box, state)


def warm_up() -> None:
    """Call every entry point once on a small scenario (compiles them, or loads the cache)."""
    warm_up_stepping()
    warm_up_runs()
    warm_up_rest()


def compile_in_background(on_ready: Callable[[str], None] | None = None) -> threading.Thread:
    """Use the plain-Python maths until a child process has compiled the maths into numba's
    cache, and load it in three stages, each as soon as it is cached: the stepping path (the
    live simulations switch then), DOP853's whole runs with ideal links (the trade-off curve
    starts), and the rest. The rest compiles in a second child, at the lowest priority, from
    the moment the page runs compiled: on a 2-core machine it then finishes about 10 s sooner
    (41.7 s against 51 s, from an empty cache) and the second stage no later. numba's cache
    saves are locked (compiler.py), so the two children can share it. ``on_ready`` gets a
    one-line message at each stage."""
    done = threading.Event()
    closed_loop.plain()  # built now, before any request needs it
    closed_loop.plain_until(done)

    def say(message: str) -> None:
        if on_ready is not None:
            on_ready(message)

    def compiling(*args: str) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-m", __name__, *args], stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip

    def work() -> None:
        child, rest = compiling(), None
        other: list[str] = []
        assert child.stdout is not None
        stages = {ready: (warm, names, message) for ready, warm, names, message in _STAGES}
        for line in child.stdout:
            stage = stages.get(line.strip())
            if stage is None:
                other.append(line)
                continue
            if rest is None:  # the stepping path is in: the page no longer needs a core
                rest = compiling(REST)
            warm, names, message = stage
            with closed_loop.compiled_in_this_thread():
                warm()  # loads what the child cached
            closed_loop.compiled_for(names)
            say(message)
        failed = child.wait() != 0
        if rest is not None:
            other.append(rest.communicate()[0])
            failed = failed or rest.returncode != 0
        if failed or rest is None:
            say(f"warning: compiling failed, staying on plain Python: {''.join(other)[-2000:]}")
            return
        with closed_loop.compiled_in_this_thread():
            warm_up()  # loads the rest, while the others still run as before
        done.set()
        say("compiled maths ready")

    thread = threading.Thread(target=work, daemon=True, name="compile-maths")
    thread.start()
    return thread


#: The first start's stages before the last, in order: (the child's line once it has cached
#: them, what loads them, the entry points that then run compiled, what the console says).
_STAGES = (
    (STEPPING_READY, warm_up_stepping, closed_loop.STEPPING,
     "compiled maths ready for the live simulations"),
    (RUNS_READY, warm_up_runs, closed_loop.ADAPTIVE_RUNS, "compiled DOP853 runs ready"),
)  # fmt: skip


if __name__ == "__main__":
    if sys.argv[1:] == [REST]:
        os.nice(19)  # it takes what the page and the first child leave of the cores
        warm_up_rest()
    else:
        for ready, warm, _, _ in _STAGES:
            warm()
            print(ready, flush=True)
