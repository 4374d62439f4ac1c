"""Gains take the short path: straight into the running simulation, past the
worker that validates whole drafts, and never lost to a draft the worker is still validating."""

from __future__ import annotations

import dataclasses
import threading
from collections.abc import Iterator

import numpy as np
import pytest

import support
from formation_playground import GainChange, Scenario, certify, load_preset
from formation_playground.app.session import edits, validation
from formation_playground.app.session.session import Hooks, Session
from formation_playground.maths.model import Model


def wait_until(condition, what: str) -> object:
    return support.wait_until(condition, what, timeout=60)


def same(a: object, b: object) -> bool:
    """Two certificates (dataclasses of numbers and arrays) are equal field by field."""
    fields = dataclasses.fields(a)  # type: ignore[arg-type]
    return all(np.array_equal(getattr(a, f.name), getattr(b, f.name)) for f in fields)


def live_model(session: Session, fleet: int = 0) -> Model:
    """The Model the running controller reads, fetched on the sim thread."""
    box: list[Model] = []
    session.call(lambda sim: box.append(sim.model), fleet)
    return wait_until(lambda: box and box[0], "the sim thread to answer")


@pytest.fixture
def gate(monkeypatch: pytest.MonkeyPatch) -> Iterator[threading.Event]:
    """Hold every draft in the validation worker until the test sets the gate."""
    gate, real = threading.Event(), validation.validate

    def held(draft: edits.Draft) -> Scenario:
        assert gate.wait(30), "the test never opened the gate"
        return real(draft)

    monkeypatch.setattr(validation, "validate", held)
    yield gate
    gate.set()


@pytest.fixture
def session() -> Iterator[Session]:
    scenarios: list[Scenario] = []
    s = Session(
        load_preset("paper-social"),
        hooks=Hooks(on_scenario=lambda k, sc, cert, reset: scenarios.append(sc)),
    ).start()
    s.accepted = scenarios  # type: ignore[attr-defined]
    yield s
    s.close()


def test_a_gain_reaches_the_controller_without_the_worker(gate, session) -> None:
    session.set_gains(GainChange(alpha=2.5, beta=0.5))
    # The worker is held, so this can only have come by the short path.
    wait_until(lambda: np.all(live_model(session).alpha == 2.5), "α in the running Model")
    model = live_model(session)
    assert np.all(model.beta == 0.5)
    scenario = session.fleet_scenario(0)
    assert [u.alpha for u in scenario.uavs] == [2.5] * 5
    assert session.exported_scenario(0).name == "paper-social-edited"  # not the preset
    # The guarantee is certified for the new gains, in the background (the worker's certify
    # job is not a draft: it does not wait for the gate).
    wait_until(lambda: session.accepted and session.accepted[-1] is scenario, "certified")
    assert same(session.fleet_certificate(0), certify(scenario))


def test_a_gain_change_survives_a_draft_in_validation(gate, session) -> None:
    session.edit(lambda d: edits.set_uav_field(d, None, "mass", 1.5))  # held in the worker
    session.set_gains(GainChange(alpha=2.5))
    session.set_gains(GainChange(uav=1, beta=4.0))
    wait_until(lambda: live_model(session).alpha[0] == 2.5, "α applied meanwhile")
    gate.set()  # the draft (mass 1.5, submitted before the gains) is applied now
    wait_until(lambda: live_model(session).mass[0] == 1.5, "the mass draft applied")
    wait_until(session.settled, "everything applied")
    model = live_model(session)
    np.testing.assert_array_equal(model.mass, [1.5] * 5)
    np.testing.assert_array_equal(model.alpha, [2.5] * 5)
    np.testing.assert_array_equal(model.beta, [1 / 3, 4.0, 1 / 3, 1 / 3, 1 / 3])
    scenario = session.fleet_scenario(0)
    assert [u.mass for u in scenario.uavs] == [1.5] * 5
    assert [u.beta for u in scenario.uavs] == [1 / 3, 4.0, 1 / 3, 1 / 3, 1 / 3]
    wait_until(lambda: same(session.fleet_certificate(0), certify(scenario)), "certified")
    # and the draft, where the next edit starts, holds all of it
    draft = session.draft(0)
    assert [u["alpha"] for u in draft["uavs"]] == [2.5] * 5
    assert draft["uavs"][1]["beta"] == 4.0


def test_a_rejected_draft_keeps_later_gains(gate, session) -> None:
    session.edit(lambda d: {**d, "gravity": -1.0})  # refused by the worker
    session.set_gains(GainChange(alpha=0.75))
    gate.set()
    wait_until(session.settled, "the rejection and the gain applied")
    assert np.all(live_model(session).alpha == 0.75)
    assert session.fleet_scenario(0).gravity == 9.81
