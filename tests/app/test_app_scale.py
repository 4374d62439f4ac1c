"""A thousand UAVs in the playground: the count, the graphs a fleet that
large may have, and what the scene draws of it (sampled trails, a few labels, aggregate plots)
instead of per-UAV detail nobody can read. Rates are measured in
benchmarks/playground_rates.py, not here."""

from __future__ import annotations

import numpy as np
import pytest
import viser

from formation_playground import load_preset
from formation_playground.app.panels import tradeoff as tradeoff_panel
from formation_playground.app.scene import scene
from formation_playground.app.session import edits, snapshot, tradeoff
from formation_playground.app.session.history import per_uav_series
from formation_playground.app.session.validation import validate
from formation_playground.scenario.graph import topology


@pytest.fixture(scope="module")
def social() -> dict:
    return load_preset("paper-social").model_dump(mode="json")


@pytest.fixture(scope="module")
def thousand(social: dict) -> dict:
    return edits.set_topology(edits.resize(social, 1000), "both", "ring")


def test_the_count_reaches_a_thousand_on_a_ring(thousand: dict) -> None:
    assert edits.MAX_UAVS >= 1000
    assert len(thousand["uavs"]) == 1000
    edges = edits.position_edges(thousand)
    assert len(edges) == 1000 and (0, 999) in edges and (499, 500) in edges
    assert edits.detect_topology(edges, 1000) == "ring"
    assert validate(thousand).n == 1000
    with pytest.raises(ValueError, match="UAV count"):
        edits.resize(thousand, edits.MAX_UAVS + 1)


def test_a_graph_too_large_to_simulate_is_refused_by_its_edge_count(social: dict) -> None:
    two_hundred = edits.resize(social, 200)
    full = edits.set_topology(two_hundred, "position", "complete")
    assert len(edits.position_edges(full)) == 200 * 199 // 2  # the largest allowed
    three_hundred = edits.resize(social, 300)
    with pytest.raises(ValueError, match=r"complete graph: 44850 edges for 300 UAVs"):
        edits.set_topology(three_hundred, "both", "complete")
    # Growing a complete graph past the cap is refused too, before it is built.
    with pytest.raises(ValueError, match="edges for 1000 UAVs"):
        edits.resize(full, 1000)


def test_detect_topology_at_a_thousand_agrees_with_the_edge_lists() -> None:
    for kind in ("chain", "ring", "star", "none"):
        assert edits.detect_topology(topology(kind, 1000), 1000) == kind
    assert edits.detect_topology(topology("complete", 9), 9) == "complete"
    almost_ring = [*topology("ring", 1000)[:-1], (0, 500)]
    assert edits.detect_topology(almost_ring, 1000) is None


def test_trails_are_drawn_for_an_even_sample_with_the_selected_uav() -> None:
    assert list(scene.trailed_uavs(scene.MAX_TRAILS)) == list(range(scene.MAX_TRAILS))
    chosen = scene.trailed_uavs(1000, selected=501)
    assert len(chosen) == scene.MAX_TRAILS
    assert chosen[0] == 0 and chosen[-1] == 999 and 501 in chosen
    assert np.all(np.diff(chosen) > 0)
    gaps = np.diff(chosen)
    assert gaps.max() <= 2 * int(np.ceil(999 / (scene.MAX_TRAILS - 1)))  # evenly spread


def test_trail_colours_fade_from_the_background_to_the_uav_colour() -> None:
    base = np.array([[200, 0, 0], [0, 100, 50]], dtype=np.uint8)
    col = scene.trail_colors(base, 4)  # 3 segments per UAV, the oldest first
    assert col.shape == (6, 2, 3)
    # Segment 0 of UAV 2 (index 1), weight 0.1: 0.1 * colour + 0.9 * white, both ends.
    expected = (0.1 * np.array([0, 100, 50]) + 0.9 * 255).astype(np.uint8)
    assert np.array_equal(col[1, 0], expected) and np.array_equal(col[1, 1], expected)
    assert np.array_equal(col[4, 0], [200, 0, 0])  # newest segment of UAV 1: weight 1


def test_a_thousand_uav_frame_draws_sampled_trails_three_labels_and_one_edge_set(
    thousand: dict,
) -> None:
    from formation_playground import Simulation

    scenario = validate(thousand)
    sim = Simulation(scenario, dt=0.02)
    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        fleet = scene.FormationScene(server.scene, atomic=server.atomic)
        drawn: list[int] = []
        draw = fleet._draw_trails
        fleet._draw_trails = lambda b, n: (drawn.append(fleet.trail_count), draw(b, n))  # type: ignore[method-assign]
        fleet.render(snapshot.build(scenario, sim.state, sim.evaluation))
        fleet.set_selected(500)  # UAV 501: its own label, and a trail from now on
        assert 500 in fleet.trail_uavs
        for _ in range(5):
            snap = snapshot.build(scenario, sim.state, sim.evaluation)
            fleet.render(snap)
            fleet.render(snap)  # the same instant again: the trail is not sent again
            sim.step(int(scene.TRAIL_SPACING / 0.02) + 1)  # a little more than the spacing
        # the new selection restarted the trail once (drawn at once); then every second sample
        assert scene.TRAIL_REDRAW == 2 and drawn == [1, 1, 3, 5]
        assert [label.text for label in fleet.labels] == ["UAV 1", "UAV 501", "UAV 1000"]
        segments = np.asarray(fleet.trails.points)
        assert segments.shape == (4 * scene.MAX_TRAILS, 2, 3)
        # The trail is kept relative to the formation frame's origin, which its frame carries.
        assert np.allclose(fleet.origin.position, snap.formation_position)
        edges = np.asarray(fleet.position_edges.points)
        assert edges.shape == (1000, 2, 3)  # the ring: one batched line set
        assert np.allclose(edges[999], snap.position[[999, 0]], atol=1e-5)
    finally:
        server.stop()


def test_plots_of_a_thousand_uavs_are_max_and_mean() -> None:
    values = np.arange(12.0).reshape(3, 4) @ np.ones((4, 1000)) + np.arange(1000.0)
    names, series = per_uav_series(values, 1000)
    assert names == ["max", "mean"]
    assert np.allclose(series[0], values[:, -1]) and np.allclose(series[1], values.sum(1) / 1000)


def test_no_trade_off_curve_for_a_large_fleet(thousand: dict, social: dict) -> None:
    assert tradeoff.has_curve(validate(social))
    assert not tradeoff.has_curve(validate(thousand))


def test_the_trade_off_picture_is_drawn_once_for_every_tab() -> None:
    first = tradeoff_panel.render(None, (None,), ())
    again = tradeoff_panel.render(None, [None], [])
    assert first is again and not first.flags.writeable
    other = tradeoff_panel.render(None, (None,), (), "another note")
    assert other is not first and other.shape == first.shape


def test_quaternions_of_rotations_agree_with_viser_and_rebuild_the_matrices() -> None:
    import viser.transforms as vtf

    rng = np.random.default_rng(7)
    q = rng.normal(size=(500, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    axis = rng.normal(size=(50, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    half_turns = 2 * axis[:, :, None] * axis[:, None, :] - np.eye(3)  # w = 0: the hard case
    rotations = np.concatenate([vtf.SO3(q).as_matrix(), half_turns, np.eye(3)[None]])
    mine = scene.wxyz(rotations)
    theirs = np.asarray(vtf.SO3.from_matrix(rotations).wxyz)
    same = np.minimum(np.abs(mine - theirs).max(1), np.abs(mine + theirs).max(1))
    assert same.max() < 1e-12  # q and -q are the same rotation
    assert np.abs(vtf.SO3(mine).as_matrix() - rotations).max() < 1e-12
    assert np.all(mine[:, 0] >= 0) and np.allclose(scene.wxyz(np.eye(3)), [1, 0, 0, 0])
    assert scene.wxyz(rotations[:6].reshape(2, 3, 3, 3)).shape == (2, 3, 4)


def test_a_second_start_at_t0_from_another_state_restarts_the_trail() -> None:
    """Loading a lesson step restarts the fleets one after the other: the scene can see t = 0
    twice, from the old start and then the new one. The trail keeps only the new run."""
    from formation_playground import Simulation

    def sim_with_uav5_at(x: float) -> Simulation:
        data = load_preset("paper-social").model_dump(mode="json")
        data["uavs"][4]["initial"] = {"position": [x, 0.0, 0.0]}
        return Simulation(validate(data), dt=0.02)

    server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        fleet = scene.FormationScene(server.scene, atomic=server.atomic)
        old, new = sim_with_uav5_at(-30.0), sim_with_uav5_at(0.0)
        fleet.render(snapshot.build(old.scenario, old.state, old.evaluation))  # the old start
        for _ in range(4):  # the new start, then 0.1 s samples of the new run
            fleet.render(snapshot.build(new.scenario, new.state, new.evaluation))
            new.step(int(scene.TRAIL_SPACING / 0.02) + 1)
        fleet.render(snapshot.build(new.scenario, new.state, new.evaluation))
        points = np.asarray(fleet.trails.points)
        assert len(points) == 4 * 5  # four segments per UAV, none from the old start
        assert np.abs(points[..., 0]).max() < 10.0  # UAV 5 started 30 m away in the old run
    finally:
        server.stop()


# ---- a large fleet is framed -------------------------------------------------------------------
def _in_view(cam: object, points: np.ndarray) -> tuple[bool, float]:
    """Whether every point is in front of the tab's camera, inside its view and nearer than its
    far plane; and the points' width as a fraction of the view's (at the aspect viser assumes
    until the tab reports its canvas)."""
    import support
    from formation_playground.app.tab.view import DEFAULT_ASPECT

    uvd = support.view_fractions(cam, points, DEFAULT_ASPECT)
    inside = bool(np.all(uvd[:, 2] > 0) and np.all(np.abs(uvd[:, :2]) <= 1))
    return inside and bool(uvd[:, 2].max() < cam.far), float(np.ptp(uvd[:, 0]) / 2.0)  # type: ignore[attr-defined]


def _fleet_points(view: object) -> np.ndarray:
    snap = view._last[0]  # type: ignore[attr-defined]
    sc = view.scenes[0]  # type: ignore[attr-defined]
    return np.concatenate([snap.position, snap.reference_position]) + sc.offset + view.root.shift  # type: ignore[attr-defined]


@pytest.mark.slow  # a thousand UAVs live
def test_a_thousand_uavs_are_framed_by_the_first_camera_and_by_frame_the_fleet(
    thousand: dict,
) -> None:
    """The chase view shows a few metres; a fleet of a thousand is 1.4 km long: a new tab's
    camera frames it, within its far plane (beyond viser's 1000 m it was blank)."""
    import support
    from formation_playground.app.server.playground import Playground

    pg = Playground(validate(thousand), port=0)
    try:
        client, view = support.open_tab(pg, 300)
        cam = next(iter(pg.server.get_clients().values())).camera
        support.wait_until(lambda: _in_view(cam, _fleet_points(view))[0], "the fleet in view", 60)
        assert _in_view(cam, _fleet_points(view))[1] >= 0.5
        client.click(view.panel.view.frame_button)
        support.wait_until(lambda: _in_view(cam, _fleet_points(view))[0], "framed again", 60)
        assert _in_view(cam, _fleet_points(view))[1] >= 0.5
        client.close()
    finally:
        pg.close()


def test_a_new_uav_count_is_framed(social: dict) -> None:
    """Five UAVs to fifty: the chain no longer fits the chase view, and is framed."""
    import support
    from formation_playground.app.server.playground import Playground

    pg = Playground(load_preset("paper-social"), port=0)
    try:
        client, view = support.open_tab(pg, 150)
        cam = next(iter(pg.server.get_clients().values())).camera
        client.set_value(view.panel.gains.count, 50)
        support.wait_until(lambda: view._last[0].n == 50, "fifty UAVs", 60)
        support.wait_until(lambda: _in_view(cam, _fleet_points(view))[0], "all fifty in view", 60)
        client.close()
    finally:
        pg.close()


def test_the_far_plane_lies_beyond_what_is_framed() -> None:
    from formation_playground.app.scene.camera import clip_planes

    for distance in (1.0, 9.0, 1500.0, 20000.0):
        near, far = clip_planes(distance)
        assert far >= 4.0 * distance and far >= 1000.0
        assert 0 < near <= 1e-3 * distance or near == 0.01
