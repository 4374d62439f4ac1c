"""`serve` runs the maths as plain Python while a child process compiles it, then switches."""

from __future__ import annotations

import pytest

import support
from formation_playground import Simulation, load_preset
from formation_playground.app.commands.serve import _plain_python_until_compiled
from formation_playground.engine import execution


@pytest.fixture
def restore():
    yield
    execution.plain_until(None)


def test_plain_python_first_then_compiled(restore):
    _plain_python_until_compiled()
    assert execution.kernels() is execution.plain()  # at once: nothing waits for numba
    sim = Simulation(load_preset("paper-social"), dt=0.02)
    sim.step(5)  # runs meanwhile, on whichever execution is ready at each call
    support.wait_until(
        lambda: execution.kernels() is execution.COMPILED, "the compiled maths", 600.0
    )
    sim.step(5)
    assert sim.t == pytest.approx(0.2)


def test_the_stepping_path_switches_first_then_the_whole_runs(restore):
    """The console's stages, each with what then runs compiled. The links compile in the other
    child, beside these stages, so they may already be in at either of the first two."""
    from formation_playground.warm_up import compile_in_background

    seen: list[tuple[str, execution.Kernels]] = []
    # the children's stages, as from an empty cache (from a warm one nothing would be staged)
    compile_in_background(lambda message: seen.append((message, execution.kernels())),
                          cached_first=False)  # fmt: skip
    assert execution.kernels() is execution.plain()
    support.wait_until(lambda: len(seen) == 3, "the three stages", 600.0)
    (first, stepping), (second, runs), (third, after) = seen
    compiled, plain = execution.COMPILED, execution.plain()

    def compiled_ones(kernels: execution.Kernels) -> set[str]:
        every = set(execution.Kernels._fields)
        ready = {f for f in every if getattr(kernels, f) is getattr(compiled, f)}
        slow = {f for f in every if getattr(kernels, f) is getattr(plain, f)}
        assert slow == every - ready  # each entry point is one or the other
        return ready

    links = set(execution.LINKS)
    assert first == "compiled maths ready for the live simulations"
    assert compiled_ones(stepping) - links == {"evaluate_into", "references",
                                               "reference_extrema", "rkmk4_advance"}  # fmt: skip
    assert second == "compiled DOP853 runs ready"
    assert compiled_ones(runs) - links == compiled_ones(stepping) - links | {"dop853_run"}
    assert third == "compiled maths ready"
    assert after is compiled


def test_a_warm_start_loads_the_cache_here_and_starts_no_compiling_process(restore, monkeypatch):
    """Everything in numba's cache: it is loaded in this process (about a second), the plain
    execution runs meanwhile, and no child process starts."""
    from formation_playground import warm_up

    warm_up.warm_up()  # compiles into the cache or loads from it: the cache is warm now

    def no_child(*args: object, **kwargs: object) -> None:
        raise AssertionError(f"a compiling process was started: {args}")

    monkeypatch.setattr(warm_up.subprocess, "Popen", no_child)
    said: list[str] = []
    warm_up.compile_in_background(said.append)
    assert execution.kernels() is execution.plain()  # at once: the load runs meanwhile
    support.wait_until(
        lambda: execution.kernels() is execution.COMPILED, "the compiled maths", 60.0
    )
    support.wait_until(lambda: said, "the console's line", 10.0)
    assert said == ["compiled maths ready"]
