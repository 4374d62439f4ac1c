"""Scenario files: the contract fields, defaults, and every rejection with its message."""

import json

import numpy as np
import pytest

from formation_playground import Scenario, ScenarioError, load_preset, preset_names
from formation_playground.engine.runs import reference_at
from formation_playground.scenario.guarantee import warnings_for
from formation_playground.scenario.presets import path as preset_path
from support import scenario

BASE = {
    "name": "t",
    "uavs": [{"shape": [0, 0, 0]}, {"shape": [1, 0, 0]}, {"shape": [0, 1, 0]}],
    "position_edges": [[0, 1], [1, 2]],
}


def load(**changes):
    data = json.loads(json.dumps({**BASE, **changes}))
    return Scenario.from_json(json.dumps(data), source="bad.json")


def uav(i, **fields):
    uavs = [dict(u) for u in BASE["uavs"]]
    uavs[i] = {**uavs[i], **fields}
    return uavs


REJECTIONS = [
    (
        {"uavs": uav(1, initial={"attitude": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]})},
        "uavs.1.initial.attitude: not a rotation matrix",
    ),
    (
        {"uavs": uav(1, initial={"attitude": [[1, 0, 0], [0, 1, 0], [0, 0, -1]]})},
        "det R = -1",
    ),
    (
        {"uavs": uav(2, inertia=[1.0, -0.1, 1.0])},
        "uavs.2.inertia: inertia must be positive definite",
    ),
    (
        {"uavs": uav(0, inertia=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]])},
        "uavs.0.inertia: inertia must be symmetric",
    ),
    ({"position_edges": [[0, 1], [1, 3]]}, "position_edges[1] = [1, 3]: index 3 does not exist"),
    ({"velocity_edges": [[0, 5]]}, "velocity_edges[0] = [0, 5]: index 5 does not exist"),
    ({"position_edges": [[0, 1], [2, 2]]}, "position_edges[1] = [2, 2]: self-loop"),
    (
        {"controller": {"k": [1.0, 1.0, 1.1]}},
        "controller.k: k = [1.0, 1.0, 1.1]: k1, k2, k3 must be distinct",
    ),
    ({"controller": {"k": [1.0, -1.0, 1.1]}}, "every k_j must be positive"),
    (
        {"controller": {"K_omega": [1.0, 0.0, 1.0]}},
        "controller.K_omega: K_omega must be positive definite",
    ),
    (
        {"uavs": uav(1, controller={"k": [2.0, 2.0, 2.0]})},
        "uavs.1.controller.k: k = [2.0, 2.0, 2.0]: k1, k2, k3 must be distinct",
    ),
    (
        # r Omega^2 = g: the reference thrust vanishes at the top of the loop
        {
            "formation": {
                "kind": "loop",
                "radius": 9.81 / 4,
                "angular_velocity": 2.0,
                "heading": {"kind": "pin", "body_axis": "y", "direction": [0, 1, 0]},
            },
            "uavs": [{"shape": [0, 0, 0]}],
            "position_edges": [],
        },
        "formation: the reference thrust of UAV 1 drops to",
    ),
    (
        {"formation": {"kind": "loop", "radius": 5, "angular_velocity": 2.0}},
        "the 'tilt' heading is singular in inverted flight",
    ),
    ({"uavs": uav(0, mass=0)}, "uavs.0.mass: Input should be greater than or equal to 0.001"),
    ({"uavs": uav(0, alpha=-1)}, "uavs.0.alpha: Input should be greater than or equal to 0"),
    ({"controller": {"sigma": {"kind": "cubic"}}}, "controller.sigma"),
    ({"formation": {"kind": "spiral"}}, "formation"),
    ({"uavs": uav(0, colour="red")}, "uavs.0.colour: Extra inputs are not permitted"),
    ({"uavs": []}, "uavs: List should have at least 1 item"),
]


@pytest.mark.parametrize(("changes", "message"), REJECTIONS)
def test_bad_scenarios_name_the_field_and_the_reason(changes, message):
    with pytest.raises(ScenarioError) as info:
        load(**changes)
    assert message in str(info.value)
    assert str(info.value).startswith("bad.json: invalid scenario")


def test_bad_json_is_reported():
    with pytest.raises(ScenarioError, match=r"bad\.json: not valid JSON"):
        Scenario.from_json("{", source="bad.json")


def test_defaults_and_missing_initial_mean_on_reference():
    s = load()
    assert s.gravity == 9.81 and s.output_dt == 0.01
    assert s.effective_velocity_edges == s.position_edges
    assert s.integrator.method == "dop853"
    model = s.model()
    st = s.initial_state(model)
    _, ref = reference_at(model, 0.0)
    assert np.array_equal(st.position, ref.position)
    assert np.array_equal(st.attitude, ref.attitude)
    s2 = load(uavs=uav(1, initial={"position": [5, 5, 5], "velocity": None}))
    st2 = s2.initial_state()
    assert st2.position[1].tolist() == [5, 5, 5]
    assert np.array_equal(st2.velocity[1], ref.velocity[1])


def test_inertia_as_vector_or_matrix_and_overrides():
    s = load(
        uavs=uav(
            1,
            inertia=[[2, 0.1, 0], [0.1, 3, 0], [0, 0, 4]],
            controller={"K_omega": [5, 6, 7], "k": [1, 2, 3]},
        )
    )
    p = g = s.model()
    assert np.array_equal(p.inertia[0], np.eye(3))
    assert np.array_equal(p.inertia[1], [[2, 0.1, 0], [0.1, 3, 0], [0, 0, 4]])
    assert np.array_equal(g.K_omega[1], np.diag([5, 6, 7]))
    assert np.array_equal(g.K_omega[0], np.eye(3))
    assert g.k[1].tolist() == [1, 2, 3] and g.k[0].tolist() == [0.9, 1.0, 1.1]


def test_warnings_void_the_guarantee_but_are_not_errors():
    assert warnings_for(load()) == []
    w = warnings_for(load(position_edges=[[0, 1]], velocity_edges=[[0, 1], [1, 2]]))
    assert w == ["the position graph A is not connected"]
    zero = [{**u, "alpha": 0.0} for u in BASE["uavs"]]
    assert "sum of alpha_i is 0 (no UAV tracks its position reference)" in warnings_for(
        load(uavs=zero)
    )
    zero_b = [{**u, "beta": 0.0} for u in BASE["uavs"]]
    assert any("sum of beta_i is 0" in x for x in warnings_for(load(uavs=zero_b)))
    lin = warnings_for(load(controller={"sigma": {"kind": "linear", "k0": 1.0}}))
    assert len(lin) == 3 and "linear sigma is unbounded" in lin[0]
    heavy = [{**u, "alpha": 5.0, "beta": 5.0} for u in BASE["uavs"]]
    heavy_w = warnings_for(load(uavs=heavy))  # D_i = kinf (deg_A + deg_B + alpha + beta)
    assert "UAV 1: saturation bound 12 >= f_r,min/m = 9.81 m/s^2" in heavy_w
    assert "UAV 2: saturation bound 14 >= f_r,min/m = 9.81 m/s^2" in heavy_w


def test_every_preset_loads_round_trips_and_is_a_shipped_json_file():
    names = preset_names()
    for required in (
        "paper-nonsocial",
        "paper-social",
        "heterogeneous",
        "circle",
        "loop",
        "upside-down",
    ):
        assert required in names
    for name in names:
        s = load_preset(name)
        assert s.name == name
        assert Scenario.from_json(s.to_json()) == s
        assert Scenario.from_file(preset_path(name)) == s


def test_heterogeneous_preset_really_is_heterogeneous():
    s = load_preset("heterogeneous")
    masses = {u.mass for u in s.uavs}
    assert len(masses) == s.n
    inertia = s.model().inertia
    assert (
        np.abs(inertia - np.diagonal(inertia, axis1=1, axis2=2)[:, :, None] * np.eye(3)).max() > 0
    )


def test_contract_field_names_are_in_the_json_schema():
    schema = Scenario.model_json_schema()
    props = schema["properties"]
    for key in (
        "name",
        "description",
        "gravity",
        "uavs",
        "position_edges",
        "velocity_edges",
        "formation",
        "controller",
        "duration",
        "output_dt",
        "integrator",
    ):
        assert key in props
    uav_props = schema["$defs"]["Uav"]["properties"]
    for key in ("mass", "inertia", "alpha", "beta", "shape", "initial"):
        assert key in uav_props
    assert set(schema["$defs"]["Initial"]["properties"]) == {
        "position",
        "velocity",
        "attitude",
        "angular_velocity",
    }
    assert {"sigma", "K_omega", "k"} <= set(schema["$defs"]["ControllerSpec"]["properties"])
    assert {"method", "dt", "rtol", "atol"} <= set(schema["$defs"]["IntegratorSpec"]["properties"])
    assert "kg" in uav_props["mass"]["description"]


def test_support_scenario_is_valid():
    assert scenario().n == 3


# ---- a JSON true or false is not a number (pydantic's lax mode would take it as 1 or 0) ------
COMMUNICATION = {"rate": 20.0, "hold": "zero_order"}
BOOLEANS = [
    ({"communication": {**COMMUNICATION, "rate": True}}, "communication.rate"),  # once 1 Hz
    ({"communication": {**COMMUNICATION, "seed": False}}, "communication.seed"),
    ({"duration": True}, "duration"),
    ({"uavs": uav(0, shape=[0, True, 0])}, "uavs.0.shape.1"),
    ({"uavs": uav(2, mass=True)}, "uavs.2.mass"),
    ({"uavs": uav(1, inertia=[[1, 0, 0], [0, 1, 0], [0, 0, True]])}, "uavs.1.inertia.2.2"),
    ({"position_edges": [[0, 1], [1, True]]}, "position_edges.1.1"),  # once the edge (1, 1)
    ({"controller": {"k": [0.9, True, 1.1]}}, "controller.k.1"),
    ({"controller": {"sigma": {"kind": "bounded", "kinf": True}}}, "controller.sigma.bounded.kinf"),
    ({"integrator": {"method": "rk4", "dt": True}}, "integrator.dt"),
    ({"expect": {"max_error": [{"uavs": [True], "at_most": 1}]}}, "expect.max_error.0.uavs.0"),
    ({"expect": {"social": {"at_least": False}}}, "expect.social.at_least"),
]


@pytest.mark.parametrize(("changes", "field"), BOOLEANS)
def test_booleans_are_not_numbers_anywhere_in_a_scenario(changes, field):
    with pytest.raises(ScenarioError) as info:
        load(**changes)
    message = str(info.value)
    assert f"{field}: Input should be a number, not the boolean" in message, message


def test_booleans_are_not_numbers_in_a_grid_or_a_monte_carlo_spec():
    from formation_playground.study.grid import Grid, GridError
    from formation_playground.study.montecarlo import MonteCarloError, MonteCarloSpec

    grids = [
        ({"rate": [5, True]}, "rate.1"),
        ({"alpha_beta": [1], "seed": True}, "seed"),
        ({"sigma_bound": ["linear", False]}, "sigma_bound.1"),
    ]
    for grid, field in grids:
        with pytest.raises(GridError, match=f"{field}: Input should be a number, not the bool"):
            Grid.parse(grid)
    for spec, field in (({"samples": True}, "samples"), ({"mass": [True, 2]}, "mass.0"),
                        ({"duration": True}, "duration")):  # fmt: skip
        with pytest.raises(MonteCarloError, match=f"{field}: Input should be a number, not"):
            MonteCarloSpec.parse(spec)
    # text still converts (the CLI's comma-separated flags arrive as text), as do real booleans
    assert Grid.parse({"alpha_beta": ["1", "2.5"]}).alpha_beta == [1.0, 2.5]
    assert MonteCarloSpec.parse({"uniform_attitude": False, "baseline": True}).baseline
    assert load(formation={"kind": "path", "waypoints": [[0, 0, -5], [10, 0, -5], [20, 5, -5]],
                           "speed": 1.0, "closed": True}).formation.closed  # fmt: skip
