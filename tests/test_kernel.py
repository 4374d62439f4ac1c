"""The numba kernel against the numpy reference implementation, option by option.

Every signal of one closed-loop evaluation must agree to ~1e-12 relative (they differ only by
the order of floating-point operations); integrations must take the same steps and agree to
rounding error accumulated over the run.
"""

from __future__ import annotations

import numpy as np
import pytest

from formation_playground import Scenario, Simulation, backend, load_preset, preset_names, simulate
from formation_playground.closed_loop import evaluate
from formation_playground.integrate import rkmk4_step
from formation_playground.scenario import reference_thrust_per_mass
from formation_playground.so3 import exp, is_rotation
from formation_playground.state import State

pytestmark = pytest.mark.skipif("numba" not in backend.available(), reason="numba not installed")

RTOL = 1e-12


def _uavs(n: int, rng: np.random.Generator, **extra: object) -> list[dict[str, object]]:
    return [{"shape": list(rng.uniform(-2, 2, 3)), **extra} for _ in range(n)]


def _options() -> dict[str, dict[str, object]]:
    """Scenarios covering every option of the reference and the controller."""
    rng = np.random.default_rng(7)
    inertia = [[0.03, 0.001, 0.0005], [0.001, 0.04, 0.0002], [0.0005, 0.0002, 0.06]]
    hetero = [
        {
            "mass": m,
            "inertia": inertia if i % 2 else [0.02 * m, 0.03 * m, 0.05 * m],
            "alpha": 0.2 + i,
            "beta": 1.5 - 0.3 * i,
            "shape": list(rng.uniform(-2, 2, 3)),
        }
        for i, m in enumerate([0.5, 1.2, 2.0, 0.8])
    ]
    hetero[1]["controller"] = {
        "K_omega": [[0.3, 0.01, 0.0], [0.01, 0.4, 0.02], [0.0, 0.02, 0.5]],
        "k": [0.4, 0.7, 1.3],
        "sigma_position": {"kind": "linear", "k0": 0.7},
        "sigma_velocity": {"kind": "bounded", "k0": 2.0, "kinf": 0.5},
    }
    hetero[3]["controller"] = {"sigma_velocity": {"kind": "linear", "k0": 1.3}}
    loop = {
        "kind": "loop",
        "center": [0, 0, -11],
        "radius": 6.0,
        "angular_velocity": 1.8,
        "heading": {"kind": "pin", "body_axis": "y", "direction": [0, 1, 0]},
    }
    return {
        "line-breathing": {
            "uavs": _uavs(5, rng),
            "position_edges": [[0, 1], [1, 2], [2, 3], [3, 4], [4, 0]],
            "formation": {
                "kind": "line",
                "velocity": [1.0, -0.5, 0.2],
                "origin": [1, 2, -3],
                "breathing": {"amplitude": 0.3, "period": 4.0, "phase": 0.4},
            },
        },
        "circle-pin-x": {
            "uavs": _uavs(4, rng),
            "position_edges": [[0, 1], [1, 2], [2, 3]],
            "formation": {
                "kind": "circle",
                "radius": 4.0,
                "angular_velocity": -0.6,
                "phase": 0.3,
                "heading": {"kind": "pin", "body_axis": "x", "direction": [1, 0.2, 0]},
                "breathing": {"amplitude": 0.2, "period": 3.0},
            },
        },
        "loop-pin-y-breathing": {
            "uavs": _uavs(4, rng),
            "position_edges": [[0, 1], [1, 2], [1, 3]],
            "formation": {**loop, "breathing": {"amplitude": 0.1, "period": 5.0}},
        },
        "linear-sigma-different-graphs": {
            "uavs": _uavs(5, rng),
            "position_edges": [[0, 1], [1, 2], [2, 3], [3, 4]],
            "velocity_edges": [[0, 2], [0, 4], [1, 3]],
            "controller": {
                "sigma": {"kind": "linear", "k0": 0.8},
                "sigma_position_edge": {"kind": "bounded", "k0": 1.5, "kinf": 2.0},
                "sigma_velocity": {"kind": "bounded", "k0": 0.5, "kinf": 3.0},
            },
        },
        "heterogeneous-overrides": {
            "uavs": hetero,
            "position_edges": [[0, 1], [1, 2], [2, 3]],
            "velocity_edges": [],
            "formation": {"kind": "circle", "radius": 3.0, "angular_velocity": 0.4},
            "controller": {"K_omega": [0.2, 0.25, 0.3], "k": [0.5, 0.6, 0.7]},
        },
        "no-edges-tilt": {"uavs": _uavs(3, rng), "position_edges": []},
    }


def _scenario(name: str) -> Scenario:
    if name in preset_names():
        return load_preset(name)
    return Scenario.model_validate({"name": name, "duration": 10.0, **_options()[name]})


CASES = sorted(preset_names()) + sorted(_options())


def _perturbed(s: Scenario, t: float, seed: int) -> State:
    """The reference state at t moved off it: positions, velocities, attitudes, body rates."""
    rng = np.random.default_rng(seed)
    model = s.model()
    ref = model.reference.at(t)
    n = s.n
    att = ref.attitude @ exp(rng.uniform(-0.6, 0.6, (n, 3)))
    return State(
        t,
        ref.position + rng.normal(0, 1.5, (n, 3)),
        ref.velocity + rng.normal(0, 1.0, (n, 3)),
        att,
        ref.angular_velocity + rng.normal(0, 0.5, (n, 3)),
    )


def _assert_close(a: object, b: object, what: str) -> None:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(1.0, float(np.abs(a).max(initial=0.0)))
    err = float(np.abs(a - b).max(initial=0.0))
    assert err <= RTOL * scale, f"{what}: |numba - numpy| = {err:.3g} (scale {scale:.3g})"


def _evaluations(s: Scenario, state: State):
    model = s.model()
    with backend.use("numpy"):
        ref = evaluate(model, state)
    with backend.use("numba"):
        fast = evaluate(model, state)
    return ref, fast


@pytest.mark.parametrize("name", CASES)
@pytest.mark.parametrize("t", [0.0, 1.37, 7.9])
def test_every_signal_of_one_evaluation_agrees(name, t):
    s = _scenario(name)
    ref, fast = _evaluations(s, _perturbed(s, t, seed=int(10 * t) + len(name)))
    for group in ("control", "reference", "rate"):
        a, b = getattr(ref, group), getattr(fast, group)
        for field in vars(a):
            _assert_close(getattr(a, field), getattr(b, field), f"{name} {group}.{field}")
    for k in range(5):
        _assert_close(ref.frame.position[k], fast.frame.position[k], f"{name} rho_f^({k})")
        _assert_close(ref.frame.rotation[k], fast.frame.rotation[k], f"{name} R_f^({k})")


@pytest.mark.parametrize("name", CASES)
def test_an_rkmk4_step_agrees(name):
    s = _scenario(name)
    model = s.model()
    state = _perturbed(s, 0.5, seed=3)
    out = {}
    for b in backend.BACKENDS:
        with backend.use(b):
            st = state
            for _ in range(3):
                st = rkmk4_step(model, st, 0.01)
            out[b] = st
    for field in ("position", "velocity", "attitude", "angular_velocity"):
        _assert_close(getattr(out["numpy"], field), getattr(out["numba"], field), field)
    assert out["numba"].t == pytest.approx(out["numpy"].t, abs=1e-15)
    assert is_rotation(out["numba"].attitude, tol=1e-12)


@pytest.mark.parametrize("name", ["paper-social", "loop", "heterogeneous-overrides"])
@pytest.mark.parametrize("method", ["rk4", "dop853"])
def test_simulate_agrees(name, method):
    s = _scenario(name)
    s = Scenario.model_validate(
        {**s.model_dump(), "duration": 2.0, "integrator": {"method": method, "dt": 0.005}}
    )
    results = {}
    for b in backend.BACKENDS:
        with backend.use(b):
            results[b] = simulate(s)
    a, b = results["numpy"], results["numba"]
    assert np.array_equal(a.t, b.t)
    for field in a.arrays():
        err = np.abs(a.arrays()[field] - b.arrays()[field]).max()
        assert err < 1e-9, f"{field}: {err:.3g}"
    assert a.stats["steps"] == b.stats["steps"]
    if method == "dop853":
        assert a.stats["max_drift"] == pytest.approx(b.stats["max_drift"], rel=1e-3, abs=1e-14)
    assert a.metrics.to_dict().keys() == b.metrics.to_dict().keys()


def test_stepping_agrees_and_kick_update_reset_work():
    s = _scenario("heterogeneous")
    sims = {}
    for b in backend.BACKENDS:
        with backend.use(b):
            sim = Simulation(s, dt=0.004)
            sim.step(25)
            sim.kick(2, [0.5, -0.2, 0.1])
            sim.step(10)
            sims[b] = (sim.state, sim.evaluation)
    (sa, ea), (sb, eb) = sims["numpy"], sims["numba"]
    assert sa.t == pytest.approx(sb.t, abs=1e-14)
    for field in ("position", "velocity", "attitude", "angular_velocity"):
        _assert_close(getattr(sa, field), getattr(sb, field), field)
    _assert_close(ea.control.torque, eb.control.torque, "torque")


def test_divergence_is_reported_the_same_way():
    s = Scenario.model_validate(
        {
            "name": "diverge",
            "uavs": [
                {"shape": [0, 0, 0], "initial": {"position": [0, 0, 60]}},
                {"shape": [1, 0, 0]},
            ],
            "position_edges": [[0, 1]],
            "controller": {"sigma": {"kind": "linear", "k0": 3.0}},
            "duration": 5.0,
        }
    )
    errors = {}
    for b in backend.BACKENDS:
        with backend.use(b), pytest.raises(Exception) as info:
            simulate(s)
        errors[b] = info.value
    assert type(errors["numpy"]) is type(errors["numba"])
    assert str(errors["numpy"]) == str(errors["numba"])


@pytest.mark.parametrize("name", CASES)
def test_reference_check_agrees(name):
    s = _scenario(name)
    out = {}
    for b in backend.BACKENDS:
        with backend.use(b):
            out[b] = reference_thrust_per_mass(s)
    for a, b in zip(out["numpy"], out["numba"], strict=True):
        _assert_close(a, b, "reference extrema")


def test_backend_switch():
    with backend.use("numpy"):
        assert backend.current() == "numpy"
        with backend.use("numba"):
            assert backend.fast()
        assert not backend.fast()
    with pytest.raises(ValueError):
        backend.set("fortran")


def test_dop853_tableau_is_scipys():
    from scipy.integrate._ivp import dop853_coefficients as scipy_tableau

    from formation_playground import kernel_dop853 as ours

    for name in ("A", "B", "C", "E3", "E5", "D"):
        assert np.array_equal(getattr(ours, name), getattr(scipy_tableau, name)), name


def test_integrate_generators_agree():
    """integrate.adaptive and integrate.fixed_step yield the same (state, evaluation) pairs."""
    from formation_playground import integrate

    s = _scenario("loop")
    model = s.model()
    state = s.initial_state(model)
    times = np.linspace(0.0, 0.5, 11)
    runs = {}
    for b in backend.BACKENDS:
        with backend.use(b):
            adaptive = list(integrate.adaptive(model, state, times, 1e-9, 1e-11))
            fixed = list(integrate.fixed_step(model, state, 0.01, 20))
            runs[b] = (adaptive, fixed)
    for (sa, ea), (sb, eb) in zip(
        *(runs[b][0] + runs[b][1] for b in backend.BACKENDS), strict=True
    ):
        assert sa.t == pytest.approx(sb.t, abs=1e-14)
        _assert_close(sa.position, sb.position, "position")
        _assert_close(sa.attitude, sb.attitude, "attitude")
        _assert_close(ea.control.torque, eb.control.torque, "torque")
