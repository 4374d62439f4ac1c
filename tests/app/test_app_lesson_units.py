"""Unit tests of the lesson's pure parts: labels, plot units and ranges, the ε floor, camera
maths, fleets' gains, edited names and the lesson's scenarios."""

from __future__ import annotations

import time

import numpy as np
import pytest

import support
from formation_playground import GainChange, Scenario, certify, load_preset
from formation_playground.app.panels import lesson_steps, plots
from formation_playground.app.panels.lesson import step_scenarios
from formation_playground.app.scene import camera, scene
from formation_playground.app.session import edits, provenance
from formation_playground.app.session.clock import window_samples
from formation_playground.app.session.fleets import COMPARE_FLEETS, mean_gains
from formation_playground.app.session.validation import validate


# ---- labels (5.1, 5.11) --------------------------------------------------------------------
def test_every_uav_of_a_small_fleet_is_labelled() -> None:
    assert scene.label_indices(5) == [0, 1, 2, 3, 4]
    assert scene.label_indices(scene.MAX_LABELS) == list(range(scene.MAX_LABELS))


def test_a_large_fleet_labels_only_first_last_and_selected() -> None:
    assert scene.label_indices(50, selected=17) == [0, 17, 49]
    assert scene.label_indices(200, selected=0) == [0, 199]
    assert scene.label_indices(60, selected=500) == [0, 59]  # out of range: clipped


class _Label:
    """Stands in for a viser label: records removal and visibility."""

    def __init__(self, name: str, text: str, visible: bool) -> None:
        self.name, self.text, self.visible, self.removed = name, text, visible, False
        self.position = np.zeros(3)

    def remove(self) -> None:
        self.removed = True


class _Node:
    def __init__(self, **kw: object) -> None:
        self.__dict__.update(kw)
        self.visible = kw.get("visible", True)

    def remove(self) -> None:
        pass


class _FakeScene:
    """Just enough of viser's SceneApi for FormationScene (records the labels)."""

    def __init__(self) -> None:
        self.labels: list[_Label] = []

    def add_label(self, name: str, text: str, visible: bool = True, **kw: object) -> _Label:
        label = _Label(name, text, visible)
        self.labels.append(label)
        return label

    def __getattr__(self, name: str):  # add_frame, add_batched_meshes_simple, ...
        return lambda *a, **kw: _Node(**kw)


def _snap(n: int):
    from formation_playground import Simulation
    from formation_playground.app.session.snapshot import build

    base = load_preset("paper-social").model_dump(mode="json")
    s = validate(edits.resize(base, n))
    sim = Simulation(s, dt=0.02)
    return build(s, sim.state, sim.evaluation)


def test_shrinking_the_fleet_removes_the_stale_labels() -> None:
    fake = _FakeScene()
    fs = scene.FormationScene(fake, options=scene.ViewOptions())  # type: ignore[arg-type]
    fs.render(_snap(8))
    first = [lb for lb in fake.labels if lb.text.startswith("UAV")]
    assert [lb.text for lb in first] == [f"UAV {k}" for k in range(1, 9)]
    fs.render(_snap(3))
    alive = [lb for lb in fake.labels if lb.text.startswith("UAV") and not lb.removed]
    assert [lb.text for lb in alive] == ["UAV 1", "UAV 2", "UAV 3"]
    assert all(lb.removed for lb in first)  # "UAV 4"–"UAV 8" are gone, not left behind


def test_labels_follow_the_labels_checkbox_even_when_rebuilt() -> None:
    fake = _FakeScene()
    fs = scene.FormationScene(fake, options=scene.ViewOptions(labels=False))  # type: ignore[arg-type]
    fs.render(_snap(5))
    uav_labels = [lb for lb in fake.labels if lb.text.startswith("UAV")]
    assert uav_labels and not any(lb.visible for lb in uav_labels)
    fs.set_options(scene.ViewOptions(labels=True))
    assert all(lb.visible for lb in uav_labels)


# ---- plot units and ranges (5.3) -----------------------------------------------------------
def _ticks(lo: float, hi: float, count: int = 5) -> list[str]:
    """Evenly spaced ticks formatted as uPlot's default does (at most 3 decimals)."""
    return [f"{round(v, 3):g}" for v in np.linspace(lo, hi, count)]


@pytest.mark.parametrize("peak", [0.0015, 2.3e-4, 7e-6, 0.03])
def test_small_errors_get_a_unit_whose_ticks_are_distinct(peak: float) -> None:
    values = [np.linspace(0.0, peak, 50)]
    unit = plots.readable_unit(values, "m")
    assert unit.factor > 1.0 and unit.label.endswith("m")
    ticks = _ticks(0.0, peak * unit.factor)
    assert len(set(ticks)) == len(ticks)  # no two ticks read the same (e.g. all "0")
    if peak < 0.002:
        raw = _ticks(0.0, peak)
        assert len(set(raw)) < len(raw)  # in metres they would collide


def test_errors_of_a_metre_stay_in_metres() -> None:
    unit = plots.readable_unit([np.array([0.0, 2.2]), np.array([np.nan, np.inf])], "m")
    assert unit == plots.Unit(1.0, "m")


def test_degrees_get_a_power_of_ten() -> None:
    unit = plots.readable_unit([np.array([1e-4, 3e-4])], "deg")
    assert unit.factor == 1e3 and unit.label == "10⁻³ deg"  # the largest readable unit
    assert 3e-4 * unit.factor >= plots.READABLE


def test_charts_leave_room_for_the_top_tick_label() -> None:
    assert plots.PADDING[0] >= 10  # viser's default top padding of 0 clips the top label


# ---- the ε floor under linear σ (5.2) ------------------------------------------------------
def test_epsilon_floor_is_finite_under_linear_sigma() -> None:
    base = load_preset("paper-social").model_dump(mode="json")
    linear = validate(edits.set_sigma(base, "linear", 1.0, 1.0))
    cert = certify(linear)
    assert not np.isfinite(np.min(cert.epsilon))  # the guarantee gives no floor
    value, label = plots.epsilon_floor(cert.epsilon)
    assert value == 0.0 and "no ε floor" in label


def test_epsilon_floor_is_min_epsilon_when_bounded() -> None:
    cert = certify(load_preset("paper-social"))
    value, label = plots.epsilon_floor(cert.epsilon)
    assert value == pytest.approx(float(np.min(cert.epsilon)))
    assert label.startswith("ε floor")


# ---- camera maths ----------------------------------------------------------------------------
def test_projection_matches_a_hand_computed_pinhole() -> None:
    R = camera.basis((0.0, 1.0, 0.0))  # looking along +y, -z up
    # x right = y_down × z_forward = (0,0,1) × (0,1,0) = (-1,0,0): +x appears on the left.
    assert np.allclose(R[:, 0], [-1, 0, 0]) and np.allclose(R[:, 1], [0, 0, 1])
    position = np.array([0.0, -10.0, 0.0])
    fov = np.radians(60.0)
    uv, depth = camera.project(np.array([[1.0, 0.0, -0.5]]), position, R, fov, 800, 600)
    focal = 300.0 / np.tan(np.radians(30.0))
    assert depth[0] == pytest.approx(10.0)
    assert uv[0, 0] == pytest.approx(400.0 - focal * 1.0 / 10.0)
    assert uv[0, 1] == pytest.approx(300.0 - focal * 0.5 / 10.0)


def test_basis_agrees_with_the_rotation_viser_reports() -> None:
    import viser.transforms as vtf

    R = camera.basis((0.3, -0.9, 0.2))
    assert np.allclose(camera.rotation(vtf.SO3.from_matrix(R).wxyz), R, atol=1e-9)


def test_framed_points_land_inside_the_visible_part_of_the_canvas() -> None:
    rng = np.random.default_rng(3)
    points = rng.normal(size=(40, 3)) * (3.0, 2.0, 1.0)
    preset = camera.PRESETS["broadside"]
    fov, width, height = np.radians(preset.fov_deg), 1600, 1000
    centre = camera.visible_centre(width)
    position, _ = camera.frame(points, preset.direction, fov, 1.6, 0.05, centre)
    uv, depth = camera.project(points, position, camera.basis(preset.direction), fov, width,
                               height)  # fmt: skip
    assert np.all(depth > 0)
    assert uv[:, 0].min() >= 0 and uv[:, 0].max() <= width - camera.PANEL_PX + 1e-6
    assert uv[:, 1].min() >= 0 and uv[:, 1].max() <= height
    # ... and fill it: one side touches its margin.
    assert uv[:, 1].min() < 0.06 * height or uv[:, 0].min() < 0.06 * width


# ---- fleets, names, the lesson ----------------------------------------------------------------
def test_a_fleets_gains_are_the_common_values_or_the_means() -> None:
    s = load_preset("paper-social")
    assert mean_gains(s) == (pytest.approx(1 / 3), pytest.approx(1 / 3))
    one = GainChange(uav=0, alpha=3.0, beta=2.0).apply(s)  # UAV 1 differs from the others
    assert mean_gains(one) == (pytest.approx((3.0 + 4 / 3) / 5), pytest.approx((2.0 + 4 / 3) / 5))


def test_compare_fleets_are_the_papers_two_runs() -> None:
    gains = [(f.alpha, f.beta) for f in COMPARE_FLEETS]
    assert gains == [(3.0, 3.0), (1 / 3, 1 / 3)]
    assert len({f.offset for f in COMPARE_FLEETS}) == 2


def test_an_edited_scenario_no_longer_claims_the_preset() -> None:
    preset = load_preset("paper-social")
    assert "1/3" in (preset.description or "")
    same = validate(preset.model_dump(mode="json"))  # loaded again, not edited
    assert provenance.exported(same, preset) is same
    edited = validate(edits.set_uav_field(preset.model_dump(mode="json"), None, "alpha", 2.0))
    s = provenance.exported(edited, preset)
    assert s.name == "paper-social-edited"
    assert "1/3" not in (s.description or "") and "paper-social" in (s.description or "")
    assert s.uavs == edited.uavs  # only the name and description say it
    assert provenance.exported(s, preset) is s  # an export loaded again keeps its name


@pytest.mark.parametrize("dt", [0.02, 0.01, 0.03, 0.005])
def test_plot_window_holds_the_whole_run(dt: float) -> None:
    from formation_playground import Simulation
    from formation_playground.app.session.clock import steps_per_sample

    # the samples a 30 s run really takes (the session samples so), and the window
    sim = Simulation(load_preset("paper-social"), dt=dt)
    taken = len(sim.step_sampled(round(30.0 / dt), steps_per_sample(dt)).t)
    assert window_samples(30.0, dt) >= taken + 1  # the initial sample too
    assert window_samples(1e4, dt) * steps_per_sample(dt) * dt <= 125.0


def test_the_lesson_has_four_to_six_plain_steps() -> None:
    assert 4 <= len(lesson_steps.STEPS) <= 6
    for step in lesson_steps.STEPS:
        for jargon in ("(fails:", "D_i", "ε_i"):
            assert jargon not in step.text
        assert step.show_me.camera in camera.PRESETS


def test_every_step_builds_valid_scenarios_that_differ_only_in_gains() -> None:
    for step in lesson_steps.STEPS:
        scenarios = step_scenarios(step, 2)
        assert all(isinstance(s, Scenario) for s in scenarios)
        a, b = (s.model_dump(mode="json") for s in scenarios)
        for d in (a, b):
            for u in d["uavs"]:
                u.pop("alpha"), u.pop("beta")
            d.pop("name"), d.pop("description")
        assert a == b


def test_lesson_steps_change_what_they_say() -> None:
    by_title = {s.title.split(". ", 1)[1]: step_scenarios(s, 2) for s in lesson_steps.STEPS}
    cut = by_title["What breaks it: a broken graph"][1]
    assert (1, 2) not in {tuple(e) for e in cut.position_edges}
    assert not certify(cut).position_graph_connected
    linear = by_title["What breaks it: an uncapped push"][0]
    assert linear.controller.sigma.kind == "linear"
    spread = by_title["News travels along the graph"][1]
    assert spread.uavs[4].initial is None and spread.uavs[0].initial is not None


def test_the_tradeoff_curve_and_dots_wait_for_the_compiled_whole_runs_on_a_first_start(
    monkeypatch,
):
    import threading

    from formation_playground.app.session import tradeoff
    from formation_playground.engine import execution

    compiled = execution.COMPILED
    runs_on: list[tuple[bool, bool, bool]] = []  # per curve run: DOP853, RKMK4, links compiled?

    def run_point(scenario: Scenario, certificate: object = None) -> tradeoff.Point:
        k = execution.kernels()
        runs_on.append((k.dop853_run is compiled.dop853_run, k.rkmk4_run is compiled.rkmk4_run,
                        k.hybrid_run is compiled.hybrid_run))  # fmt: skip
        return tradeoff.Point(1.0, 1.0, "ok", 0.1, 1.0, 2.0)

    monkeypatch.setattr(tradeoff, "run_point", run_point)
    done = threading.Event()
    execution.plain_until(done)  # as serve does while numba compiles in a child process
    service = tradeoff.TradeoffService(gains=(0.5, 2.0), name="test-tradeoff")
    ideal: list[tradeoff.Curve] = []
    rk4: list[tradeoff.Curve] = []
    links: list[tradeoff.Curve] = []
    dots: list[tradeoff.Point] = []
    try:
        # a fleet's dot (a point: one run of its own setting), and the curve
        dot = support.with_changes(load_preset("paper-social"), name="a-dot-not-in-the-cache")
        service.request_point(dot, object(), dots.append)
        service.request_curve(load_preset("paper-social"), object(), ideal.append)
        execution.compiled_for(execution.STEPPING)  # the child's first stage
        time.sleep(1.0)
        assert runs_on == [] and ideal == [] and dots == []  # nothing run as plain Python
        execution.compiled_for(execution.ADAPTIVE_RUNS)  # the second: both start
        support.wait_until(lambda: ideal, "the curve once DOP853's runs are compiled", 60)
        assert len(dots) == 1  # the dot first, then the curve's two runs
        assert runs_on == [(True, False, False)] * 3 and len(ideal[0].points) == 2
        # RKMK4's whole runs, and the closed loop with messages, come with the last stage.
        fixed = support.with_changes(load_preset("paper-social"), integrator={"method": "rk4"})
        service.request_curve(fixed, object(), rk4.append)
        service.request_curve(load_preset("range-wander"), object(), links.append)
        time.sleep(1.0)
        assert rk4 == [] and links == [] and len(runs_on) == 3
        done.set()
        support.wait_until(lambda: rk4 and links, "both curves once everything is compiled", 60)
        assert runs_on[3:] == [(True, True, True)] * 4
    finally:
        execution.plain_until(None)
        service.close()


def test_closing_the_tradeoff_service_waits_for_the_run_in_progress(monkeypatch):
    """A process that exits while the service's (daemon) thread is inside pydantic-core aborts
    ("FATAL: exception not rethrown"): close() returns only once the thread has ended."""
    import threading

    from formation_playground.app.session import tradeoff

    started, finished = threading.Event(), threading.Event()

    def run_point(scenario: Scenario, certificate: object = None) -> tradeoff.Point:
        started.set()
        time.sleep(0.5)  # a run in progress (it builds and validates scenarios)
        finished.set()
        return tradeoff.Point(1.0, 1.0, "ok", 0.1, 1.0, 2.0)

    monkeypatch.setattr(tradeoff, "run_point", run_point)
    service = tradeoff.TradeoffService(gains=(0.5, 2.0), name="test-tradeoff")
    unique = support.with_changes(load_preset("paper-social"), name="not-in-the-point-cache")
    service.request_point(unique, object(), lambda point: None)
    assert started.wait(30)
    service.close()
    assert finished.is_set() and not service._thread.is_alive()


def test_long_plot_windows_are_thinned_to_what_a_chart_can_show() -> None:
    from formation_playground.app.panels.plots import MAX_POINTS, thinned

    for length in (0, 1, 2, MAX_POINTS, MAX_POINTS + 1, 2402):
        keep = thinned(length)
        assert len(keep) <= MAX_POINTS
        assert len(keep) == min(length, MAX_POINTS) or length > MAX_POINTS
        if length:
            assert keep[0] == 0 and keep[-1] == length - 1  # the newest sample is always shown
            steps = np.diff(keep)
            assert np.all(steps > 0) and len(set(steps[:-1].tolist())) <= 1  # evenly strided
    assert len(thinned(2402)) > MAX_POINTS // 2  # thinned, not starved


def test_departure_lines_start_at_the_ghost_and_scale_the_departure() -> None:
    snap = _snap(5)
    ghost = snap.reference_position
    uav = ghost + np.array([[0.1, -0.2, 0.05]] * 5)  # a known departure of every UAV
    moved = type(snap)(**{**snap.__dict__, "position": uav})
    true = scene.departure_lines(moved, 1.0)
    assert np.allclose(true[:, 0], ghost) and np.allclose(true[:, 1], uav)
    tripled = scene.departure_lines(moved, 3.0)
    assert np.allclose(tripled[:, 1] - tripled[:, 0], [0.3, -0.6, 0.15])


def test_a_scaled_departure_line_is_said_in_the_title() -> None:
    assert scene.departure_caption(scene.ViewOptions()) == ""
    assert scene.departure_caption(scene.ViewOptions(departure_scale=3.0)) == (
        " · lines to ghosts ×3"
    )
    hidden = scene.ViewOptions(departure_scale=3.0, ghost_lines=False)
    assert scene.departure_caption(hidden) == ""  # no lines, nothing to say of them
