"""The pieces of the communication layer (links.py) against independent computations: the
packet-loss random numbers and channels, the holds, the event grid and the scenario section."""

from __future__ import annotations

import json

import numpy as np
import pytest

from formation_playground import load_preset, preset_names
from formation_playground.engine import execution, runs
from formation_playground.errors import ScenarioError
from formation_playground.maths import hybrid, links
from formation_playground.scenario import presets
from formation_playground.scenario.scenario import Scenario


def _scenario(communication: dict | None, **extra: object) -> Scenario:
    data = {**load_preset("paper-social").model_dump(), "duration": 2.0}
    data["integrator"] = {"method": "rk4", "dt": 0.002}
    data["communication"] = communication
    data.update(extra)
    return Scenario.model_validate(data)


def _network(communication: dict) -> links.Network:
    return _scenario(communication).network()


def test_no_section_means_ideal_and_every_preset_keeps_its_meaning():
    plain = 0
    for name in preset_names():
        s = load_preset(name)
        if "communication" not in json.loads(presets.text(name)):
            plain += 1
            assert s.communication is None
            assert not s.messages_needed
    assert plain >= 7  # the presets written before the section existed
    assert not _scenario({}).messages_needed  # the defaults are the ideal links
    assert _scenario({"rate": 10}).messages_needed
    assert _scenario({"messages": "position"}).messages_needed


def test_network_lists_each_pair_of_the_union_once_with_its_edges():
    s = _scenario({"rate": 10}, position_edges=[[0, 1], [1, 2], [3, 4]],
                  velocity_edges=[[2, 1], [2, 3]])  # fmt: skip
    net = s.network()
    model = s.model()
    assert net.pairs.tolist() == [[0, 1], [1, 2], [2, 3], [3, 4]]
    for p, (a, b) in enumerate(net.pairs.tolist()):
        e = net.pair_position_edge[p]
        assert (e >= 0) == ([a, b] in model.position_edges.tolist())
        if e >= 0:
            assert model.position_edges[e].tolist() == [a, b]
        e = net.pair_velocity_edge[p]
        assert (e >= 0) == ([a, b] in model.velocity_edges.tolist())


def test_uniform_numbers_are_deterministic_uniform_and_depend_on_every_input():
    u = np.array([links.uniform(3, 5, k, 0) for k in range(20000)])
    assert np.array_equal(u, [links.uniform(3, 5, k, 0) for k in range(20000)])
    assert u.min() >= 0.0 and u.max() < 1.0
    # mean and variance of U(0, 1): 1/2 and 1/12, within 5 standard errors
    assert abs(u.mean() - 0.5) < 5 * np.sqrt(1 / 12 / len(u))
    assert abs(u.var() - 1 / 12) < 5 * np.sqrt(1 / 180 / len(u))
    # neighbouring draws are uncorrelated
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 5 / np.sqrt(len(u))
    for other in ((4, 5, 0, 0), (3, 6, 0, 0), (3, 5, 0, 1)):
        assert links.uniform(*other) != links.uniform(3, 5, 0, 0)


def test_bernoulli_loss_rate_is_p():
    net = _network({"rate": 10, "loss": {"kind": "bernoulli", "p": 0.3}, "seed": 11})
    box = links.inbox(net, 5)
    k = 20000
    lost = sum(links.lost(net.loss, net.loss_params, net.seed, box.channel, 1, i) for i in range(k))
    assert abs(lost / k - 0.3) < 5 * np.sqrt(0.3 * 0.7 / k)


def test_gilbert_elliott_channel_has_the_stationary_loss_and_burst_length_of_its_chain():
    spec = {"kind": "gilbert_elliott", "p_good_to_bad": 0.05, "p_bad_to_good": 0.25,
            "loss_good": 0.0, "loss_bad": 1.0}  # fmt: skip
    net = _network({"rate": 10, "loss": spec, "seed": 2})
    box = links.inbox(net, 5)
    k = 60000
    lost = np.array(
        [links.lost(net.loss, net.loss_params, net.seed, box.channel, 0, i) for i in range(k)]
    )
    # the chain: stationary P(bad) = p_gb / (p_gb + p_bg) = 1/6; with loss 0 / 1 the losses are
    # the bad states, whose runs are geometric with mean 1 / p_bg = 4 packets
    assert abs(lost.mean() - 1 / 6) < 0.02
    edges = np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0]))
    runs = edges[1::2] - edges[::2]
    assert abs(runs.mean() - 4.0) < 0.3
    # Bernoulli losses of the same rate come in much shorter runs (mean 1 / (1 - 1/6) = 1.2)
    assert runs.mean() > 3 * 1.2


def test_taylor_hold_extrapolates_a_quadratic_exactly_and_zero_order_holds():
    for kind in ("taylor", "zero_order"):
        net = _network({"rate": 10, "hold": kind})
        box = links.inbox(net, 5)
        rng = np.random.default_rng(1)
        box.held[:] = rng.normal(size=box.held.shape)
        box.stamp[:] = 0.3
        box.stamp[3] = np.nan  # nothing held there
        links.hold(net, box, 0.42)
        tau = 0.12
        for link in (0, 1, 5):
            h = box.held[link]
            if kind == "taylor":
                for base in (0, 3):
                    # x(t) = x + tau x' + tau^2/2 x'' and its first two derivatives
                    for a in range(3):
                        poly = np.polynomial.Polynomial(
                            [h[base, a], h[base + 1, a], 0.5 * h[base + 2, a]]
                        )
                        want = [poly(tau), poly.deriv()(tau), poly.deriv(2)(tau)]
                        assert np.allclose(box.now[link, base : base + 3, a], want, atol=1e-14)
            else:
                assert np.array_equal(box.now[link], h)


def test_breakpoints_hold_every_event_once_and_keep_the_sample_times():
    s = _scenario({"rate": 30, "delay": 0.05})
    net = s.network()
    times = np.linspace(0, 1, 11)
    bp = runs.breakpoints(net, times)
    assert np.all(np.diff(bp.times) > 0)
    assert np.array_equal(bp.times[bp.index[:, 2] >= 0], times)
    broadcasts = bp.times[bp.index[:, 0] >= 0]
    assert np.allclose(broadcasts, np.arange(31) / 30, atol=1e-12)
    arrivals = bp.times[bp.index[:, 1] >= 0]
    want = np.arange(31) / 30 + 0.05
    assert np.allclose(arrivals, want[want <= 1 + 1e-12], atol=1e-12)
    assert np.array_equal(bp.index[bp.index[:, 0] >= 0, 0], np.arange(31))
    for kind, col in ((hybrid.BROADCAST, 0), (hybrid.ARRIVAL, 1), (hybrid.OUTPUT, 2)):
        assert np.array_equal((bp.kinds & kind) > 0, bp.index[:, col] >= 0)


@pytest.mark.parametrize(
    ("communication", "extra", "words"),
    [
        ({"delay": 0.1}, {}, ("communication", "delay needs a broadcast rate")),
        ({"loss": {"kind": "bernoulli", "p": 0.1}}, {}, ("loss needs a broadcast rate",)),
        ({"rate": 10, "loss": {"kind": "bernoulli", "p": 1.5}}, {}, ("communication.loss",)),
        ({"rate": -1}, {}, ("communication.rate", "greater than 0")),
        ({"rate": 10, "range": {"radius": 2, "hysteresis": 2}}, {}, ("hysteresis",)),
        ({"rate": 10, "delay": 11}, {}, ("communication.delay",)),
        ({"messages": "position", "hold": "taylor", "rate": 5}, {}, ("taylor",)),
        ({"messages": "radio"}, {}, ("communication.messages",)),
        ({"rate": 10, "colour": 1}, {}, ("communication.colour",)),
        ({"messages": "position"}, {"velocity_edges": [[0, 2]]}, ("B = A",)),
        ({"rate": 10}, {"integrator": {"method": "dop853"}}, ("integrator.method", "rk4")),
    ],
)
def test_bad_communication_sections_name_the_field(communication, extra, words):
    data = {**load_preset("paper-social").model_dump(), "duration": 2.0}
    data["integrator"] = {"method": "rk4"}
    data.update(extra)
    data["communication"] = communication
    with pytest.raises(ScenarioError) as info:
        Scenario.from_data(data, source="f.json")
    for word in words:
        assert word in str(info.value)


@pytest.mark.parametrize(
    "communication",
    [
        {"rate": 25, "delay": 0.03, "hold": "taylor",
         "loss": {"kind": "gilbert_elliott", "p_good_to_bad": 0.2, "p_bad_to_good": 0.5}},
        {"messages": "position", "rate": 40, "range": {"radius": 3.0, "hysteresis": 0.2}},
    ],
)  # fmt: skip
def test_plain_python_and_compiled_hybrid_runs_agree(communication):
    """The playground runs the plain-Python execution while numba compiles: the hybrid run too."""
    s = _scenario(communication, duration=0.4, output_dt=0.05)
    model, net = s.model(), s.network()
    times = np.linspace(0, 0.4, 9)
    results = []
    for kernels in (execution.COMPILED, execution.plain()):
        with execution.forced(kernels):
            results.append(runs.run_hybrid(model, net, s.initial_state(model), times, 0.01))
    (a, sa, ba), (b, sb, bb) = results
    assert sa == sb
    assert np.allclose(a.position, b.position, rtol=0, atol=1e-12)
    assert np.allclose(ba.observer, bb.observer, rtol=0, atol=1e-12)
