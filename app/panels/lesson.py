"""The Lesson folder: each step of :mod:`.lesson` as a paragraph and a *Show me* button.

*Show me* builds one scenario per fleet (the step's preset and changes, each fleet's gains),
hands them to the session (which resets and runs, stopping at the preset's duration so the
transient can be replayed), and asks the view for the step's camera on their first frame.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import viser

from formation_playground import GainChange, Scenario, load_preset

from ..session.session import Session
from ..session.validation import validate
from .lesson_steps import STEPS, Step, apply_changes
from .run import speed_label

INTRO = (
    "Six short steps. Each **Show me** restarts both fleets on the same clock; the run stops "
    "at the end of the preset (30 s) and **Replay** (under *Run*) plays it again. Watch the "
    "line from each pale ghost (a UAV's own reference) to its UAV: it is drawn three times "
    "the true distance (*View* → *Lines drawn*), and the labels give the true one."
)


def slow_motion_note(speed: float) -> str:
    """What the lesson says of a step played slower or faster than real time."""
    if speed == 1.0:
        return ""
    slow = " (slow motion)" if speed < 1.0 else ""
    return f" · played at **{speed_label(speed)}** speed{slow}"


def step_scenarios(step: Step, fleets: int) -> list[Scenario]:
    """One validated scenario per fleet for ``step`` (the fleets differ only in α, β)."""
    show = step.show_me
    changed = validate(apply_changes(load_preset(show.preset).model_dump(mode="json"), show))
    out = []
    for k in range(fleets):
        alpha, beta = show.gains[min(k, len(show.gains) - 1)]
        out.append(GainChange(alpha=alpha, beta=beta).apply(changed))
    return out


class LessonPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        session: Session,
        on_camera: Callable[[str, Any], None],
        on_show: Callable[[Step], None] = lambda step: None,
    ) -> None:
        self.gui, self.session = gui, session
        self.on_camera, self.on_show = on_camera, on_show
        self.buttons: list[viser.GuiButtonHandle] = []
        self.shown: Step | None = None
        with gui.add_folder("Lesson", expand_by_default=True):
            gui.add_markdown(INTRO)
            for step in STEPS:
                gui.add_markdown(f"**{step.title}**\n\n{step.text}")
                button = gui.add_button(f"Show me: {step.title.split('. ', 1)[1]}")
                button.on_click(lambda event, step=step: self._show(step, event))
                self.buttons.append(button)
            self.note = gui.add_markdown("")

    def _show(self, step: Step, event: Any) -> None:
        try:
            scenarios = step_scenarios(step, self.session.fleet_count)
        except Exception as exc:  # a broken step must say so, never kill the panel
            self.note.content = f"⚠ {type(exc).__name__}: {exc}"
            return
        # the camera first: it waits for these scenarios, which may load at once
        self.on_camera(step.show_me.camera, getattr(event, "client", None))
        self.session.set_stop_at_end(True)
        self.session.set_speed(step.show_me.speed)
        self.session.load_fleets(scenarios, origin=load_preset(step.show_me.preset))
        self.shown = step
        self.note.content = f"Showing **{step.title}**" + slow_motion_note(step.show_me.speed)
        self.on_show(step)
