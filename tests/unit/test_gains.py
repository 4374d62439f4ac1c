"""A gain change (gains.py): the scenario and Model it makes equal a full validation of the same
settings written by hand, mid-run it acts as a restart from the same state would, and bad
values are refused with the field's name."""

import copy

import numpy as np
import pytest
from pydantic import ValidationError

from formation_playground import GainChange, Scenario, Simulation, load_preset
from support import scenario

BOUNDED = {"kind": "bounded", "k0": 2.0, "kinf": 0.7}
LINEAR = {"kind": "linear", "k0": 1.5}


def start() -> Scenario:
    """Three distinct UAVs with per-UAV and per-term overrides, which a common gain clears."""
    data = scenario().model_dump(mode="json")
    data["uavs"][0]["alpha"], data["uavs"][2]["beta"] = 0.5, 4.0
    data["uavs"][1]["controller"] = {
        "K_omega": [2.0, 3.0, 4.0], "k": [1.0, 2.0, 3.0], "sigma_position": LINEAR,
    }  # fmt: skip
    data["controller"]["sigma_velocity_edge"] = LINEAR
    return Scenario.model_validate(data)


def by_hand(data: dict, name: str, value: object, uav: int | None) -> dict:
    """What the settings are after the change, written out field by field."""
    out = copy.deepcopy(data)
    if name in ("alpha", "beta"):
        for i in range(len(out["uavs"])) if uav is None else [uav]:
            out["uavs"][i][name] = value
    elif name in ("K_omega", "k"):
        out["controller"][name] = value
        out["uavs"][1]["controller"][name] = None
    else:
        c = out["controller"]
        c["sigma"] = value
        for key in ("sigma_position", "sigma_velocity", "sigma_position_edge",
                    "sigma_velocity_edge"):  # fmt: skip
            c[key] = None
        out["uavs"][1]["controller"]["sigma_position"] = None
        out["uavs"][1]["controller"]["sigma_velocity"] = None
    return out


CHANGES = [
    ("alpha", 2.5, None),
    ("alpha", 0.0, 1),
    ("beta", 7.0, None),
    ("beta", 0.25, 2),
    ("K_omega", [1.5, 1.5, 1.5], None),
    ("K_omega", [[2.0, 0.5, 0.0], [0.5, 2.0, 0.0], [0.0, 0.0, 1.0]], None),
    ("k", [0.5, 1.5, 2.5], None),
    ("sigma", BOUNDED, None),
    ("sigma", LINEAR, None),
]


@pytest.mark.parametrize(("name", "value", "uav"), CHANGES)
def test_a_change_equals_the_same_settings_validated_in_full(name, value, uav) -> None:
    s = start()
    change = GainChange.model_validate({name: value, "uav": uav})
    expected = Scenario.model_validate(by_hand(s.model_dump(mode="json"), name, value, uav))
    assert change.apply(s) == expected
    assert Scenario.model_validate(change.apply_to_data(s.model_dump(mode="json"))) == expected

    sim = Simulation(s, dt=0.01)
    sim.set_gains(change)
    full = expected.model()
    for field in full._fields:
        a, b = getattr(sim.model, field), getattr(full, field)
        for x, y in zip(a, b, strict=True) if isinstance(a, tuple) else [(a, b)]:
            np.testing.assert_array_equal(x, y, err_msg=field)


def test_apply_to_data_leaves_its_input_alone() -> None:
    data = start().model_dump(mode="json")
    before = copy.deepcopy(data)
    GainChange(sigma=BOUNDED, k=(1.0, 2.0, 4.0)).apply_to_data(data)
    assert data == before


def test_mid_run_it_acts_as_a_restart_from_the_same_state() -> None:
    s = load_preset("paper-social")
    live = Simulation(s, dt=0.01)
    live.step(50)
    change = GainChange(alpha=3.0, beta=3.0, K_omega=(2.0, 2.0, 2.0))
    state = live.state
    live.set_gains(change)
    live.step(50)

    fresh_scenario = Scenario.model_validate(
        {
            **s.model_dump(mode="json"),
            "uavs": [{**u, "alpha": 3.0, "beta": 3.0} for u in s.model_dump(mode="json")["uavs"]],
            "controller": {**s.model_dump(mode="json")["controller"], "K_omega": [2.0] * 3},
        }
    )
    fresh = Simulation(fresh_scenario, dt=0.01)
    fresh.set_state(state)
    fresh.step(50)
    assert live.t == pytest.approx(fresh.t)
    np.testing.assert_array_equal(live.state.position, fresh.state.position)
    np.testing.assert_array_equal(live.state.attitude, fresh.state.attitude)
    # and the gains did change the flight
    unchanged = Simulation(s, dt=0.01)
    unchanged.step(100)
    assert np.abs(unchanged.state.position - live.state.position).max() > 1e-4


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"alpha": -1.0}, "alpha"),
        ({"beta": 1e9}, "beta"),
        ({"alpha": float("nan")}, "alpha"),
        ({"k": [1.0, 1.0, 2.0]}, "distinct"),
        ({"k": [-1.0, 1.0, 2.0]}, "positive"),
        ({"K_omega": [[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}, "symmetric"),
        ({"K_omega": [1.0, -1.0, 1.0]}, "positive definite"),
        ({"sigma": {"kind": "bounded", "k0": 0.0, "kinf": 1.0}}, "k0"),
        ({"uav": 0, "k": [1.0, 2.0, 3.0]}, "only alpha and beta"),
        ({"uav": -1, "alpha": 1.0}, "uav"),
    ],
)
def test_bad_values_are_refused_naming_the_field(fields, message) -> None:
    with pytest.raises(ValidationError, match=message):
        GainChange.model_validate(fields)


def test_a_uav_that_does_not_exist_is_named() -> None:
    with pytest.raises(ValueError, match="no UAV with index 3 \\(there are 3: 0 to 2\\)"):
        GainChange(uav=3, alpha=1.0).apply(start())
