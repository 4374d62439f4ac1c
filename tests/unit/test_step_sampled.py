"""Simulation.step_sampled: the steps of step(), with samples taken on the way in one call.

The oracle is the same simulation stepped one step at a time, read through the public
``state`` and ``evaluation`` after each step (the stepping path the playground used before).
"""

from __future__ import annotations

import numpy as np
import pytest

from formation_playground import DivergenceError, Scenario, Simulation, load_preset
from formation_playground.results.result import ARRAYS


def oracle_rows(sim: Simulation, steps: int, every: int, phase: int) -> list[dict]:
    rows = []
    for j in range(1, steps + 1):
        sim.step(1)
        if (phase + j) % every == 0:
            s, ev = sim.state, sim.evaluation
            rows.append({
                "t": s.t, "position": s.position, "velocity": s.velocity,
                "attitude": s.attitude, "angular_velocity": s.angular_velocity,
                "attitude_error": ev.control.attitude_error, "thrust": ev.control.thrust,
                "torque": ev.control.torque, "p_e": ev.control.p_e, "v_e": ev.control.v_e,
                "reference_position": ev.reference.position,
                "reference_attitude": ev.reference.attitude,
                "formation_position": ev.frame.position[0],
                "formation_attitude": ev.frame.rotation[0],
            })  # fmt: skip
    return rows


@pytest.mark.parametrize("preset", ["paper-social", "range-wander"])  # ideal links, and not
@pytest.mark.parametrize(("steps", "every", "phase"), [(7, 2, 0), (7, 2, 1), (5, 3, 2), (1, 1, 0),
                                                       (4, 5, 0), (6, 0, 0)])  # fmt: skip
def test_samples_and_final_state_equal_stepping_one_at_a_time(preset, steps, every, phase):
    scenario = load_preset(preset)
    fast, slow = Simulation(scenario, dt=0.01), Simulation(scenario, dt=0.01)
    fast.step(3)
    slow.step(3)
    samples = fast.step_sampled(steps, every, phase)
    expected = oracle_rows(slow, steps, every, phase) if every else (slow.step(steps), [])[1]
    assert len(samples.t) == len(expected)
    for k, row in enumerate(expected):
        for name in ARRAYS:
            np.testing.assert_allclose(getattr(samples, name)[k], row[name], rtol=0,
                                       atol=1e-12, err_msg=f"{name} row {k}")  # fmt: skip
    assert fast.t == pytest.approx(slow.t, abs=1e-12)
    np.testing.assert_allclose(fast.state.position, slow.state.position, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.state.attitude, slow.state.attitude, rtol=0, atol=1e-12)


def test_a_divergence_keeps_the_last_good_state_and_the_samples_before_it():
    data = load_preset("paper-social").model_dump()
    data["controller"]["sigma"] = {"kind": "linear", "k0": 5.0}
    scenario = Scenario.model_validate(data)

    def doomed() -> Simulation:
        # A breathing of amplitude 10 (no scenario allows it; set on the Model): the shape
        # grows tenfold within a second, and the linear sigma's thrust direction leaves
        # f_d3 > 0 after a few steps.
        sim = Simulation(scenario, dt=0.01)
        sim._model = sim._model._replace(scale_params=np.array([10.0, 10.0, 0.0]))
        return sim

    slow, steps_before = doomed(), 0
    with pytest.raises(DivergenceError) as first:
        while True:
            slow.step(1)
            steps_before += 1
    assert steps_before >= 2  # the test needs samples before the failure
    fast = doomed()
    with pytest.raises(DivergenceError) as info:
        fast.step_sampled(400, 1)
    samples = info.value.samples  # type: ignore[attr-defined]
    assert info.value.t == first.value.t and info.value.uav == first.value.uav
    # step(1) reached steps_before states; the last of them failed the checks of the next
    # step (its evaluation has f_d3 <= 0): every state before it is a sample, it is not
    np.testing.assert_allclose(samples.t, 0.01 * np.arange(1, steps_before), atol=1e-12)
    assert np.isfinite(samples.position).all()
    assert fast.t == pytest.approx(slow.t, abs=1e-12)  # the last good state, as step() keeps
    np.testing.assert_allclose(fast.state.position, slow.state.position, rtol=0, atol=1e-12)
