"""The route formation (path.py): derivatives against independent computations, a UAV that stays
on its reference along the whole route, and routes that cannot be flown rejected by name."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.interpolate import make_interp_spline

from formation_playground import Scenario, ScenarioError, simulate
from formation_playground.maths import path as fpath
from formation_playground.maths import so3
from formation_playground.maths.model import evaluation

FIGURE_EIGHT = [
    [20.0 * np.sin(a), 10.0 * np.sin(2.0 * a), -5.0 - np.cos(a)]
    for a in np.linspace(0.0, 2.0 * np.pi, 9)[:-1]
]
OPEN_ROUTE = [[0.0, 0.0, -5.0], [12.0, 2.0, -5.0], [22.0, 12.0, -7.0], [30.0, 12.0, -6.0]]

# Central finite-difference weights of order 6 for derivatives 1..4 (9 points, spacing h).
FD = {
    1: [1 / 280, -4 / 105, 1 / 5, -4 / 5, 0, 4 / 5, -1 / 5, 4 / 105, -1 / 280],
    2: [-1 / 560, 8 / 315, -1 / 5, 8 / 5, -205 / 72, 8 / 5, -1 / 5, 8 / 315, -1 / 560],
    3: [-7 / 240, 3 / 10, -169 / 120, 61 / 30, 0, -61 / 30, 169 / 120, -3 / 10, 7 / 240],
    4: [7 / 240, -2 / 5, 169 / 60, -122 / 15, 91 / 8, -122 / 15, 169 / 60, -2 / 5, 7 / 240],
}


def vee(m: np.ndarray) -> np.ndarray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


def route(waypoints, closed, speed=4.0):
    points = np.asarray(waypoints, dtype=float)
    knots = fpath.knot_times(points, None, speed, closed)
    return points, knots, fpath.fit(points, knots, closed)


def scenario(formation: dict, duration: float = 20.0, uavs: list | None = None) -> dict:
    return {
        "name": "route",
        "uavs": uavs
        or [
            {"shape": [0.0, 0.0, 0.0]},
            {"shape": [-2.0, 1.5, 0.0]},
            {"shape": [-2.0, -1.5, 0.0]},
        ],
        "position_edges": [[0, 1], [0, 2]],
        "formation": formation,
        "duration": duration,
        "output_dt": 0.05,
    }


@pytest.mark.parametrize("closed", [True, False])
def test_position_derivatives_match_scipys_spline(closed):
    points, knots, params = route(FIGURE_EIGHT if closed else OPEN_ROUTE, closed)
    data = np.vstack([points, points[:1]]) if closed else points
    if closed:
        spline = make_interp_spline(knots, data, k=7, bc_type="periodic")
        times = np.linspace(0.0, 2.5 * knots[-1], 61)  # past the seam: the route repeats
    else:
        start = (data[1] - data[0]) / (knots[1] - knots[0])  # chord velocities, still ends
        end = (data[-1] - data[-2]) / (knots[-1] - knots[-2])
        still = [(2, np.zeros(3)), (3, np.zeros(3))]
        bc = ([(1, start), *still], [(1, end), *still])
        spline = make_interp_spline(knots, data, k=7, bc_type=bc)
        times = np.linspace(0.0, knots[-1], 61)
    jet = np.zeros((6, 3))
    for t in times:
        fpath.position_jet(params, t, jet)
        local = t % knots[-1] if closed else t
        expected = np.array([spline(local, nu=k) for k in range(6)])
        assert np.allclose(jet, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    for k, waypoint in enumerate(points):  # it passes through every waypoint on time
        fpath.position_jet(params, knots[k], jet)
        assert np.allclose(jet[0], waypoint, atol=1e-9)


def test_a_closed_route_is_smooth_through_its_seam():
    _, knots, params = route(FIGURE_EIGHT, closed=True)
    before, after = np.zeros((6, 3)), np.zeros((6, 3))
    fpath.position_jet(params, knots[-1] - 1e-9, before)
    fpath.position_jet(params, knots[-1] + 1e-9, after)
    scale = np.abs(before).max(axis=1, keepdims=True)
    assert np.all(np.abs(before - after) <= 1e-6 * scale)  # rho_f^(0..5) continuous


def test_tangent_derivatives_are_exact_on_a_circle():
    radius, rate, climb = 7.0, 0.45, -0.3
    tangent, series = np.zeros((5, 3)), np.zeros((4, 5))
    for t in np.linspace(0.0, 12.0, 13):
        theta = rate * t
        velocity = np.array(
            [
                [radius * rate ** (k + 1) * np.cos(theta + (k + 1) * np.pi / 2),
                 radius * rate ** (k + 1) * np.sin(theta + (k + 1) * np.pi / 2),
                 climb if k == 0 else 0.0]
                for k in range(5)
            ]
        )  # fmt: skip
        fpath.tangent_jet(velocity, tangent, series)
        # u = (-sin theta, cos theta): its k-th derivative is rate^k times a quarter turn each
        expected = [
            [rate**k * -np.sin(theta + k * np.pi / 2), rate**k * np.cos(theta + k * np.pi / 2), 0]
            for k in range(5)
        ]
        assert np.allclose(tangent, expected, rtol=0, atol=1e-12)


def test_tangent_derivatives_match_finite_differences_along_a_turning_route():
    _, _, params = route(FIGURE_EIGHT, closed=True)
    jet, tangent, series = np.zeros((6, 3)), np.zeros((5, 3)), np.zeros((4, 5))

    def unit_tangent(t: float) -> np.ndarray:
        fpath.position_jet(params, t, jet)
        v = np.array([jet[1, 0], jet[1, 1], 0.0])
        return v / np.linalg.norm(v)

    h = 1e-2
    for t in (1.3, 7.7, 12.1, 20.4):
        fpath.position_jet(params, t, jet)
        fpath.tangent_jet(jet[1:], tangent, series)
        samples = np.array([unit_tangent(t + (j - 4) * h) for j in range(9)])
        for k, weights in FD.items():
            fd = np.tensordot(weights, samples, axes=1) / h**k
            assert np.allclose(tangent[k], fd, rtol=0, atol=1e-5 * max(1.0, abs(fd).max()))


def test_the_frame_is_a_rotation_that_turns_at_a_changing_rate():
    _, knots, params = route(FIGURE_EIGHT, closed=True)
    frame = evaluation(1).frame
    rotation = frame.rotation
    rates = []
    for t in np.linspace(0.0, knots[-1], 200):
        fpath.frame_jet(params, t, frame)
        r, dr, ddr = rotation[0], rotation[1], rotation[2]
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-12) and np.linalg.det(r) > 0
        w = r.T @ dr
        assert np.allclose(w, -w.T, atol=1e-12)  # R_f^T R_f' = S(omega_f)
        rates.append((vee(w), vee(r.T @ ddr)))  # omega_f, omega_f'
    turn = np.array([w[2] for w, _ in rates])
    turn_rate = np.array([dw[2] for _, dw in rates])
    assert turn.max() > 0.1 and turn.min() < -0.1  # a figure eight turns both ways
    assert np.abs(turn_rate).max() > 0.02  # omega_f' != 0: not a constant turn


@pytest.mark.parametrize("closed", [True, False])
def test_uavs_started_on_their_references_stay_on_them_along_the_whole_route(closed):
    formation = {
        "kind": "path",
        "waypoints": FIGURE_EIGHT if closed else OPEN_ROUTE,
        "speed": 4.0,
        "closed": closed,
    }
    duration = 45.0 if closed else 8.0
    result = simulate(Scenario.model_validate(scenario(formation, duration)))
    assert np.abs(result.p_e).max() < 1e-6  # metres flown: about 180 (closed), 32 (open)
    assert so3.angle(result.attitude_error).max() < 1e-6  # R~ stays at I
    flown = np.linalg.norm(np.diff(result.formation_position, axis=0), axis=1).sum()
    assert flown > 0.8 * 4.0 * duration


@pytest.mark.parametrize(
    ("formation", "duration", "message"),
    [
        ({"waypoints": OPEN_ROUTE, "speed": 4.0}, 60.0, "the route ends at t ="),
        ({"waypoints": OPEN_ROUTE, "speed": 4.0, "times": [0, 1, 2, 3]}, 2.0, "either times"),
        ({"waypoints": OPEN_ROUTE}, 2.0, "either times"),
        ({"waypoints": OPEN_ROUTE, "times": [0, 1, 2]}, 2.0, "times: 3 given, 4 needed"),
        ({"waypoints": OPEN_ROUTE, "times": [0, 2, 2, 3]}, 2.0, "times[2] = 2.0 s is not after"),
        ({"waypoints": OPEN_ROUTE, "times": [1, 2, 3, 4]}, 2.0, "starts at t = 0"),
        ({"waypoints": [[0, 0, 0], [0, 0, 0], [1, 0, 0]], "speed": 1.0}, 1.0, "coincide"),
        ({"waypoints": [[0, 0, 0], [5, 0, 0]], "speed": 1.0, "closed": True}, 1.0, "at least 3"),
        (  # a climb straight up: no horizontal velocity, so no heading
            {"waypoints": [[0, 0, -5], [10, 0, -5], [10, 0, -25], [20, 0, -25]], "speed": 3.0},
            10.0,
            "between waypoints[1] and waypoints[2] the route's horizontal speed falls",
        ),
        (  # a dive far faster than gravity: the reference thrust vanishes there
            {
                "waypoints": [[0, 0, -50], [10, 0, -50], [20, 0, 0], [30, 0, 0]],
                "times": [0, 2, 3, 5],
            },
            4.0,
            # its thrust vanishes there, or (sampled just past the zero) it flies inverted
            r"reference thrust of UAV \d drops to .* \(between waypoints|a dive or a turn",
        ),
    ],
)
def test_routes_that_cannot_be_flown_are_rejected_naming_what_to_change(
    formation, duration, message
):
    with pytest.raises(ScenarioError) as info:
        Scenario.from_data(scenario({"kind": "path", **formation}, duration))
    assert message in str(info.value) or re.search(message, str(info.value))
    assert "formation" in str(info.value)


@pytest.mark.parametrize(
    ("formation", "field", "reason"),
    [
        # below the documented floor PATH_MIN_SPEED; 1e-300 once validated, then "diverged"
        ({"waypoints": OPEN_ROUTE, "speed": 1e-100}, "formation.path.speed", "0.05"),
        ({"waypoints": OPEN_ROUTE, "speed": 1e-300}, "formation.path.speed", "0.05"),
        ({"waypoints": OPEN_ROUTE, "speed": 0.0499}, "formation.path.speed", "0.05"),
        # scipy's own errors on knots it cannot use, once "(top level): ..." with no field
        ({"waypoints": OPEN_ROUTE, "times": [0, 1e-300, 1, 2]}, "formation.path.times",
         "no smooth route"),
        ({"waypoints": OPEN_ROUTE[:3], "times": [0, 5e-324, 1e-323]}, "formation.path.times",
         "no smooth route"),
        # chords of 1e-6 m and 1e5 m: scipy warns of an ill-conditioned system
        ({"waypoints": [[0, 0, -5], [1e-6, 0, -5], [1e5, 0, -5]], "speed": 4.0, "closed": True},
         "formation.path.waypoints", "ill-conditioned"),
    ],
)  # fmt: skip
def test_a_route_too_slow_or_with_unusable_times_is_refused_naming_its_field(
    formation, field, reason
):
    with pytest.raises(ScenarioError) as info:
        Scenario.from_data(scenario({"kind": "path", **formation}, 0.5))
    message = str(info.value)
    assert f"{field}: " in message and reason in message, message
    assert "(top level)" not in message


def test_a_straight_route_just_above_the_floor_validates():
    from formation_playground.scenario.scenario import PATH_MIN_SPEED

    straight = [[0.0, 0.0, -5.0], [10.0, 0.0, -5.0]]  # constant speed: no bend undershoots it
    formation = {"kind": "path", "waypoints": straight, "speed": 1.01 * PATH_MIN_SPEED}
    assert Scenario.from_data(scenario(formation, 1.0)).formation.speed > PATH_MIN_SPEED
