"""The controller (14), (16)-(20): the sharpest checks of the working notes."""

import numpy as np
import pytest

from formation_playground import DivergenceError, Simulation, certify, load_preset, simulate
from formation_playground.engine.runs import evaluate, step
from formation_playground.maths.so3 import random_rotations
from support import aligned, scenario, vee, with_changes
from support import rotation as exp

E = np.eye(3)


def rich(**changes):
    """Every term of the controller at work: a turning, breathing frame (omega_f != 0),
    different masses and full inertias, different graphs A != B, per-UAV sigma overrides,
    large position and velocity errors."""
    s = scenario(
        uavs=[
            {
                "mass": 0.6,
                "inertia": [[0.03, 0.004, 0.0], [0.004, 0.02, 0.001], [0.0, 0.001, 0.05]],
                "alpha": 0.7,
                "beta": 1.2,
                "shape": [1.0, 0.0, 0.0],
                "initial": {"position": [6.0, -2.0, -3.0], "velocity": [1.0, 2.0, 0.0]},
            },
            {
                "mass": 1.4,
                "inertia": [0.05, 0.06, 0.09],
                "alpha": 0.2,
                "beta": 0.4,
                "shape": [0.0, 1.5, 0.0],
                "controller": {
                    "sigma_position": {"kind": "bounded", "k0": 2.0, "kinf": 0.5},
                    "K_omega": [0.3, 0.2, 0.25],
                    "k": [1.1, 0.8, 1.4],
                },
            },
            {
                "mass": 2.1,
                "inertia": [0.1, 0.1, 0.2],
                "alpha": 1.5,
                "beta": 0.0,
                "shape": [-1.0, -1.0, 0.2],
                "initial": {"velocity": [-2.0, 0.0, 1.0]},
            },
            {
                "mass": 0.9,
                "inertia": [0.02, 0.03, 0.04],
                "alpha": 0.0,
                "beta": 0.8,
                "shape": [0.5, -1.5, 0.0],
                "initial": {"position": [3.0, 3.0, 1.0]},
            },
        ],
        position_edges=[[0, 1], [1, 2], [2, 3]],
        velocity_edges=[[0, 2], [1, 3], [0, 3]],
        formation={
            "kind": "circle",
            "radius": 5.0,
            "angular_velocity": 0.6,
            "breathing": {"amplitude": 0.3, "period": 2.5},
            "heading": {"kind": "pin", "body_axis": "x", "direction": [1.0, 0.0, 0.0]},
        },
        controller={
            "sigma": {"kind": "bounded", "k0": 1.5, "kinf": 0.8},
            "sigma_velocity_edge": {"kind": "bounded", "k0": 1.0, "kinf": 0.6},
            "K_omega": [[0.4, 0.05, 0.0], [0.05, 0.3, 0.0], [0.0, 0.0, 0.35]],
            "k": [0.9, 1.0, 1.2],
        },
    )
    return with_changes(s, **changes) if changes else s


def aligned_scenario(s, twist=None):
    """``s`` with initial attitudes and rates such that R~ = twist, omega~ = 0 at t = 0."""
    model = s.model()
    st = aligned(model, s.initial_state(model), twist)
    uavs = [
        {
            **u.model_dump(),
            "initial": {
                "position": st.position[i].tolist(),
                "velocity": st.velocity[i].tolist(),
                "attitude": st.attitude[i].tolist(),
                "angular_velocity": st.angular_velocity[i].tolist(),
            },
        }
        for i, u in enumerate(s.uavs)
    ]
    return with_changes(s, uavs=uavs)


def test_attitude_error_stays_at_identity_from_an_aligned_start():
    """J omega~' = -K omega~ + sum k_j e_j x R~^T e_j holds exactly (Theorem 6), so from R~ = I,
    omega~ = 0 nothing can move R~, whatever the position errors do. Any error in omega_d or
    omega_d' (u_e', u_e'' through the graph, two hops) shows up as drift."""
    s = aligned_scenario(
        rich(
            duration=4.0,
            output_dt=0.05,
            integrator={"method": "dop853", "rtol": 1e-11, "atol": 1e-12},
        )
    )
    r = simulate(s)
    assert np.abs(r.attitude_error[0] - E).max() < 1e-12
    # the positions really move a lot meanwhile ...
    assert np.linalg.norm(r.p_e[-1] - r.p_e[0], axis=-1).max() > 1.0
    # ... and R_d really turns (so R stays aligned with a moving target)
    assert np.abs(r.attitude[-1] - r.attitude[0]).max() > 0.1
    assert np.abs(r.attitude_error - E).max() < 1e-7


def _around(model, state, h, substeps=20):
    """States at t - h, t, t + h along the closed loop (fine RKMK4, test side)."""
    out = []
    for direction in (-1, 1):
        x = state
        for _ in range(substeps):
            x = step(model, x, direction * h / substeps, 1)
        out.append(x)
    return out[0], state, out[1]


def _central_error(model, state, signal, exact, hs=(1e-3, 1e-4)):
    """|central difference of signal - exact| for two step sizes. An exact formula leaves only
    the O(h^2) truncation error, so it drops ~100x when h drops 10x; a wrong one stalls."""
    errs = []
    for h in hs:
        cm, c0, cp = (evaluate(model, x).control for x in _around(model, state, h))
        errs.append(np.abs((signal(cp) - signal(cm)) / (2 * h) - exact(c0)).max())
    return errs


def generic_state(s, seed, rate=1.0):
    model = s.model()
    rng = np.random.default_rng(seed)
    st = s.initial_state(model)
    return model, st.replace(
        attitude=random_rotations(st.n, rng), angular_velocity=rate * rng.standard_normal((st.n, 3))
    )


def test_attitude_error_dynamics_hold_exactly_at_a_generic_state():
    """d/dt omega~ along the closed loop equals J^-1 (-K omega~ + sum_j k_j e_j x R~^T e_j)
    (Theorem 6 with (20)), and R~^T R~' = S(omega~) (19)."""
    model, st = generic_state(rich(), 4)

    def expected(c):
        rt = c.attitude_error
        restoring = sum(model.k[:, j, None] * np.cross(E[j], rt[:, j, :]) for j in range(3))
        rhs = -np.einsum("nij,nj->ni", model.K_omega, c.omega_error) + restoring
        return np.linalg.solve(model.inertia, rhs[..., None])[..., 0]

    coarse, fine = _central_error(model, st, lambda c: c.omega_error, expected)
    assert fine < 1e-6 * np.abs(expected(evaluate(model, st).control)).max()
    assert fine < coarse / 50

    cm, c0, cp = (evaluate(model, x).control for x in _around(model, st, 1e-4))
    d_rt = (cp.attitude_error - cm.attitude_error) / 2e-4
    assert np.allclose(vee(np.swapaxes(c0.attitude_error, 1, 2) @ d_rt), c0.omega_error, atol=1e-6)


def test_omega_d_is_the_body_rate_of_R_d_along_the_closed_loop():
    """(18), with f_d' from u_e' (the neighbours' p_e', v_e'), against a finite difference of
    R_d along the closed-loop trajectory; omega_d' (u_e'', two hops) against one of omega_d."""
    model, st = generic_state(rich(), 5, rate=0.5)
    c = evaluate(model, st).control
    assert np.abs(c.omega_d).max() > 0.05  # the check is not vacuous
    cm, c0, cp = (evaluate(model, x).control for x in _around(model, st, 1e-4))
    d_rd = (cp.desired_rotation - cm.desired_rotation) / 2e-4
    omega_fd = vee(np.swapaxes(c0.desired_rotation, 1, 2) @ d_rd)
    assert np.allclose(c0.omega_d, omega_fd, atol=1e-6 * np.abs(omega_fd).max())
    coarse, fine = _central_error(model, st, lambda c: c.omega_d, lambda c: c.omega_d_dot)
    assert fine < 2e-5 * max(1.0, np.abs(c.omega_d_dot).max())
    assert fine < coarse / 50


def attitude_lyapunov(c, model):
    """V_i = sum_j k_ji (1 - e_j^T R~_i e_j) + 1/2 omega~_i^T J_i omega~_i (Theorem 6)."""
    diag = np.diagonal(c.attitude_error, axis1=-2, axis2=-1)
    w = c.omega_error
    return np.sum(model.k * (1.0 - diag), -1) + 0.5 * np.einsum("ni,nij,nj->n", w, model.inertia, w)


def test_attitude_lyapunov_function_never_increases():
    s = rich(duration=3.0)
    model = s.model()
    rng = np.random.default_rng(6)
    st = s.initial_state(model)
    st = st.replace(
        attitude=random_rotations(st.n, rng), angular_velocity=2.0 * rng.standard_normal((st.n, 3))
    )
    sim = Simulation(s, dt=0.002)
    sim.set_state(st)
    values = []
    for _ in range(600):
        ev = sim.evaluation
        values.append(attitude_lyapunov(ev.control, model))
        sim.step()
    v = np.array(values)
    assert np.all(np.diff(v, axis=0) <= 1e-9)
    assert np.all(v[-1] < 0.5 * v[0])  # and it really decreases


def test_actual_virtual_input_equals_desired_when_attitude_is_aligned():
    s = rich()
    model = s.model()
    st = aligned(model, s.initial_state(model))
    c = evaluate(model, st).control
    assert np.allclose(c.u_bar, c.u_e, atol=1e-12)
    assert np.abs(c.u_e).max() > 0.1
    # and away from alignment they differ (step 4 of the notes)
    tilted = st.replace(attitude=st.attitude @ exp(np.array([0.3, 0.0, 0.0])))
    c2 = evaluate(model, tilted).control
    assert np.abs(c2.u_bar - c2.u_e).max() > 0.1


TWISTS = [np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]
FAST_ATTITUDE = {
    "uavs": [
        {"inertia": [0.02, 0.02, 0.04], "shape": [0.0, 0.0, 0.0]},
        {"inertia": [0.02, 0.02, 0.04], "shape": [1.0, 0.0, 0.0]},
    ],
    "position_edges": [[0, 1]],
    "controller": {"K_omega": [0.1, 0.1, 0.1], "k": [0.5, 0.8, 1.2]},
}


@pytest.mark.parametrize("twist", range(3))
def test_unstable_equilibria_stay_put_exactly(twist):
    """R~ in E_c \\ {I} with omega~ = 0 is invariant: sum_j k_j e_j x R~^T e_j = 0 there. Being
    unstable, it amplifies rounding errors (here about e^{6.5 t}), so the run is kept short."""
    s = aligned_scenario(
        scenario(
            **FAST_ATTITUDE,
            duration=2.0,
            output_dt=0.1,
            integrator={"method": "dop853", "rtol": 1e-11, "atol": 1e-12},
        ),
        TWISTS[twist],
    )
    r = simulate(s)
    assert np.abs(r.attitude_error - TWISTS[twist]).max() < 1e-8
    if TWISTS[twist][2, 2] < 0:  # body z flipped: the thrust points up, the UAVs fall away
        assert np.abs(r.p_e[-1]).max() > 1.0
    else:  # a pure yaw flip leaves the thrust direction, hence the positions, untouched
        assert np.abs(r.p_e).max() < 1e-9


@pytest.mark.parametrize("twist", range(3))
def test_unstable_equilibria_recover_when_perturbed(twist):
    perturbed = TWISTS[twist] @ exp(np.array([1e-3, -1e-3, 1e-3]))
    s = aligned_scenario(
        scenario(
            **FAST_ATTITUDE,
            duration=25.0,
            output_dt=0.1,
            integrator={"method": "dop853", "rtol": 1e-8, "atol": 1e-10},
        ),
        perturbed,
    )
    r = simulate(s)
    angle = np.arccos(np.clip((np.trace(r.attitude_error, axis1=2, axis2=3) - 1) / 2, -1, 1))
    assert np.all(angle[0] > 3.1)
    assert np.all(angle[-1] < 1e-3)


def hand_epsilon(s):
    """eps_i = f_r,min - m_i (sum_j a_ij M_pij + b_ij M_vij + alpha_i M_pi + beta_i M_vi) for a
    hovering/straight-line reference (f_r = m g) and one bounded sigma (M = kinf)."""
    kinf = s.controller.sigma.kinf
    out = []
    for i, u in enumerate(s.uavs):
        deg_a = sum(i in e for e in s.position_edges)
        deg_b = sum(i in e for e in s.effective_velocity_edges)
        demand = kinf * (deg_a + deg_b + u.alpha + u.beta)
        out.append(u.mass * s.gravity - u.mass * demand)
    return np.array(out)


@pytest.mark.parametrize("seed", [0, 1])
def test_thrust_stays_above_epsilon_when_the_saturation_bound_holds(seed):
    rng = np.random.default_rng(seed)
    n = 5
    kinf = 1.2
    uavs = [
        {
            "mass": float(rng.uniform(0.5, 2.0)),
            "inertia": [0.02, 0.02, 0.04],
            "alpha": float(rng.uniform(0.1, 1.5)),
            "beta": float(rng.uniform(0.1, 1.5)),
            "shape": rng.uniform(-2, 2, 3).tolist(),
            "initial": {
                "position": rng.uniform(-15, 15, 3).tolist(),
                "velocity": rng.uniform(-5, 5, 3).tolist(),
                "attitude": random_rotations(1, rng)[0].tolist(),
                "angular_velocity": rng.uniform(-3, 3, 3).tolist(),
            },
        }
        for _ in range(n)
    ]
    s = scenario(
        uavs=uavs,
        position_edges=[[i, i + 1] for i in range(n - 1)],
        velocity_edges=[[0, 2], [2, 4], [1, 3], [3, 0]],
        formation={"kind": "line", "velocity": [1.0, 0.0, 0.0]},
        controller={
            "sigma": {"kind": "bounded", "k0": 1.0, "kinf": kinf},
            "K_omega": [0.1, 0.1, 0.1],
            "k": [0.5, 0.8, 1.2],
        },
        duration=6.0,
        output_dt=0.02,
    )
    eps = hand_epsilon(s)
    assert np.all(eps > 0)
    cert = certify(s)
    assert cert.certified
    assert np.allclose(cert.epsilon, eps)
    r = simulate(s)
    assert np.all(r.thrust.min(axis=0) >= eps - 1e-9)
    assert all(r.metrics.thrust_above_epsilon)
    # the floor is approached, so the check is not vacuous
    assert np.any(r.thrust.min(axis=0) < s.gravity * np.array([u.mass for u in s.uavs]) - 1.0)


def test_paper_certificate_non_social_middle_uavs_not_certified():
    ns = certify(load_preset("paper-nonsocial"))
    assert ns.saturation_ok.tolist() == [True, False, False, False, True]
    assert np.allclose(ns.demand, [8.0, 10.0, 10.0, 10.0, 8.0])  # 2 deg + 3 + 3, M = 1
    assert not ns.certified
    assert "UAV 2: saturation bound 10" in ns.summary()
    social = certify(load_preset("paper-social"))
    assert social.certified and social.summary() == "certified"


def test_linear_sigma_with_a_big_offset_diverges_and_is_reported():
    s = scenario(
        uavs=[
            {"shape": [0.0, 0.0, 0.0], "initial": {"position": [0.0, 0.0, -10.0]}},
            {"shape": [1.0, 0.0, 0.0]},
        ],
        position_edges=[[0, 1]],
        controller={"sigma": {"kind": "linear", "k0": 5.0}},
    )
    assert not certify(s).certified
    with pytest.raises(DivergenceError) as info:
        simulate(s)
    assert info.value.uav == 0
    assert "f_d3" in str(info.value)
    sim = Simulation(s)
    with pytest.raises(DivergenceError):
        sim.step()
    assert sim.t == 0.0 and sim.state.is_finite()
