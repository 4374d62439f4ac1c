"""Section 7 of the paper, checked against an independent model written here.

With R_f = I and omega_f = 0, (12) and (14) are five coupled double integrators
p_e'' = u_e(p_e, v_e). When the attitude is aligned (R~ = I, omega~ = 0) it stays aligned
(Theorem 6), the actual virtual input equals the desired one, and the full closed loop on SO(3)
must reproduce that independent model to integration accuracy.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from formation_playground import load_preset, simulate
from support import aligned, with_changes

N = 5
START = np.array([-4.0, -2.0, 1.0])  # UAV 5's initial position
SHAPE5 = np.array([-2.0, -2.0, 0.0])  # its reference at t = 0: (3 - 5)(1, 1, 0)


def consensus_model(weight: float, duration: float, dt: float) -> np.ndarray:
    """p_e(t) of the double integrators with (14), dense adjacency, loops, scipy's RK45."""
    a = np.zeros((N, N))
    for i in range(N - 1):
        a[i, i + 1] = a[i + 1, i] = 1.0

    def sig(e):
        return e / np.sqrt(1.0 + e @ e)

    def rhs(_t, y):
        p, v = y[: 3 * N].reshape(N, 3), y[3 * N :].reshape(N, 3)
        u = np.zeros((N, 3))
        for i in range(N):
            for j in range(N):
                u[i] -= a[i, j] * (sig(p[i] - p[j]) + sig(v[i] - v[j]))
            u[i] -= weight * sig(p[i]) + weight * sig(v[i])
        return np.concatenate([v.ravel(), u.ravel()])

    p0 = np.zeros((N, 3))
    p0[4] = SHAPE5 - START  # p_e = rho_r - rho
    ts = np.arange(0.0, duration + 1e-9, dt)
    sol = solve_ivp(
        rhs,
        (0.0, duration),
        np.concatenate([p0.ravel(), np.zeros(3 * N)]),
        t_eval=ts,
        rtol=1e-10,
        atol=1e-12,
    )
    return sol.y[: 3 * N].T.reshape(-1, N, 3)


def aligned_variant(name: str, duration: float):
    s = with_changes(
        load_preset(name),
        duration=duration,
        output_dt=0.05,
        integrator={"method": "dop853", "rtol": 1e-10, "atol": 1e-12},
    )
    model = s.model()
    st = aligned(model, s.initial_state(model))
    uavs = [
        {
            **u.model_dump(),
            "initial": {
                "position": st.position[i].tolist(),
                "attitude": st.attitude[i].tolist(),
                "angular_velocity": st.angular_velocity[i].tolist(),
            },
        }
        for i, u in enumerate(s.uavs)
    ]
    return with_changes(s, uavs=uavs)


@pytest.mark.parametrize(("name", "weight"), [("paper-nonsocial", 3.0), ("paper-social", 1 / 3)])
def test_full_closed_loop_reproduces_the_independent_consensus_model(name, weight):
    s = aligned_variant(name, duration=10.0)
    r = simulate(s)
    expected = consensus_model(weight, 10.0, 0.05)
    assert np.abs(r.p_e - expected).max() < 1e-6
    assert np.abs(expected).max() > 1.0  # not a trivial agreement at zero


@pytest.fixture(scope="module")
def paper_runs():
    return {name: simulate(load_preset(name)) for name in ("paper-nonsocial", "paper-social")}


def test_paper_presets_are_section_7():
    for name, weight in (("paper-nonsocial", 3.0), ("paper-social", 1 / 3)):
        s = load_preset(name)
        assert s.n == 5 and s.gravity == 9.81
        assert [u.alpha for u in s.uavs] == [weight] * 5 == [u.beta for u in s.uavs]
        assert [list(u.shape) for u in s.uavs] == [[3.0 - i] * 2 + [0.0] for i in range(1, 6)]
        assert [list(e) for e in s.position_edges] == [[0, 1], [1, 2], [2, 3], [3, 4]]
        assert s.velocity_edges is None
        assert list(s.formation.velocity) == [1.0, 0.0, 0.0]
        assert s.controller.sigma.k0 == s.controller.sigma.kinf == 1.0
        assert list(s.controller.k) == [0.9, 1.0, 1.1]
        assert all(u.mass == 1.0 and list(u.inertia) == [1.0, 1.0, 1.0] for u in s.uavs)
        assert all(u.initial is None for u in s.uavs[:4])
        assert list(s.uavs[4].initial.position) == START.tolist()
        assert s.uavs[4].initial.attitude is None  # "on its reference"


def test_non_social_uavs_1_to_4_barely_move_and_social_ones_leave(paper_runs):
    ns, so = paper_runs["paper-nonsocial"], paper_runs["paper-social"]
    dep_ns = np.array(ns.metrics.departure[:4])
    dep_so = np.array(so.metrics.departure[:4])
    assert np.all(dep_ns < 0.1)
    assert np.all(dep_so > 0.15)
    assert np.all(dep_so > 3 * dep_ns)
    # the independent (ideally attitude-controlled) model predicts the same ordering and size
    ideal_ns = np.linalg.norm(consensus_model(3.0, 30.0, 0.05), axis=-1).max(axis=0)[:4]
    ideal_so = np.linalg.norm(consensus_model(1 / 3, 30.0, 0.05), axis=-1).max(axis=0)[:4]
    assert np.all((dep_ns > 0.5 * ideal_ns) & (dep_ns < 3 * ideal_ns))
    assert np.all((dep_so > 0.8 * ideal_so) & (dep_so < 1.6 * ideal_so))
    # in both runs the disturbance spreads down the chain: UAV 4 moves most, UAV 1 least
    assert np.all(np.diff(dep_ns) > 0)


def test_social_uavs_move_towards_uav_5_then_the_formation_converges(paper_runs):
    so = paper_runs["paper-social"]
    k = np.argmax(np.linalg.norm(so.p_e[:, 3], axis=-1))  # UAV 4's largest departure
    towards = so.p_e[0, 4] / np.linalg.norm(so.p_e[0, 4])
    # p_e = rho_r - rho: leaving the reference towards UAV 5 gives p_e along UAV 5's p_e
    p = so.p_e[k, :4]
    assert np.all(p @ towards > 0.9 * np.linalg.norm(p, axis=-1))
    assert so.metrics.formation_time is not None and so.metrics.tracking_time is not None
    assert so.metrics.formation_time < so.metrics.tracking_time  # formation first (Fig. 2)
    assert max(so.metrics.final_error) < 0.01
