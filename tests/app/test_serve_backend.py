"""`serve` runs the maths as plain Python while a child process compiles it, then switches."""

from __future__ import annotations

import pytest

import support
from formation_playground import Simulation, closed_loop, load_preset
from formation_playground.commands.serve import _plain_python_until_compiled


@pytest.fixture
def restore():
    yield
    closed_loop.plain_until(None)


def test_plain_python_first_then_compiled(restore):
    _plain_python_until_compiled()
    assert closed_loop.kernels() is closed_loop.plain()  # at once: nothing waits for numba
    sim = Simulation(load_preset("paper-social"), dt=0.02)
    sim.step(5)  # runs meanwhile, on whichever execution is ready at each call
    support.wait_until(
        lambda: closed_loop.kernels() is closed_loop.COMPILED, "the compiled maths", 600.0
    )
    sim.step(5)
    assert sim.t == pytest.approx(0.2)
