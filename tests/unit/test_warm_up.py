"""The first start's compiling children: what the links child compiles before the closed loop
with messages must be the very versions that loop calls, or it compiles them for nothing."""

from __future__ import annotations

import sys

import numba
import numpy as np

from formation_playground import warm_up
from formation_playground.engine import execution, runs
from formation_playground.maths import links
from formation_playground.maths.compiler import MODULES, plain_python

#: Each part of warm_up._links_parts, and a function of the module that calls it.
CALLERS = {
    "observe": "links.add_link_sums",
    "add_link_sums": "controller.received_input",
    "received_input": "controller.control",
    "broadcast": "hybrid.run",
    "deliver": "hybrid.run",
}


def test_the_links_parts_compiled_first_are_the_versions_the_loop_with_messages_calls() -> None:
    """The plain execution calls each part with the types numba compiles it for: its
    arguments' numba.typeof, recorded at each call, is the signature the child compiles."""
    f = plain_python(sys.modules[f"formation_playground.maths.{name}"] for name in MODULES)
    seen: dict[str, set[tuple]] = {name: set() for name in CALLERS}

    def spy(name: str, function):
        def call(*args):
            seen[name].add(tuple(numba.typeof(a) for a in args))
            return function(*args)

        return call

    for name, caller in CALLERS.items():
        namespace = f[caller].__globals__  # the caller's module, as the plain execution runs it
        namespace[name] = spy(name, namespace[name])
    with execution.forced(execution.plain_entry_points(f)):
        model, state, net, box, control = warm_up._links_scenario()
        runs.run_hybrid(model, net, state, np.array([0.0, 0.05]), 0.01)  # broadcasts too
        positions = net._replace(mode=links.POSITION)  # the observer's messages: the same types
        runs.evaluate_received(model, positions, runs.start_inbox(model, positions, state), state)

        parts = warm_up._links_parts(model, net, box, control)
        assert sorted(function.__name__ for function, _ in parts) == sorted(CALLERS)
        for function, signature in parts:
            assert seen[function.__name__] == {tuple(signature)}, function.__name__
