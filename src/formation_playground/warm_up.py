"""The first start: compile the maths into numba's cache, in child processes if asked.

:func:`warm_up` calls every entry point once on a small scenario, which compiles them into the
cache (or loads them from it). :func:`compile_in_background` does that in two child processes
(``python -m formation_playground.warm_up``: the stepping path, then the whole runs; with
``links``: the closed loop with messages), which use the cores this process leaves and do not
hold its GIL, while it runs the same functions as plain Python; then it loads the compiled code
here, stage by stage. From a warm cache (:func:`load_cached`) it loads everything here instead,
in about a second, and starts no child.
"""

from __future__ import annotations

import os
import queue
import signal
import stat
import subprocess
import sys
import threading
from collections.abc import Callable

import numba
import numpy as np

from .engine import execution, runs
from .engine.state import State
from .maths import compiler, controller, links
from .maths.model import Control, Model
from .scenario.presets import load_preset

#: The lines the compiling children print when a stage is in the cache.
STEPPING_READY = "stepping path compiled"
RUNS_READY = "adaptive runs compiled"
FIXED_READY = "fixed-step runs compiled"
LINKS_READY = "links compiled"
#: The argument that makes ``python -m formation_playground.warm_up`` compile the links.
LINKS = "links"


def _small() -> tuple:
    scenario = load_preset("paper-social")
    model = scenario.model()
    return model, scenario.initial_state(model)


def warm_up_stepping() -> None:
    """What the playground steps: evaluations, references and RKMK4 steps (about 40 % of the
    compile; a first start switches to it as soon as it is ready)."""
    model, state = _small()
    runs.evaluate(model, state)
    runs.reference_extrema(model, np.array([0.0, 0.01]))
    runs.step(model, state, 0.01, 2)


def warm_up_runs() -> None:
    """DOP853's whole runs (simulate's default integrator, sweeps, the trade-off curve)."""
    model, state = _small()
    runs.run_adaptive(model, state, np.array([0.0, 0.01]), 1e-6, 1e-8)


def warm_up_fixed_runs() -> None:
    """RKMK4's whole runs (simulate with ``rk4``)."""
    model, state = _small()
    runs.run_fixed(model, state, 0.01, 2, 1)


def warm_up_links(links_parts_first: bool = False) -> None:
    """The closed loop with messages (links.py, hybrid.py): a run, the stepping API's windows
    and an evaluation from the inbox (one set of types whatever the links' settings).

    In the order that leaves the least to wait for when the first child compiles beside it:
    the scenario is set up on plain Python (its checks sample the references, which the first
    child compiles first); what only the links use comes next (with ``links_parts_first``, as
    the compiling child calls it: :func:`_links_parts` too), then the closed loop from the
    messages, whose shared parts the first child has cached by then."""
    with execution.compiled_in_this_thread(False):
        model, state, net, box, control = _links_scenario()
    links.hold(net, box, state.t)
    execution.COMPILED.hybrid_start_observer(net, box, control.p_e)
    if links_parts_first:  # (loading them would only cost a warm start time)
        for function, signature in _links_parts(model, net, box, control):
            function.compile(signature)
    runs.evaluate_received(model, net, box, state)
    runs.run_hybrid(model, net, state, np.array([0.0, 0.05]), 0.01)
    runs.advance_hybrid(model, net, box, state, 0.01, 2)


def _links_scenario() -> tuple[Model, State, links.Network, links.Inbox, Control]:
    """What the links child compiles with: range-wander, its network, an inbox, and the
    exact controller's signals at the start."""
    scenario = load_preset("range-wander")
    model = scenario.model()
    state = scenario.initial_state(model)
    net = scenario.network(model)
    box = runs.start_inbox(model, net, state)
    return model, state, net, box, runs.evaluate(model, state).control


def _links_parts(model: Model, net: links.Network, box: links.Inbox, control: Control) -> list:
    """What only the closed loop with messages calls, and the versions it calls: compiled
    first, while the first child compiles the parts both share. The links child, at the lowest
    priority, would otherwise lock a shared part first (controller.virtual_input: numba types
    both branches of the controller) and the first child would wait for it (0.8 s of its
    stepping path, measured)."""
    typeof = numba.typeof
    rx = typeof(links.Received(net, box, box.observer, box.observer_rate))
    vec, rows = typeof((0.0, 0.0, 0.0)), typeof(control.p_e)
    sums = (typeof(model), rx, numba.int64, vec, vec, *(rows,) * 7)
    return [
        (links.observe, (typeof(net), rx, vec, vec, rows)),
        (links.add_link_sums, sums),
        (controller.received_input, sums),
        (links.broadcast, (typeof(net), typeof(box), numba.int64, numba.float64, rows,
                           typeof(control))),
        (links.deliver, (typeof(net), typeof(box), numba.int64)),
    ]  # fmt: skip


def warm_up() -> None:
    """Call every entry point once on a small scenario (compiles them, or loads the cache)."""
    warm_up_stepping()
    warm_up_runs()
    warm_up_fixed_runs()
    warm_up_links()


def load_cached() -> bool:
    """Load every entry point from numba's cache into this process, compiling nothing: True if
    the cache held them all (a warm start), False at the first one it lacks (at once where an
    entry point has no index in the cache: a first start)."""
    entries = [getattr(execution.COMPILED, name) for name in execution.Kernels._fields]
    if not all(compiler.has_cache_index(entry) for entry in entries):
        return False
    try:
        with compiler.loading_only(), execution.compiled_in_this_thread():
            warm_up()
    except compiler.NotCachedError:
        return False
    return True


def compile_in_background(
    on_ready: Callable[[str], None] | None = None, cached_first: bool = True
) -> threading.Thread:
    """Use the plain-Python maths until two child processes have compiled the maths into
    numba's cache, and load each stage as soon as it is cached. With ``cached_first``, first
    load what is cached here: on a warm start that is everything (about a second), and no
    child starts.

    One child compiles the stepping path (the live simulations switch then), DOP853's whole
    runs (the trade-off curve starts) and RKMK4's. The other compiles the closed loop with
    messages beside it, at the lowest priority, so that the page keeps its share of a core.
    compiler.py locks each version of a function while it compiles: what both need is compiled
    once, by whichever comes first, and loaded by the other (benchmarks/first_start.py times
    it). ``on_ready`` gets a
    one-line message at the first two stages and when everything is in."""
    done = threading.Event()
    execution.plain()  # built now, before any request needs it
    execution.plain_until(done)
    lines: queue.Queue[str | None] = queue.Queue()

    def say(message: str) -> None:
        if on_ready is not None:
            on_ready(message)

    def compiling(*args: str) -> subprocess.Popen:
        # Its standard input is a pipe from this process: it closes when this process ends,
        # however it ends, and the child then stops (_exit_with_parent).
        child = subprocess.Popen(
            [sys.executable, "-m", __name__, *args], stdin=subprocess.PIPE,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip

        def read() -> None:
            assert child.stdout is not None
            for line in child.stdout:
                lines.put(line)
            lines.put(None)

        threading.Thread(target=read, daemon=True, name="compile-output").start()
        return child

    def work() -> None:
        if cached_first and load_cached():
            done.set()
            say("compiled maths ready")
            return
        children = (compiling(), compiling(LINKS))
        stages = {ready: (warm, names, message) for ready, warm, names, message in _STAGES}
        loaded: list[str] = []  # the stages' lines, as they came
        other: list[str] = []
        open_pipes = len(children)
        while open_pipes:
            line = lines.get()
            if line is None:
                open_pipes -= 1
                continue
            stage = stages.get(line.strip())
            if stage is None:
                other.append(line)
                continue
            loaded.append(line.strip())
            warm, _, message = stage
            with execution.compiled_in_this_thread():
                warm()  # loads what the child cached
            execution.compiled_for(tuple(name for ready in loaded for name in stages[ready][1]))
            if message:
                say(message)
        if any(child.wait() != 0 for child in children):
            say(f"warning: compiling failed, staying on plain Python: {''.join(other)[-2000:]}")
            return
        if set(loaded) != set(stages):  # a stage's line went missing: load what it had cached
            with execution.compiled_in_this_thread():
                warm_up()
        done.set()
        say("compiled maths ready")

    thread = threading.Thread(target=work, daemon=True, name="compile-maths")
    thread.start()
    return thread


#: The first start's stages: (the child's line once it has cached them, what loads them, the
#: entry points that then run compiled, what the console says then, if anything).
_STAGES = (
    (STEPPING_READY, warm_up_stepping, execution.STEPPING,
     "compiled maths ready for the live simulations"),
    (RUNS_READY, warm_up_runs, execution.ADAPTIVE_RUNS, "compiled DOP853 runs ready"),
    (FIXED_READY, warm_up_fixed_runs, execution.FIXED_RUNS, ""),
    (LINKS_READY, warm_up_links, execution.LINKS, ""),
)  # fmt: skip
#: What each child compiles, in order.
_FIRST_CHILD, _LINKS_CHILD = _STAGES[:3], _STAGES[3:]


def _exit_with_parent() -> None:
    """A compiling child stops when its parent ends (its standard input, a pipe from the
    parent, closes): a serve that exits at once, e.g. on an address it cannot bind, leaves no
    process compiling behind it (from an empty cache one went on for about 20 s)."""

    def wait_for_eof() -> None:
        sys.stdin.read()
        os._exit(1)

    if not stat.S_ISFIFO(os.fstat(0).st_mode):  # run by hand (a terminal, /dev/null): no parent
        return
    threading.Thread(target=wait_for_eof, daemon=True, name="parent-watch").start()


if __name__ == "__main__":
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's; it ends with it
    _exit_with_parent()
    links_child = sys.argv[1:] == [LINKS]
    if links_child:
        os.nice(19)  # it takes what the page and the first child leave of the cores
    for ready, warm, _, _ in _LINKS_CHILD if links_child else _FIRST_CHILD:
        if warm is warm_up_links:
            warm_up_links(links_parts_first=True)
        else:
            warm()
        print(ready, flush=True)
