"""Server-level tests: a real Playground on port 0, driven by headless protocol tabs.

Every GUI change goes over the websocket as the browser sends it, and the assertions read
the server-side Session. Waits poll with generous timeouts; nothing asserts on speed.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from protocol_client import ProtocolClient

import support
from formation_playground import load_preset
from formation_playground.app.server.playground import Playground
from formation_playground.app.tab.view import SessionView

TIMEOUT = 150.0  # generous: the first step may JIT-compile the core for a minute


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


@pytest.fixture
def playground() -> Iterator[Playground]:
    pg = Playground(load_preset("paper-social"), port=0)
    yield pg
    pg.close()


def open_tab(pg: Playground) -> tuple[ProtocolClient, SessionView]:
    return support.open_tab(pg, TIMEOUT)  # type: ignore[return-value]


def settled(view: SessionView) -> None:
    wait_until(view.session.settled, "the session to apply the change")


def test_alpha_slider_changes_the_dynamics(playground: Playground) -> None:
    client, view = open_tab(playground)
    session = view.session
    client.click(view.panel.run.pause_button)
    wait_until(lambda: not session.status.running, "paused")
    # Same (paused) state, two alphas: the closed loop's virtual input u_e differs.
    u_e: dict[float, np.ndarray] = {}
    times: list[float] = []
    for alpha in (3.0, 0.5):
        client.set_value(view.panel.gains.alpha_all, alpha)
        wait_until(lambda a=alpha: session.scenario.uavs[4].alpha == a, f"alpha = {alpha}")
        assert all(u.alpha == alpha for u in session.scenario.uavs)
        box: list[tuple[float, np.ndarray]] = []
        session.call(lambda sim, box=box: box.append((sim.t, sim.evaluation.control.u_e.copy())))
        wait_until(lambda box=box: box, "the control input")
        times.append(box[0][0])
        u_e[alpha] = box[0][1]
    assert times[0] == times[1]
    assert not np.allclose(u_e[3.0], u_e[0.5])
    client.click(view.panel.run.resume_button)
    wait_until(lambda: session.status.running, "running again")
    client.close()


def test_edge_checkbox_removes_an_edge(playground: Playground) -> None:
    client, view = open_tab(playground)
    session = view.session
    assert [2, 3] in [list(e) for e in session.scenario.position_edges]
    client.set_value(view.panel.graphs.edge_boxes[("position", 2, 3)], False)
    wait_until(
        lambda: (2, 3) not in {tuple(e) for e in session.scenario.position_edges},
        "edge 3-4 removed from graph A",
    )
    assert (2, 3) in {tuple(e) for e in session.scenario.effective_velocity_edges}
    assert not session.certificate.position_graph_connected
    assert "not connected" in view.panel.guarantee.guarantee_md.content
    client.close()


def test_preset_switch_loads_and_resets(playground: Playground) -> None:
    client, view = open_tab(playground)
    session = view.session
    wait_until(lambda: session.status.t > 0.5, "some simulated time")
    client.click(view.panel.run.pause_button)  # paused, a reset stays visible at t = 0
    wait_until(lambda: not session.status.running, "paused")
    client.set_value(view.panel.run.preset, "paper-nonsocial")
    wait_until(lambda: session.scenario.name == "paper-nonsocial", "the preset to load")
    wait_until(lambda: session.status.t == 0.0, "the preset to reset the run")
    assert session.scenario.uavs[0].alpha == 3.0
    wait_until(
        lambda: view.panel.gains.alpha_all.value == 3.0, "the alpha slider to follow the preset"
    )
    cert = session.certificate
    assert list(np.flatnonzero(~cert.saturation_ok)) == [1, 2, 3]
    assert "Not certified" in view.panel.guarantee.guarantee_md.content
    assert "UAV 2, 3, 4" in view.panel.guarantee.guarantee_md.content  # 1-based in the UI
    client.close()


def test_reset_button_goes_back_to_t0(playground: Playground) -> None:
    client, view = open_tab(playground)
    wait_until(lambda: view.session.status.t > 0.5, "some simulated time")
    client.click(view.panel.run.pause_button)
    wait_until(lambda: not view.session.status.running, "paused")
    t = view.session.status.t
    client.click(view.panel.run.step_button)
    wait_until(lambda: view.session.status.t > t, "one step")
    assert view.session.status.t == pytest.approx(t + view.session.dt)
    client.click(view.panel.run.reset_button)
    wait_until(lambda: view.session.status.t == 0.0, "t back to 0")
    client.close()


def test_invalid_k_is_rejected_with_a_message(playground: Playground) -> None:
    client, view = open_tab(playground)
    client.set_value(view.panel.gains.k[0], 1.0)  # k1 = k2 = 1: not distinct
    wait_until(lambda: "Rejected" in view.panel.run.message_md.content, "a visible rejection")
    assert "distinct" in view.panel.run.message_md.content
    assert view.session.scenario.controller.k == (0.9, 1.0, 1.1)
    t = view.session.status.t
    wait_until(lambda: view.session.status.t > t + 0.2, "the simulation to keep running")
    client.close()


def test_divergence_pauses_only_that_session(playground: Playground) -> None:
    a, view_a = open_tab(playground)
    b, view_b = open_tab(playground)
    a.set_value(view_a.panel.gains.sigma_kind, "linear")
    a.set_value(view_a.panel.gains.sigma_k0, 5.0)
    wait_until(lambda: view_a.session.scenario.controller.sigma.kind == "linear", "linear sigma")
    wait_until(lambda: view_a.session.scenario.controller.sigma.k0 == 5.0, "k0 = 5")
    a.set_value(view_a.panel.disturb.kick_vector, (0.0, 0.0, 20.0))
    a.click(view_a.panel.disturb.kick_button)
    wait_until(lambda: view_a.session.status.diverged, "the session to pause on divergence")
    status = view_a.session.status
    assert not status.running
    assert "diverged at t =" in status.diverged
    wait_until(
        lambda: (
            f"Press **{view_a.panel.run.reset_button.label}**" in view_a.panel.run.status_md.content
        ),
        "the panel to say so",
    )
    tb = view_b.session.status.t
    wait_until(lambda: view_b.session.status.t > tb + 0.3, "the other tab to keep running")
    a.click(view_a.panel.run.reset_button)
    wait_until(lambda: not view_a.session.status.diverged, "reset clears the divergence")
    a.close()
    b.close()


def test_tabs_are_isolated_and_freed(playground: Playground) -> None:
    a, view_a = open_tab(playground)
    b, view_b = open_tab(playground)
    a.set_value(view_a.panel.gains.beta_all, 2.0)
    wait_until(lambda: view_a.session.scenario.uavs[0].beta == 2.0, "beta in tab A")
    assert view_b.session.scenario.uavs[0].beta != 2.0
    a.close()
    wait_until(lambda: not view_a.session.alive, "tab A's sim thread to stop")
    assert len(playground.views) == 1
    b.close()


def test_share_url_request_does_nothing(playground: Playground) -> None:
    client, _ = open_tab(playground)
    client.send("ShareUrlRequest")
    wait_until(lambda: playground.share_refusal.refused >= 1, "the request to be refused")
    time.sleep(0.5)  # a tunnel would be on its way by now
    assert playground.server._share_tunnel is None
    client.close()


def test_exports_run_headless(playground: Playground, tmp_path) -> None:
    from formation_playground import Scenario, simulate

    client, view = open_tab(playground)
    client.set_value(view.panel.gains.alpha_all, 2.5)
    wait_until(lambda: view.session.scenario.uavs[0].alpha == 2.5, "alpha = 2.5")
    text = view.session.export_json()
    scenario = Scenario.model_validate_json(text)
    assert scenario.uavs[0].alpha == 2.5
    result = simulate(scenario, duration=0.2)
    assert result.p_e.shape[1] == 5
    wait_until(lambda: len(view.session.fleets[0].recent) > 3, "recorded samples")
    data = view.session.export_npz()
    path = tmp_path / "recent.npz"
    path.write_bytes(data)
    with np.load(path) as npz:
        assert npz["position"].shape[1:] == (5, 3)
        assert Scenario.model_validate_json(str(npz["scenario"])).uavs[0].alpha == 2.5
    client.close()


def test_shared_mode_is_one_simulation_for_every_tab() -> None:
    pg = Playground(load_preset("paper-social"), port=0, shared=True)
    try:
        a, b = ProtocolClient(pg.url), ProtocolClient(pg.url)
        wait_until(lambda: len(pg.server.get_clients()) == 2, "two tabs")
        view = pg.shared_view
        assert view is not None and not pg.views
        assert pg.session_for(0) is pg.session_for(1) is view.session
        b.set_value(view.panel.gains.alpha_all, 1.5)
        wait_until(lambda: view.session.scenario.uavs[0].alpha == 1.5, "alpha from tab B")
        a.close()
        b.close()
        t = view.session.status.t
        wait_until(lambda: view.session.status.t > t + 0.2, "the shared sim to keep running")
    finally:
        pg.close()


def test_dragging_the_gizmo_holds_the_selected_uav(playground: Playground) -> None:
    client, view = open_tab(playground)
    session = view.session
    client.set_value(view.panel.gains.selected, "5")
    # viser may handle a tab's messages on different threads: let the selection land first
    # (no person selects and drags within the same millisecond)
    wait_until(lambda: view.panel.selected_uav() == 4, "UAV 5 selected")
    client.set_value(view.panel.disturb.drag, True)
    wait_until(lambda: view.gizmo.visible, "the gizmo to show")
    owner = view.scene.scene._owner_id
    client.send("TransformControlsDragStartMessage", name="/world/drag", owner=owner)
    wait_until(lambda: view._dragging, "the drag to start")  # handled on viser's thread pool
    target = (3.0, 9.0, -1.0)
    client.send("TransformControlsUpdateMessage", name="/world/drag", wxyz=(1.0, 0.0, 0.0, 0.0),
                position=target, owner=owner)  # fmt: skip

    def held() -> bool:
        box: list[np.ndarray] = []
        session.call(lambda sim: box.append(sim.state.position[4].copy()))
        wait_until(lambda: box, "the position")
        return bool(np.allclose(box[0], target))

    wait_until(held, "UAV 5 held at the gizmo")
    client.send("TransformControlsDragEndMessage", name="/world/drag", owner=owner)
    wait_until(lambda: not held(), "UAV 5 released")
    client.close()


def test_download_buttons_send_the_files(playground: Playground) -> None:
    from formation_playground import Scenario

    client, view = open_tab(playground)
    sent: dict[str, bytes] = {}
    for handle in playground.server.get_clients().values():
        handle.send_file_download = (  # type: ignore[method-assign]
            lambda name, content, **kw: sent.__setitem__(name, content)
        )
    client.click(view.panel.export.download_json)
    wait_until(lambda: "paper-social.json" in sent, "the scenario download")
    assert Scenario.model_validate_json(sent["paper-social.json"]).name == "paper-social"
    wait_until(lambda: len(view.session.fleets[0].recent) > 2, "recorded samples")
    client.click(view.panel.export.download_npz)
    wait_until(lambda: "paper-social-recent.npz" in sent, "the run download")
    assert sent["paper-social-recent.npz"][:2] == b"PK"  # an npz is a zip
    client.close()


def test_uav_count_rebuilds_the_fleet_and_its_controls(playground: Playground) -> None:
    client, view = open_tab(playground)
    session = view.session
    client.set_value(view.panel.gains.count, 7)
    wait_until(lambda: session.scenario.n == 7, "seven UAVs")
    wait_until(
        lambda: len(view.panel.graphs.edge_boxes) == 2 * 21, "one checkbox per possible edge"
    )
    assert view.panel.gains.selected.options == tuple(str(i) for i in range(1, 8))
    wait_until(lambda: view.plots.n == 7, "plots for seven UAVs")
    t = session.status.t
    wait_until(lambda: session.status.t > t + 0.2, "the bigger fleet to fly")
    client.set_value(view.panel.gains.count, 30)
    wait_until(lambda: session.scenario.n == 30, "thirty UAVs")
    wait_until(lambda: not view.panel.graphs.edge_boxes, "no per-edge checkboxes for 30 UAVs")
    assert session.certificate.position_graph_connected  # the chain grew with the fleet
    client.close()
