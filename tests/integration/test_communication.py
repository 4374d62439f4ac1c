"""Runs with messages over links, each against an independent computation: the exact
controller, limits in the rate and the step, an observer integrated by scipy, and switching
times predicted from the distances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from formation_playground import load_preset, preset_names
from formation_playground.engine import runs
from formation_playground.scenario.scenario import Scenario
from formation_playground.simulation import simulate


def _data(name: str, duration: float, dt: float, communication: dict | None) -> dict:
    data = {**load_preset(name).model_dump(), "duration": duration}
    data["integrator"] = {"method": "rk4", "dt": dt}
    data["communication"] = communication
    return data


def _run(name: str, duration: float, dt: float, communication: dict | None, **extra: object):
    return simulate(Scenario.model_validate({**_data(name, duration, dt, communication), **extra}))


@pytest.mark.parametrize("name", preset_names())
def test_ideal_links_through_the_messages_equal_the_exact_controller(name):
    """Continuous state messages, run through the message layer (directed links, the inbox,
    the hybrid integrator), against the existing path (edge sums with Lemma 3's antisymmetry,
    rkmk4.run) at the same step: the same closed loop, so equal to rounding."""
    base = load_preset(name)
    s = Scenario.model_validate(
        {**_data(name, min(base.duration, 12.0), 0.01, None), "communication": None}
    )
    model = s.model()
    exact = simulate(s)
    net = Scenario.model_validate({**s.model_dump(), "communication": {}}).network(model)
    rec, stats, _ = runs.run_hybrid(model, net, s.initial_state(model), exact.t, 0.01)
    assert stats["steps"] == len(exact.t) - 1
    assert np.abs(rec.position - exact.position).max() <= 1e-9
    assert np.abs(rec.attitude - exact.attitude).max() <= 1e-9
    assert np.abs(rec.thrust - exact.thrust).max() <= 1e-9


@pytest.mark.slow  # nine flights at four rates: outside the fast tier
def test_zero_order_and_taylor_holds_converge_to_ideal_at_order_one():
    """Error against ideal links as the rate doubles: both holds converge at order 1 (measured
    about 0.99 and 1.01). Taylor extrapolates values and first derivatives, but the second
    derivative (hence u_e'', omega_d') is held, and the relayed two-hop information is one
    message old, so the order stays 1; its constant is about 3 times smaller."""
    ideal = _run("paper-social", 10.0, 0.001, None)
    rates = (40, 80, 160, 320)
    errors = {}
    for hold in ("zero_order", "taylor"):
        errors[hold] = np.array([
            np.abs(_run("paper-social", 10.0, 0.001, {"rate": r, "hold": hold}).position
                   - ideal.position).max()
            for r in rates
        ])  # fmt: skip
        order = np.log2(errors[hold][:-1] / errors[hold][1:])
        assert np.all((order > 0.85) & (order < 1.15)), (hold, order)
    assert np.all(errors["taylor"] < 0.5 * errors["zero_order"])


def test_hybrid_integrator_has_order_four_in_the_step_with_delay():
    """Messages at 20 Hz arriving 12.5 ms late, output every 0.1 s: the steps are cut at every
    broadcast and every arrival (pieces of 12.5 and 37.5 ms), so RKMK4 keeps its order 4 on
    the hybrid closed loop."""
    comm = {"rate": 20, "delay": 0.0125, "hold": "taylor"}
    ref = _run("paper-social", 10.0, 0.0125 / 32, comm, output_dt=0.1)
    errors = np.array([
        np.abs(_run("paper-social", 10.0, dt, comm, output_dt=0.1).position
               - ref.position).max()
        for dt in (0.0125, 0.0125 / 2, 0.0125 / 4)
    ])  # fmt: skip
    order = np.log2(errors[:-1] / errors[1:])
    assert np.all(order > 3.5), (errors, order)


def test_constant_delay_is_monotone_on_the_paper_run():
    """Delays 0 ... 0.4 s at 50 Hz: the departure from the ideal run grows with the delay, and
    the social measure shrinks (the UAVs react later and less to UAV 5). At dt = 0.01 s (the
    figures agree with dt = 0.002 s to 1e-11: the step does not decide the trend)."""
    ideal = _run("paper-social", 15.0, 0.01, None)
    runs = [_run("paper-social", 15.0, 0.01, {"rate": 50, "delay": d})
            for d in (0.0, 0.02, 0.05, 0.1, 0.2, 0.4)]  # fmt: skip
    deviation = [np.abs(r.position - ideal.position).max() for r in runs]
    social = [r.metrics.social for r in runs]
    assert np.all(np.diff(deviation) > 0), deviation
    assert np.all(np.diff(social) < 0), social


def _observer_oracle(t, p_e, model, senders: list[int], lam: float) -> np.ndarray:
    """The observer's ODE (links.py's doc) integrated by scipy from the recorded p_e (samples
    at ``t``) of each sender, with S(omega_f) = R_f^T dR_f/dt from the frame's jet: (p^, v^)
    per sender at t[-1], one row each (solved as one system: one jet per time)."""
    y = CubicSpline(t, p_e[:, senders])  # (time, sender, 3)
    count = len(senders)

    def rhs(t, x):
        frame, _ = runs.reference_at(model, t)
        skew = frame.rotation[0].T @ frame.rotation[1]  # S(omega_f), exactly
        p, v = x.reshape(count, 2, 3).transpose(1, 0, 2)
        innovation = y(t) - p
        dp = -p @ skew.T + v + 2 * lam * innovation
        dv = -v @ skew.T + lam**2 * innovation
        return np.stack([dp, dv], axis=1).ravel()

    x0 = np.stack([p_e[0, senders], np.zeros((count, 3))], axis=1).ravel()
    sol = solve_ivp(rhs, (t[0], t[-1]), x0, method="DOP853", rtol=1e-11,
                    atol=1e-12)  # fmt: skip
    return sol.y[:, -1].reshape(count, 6)


@pytest.mark.slow  # five flights up to 40 s at dt = 2 ms: outside the fast tier
@pytest.mark.parametrize("name", ["paper-social", "circle"])
def test_observer_error_tends_to_zero_with_ideal_links_and_matches_scipy(name):
    """Position-only messages (Remark 16) over continuous links: the estimate of each
    neighbour's v_e,j converges to it as the formation converges, and it is the solution of the
    observer's ODE (scipy, from the recorded positions)."""
    lam = 30.0
    comm = {"messages": "position", "observer": {"bandwidth": lam}}
    s = Scenario.model_validate(_data(name, 40.0, 0.002, comm))
    model = s.model()
    net = s.network(model)
    whole = simulate(s)  # the public path; each shorter run below is a prefix of it
    links = np.arange(2 * len(net.pairs))
    senders = net.pairs[links // 2, 1 - links % 2]
    errors = []
    for duration in (3.0, 10.0, 20.0, 40.0):
        k = int(np.searchsorted(whole.t, duration + 1e-9))
        rec, _, box = runs.run_hybrid(model, net, s.initial_state(model),
                                             whole.t[:k], 0.002)  # fmt: skip
        assert np.array_equal(rec.position, whole.position[:k])
        errors.append(np.abs(box.observer[:, 3:] - rec.v_e[-1, senders]).max())
        if duration == 10.0:
            want = _observer_oracle(whole.t[:k], whole.p_e[:k], model,
                                    [int(senders[0]), int(senders[3])], lam)  # fmt: skip
            assert np.allclose(box.observer[[0, 3]], want, atol=1e-6)
    assert max(errors) > 1e-2  # the estimate does err while the UAVs manoeuvre
    assert np.all(np.diff(errors[1:]) < 0), errors
    assert errors[-1] < 0.15 * max(errors), errors


def test_position_only_formation_still_converges_and_is_slower():
    """Remark 16 with the default observer (30 rad/s) on the social paper run: the formation
    still forms and tracks, later than with the exact controller (docs/communication.md's table). At
    dt = 0.01 s (λ dt = 0.3: the times agree with dt = 0.002 s to 1e-9 s)."""
    ideal = _run("paper-social", 60.0, 0.01, None)
    observed = _run("paper-social", 60.0, 0.01, {"messages": "position"})
    assert observed.metrics.formation_time is not None
    assert observed.metrics.tracking_time is not None
    assert observed.metrics.formation_time > ideal.metrics.formation_time + 5.0
    assert max(observed.metrics.final_error) < 0.05


def test_same_seed_same_run_two_seeds_differ():
    comm = {"rate": 20, "loss": {"kind": "bernoulli", "p": 0.3}}
    a = _run("paper-social", 8.0, 0.005, {**comm, "seed": 1})
    b = _run("paper-social", 8.0, 0.005, {**comm, "seed": 1})
    c = _run("paper-social", 8.0, 0.005, {**comm, "seed": 2})
    for name in ("position", "attitude", "thrust"):
        assert np.array_equal(getattr(a, name), getattr(b, name))
    assert np.abs(a.position - c.position).max() > 1e-6
    assert a.stats["messages_lost"] == b.stats["messages_lost"] != c.stats["messages_lost"]
    # about 30 % of the packets are lost
    lost = a.stats["messages_lost"] / a.stats["messages_sent"]
    assert abs(lost - 0.3) < 5 * np.sqrt(0.3 * 0.7 / a.stats["messages_sent"])


def _predicted_switches(t, distance, radius, hysteresis):
    """An independent hysteresis over distances at the broadcast times."""
    up, out = True, []
    for time, d in zip(t, distance, strict=True):
        if up and d >= radius:
            up = False
            out.append((time, 0))
        elif not up and d < radius - hysteresis:
            up = True
            out.append((time, 1))
    return out


def test_range_preset_switches_the_edge_at_the_times_predicted_from_the_breathing_reference():
    """The range-wander preset with every UAV on its reference: p_e stays 0, so the UAVs fly
    their references, |rho_4 - rho_5| = (1 + a sin(2 pi t / T)) |p_r,4 - p_r,5| exactly, and
    the link must go down at the first broadcast (20 Hz) where that reaches 5 m, and come back at
    the first where it is below 4.5 m."""
    data = load_preset("range-wander").model_dump()
    data["uavs"][4]["initial"] = None
    s = Scenario.model_validate(data)
    model = s.model()
    net = s.network(model)
    times = np.linspace(0.0, s.duration, round(s.duration / s.output_dt) + 1)
    rec, stats, box = runs.run_hybrid(model, net, s.initial_state(model), times, 0.01)
    assert np.abs(rec.p_e).max() < 1e-6  # on the reference throughout, as assumed
    got = [(round(t, 9), int(p), int(up)) for t, p, up in box.log[: box.log_count[0]]]
    broadcasts = np.arange(round(s.duration * 20) + 1) / 20.0
    b = s.formation.breathing
    base = np.linalg.norm(np.subtract(s.uavs[3].shape, s.uavs[4].shape))
    distance = (1 + b.amplitude * np.sin(2 * np.pi * broadcasts / b.period + b.phase)) * base
    r = s.communication.range
    assert np.min(np.abs(distance - r.radius)) > 1e-6  # no broadcast sits on a threshold
    assert np.min(np.abs(distance - (r.radius - r.hysteresis))) > 1e-6
    want = [(round(t, 9), 3, up) for t, up in
            _predicted_switches(broadcasts, distance, r.radius, r.hysteresis)]  # fmt: skip
    assert len(want) == 4  # out and back, twice
    assert got == want  # pair 3 is (3, 4): UAV 4 - UAV 5
    assert net.pairs[3].tolist() == [3, 4]
    # the other links never switch: their distances stay below 2.2 m
    assert stats["range_switches"] == 4


def test_range_preset_as_shipped_switches_where_its_own_distances_say():
    """The shipped preset (UAV 5 off its reference): the switches the kernel logs are those an
    independent hysteresis finds on the recorded distances at the broadcast times."""
    s = load_preset("range-wander")
    model = s.model()
    times = np.linspace(0.0, s.duration, round(s.duration / s.output_dt) + 1)
    rec, _, box = runs.run_hybrid(model, s.network(model), s.initial_state(model),
                                         times, s.integrator.dt)  # fmt: skip
    at = np.abs(np.round(rec.t * 20) - rec.t * 20) < 1e-9  # the samples that are broadcasts
    assert at.sum() == round(s.duration * 20) + 1
    d = np.linalg.norm(rec.position[at, 3] - rec.position[at, 4], axis=1)
    r = s.communication.range
    want = _predicted_switches(rec.t[at], d, r.radius, r.hysteresis)
    got = [(t, int(up)) for t, p, up in box.log[: box.log_count[0]]]
    assert len(want) >= 2
    assert np.allclose([w[0] for w in want], [g[0] for g in got], atol=1e-9)
    assert [w[1] for w in want] == [g[1] for g in got]
    assert {int(p) for p in box.log[: box.log_count[0], 1]} == {3}


@pytest.mark.parametrize(
    "communication",
    [
        {"rate": 20, "delay": 0.03, "loss": {"kind": "bernoulli", "p": 0.2}, "seed": 3},
        {"messages": "position", "rate": 25},
        {},
    ],
)
def test_stepping_api_in_chunks_flies_the_run_of_simulate(communication):
    """Simulation.step(7) again and again (windows that end between events) gives the run
    simulate() integrates in one go, and its link states are those of the run."""
    from formation_playground import Simulation

    s = Scenario.model_validate(
        {**_data("paper-social", 2.1, 0.01, communication), "output_dt": 0.07}
    )
    sim = Simulation(s, dt=0.01)
    result = simulate(s)
    for k in range(1, len(result.t)):
        sim.step(7)
        assert abs(sim.t - result.t[k]) < 1e-9
        assert np.abs(sim.state.position - result.position[k]).max() < 1e-9
    assert np.abs(sim.evaluation.control.thrust - result.thrust[-1]).max() < 1e-9
    before = sim.state
    assert sim.step(0) is before or np.array_equal(sim.step(0).position, before.position)
    assert sim.t == before.t  # no steps, no change (never backwards)
    pairs, states = sim.link_states()
    assert pairs.tolist() == [[0, 1], [1, 2], [2, 3], [3, 4]]
    assert sim.live_graph_connected()
    if communication.get("rate"):
        # with 20 % loss some pair is stale now and then; at least the codes are the three
        assert set(states.tolist()) <= {runs.LIVE, runs.STALE}


def test_link_states_show_the_wandering_uav_dropped_then_live():
    from formation_playground import Simulation

    s = load_preset("range-wander")
    sim = Simulation(s, dt=0.01)
    seen = []
    for _ in range(int(12 / 0.5)):
        sim.step(50)
        states = sim.link_states()[1]
        seen.append((round(sim.t, 2), int(states[3]), sim.live_graph_connected()))
        assert (states[:3] == runs.LIVE).all()
    # the preset's switches: down at 1.85 s, back at 9.6 s (test above)
    assert all(state == runs.DROPPED and not connected
               for t, state, connected in seen if 2.0 <= t <= 9.5)  # fmt: skip
    assert all(state == runs.LIVE and connected for t, state, connected in seen if t >= 10)


def _attitude_lyapunov(sim) -> np.ndarray:
    """V_i = sum_j k_j (1 - e_j^T R~_i e_j) + 1/2 omega~_i^T J omega~_i (J = I here)."""
    c = sim.evaluation.control
    k = np.array(sim.scenario.controller.k)
    diagonal = np.einsum("nii->ni", c.attitude_error)
    return (k * (1 - diagonal)).sum(axis=1) + 0.5 * np.einsum(
        "ni,ni->n", c.omega_error, c.omega_error
    )


def test_taylor_hold_keeps_the_attitude_error_dynamics_between_messages():
    """docs/communication.md's claim on derivatives: with the Taylor hold, omega_d and omega_d'
    are the exact rates of the R_d applied between two messages, so (20) still gives (21d) there and
    the attitude Lyapunov function never increases between messages (it jumps at them). With
    the zero-order hold they are the neighbour's last reported rates, and it does increase."""
    from formation_playground import Simulation

    increase = {}
    for hold in ("taylor", "zero_order"):
        s = Scenario.model_validate(_data("paper-social", 4.0, 0.01, {"rate": 10, "hold": hold}))
        sim = Simulation(s, dt=0.01)
        inside, at_messages = [], []
        v = _attitude_lyapunov(sim)
        for k in range(1, 300):
            sim.step(1)  # a step from a broadcast (every 10th) starts with its message
            now = _attitude_lyapunov(sim)
            (at_messages if k % 10 == 1 else inside).append((now - v).max())
            v = now
        increase[hold] = (max(inside), max(at_messages))
    assert increase["taylor"][0] < 1e-12
    assert increase["zero_order"][0] > 1e-7
    assert min(increase["taylor"][1], increase["zero_order"][1]) > 1e-4  # R_d jumps
