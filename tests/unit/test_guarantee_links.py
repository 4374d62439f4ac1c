"""The certificate with a communication section: which hypotheses of Proposition 15 each
setting breaks; never "certified" unless the links are ideal; live connectivity."""

from __future__ import annotations

import numpy as np
import pytest

from formation_playground import certify, load_preset
from formation_playground.scenario.guarantee import disconnections, live_connectivity
from formation_playground.scenario.scenario import Scenario


def _with(communication: dict | None) -> Scenario:
    data = {**load_preset("paper-social").model_dump(), "duration": 2.0}
    data["integrator"] = {"method": "rk4"}
    data["communication"] = communication
    return Scenario.model_validate(data)


def test_ideal_links_certify_as_without_the_section():
    plain, ideal = certify(_with(None)), certify(_with({}))
    assert plain.certified and ideal.certified
    assert plain.communication == ideal.communication == ()


@pytest.mark.parametrize(
    ("communication", "words"),
    [
        ({"rate": 50}, ["sampled links (50 Hz, a zero-order hold)", "R_d jumps"]),
        ({"rate": 50, "hold": "taylor"}, ["a Taylor extrapolation"]),
        ({"rate": 50, "delay": 0.1}, ["delay 0.1 s"]),
        ({"rate": 50, "loss": {"kind": "bernoulli", "p": 0.1}}, ["Lemma 3", "(15)"]),
        (
            {
                "rate": 50,
                "loss": {"kind": "gilbert_elliott", "p_good_to_bad": 0.1, "p_bad_to_good": 0.5},
            },
            ["gilbert-elliott"],
        ),
        ({"rate": 50, "range": {"radius": 9.0}}, ["Assumption 8", "9 m"]),
        ({"messages": "position"}, ["Remark 16", "observer"]),
    ],
)
def test_every_non_ideal_setting_is_not_certified_and_says_which_hypothesis_breaks(
    communication, words
):
    cert = certify(_with(communication))
    assert not cert.certified
    text = " ".join(cert.reasons())
    for word in words:
        assert word in text
    # the thrust floor still holds: the bound on |u_e| does not depend on the messages
    assert np.array_equal(cert.epsilon, certify(_with(None)).epsilon)


def test_live_connectivity_of_a_chain_breaks_with_any_link():
    s = _with({"rate": 10, "range": {"radius": 5.0}})
    pairs = len(s.network().pairs)
    assert live_connectivity(s, np.ones(pairs)) == (True, True)
    for p in range(pairs):
        up = np.ones(pairs)
        up[p] = 0
        assert live_connectivity(s, up) == (False, False)


def test_disconnections_are_the_intervals_an_edge_of_the_chain_is_down():
    s = _with({"rate": 10, "range": {"radius": 5.0}})
    log = np.array([[1.0, 3, 0], [2.0, 3, 1], [2.0, 1, 0], [2.5, 1, 1], [4.0, 0, 0]])
    assert disconnections(s, log, 6.0) == [(1.0, 2.5), (4.0, 6.0)]
    assert disconnections(s, np.empty((0, 3)), 6.0) == []
