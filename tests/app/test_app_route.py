"""The playground's Route controls (waypoints of a 'path' formation) and the scenario download
with measured values as an 'expect' section, driven over viser's protocol."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest
from protocol_client import ProtocolClient

import support
from formation_playground import Scenario, load_preset
from formation_playground.app.server.playground import Playground
from formation_playground.app.session import edits
from formation_playground.app.tab.view import SessionView
from formation_playground.commands.cli import main
from formation_playground.results.result_file import read_result

TIMEOUT = 150.0


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


@pytest.fixture
def route_playground() -> Iterator[Playground]:
    # 10 s of the route: the playground's background trade-off curve (30 runs) stays cheap
    pg = Playground(load_preset("figure-eight").model_copy(update={"duration": 10.0}), port=0)
    yield pg
    pg.close()


def open_tab(pg: Playground) -> tuple[ProtocolClient, SessionView]:
    return support.open_tab(pg, TIMEOUT)  # type: ignore[return-value]


def test_route_edits_refuse_what_is_not_a_route_or_not_a_number():
    route = load_preset("figure-eight").model_dump(mode="json")
    moved = edits.set_waypoint(route, 2, (1.0, 2.0, -3.0))
    assert moved["formation"]["waypoints"][2] == [1.0, 2.0, -3.0]
    assert route["formation"]["waypoints"][2] != [1.0, 2.0, -3.0]  # a pure edit
    faster = edits.set_route_speed(route, 6.0)
    assert faster["formation"]["speed"] == 6.0 and faster["formation"]["times"] is None
    with pytest.raises(ValueError, match="no waypoint 8"):
        edits.set_waypoint(route, 8, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="not a finite number"):
        edits.set_waypoint(route, 0, (float("nan"), 0.0, 0.0))
    with pytest.raises(ValueError, match="not a route"):
        edits.set_waypoint(load_preset("paper-social").model_dump(mode="json"), 0, (0, 0, 0))


def test_the_route_folder_moves_a_waypoint_and_refuses_an_unflyable_one(route_playground):
    client, view = open_tab(route_playground)
    panel, session = view.panel, view.session
    waypoints = session.scenario.formation.waypoints
    assert panel.route.route_folder.visible
    assert [box.visible for box in panel.route.waypoints] == [k < len(waypoints) for k in range(16)]
    assert np.allclose(panel.route.waypoints[1].value, waypoints[1])
    target = (float(waypoints[1][0]) + 3.0, float(waypoints[1][1]) - 2.0, -8.0)
    client.set_value(panel.route.waypoints[1], target)
    wait_until(
        lambda: np.allclose(session.scenario.formation.waypoints[1], target), "the moved point"
    )
    assert session.status.diverged is None
    # the same point as its neighbour: the route cannot be flown, so the run keeps the old one
    client.set_value(panel.route.waypoints[2], tuple(float(x) for x in target))
    wait_until(lambda: "coincide" in panel.run.message_md.content, "the refusal in the panel")
    assert np.allclose(session.scenario.formation.waypoints[1], target)
    assert not np.allclose(session.scenario.formation.waypoints[2], target)
    # and its box shows the point the run kept, not the refused one
    kept = session.scenario.formation.waypoints[2]
    wait_until(lambda: np.allclose(panel.route.waypoints[2].value, kept), "the box put back")
    client.close()


def test_an_edit_after_the_run_has_finished_runs_it_again_with_the_edit(route_playground, tmp_path):
    """Stop at the end, then change a gain or a waypoint: the change is seen at once (the run
    starts again with it), and the recent run can be downloaded, of the new settings."""
    client, view = open_tab(route_playground)
    panel, session = view.panel, view.session
    client.set_value(panel.run.stop_at_end, True)
    client.set_value(panel.run.speed, "8×")
    for number, change in enumerate(("gain", "waypoint")):
        wait_until(lambda: session.status.finished is not None, f"the end of run {number + 1}")
        if change == "gain":
            client.set_value(panel.gains.alpha_all, 2.0)
            wait_until(lambda: session.scenario.uavs[0].alpha == 2.0, "α = 2")
        else:
            point = tuple(float(x) + 1.0 for x in session.scenario.formation.waypoints[1])
            client.set_value(panel.route.waypoints[1], point)
            wait_until(
                lambda p=point: np.allclose(session.scenario.formation.waypoints[1], p), "moved"
            )
        wait_until(lambda: session.status.running and session.status.finished is None,
                   f"the run started again after the {change} change")  # fmt: skip
        wait_until(lambda: 0.5 < session.status.t < 9.0, "it to fly its new settings")
        path = tmp_path / f"recent-{number}.npz"
        path.write_bytes(session.export_npz())
        scenario, arrays = read_result(path)
        assert scenario.uavs[0].alpha == 2.0 and len(arrays["t"]) >= 2
        assert arrays["t"][0] < 0.5  # the run started again: from its start
    client.close()


def test_a_non_route_preset_hides_the_route_folder(route_playground):
    client, view = open_tab(route_playground)
    view.session.load(load_preset("paper-social"))
    wait_until(lambda: view.session.scenario.name == "paper-social", "the preset")
    wait_until(lambda: not view.panel.route.route_folder.visible, "the route folder hidden")
    client.close()


def test_the_download_with_measured_values_is_a_check_that_passes(route_playground, tmp_path):
    client, view = open_tab(route_playground)
    text = view.session.export_json(with_expect=True)
    scenario = Scenario.model_validate_json(text)
    assert scenario.expect is not None and scenario.expect.max_error
    assert scenario.expect.thrust_above_epsilon
    path = tmp_path / "live.json"
    path.write_text(text)
    assert main(["check", str(path), "--quiet"]) == 0
    plain = Scenario.model_validate_json(view.session.export_json())
    assert plain.expect is None
    client.close()
