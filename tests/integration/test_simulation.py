"""The stepping API the playground drives."""

import numpy as np
import pytest

from formation_playground import Simulation, load_preset, simulate
from support import with_changes


def test_stepping_matches_simulate_with_rk4():
    s = with_changes(
        load_preset("paper-social"),
        duration=1.0,
        output_dt=0.1,
        integrator={"method": "rk4", "dt": 0.005},
    )
    r = simulate(s)
    sim = Simulation(s, dt=0.005)
    sim.step(200)
    assert sim.t == pytest.approx(1.0)
    assert np.allclose(sim.state.position, r.position[-1], atol=1e-12)
    assert np.allclose(sim.evaluation.control.thrust, r.thrust[-1], atol=1e-10)


def test_update_changes_parameters_live_and_keeps_the_state():
    s = load_preset("paper-social")
    sim = Simulation(s, dt=0.01)
    sim.step(50)
    before = sim.state
    u_before = sim.evaluation.control.u_e.copy()
    uavs = [{**u.model_dump(), "alpha": 3.0, "beta": 3.0} for u in s.uavs]
    sim.update(with_changes(s, uavs=uavs))
    assert sim.state is before
    assert not np.allclose(sim.evaluation.control.u_e, u_before)
    assert sim.model.alpha.tolist() == [3.0] * 5
    sim.update(with_changes(s, position_edges=[[0, 1]]))
    assert sim.model.position_edges.tolist() == [[0, 1]]
    assert sim.state is before


def test_reset_kick_and_uav_count_change():
    s = load_preset("paper-social")
    sim = Simulation(s, dt=0.01)
    sim.step(10)
    sim.kick(2, [0.0, 0.0, -3.0])
    assert sim.evaluation.control.p_e[2, 2] == pytest.approx(3.0, abs=0.1)
    sim.reset()
    assert sim.t == 0.0
    assert np.array_equal(sim.state.position, s.initial_state().position)
    fewer = with_changes(
        s, uavs=[u.model_dump() for u in s.uavs[:3]], position_edges=[[0, 1], [1, 2]]
    )
    sim.update(fewer)
    assert sim.state.n == 3
    with pytest.raises(IndexError):
        sim.kick(4, [1.0, 0.0, 0.0])
    with pytest.raises(ValueError):
        Simulation(s, dt=0.0)
