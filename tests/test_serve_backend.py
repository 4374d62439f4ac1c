"""`serve` runs on the numpy path while the compiled kernel loads, then switches to it."""

from __future__ import annotations

import pytest

import support
from formation_playground import Simulation, backend, load_preset
from formation_playground.commands.serve import _numpy_until_compiled


@pytest.fixture
def restore_backend():
    before = backend.current()
    yield
    backend.set(before)


def test_numpy_first_then_numba(monkeypatch, restore_backend):
    monkeypatch.delenv("FORMATION_PLAYGROUND_BACKEND", raising=False)
    backend.set("numba")
    switches: list[str] = []
    real_set = backend.set
    monkeypatch.setattr(backend, "set", lambda name: (switches.append(name), real_set(name)))
    scenario = load_preset("paper-social")
    _numpy_until_compiled(scenario, 0.02)
    assert switches[0] == "numpy"  # at once: nothing waits for the compiler
    sim = Simulation(scenario, dt=0.02)
    sim.step(5)  # runs meanwhile, whichever backend is current at each call
    support.wait_until(lambda: backend.current() == "numba", "the kernel to load", 600.0)
    sim.step(5)
    assert sim.t == pytest.approx(0.2)
    assert switches == ["numpy", "numba"]


def test_an_explicit_backend_choice_is_kept(monkeypatch, restore_backend):
    monkeypatch.setenv("FORMATION_PLAYGROUND_BACKEND", backend.current())
    before = backend.current()
    _numpy_until_compiled(load_preset("paper-social"), 0.02)
    assert backend.current() == before
