"""The server enforces every GUI value; the browser is not trusted.

Unit tests hold ``inputs.check_update`` against real viser controls; the server tests send
crafted values over the WebSocket, as a hostile page would, and read the server-side session.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator

import numpy as np
import pytest
import viser
from protocol_client import ProtocolClient

import support
from formation_playground import load_preset
from formation_playground.app import viser_adapter
from formation_playground.app.panels import inputs
from formation_playground.app.panels.disturb import KICK_LIMIT
from formation_playground.app.server.playground import Playground
from formation_playground.app.session import edits

TIMEOUT = 150.0


@pytest.fixture(scope="module")
def controls() -> Iterator[dict]:
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    gui = server.gui
    yield {
        "slider": gui.add_slider("mass", 0.1, 10.0, 0.05, 1.0),
        "dropdown": gui.add_dropdown("Selected UAV", ("1", "2", "3")),
        "vector": gui.add_vector3("Kick", (0.0, 3.0, 0.0), min=(-20.0,) * 3, max=(20.0,) * 3),
        "checkbox": gui.add_checkbox("Trails", True),
        "button": gui.add_button("Reset"),
        "group": gui.add_button_group("Graph A", ("chain", "ring")),
        "text": gui.add_text("Note", "x"),
    }
    server.stop()


ACCEPTED = [
    ("slider", 2.5), ("slider", 10), ("dropdown", "3"), ("vector", [1, -20.0, 20]),
    ("checkbox", False), ("button", True), ("group", "ring"), ("text", "hello"),
]  # fmt: skip
REFUSED = [
    ("slider", "abc", "not a number"), ("slider", math.nan, "not a finite number"),
    ("slider", math.inf, "not a finite number"), ("slider", 1e4, "above its maximum 10"),
    ("slider", 0.0, "below its minimum 0.1"), ("slider", True, "not a number"),
    ("slider", [1.0], "not a number"), ("dropdown", "abc", "not one of its options"),
    ("dropdown", 2, "not one of its options"), ("vector", [1e308, 0, 0], "above its maximum"),
    ("vector", [0, 0], "must be 3 numbers"), ("vector", [0, math.nan, 0], "not a finite"),
    ("checkbox", "yes", "true or false"), ("button", False, "must be true"),
    ("group", "star", "not one of its options"), ("text", "x" * 20_000, "at most"),
]  # fmt: skip


@pytest.mark.parametrize(("name", "value"), ACCEPTED)
def test_values_a_control_can_send_are_accepted(controls, name, value) -> None:
    inputs.check_update(viser_adapter.declaration(controls[name]), {"value": value})


@pytest.mark.parametrize(("name", "value", "reason"), REFUSED)
def test_values_a_control_cannot_send_are_refused_with_a_reason(controls, name, value, reason):
    with pytest.raises(inputs.InputRejectedError, match=reason):
        inputs.check_update(viser_adapter.declaration(controls[name]), {"value": value})


def test_only_the_value_may_be_changed_from_the_page(controls) -> None:
    with pytest.raises(inputs.InputRejectedError, match="only its value"):
        inputs.check_update(viser_adapter.declaration(controls["slider"]), {"max": 1e308})
    with pytest.raises(inputs.InputRejectedError, match="only its value"):
        inputs.check_update(
            viser_adapter.declaration(controls["slider"]), {"value": 1.0, "disabled": True}
        )


def test_kick_selected_uav_and_gizmo_parsers() -> None:
    assert inputs.kick_vector((1, 2, 3), 20.0) == (1.0, 2.0, 3.0)
    for bad in ((1e308, 0, 0), (0, math.nan, 0), (1, 2), "abc"):
        with pytest.raises(inputs.InputRejectedError):
            inputs.kick_vector(bad, 20.0)
    assert inputs.uav_index("5", 5) == 4
    for bad in ("abc", "0", "6", ""):
        with pytest.raises(inputs.InputRejectedError):
            inputs.uav_index(bad, 5)
    inputs.check_pose((1.0, 2.0, 3.0), (1.0, 0.0, 0.0, 0.0))
    for pos, q in (((math.nan, 0, 0), (1, 0, 0, 0)), ((1e308, 0, 0), (1, 0, 0, 0)),
                   ((0, 0, 0), (0, 0, 0, 0))):  # fmt: skip
        with pytest.raises(inputs.InputRejectedError):
            inputs.check_pose(pos, q)


def test_draft_edits_refuse_non_finite_numbers() -> None:
    draft = load_preset("paper-social").model_dump(mode="json")
    for change in (lambda d: edits.set_uav_field(d, 0, "mass", math.nan),
                   lambda d: edits.set_uav_field(d, None, "alpha", math.inf),
                   lambda d: edits.set_uav_field(d, 7, "alpha", 1.0),
                   lambda d: edits.set_k(d, (1.0, math.nan, 2.0)),
                   lambda d: edits.set_k_omega(d, "abc"),
                   lambda d: edits.set_sigma(d, "bounded", 1.0, math.nan)):  # fmt: skip
        with pytest.raises(ValueError):
            change(draft)


# ---- over the WebSocket, as a hostile page -------------------------------------------------
@pytest.fixture(scope="module")
def tab() -> Iterator[tuple[Playground, ProtocolClient, object]]:
    pg = Playground(load_preset("paper-social"), port=0)
    client = ProtocolClient(pg.url)
    view_id = support.wait_until(lambda: next(iter(pg.views), None) is not None, "a session", 60)
    assert view_id
    view = next(iter(pg.views.values()))
    support.wait_until(lambda: view.session.status.t > 0.1, "the simulation to run", TIMEOUT)
    yield pg, client, view
    client.close()
    pg.close()


def refused_after(send, needle: str) -> None:
    before = len(inputs.REFUSED)
    send()
    support.wait_until(
        lambda: any(needle in r for r in list(inputs.REFUSED)[before:]), f"refusal {needle}", 30
    )


def test_crafted_values_are_refused_and_the_session_keeps_its_settings(tab) -> None:
    _, client, view = tab
    panel, session = view.panel, view.session
    masses = [u.mass for u in session.scenario.uavs]
    refused_after(lambda: client.set_value(panel.gains.selected, "abc"), "not one of its options")
    refused_after(lambda: client.set_value(panel.gains.mass_one, 1e4), "above its maximum 10")
    refused_after(lambda: client.set_value(panel.gains.k[0], math.nan), "not a finite number")
    refused_after(lambda: client.set_value(panel.gains.alpha_all, "abc"), "not a number")
    mass_one = viser_adapter.declaration(panel.gains.mass_one).uuid
    refused_after(lambda: client.send("GuiUpdateMessage", uuid=mass_one,
                                      updates={"max": 1e308}), "only its value")  # fmt: skip
    refused_after(lambda: client.set_value(panel.disturb.kick_vector, (1e308, 0.0, 0.0)), "Kick")
    assert panel.gains.selected.value == "1" and panel.disturb.kick_vector.value == (0.0, 3.0, 0.0)
    assert panel.gains.mass_one.max == 10.0
    assert [u.mass for u in session.scenario.uavs] == masses
    assert all(math.isfinite(x) for x in session.scenario.controller.k)
    # the status line stays clean, the run goes on, and a valid value still works
    t = session.status.t
    support.wait_until(lambda: session.status.t > t + 0.2, "the run to go on", TIMEOUT)
    assert session.status.error is None and "error" not in panel.run.status_md.content
    client.set_value(panel.gains.selected, "3")
    support.wait_until(lambda: panel.selected_uav() == 2, "UAV 3 selected", 30)
    time.sleep(1.0)  # let the selection's own callback resync the sliders first
    client.set_value(panel.gains.mass_one, 2.0)
    support.wait_until(lambda: session.scenario.uavs[2].mass == 2.0, "UAV 3's mass", TIMEOUT)


def test_a_kick_uses_the_bounded_vector(tab) -> None:
    _, client, view = tab
    refused_after(
        lambda: client.set_value(view.panel.disturb.kick_vector, (0.0, 0.0, math.inf)), "Kick"
    )
    client.click(view.panel.disturb.kick_button)
    box: list[np.ndarray] = []
    support.wait_until(lambda: view.session.call(lambda sim: box.append(sim.state.position))
                       or box, "the state", 30)  # fmt: skip
    assert np.isfinite(box[0]).all() and np.abs(box[0]).max() < 1e3
    assert KICK_LIMIT <= 20.0


# ---- the pace of one tab's messages ---------------------------------------------------------
def test_a_controls_values_are_applied_at_most_at_the_pace_the_newest_waiting() -> None:
    pace = inputs.InputPace(updates_per_s=10.0)
    slider, other = ("tab", "alpha"), ("tab", "beta")
    assert pace.admit(slider, False, now=100.0) == 100.0  # the first at once
    assert pace.admit(slider, False, now=100.01) == pytest.approx(100.1)
    assert pace.admit(slider, False, now=100.02) == pytest.approx(100.2)
    assert pace.admit(other, False, now=100.02) == 100.02  # each control its own pace
    assert pace.admit(("tab 2", "alpha"), False, now=100.02) == 100.02  # and each tab
    assert pace.admit(slider, False, now=105.0) == 105.0  # after a pause, at once again


def test_a_tabs_clicks_beyond_the_pace_are_dropped_and_it_is_told_once_a_second() -> None:
    pace = inputs.InputPace(clicks_per_s=10.0)
    admitted = [pace.admit(("tab", f"b{i % 3}"), True, now=50.0) for i in range(15)]
    assert admitted == [50.0] * 10 + [None] * 5  # a burst of ten, of any buttons
    assert pace.admit(("tab 2", "b0"), True, now=50.0) == 50.0  # another tab's are its own
    assert pace.admit(("tab", "b0"), True, now=50.1) == 50.1  # a click's worth came back
    notices = [pace.drop_notice("tab", now=50.0 + i / 10) for i in range(25)]
    told = [i for i, notice in enumerate(notices) if notice is not None]
    assert told == [0, 10, 20] and "at most 10 a second" in notices[0]
