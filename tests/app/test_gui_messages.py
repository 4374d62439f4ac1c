"""What a page sends is handled in the order it came, with the value it carried (gui.py's top).

A real Playground and a protocol tab. To make the order of events certain, a test holds the
panel's inbox (one thread) busy: the tab's message has then arrived and been stored by viser,
and is queued, not yet handled, while the test does what another thread could do meanwhile.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator
from typing import Any

import pytest

import support
from formation_playground import load_preset
from formation_playground.app import viser_adapter
from formation_playground.app.server.playground import Playground
from formation_playground.app.session import edits

TIMEOUT = 150.0


@pytest.fixture
def tab() -> Iterator[tuple[Any, Any]]:
    pg = Playground(load_preset("paper-social"), port=0)
    try:
        client, view = support.open_tab(pg, TIMEOUT)
        yield client, view
        client.close()
    finally:
        pg.close()


@contextlib.contextmanager
def inbox_held(panel: Any) -> Iterator[None]:
    """The panel's inbox busy until the block ends: messages queue up behind it."""
    started, release = threading.Event(), threading.Event()
    panel.inbox.submit(lambda: (started.set(), release.wait(TIMEOUT)))
    started.wait(TIMEOUT)
    try:
        yield
    finally:
        release.set()


def handled(client: Any, view: Any) -> None:
    """Wait until every message the tab has sent is handled and its edit applied. A last
    message flips a control with no edit behind it: once viser has stored it, the ones before
    it have arrived and are queued (one tab's messages are handled in the order sent)."""
    box = view.panel.export.export_expect
    value = not box.value
    client.set_value(box, value)
    stored(box, value)
    view.panel.inbox.submit(lambda: None).result(TIMEOUT)
    support.wait_until(view.session.settled, "the edits applied", TIMEOUT)


def stored(handle: Any, value: Any) -> None:
    """Wait until viser has stored the value a tab sent (the message has arrived)."""
    support.wait_until(lambda: handle.value == value, f"{value!r} stored", TIMEOUT)


def recording_resizes(session: Any) -> list[int]:
    """The fleet sizes of the edits the panel makes from now on (session.edit wrapped)."""
    sizes: list[int] = []
    edit = session.edit

    def recorded(change: Any, fleet: int | None = None) -> None:
        sizes.append(edits.n_uavs(change(session.draft())))
        edit(change, fleet=fleet)

    session.edit = recorded
    return sizes


def test_a_resync_from_an_older_draft_leaves_the_value_a_page_just_sent(tab) -> None:
    client, view = tab
    panel, session = view.panel, view.session
    older = edits.resize(session.draft(), 8)  # as a scenario made before the message
    with inbox_held(panel):
        client.set_value(panel.gains.count, 3)
        stored(panel.gains.count, 3)
        panel.sync_from_draft(older)  # what on_scenario does when that scenario comes in
        assert panel.gains.count.value == 3, "the resync set back a value the user had just sent"
        assert len(panel.gains.selected.options) == 8  # the rest of the panel did follow the draft
    support.wait_until(lambda: session.scenario.n == 3, "three UAVs", TIMEOUT)
    support.wait_until(lambda: view.scene.n == 3, "three UAVs drawn", TIMEOUT)
    assert panel.gains.count.value == 3


def test_the_value_applied_is_the_one_sent_even_if_the_control_was_written_since(tab) -> None:
    """Another thread may write the control after viser stored the sent value and before the
    panel's handler runs. Here an async callback placed before the panel's handler does it
    (viser awaits the async callbacks in order, on its event loop)."""
    client, view = tab
    panel, session = view.panel, view.session

    async def write_in_between(event: Any) -> None:
        if event.client_id is not None:  # the tab's message, not this write itself
            panel.gains.count.value = 8

    viser_adapter.declaration(panel.gains.count).update_cb.insert(0, write_in_between)
    client.set_value(panel.gains.count, 3)
    handled(client, view)
    assert session.scenario.n == 3
    support.wait_until(lambda: panel.gains.count.value == 3, "the control to show 3", TIMEOUT)


def test_only_the_newest_value_of_a_control_is_applied_and_in_order(tab) -> None:
    client, view = tab
    panel, session = view.panel, view.session
    sizes = recording_resizes(session)
    with inbox_held(panel):
        for n in (8, 4, 6):  # a slider dragged on while the inbox is busy
            client.set_value(panel.gains.count, n)
            stored(panel.gains.count, n)
        client.set_value(panel.gains.alpha_all, 2.5)
        stored(panel.gains.alpha_all, 2.5)
    handled(client, view)
    assert sizes == [6], "an older value of the same control was applied, or none"
    assert [u.alpha for u in session.scenario.uavs] == [2.5] * 6  # after the resize


def test_every_click_of_a_button_is_handled(tab) -> None:
    client, view = tab
    panel, session = view.panel, view.session
    client.click(panel.run.pause_button)
    support.wait_until(lambda: not session.status.running, "paused", TIMEOUT)
    support.wait_until(session.settled, "the pause applied", TIMEOUT)
    steps: list[int] = []
    step_once = session.step_once
    session.step_once = lambda: (steps.append(1), step_once())
    with inbox_held(panel):
        for _ in range(3):
            client.click(panel.run.step_button)
    handled(client, view)
    assert len(steps) == 3


def test_the_servers_own_write_to_a_control_is_not_an_edit(tab) -> None:
    client, view = tab
    panel, session = view.panel, view.session
    alphas = [u.alpha for u in session.scenario.uavs]
    panel.gains.alpha_all.value = 5.0  # the server writes the control, as a resync does
    client.set_value(panel.gains.count, 6)  # handled after anything the write could have queued
    handled(client, view)
    assert session.scenario.n == 6
    assert [u.alpha for u in session.scenario.uavs][:5] == alphas
