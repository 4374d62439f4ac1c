"""What names a fleet and a preset in the page follows the session's settings: a real
Playground in compare mode (the lesson) driven by a protocol tab; the assertions read viser's
handles in-process (the scene's fleet titles, the Fleet and Preset dropdowns, the guarantee
panel)."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from protocol_client import ProtocolClient

import support
from formation_playground import GainChange, load_preset, preset_names
from formation_playground.app.scene.scene import departure_caption
from formation_playground.app.server.playground import Playground
from formation_playground.app.session.fleets import (
    COMPARE_FLEETS,
    LINKS_COMPARE_FLEETS,
    SINGLE_FLEET,
    fleet_title,
)
from formation_playground.app.tab.view import SessionView

TIMEOUT = 150.0


def wait_until(condition: Callable[[], object], what: str, timeout: float = TIMEOUT) -> object:
    return support.wait_until(condition, what, timeout)


@pytest.fixture
def lesson() -> Iterator[tuple[ProtocolClient, SessionView]]:
    pg = Playground(load_preset("paper-social"), port=0, compare=True)
    try:
        client, view = support.open_tab(pg, TIMEOUT)
        wait_until(view.session.settled, "the tab's first edits applied")
        yield client, view  # type: ignore[misc]
        client.close()  # type: ignore[attr-defined]
    finally:
        pg.close()


def names(view: SessionView, fleet: int) -> dict[str, object]:
    """Where the page names fleet ``fleet``: its title in the scene, its option in the Fleet
    dropdown, and the guarantee panel's text."""
    label = view.scenes[fleet].title_label
    assert label is not None and view.panel.gains.fleet_choice is not None
    return {
        "scene": label.text,
        "fleet option": view.panel.gains.fleet_choice.options[fleet],
        "guarantee": view.panel.guarantee.guarantee_md.content,
    }


def assert_named(view: SessionView, fleet: int, title: str) -> None:
    """Fleet ``fleet`` is called ``title`` in the scene, the Fleet dropdown and the guarantee
    panel's verdict line."""

    def named() -> bool:
        now = names(view, fleet)
        return (
            # the scene's title may add how its departure lines are drawn (scene.departure_caption)
            now["scene"] == title + departure_caption(view.scenes[fleet].options)
            and now["fleet option"] == title
            and f"- **{title}**: " in str(now["guarantee"])
        )

    wait_until(named, f"fleet {fleet} named {title!r} (now {names(view, fleet)})")


def test_a_gain_slider_renames_the_fleet_everywhere(
    lesson: tuple[ProtocolClient, SessionView],
) -> None:
    client, view = lesson
    gains = view.panel.gains
    assert gains.fleet_choice is not None
    assert_named(view, 0, "non-social: α = β = 3")
    assert_named(view, 1, "social: α = β = 1/3")
    client.set_value(gains.fleet_choice, gains.fleet_choice.options[1])
    wait_until(lambda: view.panel.fleet == 1, "the social fleet chosen")
    client.set_value(gains.alpha_all, 1.5)
    client.set_value(gains.beta_all, 2.0)
    wait_until(lambda: view.session.gains(1) == (1.5, 2.0), "the new gains in the simulation")
    assert_named(view, 1, "social: α = 1.5, β = 2")
    assert gains.fleet_choice.value == "social: α = 1.5, β = 2"  # still the chosen fleet
    text = view.panel.guarantee.guarantee_md.content
    assert "Details for *social: α = 1.5, β = 2*" in text and "1/3" not in text
    assert_named(view, 0, "non-social: α = β = 3")  # the other fleet kept its gains
    # The renamed option still chooses its fleet.
    client.set_value(gains.fleet_choice, gains.fleet_choice.options[0])
    wait_until(lambda: view.panel.fleet == 0, "the non-social fleet chosen")
    client.set_value(gains.fleet_choice, "social: α = 1.5, β = 2")
    wait_until(lambda: view.panel.fleet == 1, "the social fleet chosen by its new name")


def test_lesson_step_2_renames_the_red_fleet(
    lesson: tuple[ProtocolClient, SessionView],
) -> None:
    client, view = lesson
    assert view.lesson is not None
    client.click(view.lesson.buttons[1])  # "Show me: The trade-off curve"
    wait_until(lambda: view.session.gains(1) == (1.0, 1.0), "the red fleet at α = β = 1")
    assert_named(view, 1, "social: α = β = 1")
    assert_named(view, 0, "non-social: α = β = 3")
    client.click(view.lesson.buttons[0])  # step 1 puts the paper's gains back
    assert_named(view, 1, "social: α = β = 1/3")


def test_the_preset_dropdown_says_whether_the_settings_are_the_presets(
    lesson: tuple[ProtocolClient, SessionView],
) -> None:
    client, view = lesson
    run, session = view.panel.run, view.session

    def shows(text: str) -> None:
        """The Preset dropdown shows ``text`` and offers the presets, and besides them only
        ``text`` when it is not one of them (the edited mark)."""
        extra = set() if text in preset_names() else {text}

        def shown() -> bool:
            return run.preset.value == text and set(run.preset.options) - presets == extra

        wait_until(shown, f"Preset {text!r} (now {run.preset.value!r} of {run.preset.options})")
        assert presets <= set(run.preset.options)

    presets = set(preset_names())

    shows("paper-social")  # a fresh lesson: its fleets' gains are the lesson's, not edits
    client.set_value(run.preset, "figure-eight")
    wait_until(lambda: session.fleet_origin(1).name == "figure-eight", "figure-eight loaded")
    wait_until(session.settled, "both fleets' loads applied and shown")
    shows("figure-eight")
    # A waypoint moved: edited.
    first = session.scenario.formation.waypoints[1]  # type: ignore[union-attr]
    moved = (first[0] + 1.0, first[1], first[2])
    client.set_value(view.panel.route.waypoints[1], moved)
    wait_until(
        lambda: tuple(session.scenario.formation.waypoints[1]) == moved,  # type: ignore[union-attr]
        "the waypoint moved",
    )
    shows("figure-eight-edited")  # the plain preset stays there to choose
    # The preset chosen again: plain.
    client.set_value(run.preset, "figure-eight")
    wait_until(
        lambda: tuple(session.scenario.formation.waypoints[1]) == tuple(first),  # type: ignore[union-attr]
        "the preset's waypoint back",
    )
    wait_until(session.settled, "both fleets' loads applied and shown")
    shows("figure-eight")
    # A gain changed: edited.
    client.set_value(view.panel.gains.alpha_all, 2.0)
    wait_until(lambda: session.gains(0)[0] == 2.0, "α of the non-social fleet")
    shows("figure-eight-edited")


def test_a_fleet_is_named_by_the_gains_its_scenario_has() -> None:
    social = load_preset("paper-social")  # every UAV at α = β = 1/3
    spec = COMPARE_FLEETS[1]
    assert fleet_title(spec) == "social: α = β = 1/3"  # the gains it starts with
    assert fleet_title(spec, social) == "social: α = β = 1/3"
    assert fleet_title(spec, GainChange(alpha=1.0, beta=1.0).apply(social)) == "social: α = β = 1"
    assert fleet_title(spec, GainChange(alpha=0.1, beta=2.5).apply(social)) == (
        "social: α = 0.1, β = 2.5"
    )
    # UAV 1 at α = 3, β = 2, the others at 1/3: the means, (3 + 4/3)/5 and (2 + 4/3)/5.
    one = GainChange(uav=0, alpha=3.0, beta=2.0).apply(social)
    assert fleet_title(spec, one) == "social: mean α = 0.867, β = 0.667"
    # A fleet whose spec does not set the gains is not named by them.
    assert fleet_title(LINKS_COMPARE_FLEETS[0], one) == LINKS_COMPARE_FLEETS[0].title
    assert fleet_title(SINGLE_FLEET, one) == ""
