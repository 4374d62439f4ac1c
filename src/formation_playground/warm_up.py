"""The first start: compile the maths into numba's cache, in a child process if asked.

``python -m formation_playground.warm_up`` calls every entry point once on a small scenario,
which compiles them into the cache (or loads them from it). :func:`compile_in_background` runs
that in a child process, which uses another core and does not hold this process's GIL, while
this process runs the same functions as plain Python; then it loads the compiled code here.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from collections.abc import Callable

import numpy as np

from . import closed_loop
from .presets import load_preset


def warm_up() -> None:
    """Call every entry point once on a small scenario (compiles them, or loads the cache)."""
    scenario = load_preset("paper-social")
    model = scenario.model()
    state = scenario.initial_state(model)
    closed_loop.evaluate(model, state)
    closed_loop.step(model, state, 0.01, 2)
    closed_loop.run_fixed(model, state, 0.01, 2, 1)
    closed_loop.run_adaptive(model, state, np.array([0.0, 0.01]), 1e-6, 1e-8)
    closed_loop.rkmk4_step(model, state, 0.01)


def compile_in_background(on_ready: Callable[[str], None] | None = None) -> threading.Thread:
    """Use the plain-Python maths until a child process has compiled the maths into numba's
    cache; then load the compiled code (about a second) and use it. ``on_ready`` gets a
    one-line message."""
    done = threading.Event()
    closed_loop.plain()  # built now, before any request needs it
    closed_loop.plain_until(done)

    def work() -> None:
        child = subprocess.run(
            [sys.executable, "-m", __name__], capture_output=True, text=True, check=False
        )
        if child.returncode != 0:
            message = f"warning: compiling failed, staying on plain Python: {child.stderr}"
        else:
            with closed_loop.compiled_in_this_thread():
                warm_up()  # loads what the child compiled, while the others still run plain
            message = "compiled maths ready"
            done.set()
        if on_ready is not None:
            on_ready(message)

    thread = threading.Thread(target=work, daemon=True, name="compile-maths")
    thread.start()
    return thread


if __name__ == "__main__":
    warm_up()
