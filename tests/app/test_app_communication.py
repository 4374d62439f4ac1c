"""The playground's Communication folder, the links drawn by state and the ideal-vs-observer
comparison, over viser's protocol (no browser)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest
from protocol_client import ProtocolClient

import support
from formation_playground import Simulation, load_preset
from formation_playground.app.panels import communication as cp
from formation_playground.app.server.playground import Playground
from formation_playground.app.session.fleets import LINKS_COMPARE_FLEETS
from formation_playground.app.session.snapshot import build, links_of
from formation_playground.app.session.validation import validate
from formation_playground.app.tab.view import SessionView
from formation_playground.engine import runs

TIMEOUT = 150.0
DEFAULTS = dict(rate=50.0, hold="zero_order", delay=0.0, loss=0.0, burst=1.0, radius=0.0,
                hysteresis=0.0, bandwidth=30.0, seed=0)  # fmt: skip


def wait_until(condition: Callable[[], object], what: str) -> object:
    return support.wait_until(condition, what, TIMEOUT)


@pytest.fixture(scope="module")
def social() -> dict:
    return load_preset("paper-social").model_dump(mode="json")


def test_each_mode_gives_a_valid_scenario_with_that_section(social: dict) -> None:
    assert validate(cp.set_communication(social, "ideal", **DEFAULTS)).communication is None
    s = validate(cp.set_communication(social, "sampled", **{**DEFAULTS, "delay": 0.1}))
    c = s.communication
    assert (c.messages, c.rate, c.delay, c.loss, c.range) == ("state", 50.0, 0.1, None, None)
    assert s.integrator.method == "rk4"
    s = validate(cp.set_communication(social, "position-only + observer", continuous=True,
                                      **DEFAULTS))  # fmt: skip
    assert (s.communication.messages, s.communication.rate) == ("position", None)
    s = validate(cp.set_communication(social, "sampled", **{**DEFAULTS, "radius": 4.0,
                                                             "hysteresis": 0.5}))  # fmt: skip
    assert (s.communication.range.radius, s.communication.range.hysteresis) == (4.0, 0.5)
    for draft in (social, cp.set_communication(social, "sampled", **DEFAULTS)):
        assert cp.mode_of(cp.set_communication(draft, "ideal", **DEFAULTS)) == "ideal"
    with pytest.raises(ValueError):
        cp.set_communication(social, "telepathy", **DEFAULTS)


def test_loss_with_bursts_is_a_gilbert_elliott_channel_with_that_mean(social: dict) -> None:
    s = validate(cp.set_communication(social, "sampled", **{**DEFAULTS, "loss": 0.3,
                                                             "burst": 5.0}))  # fmt: skip
    g = s.communication.loss
    assert g.kind == "gilbert_elliott" and g.p_bad_to_good == pytest.approx(1 / 5)
    assert g.mean_loss() == pytest.approx(0.3)
    s = validate(cp.set_communication(social, "sampled", **{**DEFAULTS, "loss": 0.3}))
    assert s.communication.loss.kind == "bernoulli" and s.communication.loss.p == 0.3


def test_snapshot_carries_the_link_states_of_the_wandering_uav() -> None:
    sim = Simulation(load_preset("range-wander"), dt=0.01)
    sim.step(400)  # t = 4 s: UAV 5 is out of range (down from 1.85 s to 9.6 s)
    snap = build(sim.scenario, sim.state, sim.evaluation, links_of(sim))
    assert snap.link_pairs.tolist() == [[0, 1], [1, 2], [2, 3], [3, 4]]
    assert snap.link_states.tolist() == [runs.LIVE] * 3 + [runs.DROPPED]
    assert snap.graph_connected is False
    ideal = Simulation(load_preset("paper-social"), dt=0.01)
    assert build(ideal.scenario, ideal.state, ideal.evaluation, links_of(ideal)).link_states is None


@pytest.fixture
def single() -> Iterator[Playground]:
    pg = Playground(load_preset("paper-social"), port=0)
    yield pg
    pg.close()


def test_the_folder_switches_the_running_simulation_to_messages_and_back(single) -> None:
    client, view = support.open_tab(single, TIMEOUT)
    assert isinstance(client, ProtocolClient) and isinstance(view, SessionView)
    session, panel = view.session, view.panel.communication
    client.set_value(panel.loss, 0.4)
    client.set_value(panel.mode, "sampled")
    wait_until(lambda: session.fleet_scenario(0).communication is not None, "links applied")
    c = session.fleet_scenario(0).communication
    assert (c.rate, c.loss.p) == (50.0, 0.4)
    box: list = []
    session.call(lambda sim: box.append(sim.network), 0)
    wait_until(lambda: box, "the network")
    assert box[-1] is not None and box[-1].period == pytest.approx(0.02)
    wait_until(lambda: "live" in panel.live.content, "the live line")
    wait_until(
        lambda: "sampled links (50 Hz" in view.panel.guarantee.guarantee_md.content, "the panel"
    )
    assert "Not certified" in view.panel.guarantee.guarantee_md.content
    client.set_value(panel.mode, "ideal")
    wait_until(lambda: session.fleet_scenario(0).communication is None, "ideal again")
    wait_until(lambda: panel.live.content == "", "no live line for ideal links")
    client.close()


def test_links_compare_runs_ideal_against_the_observer() -> None:
    pg = Playground(load_preset("paper-social"), port=0, compare="links")
    try:
        client, view = support.open_tab(pg, TIMEOUT)
        session = view.session
        assert [spec.title for spec in session.specs] == [s.title for s in LINKS_COMPARE_FLEETS]
        assert session.fleet_scenario(0).communication is None
        assert session.fleet_scenario(1).communication.messages == "position"
        assert view.lesson is None  # the lesson is about the social / non-social fleets
        session.set_speed(8.0)  # two seconds of flight in a quarter of one
        wait_until(lambda: session.status.t > 2.0, "two seconds of flight")
        got: list = []
        for k in range(2):
            session.call(lambda sim: got.append(sim.state.position.copy()), k)
        wait_until(lambda: len(got) == 2, "both states")
        assert not np.array_equal(got[0], got[1])  # the observer flies differently
        client.close()
    finally:
        pg.close()


@pytest.mark.slow  # a real serve process; compare_mode per flag is in the fast tier
def test_serve_compare_links_says_it_runs_ideal_against_the_observer() -> None:
    out = support.serve_cli("--compare-links", "--port", "0", until=("compare mode",))
    assert "serving 'paper-social' at http://127.0.0.1:" in out
    assert (
        "compare mode: ideal links (exact controller) vs positions only + observer (Remark 16)"
        in out
    )
