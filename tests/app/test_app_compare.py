"""Compare mode, server side: a real Playground on port 0 driven
by headless protocol tabs (see test_app_server.py); assertions read the Sessions."""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterator

import numpy as np
import pytest
from protocol_client import ProtocolClient

import support
from formation_playground import load_preset
from formation_playground.app.commands import serve
from formation_playground.app.panels import lesson_steps
from formation_playground.app.panels.lesson import step_scenarios
from formation_playground.app.panels.lesson_steps import STEPS
from formation_playground.app.server.playground import Playground
from formation_playground.app.session.tradeoff import GAINS
from formation_playground.app.tab.view import SessionView

TIMEOUT = 150.0


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


@pytest.fixture
def compare() -> Iterator[Playground]:
    pg = Playground(load_preset("paper-social"), port=0, compare=True)
    yield pg
    pg.close()


@pytest.fixture
def single() -> Iterator[Playground]:
    pg = Playground(load_preset("paper-social"), port=0)
    yield pg
    pg.close()


def open_tab(pg: Playground) -> tuple[ProtocolClient, SessionView]:
    return support.open_tab(pg, TIMEOUT)  # type: ignore[return-value]


def positions(view: SessionView, fleet: int) -> tuple[float, np.ndarray]:
    box: list = []
    view.session.call(lambda sim: box.append((sim.t, sim.state.position.copy())), fleet)
    wait_until(lambda: box, "the live state")
    return box[0]


def test_two_fleets_share_one_clock_and_start_alike(compare: Playground) -> None:
    client, view = open_tab(compare)
    session = view.session
    assert session.fleet_count == 2
    gains = [session.gains(k) for k in range(2)]
    assert gains == [(3.0, 3.0), (pytest.approx(1 / 3), pytest.approx(1 / 3))]
    client.click(view.panel.run.pause_button)
    wait_until(lambda: not session.status.running, "paused")
    client.click(view.panel.run.reset_button)  # "Restart all"
    wait_until(lambda: session.status.t == 0.0, "both fleets back at t = 0")
    (t0, p0), (t1, p1) = positions(view, 0), positions(view, 1)
    assert t0 == t1 == 0.0 and np.array_equal(p0, p1)  # the same initial state
    client.click(view.panel.run.step_button)
    wait_until(lambda: session.status.t > 0, "one step")
    (t0, p0), (t1, p1) = positions(view, 0), positions(view, 1)
    assert t0 == t1 == pytest.approx(session.dt)
    assert not np.array_equal(p0, p1)  # different gains, different motion
    assert view.panel.run.reset_button.label == "Restart all"
    client.close()


def test_each_fleets_gains_stay_editable(compare: Playground) -> None:
    client, view = open_tab(compare)
    session = view.session
    client.set_value(view.panel.gains.fleet_choice, view.panel.gains.fleet_choice.options[1])
    wait_until(lambda: view.panel.fleet == 1, "the social fleet chosen")
    client.set_value(view.panel.gains.alpha_all, 1.5)
    wait_until(lambda: session.fleet_scenario(1).uavs[0].alpha == 1.5, "social α = 1.5")
    assert session.fleet_scenario(0).uavs[0].alpha == 3.0  # the other fleet is untouched
    assert session.exported_scenario(1).name == "paper-social-edited"  # not the preset
    # A structure edit applies to every fleet: they stay comparable.
    client.set_value(view.panel.gains.count, 4)
    wait_until(lambda: all(session.fleet_scenario(k).n == 4 for k in range(2)), "4 UAVs each")
    client.close()


def test_the_tradeoff_curve_is_computed_and_its_dot_follows_alpha(compare: Playground) -> None:
    client, view = open_tab(compare)
    worker = view.tradeoff_worker
    wait_until(lambda: worker.curve is not None, "the trade-off curve")
    curve = worker.curve
    assert [p.alpha for p in curve.points] == pytest.approx(list(GAINS))
    assert 20 <= len(curve.points) <= 40 and GAINS[0] == 0.1 and GAINS[-1] == pytest.approx(10)
    ok = [p for p in curve.points if p.status == "ok"]
    # More social (smaller α = β) means a larger mean departure: the curve's trade-off.
    assert ok[0].social > ok[-1].social
    wait_until(lambda: all(d is not None for d in worker.dots), "the dots")
    before = worker.dots[1]
    redraws = view.tradeoff.redraws
    client.set_value(view.panel.gains.fleet_choice, view.panel.gains.fleet_choice.options[1])
    wait_until(lambda: view.panel.fleet == 1, "the social fleet chosen")
    client.set_value(view.panel.gains.alpha_all, 1.0)
    client.set_value(view.panel.gains.beta_all, 1.0)
    wait_until(lambda: worker.dots[1] is not None and worker.dots[1].beta == 1.0, "dot moved")
    assert worker.dots[1].social is not None, worker.dots[1]  # status ok
    assert worker.dots[1].social < before.social
    assert worker.curve is curve  # a gain change moves the dot, not the curve
    wait_until(lambda: view.tradeoff.redraws > redraws, "the picture redrawn")
    # A graph change recomputes the curve.
    client.set_value(view.panel.graphs.topology_both, "complete")
    wait_until(lambda: worker.curve is not curve, "a new curve for the complete graph")
    client.close()


def test_reset_after_a_divergence_runs_again_with_a_fresh_plot(single: Playground) -> None:
    client, view = open_tab(single)
    session = view.session
    client.set_value(view.panel.gains.sigma_kind, "linear")
    wait_until(lambda: session.scenario.controller.sigma.kind == "linear", "linear σ")
    client.set_value(view.panel.gains.selected, "5")
    client.set_value(view.panel.disturb.kick_vector, (0.0, 0.0, 20.0))
    client.click(view.panel.disturb.kick_button)
    wait_until(lambda: session.status.diverged, "the divergence")
    assert "UAV" in session.status.diverged and not session.status.running
    client.click(view.panel.run.reset_button)
    wait_until(lambda: not session.status.diverged, "reset clears it")
    wait_until(lambda: session.status.running and session.status.t > 0.2, "running again")
    assert session.fleets[0].history.t[0] < 1.0  # the plot window restarted with the run
    client.close()


def test_the_run_stops_at_its_duration_and_replays() -> None:
    # a 10 s run (the preset's is 30 s): the stop is at the scenario's duration, whatever it is
    pg = Playground(load_preset("paper-social").model_copy(update={"duration": 10.0}), port=0,
                    compare=True)  # fmt: skip
    try:
        client, view = open_tab(pg)
        session = view.session
        client.set_value(view.panel.run.speed, "8×")
        wait_until(lambda: session.status.finished is not None, "the end of the 10 s run", 300)
        status = session.status
        assert status.t == pytest.approx(10.0, abs=0.05) and not status.running
        assert status.finished == pytest.approx(10.0)
        assert "Replay" in status.text()
        client.click(view.panel.run.replay_button)
        wait_until(lambda: session.status.finished is None and session.status.running, "replay")
        assert session.status.t < 5.0
        client.close()
    finally:
        pg.close()


def test_every_show_me_step_loads_its_scenarios(compare: Playground) -> None:
    client, view = open_tab(compare)
    session = view.session
    assert view.lesson is not None
    for step, button in zip(STEPS, view.lesson.buttons, strict=True):
        client.click(button)
        wait_until(lambda step=step: view.lesson.shown is step, f"{step.title} shown")
        wait_until(session.settled, "the step's scenarios applied")
        if step.show_me.sigma == "linear":
            wait_until(lambda: session.status.diverged, "the uncapped push fails")
        else:
            wait_until(lambda: session.status.t > 0.1, f"{step.title} running")
        wanted = [g[0] for g in step.show_me.gains]
        assert [session.fleet_scenario(k).uavs[0].alpha for k in range(2)] == pytest.approx(wanted)
    client.close()


def test_labels_of_a_shrunk_fleet_are_removed(single: Playground) -> None:
    client, view = open_tab(single)
    client.set_value(view.panel.gains.count, 8)
    wait_until(lambda: view.scene.n == 8, "eight UAVs drawn")
    client.set_value(view.panel.gains.count, 3)
    wait_until(lambda: view.scene.n == 3, "three UAVs drawn")
    # The scene sets n before it rebuilds the labels (another thread): wait for both.
    three = ["UAV 1", "UAV 2", "UAV 3"]
    wait_until(lambda: [lb.text for lb in view.scene.labels] == three, "three labels")
    client.close()


def test_closing_a_tab_warns_nothing(single: Playground) -> None:
    """Viser warns once per closed connection that is written to; before the fix about
    every second tab close did (a frame in flight). Five closes, no warning."""
    import warnings

    for _ in range(5):
        client, view = open_tab(single)
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            client.close()
            wait_until(lambda: not single.views, "the session freed")
            wait_until(lambda view=view: not view.session.alive, "its thread stopped")
        assert not [w for w in caught if "closed connection" in str(w.message)]


def test_plain_serve_opens_the_lesson_and_says_it_runs_the_two_fleets() -> None:
    out = support.serve_cli("--port", "0", until=("compare mode",))
    assert "serving 'paper-social' at http://127.0.0.1:" in out
    assert "compare mode: non-social: α = β = 3 vs social: α = β = 1/3" in out


@pytest.mark.parametrize(
    ("args", "mode"),
    [((), True), (("--compare",), True), (("--single",), False),
     (("--preset", "paper-social"), False), (("scenario.json",), False),
     (("--compare-links",), "links"), (("--preset", "circle", "--compare"), True)],
)  # fmt: skip
def test_serve_flags_choose_the_fleets(args: tuple[str, ...], mode) -> None:
    """serve's command line as parsed: which fleets it serves (the plain serve runs as a
    subprocess above; this is the same decision for every flag, without the start-ups)."""
    parser = argparse.ArgumentParser()
    serve.add_arguments(parser)
    assert serve.compare_mode(parser.parse_args(list(args))) == mode


def test_one_fleet_says_so_and_not_compare_mode(single: Playground) -> None:
    out = "\n".join(single.messages())
    assert "sessions: one simulation per tab" in out and "compare mode" not in out


def test_camera_presets_point_the_tabs_camera(compare: Playground) -> None:
    from formation_playground.app.scene.camera import PRESETS

    client, view = open_tab(compare)
    cam = next(iter(compare.server.get_clients().values())).camera
    for name in ("top-down", "broadside", "free"):
        client.set_value(view.panel.view.camera_buttons, name)

        def looks_along(name: str = name) -> bool:
            d = np.asarray(cam._state.look_at) - np.asarray(cam._state.position)
            want = np.asarray(PRESETS[name].direction) / np.linalg.norm(PRESETS[name].direction)
            return bool(np.allclose(d / np.linalg.norm(d), want, atol=1e-6))

        wait_until(looks_along, f"the {name} view")
        assert cam._state.fov == pytest.approx(np.radians(PRESETS[name].fov_deg))
        assert view.panel.view.follow.value == PRESETS[name].follow
    # "free" stops following: the world stays put and "Frame the fleet" re-centres on it.
    assert not view.root.follow
    before = np.array(cam._state.look_at)
    client.set_value(view.panel.run.speed, "8×")  # two seconds of flight in a quarter of one
    wait_until(lambda: view.session.status.t > 2.0, "the fleet to fly on")
    client.click(view.panel.view.frame_button)
    wait_until(lambda: not np.allclose(cam._state.look_at, before), "the camera re-framed")
    client.close()


def test_each_lesson_step_frames_its_own_fleets_after_a_finished_run(compare: Playground) -> None:
    """Show me after a run has finished: Run restarts the old scenarios first, and the camera
    must frame the new step's fleets at their start, not the previous step's (UAV 5 ten metres
    low in step 4 framed step 5 at about half its size)."""
    from formation_playground.app.tab.view import DEFAULT_ASPECT

    client, view = open_tab(compare)
    cam = next(iter(compare.server.get_clients().values())).camera
    lesson = view.lesson
    assert lesson is not None
    view.session.set_speed(8.0)
    try:
        for number in (4, 5, 1):
            step = lesson_steps.STEPS[number - 1]
            lesson._show(step, None)
            wait_until(lambda: view._pending_camera is None, f"step {number}'s camera")
            first = view._initial
            expected = step_scenarios(step, view.session.fleet_count)
            for snap, scenario in zip(first, expected, strict=True):  # the step's own start
                starts = [u.initial for u in scenario.uavs]
                for i, start in enumerate(starts):
                    if start is not None:
                        assert np.allclose(snap.position[i], start.position), (number, i)
            points = np.concatenate(
                [np.concatenate([s.position, s.reference_position]) + sc.offset + view.root.shift
                 for sc, s in zip(view.scenes, first, strict=True)]
            )  # fmt: skip
            uvd = support.view_fractions(cam, points, DEFAULT_ASPECT)
            assert np.all(uvd[:, 2] > 0) and np.all(np.abs(uvd[:, :2]) <= 1.0), number
            span = max(np.ptp(uvd[:, 0]), np.ptp(uvd[:, 1])) / 2.0
            assert span >= 0.6, f"step {number}: its fleets span {span:.0%} of the view"
            # let the run finish, so that the next Show me restarts a finished run first
            wait_until(lambda: view.session.status.finished, f"step {number} to finish", 60)
    finally:
        client.close()


def test_step_3_plays_in_slow_motion_and_says_so_and_the_next_step_is_real_time(
    compare: Playground,
) -> None:
    client, view = open_tab(compare)
    lesson = view.lesson
    assert lesson is not None
    try:
        lesson._show(STEPS[2], None)
        wait_until(lambda: view.session.status.speed == 0.25, "1/4× speed")
        wait_until(lambda: view.panel.run.speed.value == "1/4×", "the Speed dropdown to say it")
        assert "1/4×" in lesson.note.content and "slow motion" in lesson.note.content
        lesson._show(STEPS[0], None)
        wait_until(lambda: view.session.status.speed == 1.0, "real time again")
        wait_until(lambda: view.panel.run.speed.value == "1×", "the Speed dropdown at 1×")
        assert "slow motion" not in lesson.note.content
    finally:
        client.close()


def test_a_divergence_names_the_restart_button_as_it_reads(compare: Playground) -> None:
    client, view = open_tab(compare)
    try:
        view.lesson._show(STEPS[5], None)  # type: ignore[union-attr]  # linear σ: diverges
        wait_until(lambda: view.session.status.diverged, "the divergence")
        label = view.panel.run.reset_button.label
        assert label == "Restart all"
        wait_until(lambda: f"Press **{label}**" in view.panel.run.status_md.content, "its name")
    finally:
        client.close()
