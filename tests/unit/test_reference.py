"""The references (6) are feasible and their derivatives exact, for every frame motion and
heading rule; a UAV started on its reference with zero errors stays on it."""

import numpy as np
import pytest

from formation_playground import load_preset, simulate
from formation_playground.engine.runs import reference_at
from formation_playground.maths.so3 import orthogonality_error
from support import scenario, vee, with_changes

G = 9.81
E3 = np.array([0.0, 0.0, 1.0])

FORMATIONS = {
    "line-tilt": {"kind": "line", "velocity": [1.0, -0.5, 0.2]},
    "line-breathing": {
        "kind": "line",
        "velocity": [0.5, 0.0, 0.0],
        "breathing": {"amplitude": 0.4, "period": 3.0, "phase": 0.3},
        "heading": {"kind": "pin", "body_axis": "x", "direction": [1.0, 1.0, 0.0]},
    },
    "circle-tilt": {"kind": "circle", "radius": 4.0, "angular_velocity": 0.5},
    "circle-pin": {
        "kind": "circle",
        "radius": 4.0,
        "angular_velocity": -0.7,
        "phase": 0.4,
        "heading": {"kind": "pin", "body_axis": "x", "direction": [1.0, 0.0, 0.0]},
    },
    "loop-pin-y": {
        "kind": "loop",
        "radius": 5.0,
        "angular_velocity": 2.0,
        "heading": {"kind": "pin", "body_axis": "y", "direction": [0.0, 1.0, 0.0]},
        "breathing": {"amplitude": 0.2, "period": 2.0},
    },
}


def make(formation):
    return scenario(
        formation=formation,
        uavs=[
            {"mass": 0.7, "shape": [0.0, 0.0, 0.0]},
            {"mass": 1.3, "shape": [1.0, -0.5, 0.0]},
            {"mass": 2.0, "shape": [-1.0, 1.0, 0.3]},
        ],
    )


def central(fun, t, h):
    return (fun(t + h) - fun(t - h)) / (2 * h)


@pytest.mark.parametrize("name", FORMATIONS)
@pytest.mark.parametrize("t", [0.0, 1.37])
def test_reference_satisfies_6_with_exact_derivatives(name, t):
    s = make(FORMATIONS[name])
    model = s.model()
    m = model.mass
    ref = reference_at(model, t)[1]
    h = 1e-5

    def field(attr):
        return lambda tt: getattr(reference_at(model, tt)[1], attr)

    assert np.allclose(ref.velocity, central(field("position"), t, h), atol=1e-7)
    assert np.allclose(ref.acceleration, central(field("velocity"), t, h), atol=1e-7)
    # (6b) in the inertial frame: rho_r'' = g e3 - (f_r/m) R_r e3, with f_r > 0
    r = ref.attitude
    assert np.all(orthogonality_error(r) < 1e-13) and np.allclose(np.linalg.det(r), 1)
    assert np.all(ref.thrust > 0)
    assert np.allclose(ref.acceleration, G * E3 - (ref.thrust / m)[:, None] * r[:, :, 2])
    # (6c): R_r' = R_r S(omega_r), and omega_r' exact
    dr = central(field("attitude"), t, h)
    assert np.allclose(vee(np.swapaxes(r, 1, 2) @ dr), ref.angular_velocity, atol=1e-7)
    assert np.allclose(
        ref.angular_acceleration, central(field("angular_velocity"), t, h), atol=1e-6
    )
    assert np.allclose(ref.thrust_rate, central(field("thrust"), t, h), atol=1e-6)
    assert np.allclose(ref.thrust_acceleration, central(field("thrust_rate"), t, h), atol=1e-6)


@pytest.mark.parametrize("name", FORMATIONS)
def test_frame_derivatives_are_exact(name):
    model = make(FORMATIONS[name]).model()

    def frame(t):
        return reference_at(model, t)[0]

    t, h = 0.9, 1e-5
    f, plus, minus = frame(t), frame(t + h), frame(t - h)
    for k in range(4):
        assert np.allclose(
            (plus.position[k] - minus.position[k]) / (2 * h),
            f.position[k + 1],
            atol=1e-6 * max(1, np.abs(f.position[k + 1]).max()),
        )
        assert np.allclose(
            (plus.rotation[k] - minus.rotation[k]) / (2 * h),
            f.rotation[k + 1],
            atol=1e-6 * max(1, np.abs(f.rotation[k + 1]).max()),
        )
        assert np.allclose(f.rotation[0].T @ f.rotation[0], np.eye(3))


def test_circle_turns_the_frame_and_loop_flies_inverted_with_positive_thrust():
    circle = reference_at(make(FORMATIONS["circle-pin"]).model(), 0.0)[0]
    assert abs(vee(circle.rotation[0].T @ circle.rotation[1])[2]) == pytest.approx(0.7)
    loop = load_preset("loop").model()
    period = 2 * np.pi / 1.8
    refs = [reference_at(loop, t)[1] for t in np.linspace(0, period, 200)]
    # every UAV goes over the top: its body z axis (the thrust is along -z body) points up
    assert np.all(np.min([r.attitude[:, 2, 2] for r in refs], axis=0) < -0.99)
    assert np.all(np.min([r.thrust for r in refs], axis=0) > 0)
    # the frame itself is upside down there
    assert reference_at(loop, period / 2)[0].rotation[0][2, 2] == pytest.approx(-1.0)


@pytest.mark.parametrize("name", ["line-breathing", "circle-pin", "loop-pin-y"])
def test_uav_started_on_its_reference_stays_on_it(name):
    """With zero errors at t = 0, u_e = 0 and f = f_r, tau = tau_r: the reference is a solution
    of the closed loop (6) = (5), so the errors stay at integration-error level."""
    s = with_changes(
        make(FORMATIONS[name]),
        duration=3.0,
        output_dt=0.1,
        integrator={"method": "dop853", "rtol": 1e-10, "atol": 1e-12},
    )
    r = simulate(s)
    assert np.abs(r.p_e).max() < 1e-7
    assert np.abs(r.v_e).max() < 1e-7
    rot_err = np.abs(r.attitude_error - np.eye(3)).max()
    assert rot_err < 1e-7
