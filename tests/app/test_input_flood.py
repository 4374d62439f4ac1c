"""A tab that floods the server with messages slows only itself, then is closed.

A real Playground; an observer tab in this process and a flooder tab in a process of its own
(devtools/hostile_clients.py: slider values and clicks as fast as its socket takes them, for
10 s, connecting again when closed as viser's page does). The server reads the flooder no
faster than security.MESSAGES_PER_S and closes it (1008, with a reason) once it has stayed
over that for security.FLOOD_S; meanwhile the observer keeps at least 80 % of the frame rate
it had before, the status page answers within a second, and the flooder's slider is applied
at most at panels/inputs.py's pace (test_gui_inputs has the pace of clicks).
"""

from __future__ import annotations

import pytest
from hostile_clients import measure_flood

from formation_playground import load_preset
from formation_playground.app.panels import inputs
from formation_playground.app.server import security
from formation_playground.app.server.playground import Playground

pytestmark = [pytest.mark.slow, pytest.mark.alone]


def test_a_tab_flooding_gui_messages_slows_only_itself() -> None:
    pg = Playground(load_preset("paper-social"), port=0)
    try:
        figures = measure_flood(pg, flood_s=10.0)
    finally:
        pg.close()

    first, *again = figures.connections
    assert first["code"] == 1008 and "messages a second" in first["reason"], first
    assert first["sent"] > 2 * security.MESSAGES_PER_S * security.FLOOD_S, first
    assert security.FLOOD_S < first["s"] < security.FLOOD_S + 5.0, first
    assert again, "the flooder did not connect again"
    assert figures.flood_hz >= 0.8 * figures.baseline_hz, (figures.baseline_hz, figures.flood_hz)
    assert max(figures.status_s) < 1.0, figures.status_s
    # At most the pace's rate over the time the flooder's first tab ran (the first value, and
    # one on the last tick, beyond it).
    applied = figures.applied
    span = applied[-1] - applied[0]
    assert len(applied) <= 2 + span * inputs.UPDATES_PER_S * 1.05, (len(applied), span)
