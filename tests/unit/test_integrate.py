"""Integrators: RKMK4 keeps R on SO(3) and has order 4; RK4 and DOP853 agree."""

import numpy as np
import pytest

from formation_playground import simulate
from formation_playground.engine.runs import evaluate, step
from formation_playground.maths.so3 import orthogonality_error, random_rotations
from support import scenario, with_changes


def tumbling():
    rng = np.random.default_rng(2)
    s = scenario(
        uavs=[
            {
                "inertia": [0.02, 0.03, 0.05],
                "shape": [0, 0, 0],
                "initial": {
                    "position": [2.0, -1.0, 1.0],
                    "attitude": random_rotations(1, rng)[0].tolist(),
                    "angular_velocity": [3.0, -2.0, 1.0],
                },
            },
            {
                "inertia": [0.04, 0.03, 0.05],
                "shape": [1, 0, 0],
                "initial": {
                    "attitude": random_rotations(1, rng)[0].tolist(),
                    "angular_velocity": [-1.0, 4.0, 0.5],
                },
            },
        ],
        position_edges=[[0, 1]],
        controller={"K_omega": [0.1, 0.1, 0.1], "k": [0.5, 0.8, 1.2]},
        duration=1.0,
    )
    return s


def run_rkmk4(s, dt, t_end):
    model = s.model()
    st = s.initial_state(model)
    for _ in range(round(t_end / dt)):
        st = step(model, st, dt, 1)
    return st


def test_rkmk4_keeps_attitude_on_so3_without_projection():
    st = run_rkmk4(tumbling(), 0.01, 2.0)
    assert orthogonality_error(st.attitude).max() < 1e-13


def test_rkmk4_converges_with_order_4():
    s = tumbling()
    exact = run_rkmk4(s, 1e-3 / 4, 0.5)
    errors = []
    for dt in (0.02, 0.01, 0.005):
        st = run_rkmk4(s, dt, 0.5)
        errors.append(
            max(
                np.abs(st.attitude - exact.attitude).max(),
                np.abs(st.angular_velocity - exact.angular_velocity).max(),
                np.abs(st.position - exact.position).max(),
            )
        )
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(orders > 3.6), orders


@pytest.mark.parametrize("preset_like", ["tumbling", "circle"])
def test_rk4_and_dop853_agree(preset_like):
    if preset_like == "tumbling":
        s = with_changes(tumbling(), duration=2.0, output_dt=0.05)
    else:
        s = scenario(
            formation={"kind": "circle", "radius": 4.0, "angular_velocity": 0.5},
            uavs=[
                {"shape": [0, 0, 0], "initial": {"position": [3.0, 1.0, -2.0]}},
                {"shape": [1, 0, 0]},
                {"shape": [0, 1, 0]},
            ],
            duration=3.0,
            output_dt=0.05,
        )
    a = simulate(with_changes(s, integrator={"method": "rk4", "dt": 0.002}))
    b = simulate(with_changes(s, integrator={"method": "dop853", "rtol": 1e-10, "atol": 1e-12}))
    assert a.t.shape == b.t.shape and np.allclose(a.t, b.t)
    assert np.abs(a.position - b.position).max() < 1e-6
    assert np.abs(a.attitude - b.attitude).max() < 1e-6
    assert a.stats["evaluations"] > b.stats["evaluations"]  # the adaptive method is cheaper
    assert b.stats["max_drift"] < 1e-8  # DOP853 integrates R in R^9: drift stays tiny


def test_rk4_step_is_reduced_to_divide_the_output_interval():
    s = with_changes(
        scenario(), duration=0.2, output_dt=0.05, integrator={"method": "rk4", "dt": 0.003}
    )
    r = simulate(s)
    assert r.stats["dt"] == pytest.approx(0.05 / 17)
    assert np.allclose(r.t, np.arange(0, 0.2001, 0.05))


def test_evaluation_is_consistent_with_dynamics_5():
    """rho'' = g e3 - (f/m) R e3 and J omega' = J omega x omega + tau (5b, 5d)."""
    s = tumbling()
    model = s.model()
    st = s.initial_state(model)
    ev = evaluate(model, st)
    m = model.mass[:, None]
    assert np.allclose(
        ev.rate.acceleration, [0, 0, 9.81] - ev.control.thrust[:, None] / m * st.attitude[:, :, 2]
    )
    j = model.inertia
    jw = np.einsum("nij,nj->ni", j, st.angular_velocity)
    lhs = np.einsum("nij,nj->ni", j, ev.rate.angular_acceleration)
    assert np.allclose(lhs, np.cross(jw, st.angular_velocity) + ev.control.torque)
