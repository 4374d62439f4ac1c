"""The Run folder: the status line, messages, the preset, Pause/Resume/Step/Reset/Replay, the
speed and whether the run stops at its end."""

from __future__ import annotations

import viser

from formation_playground import Scenario, load_preset, preset_names

from ..session.clock import SPEEDS, Status, reset_label
from ..session.provenance import edited_name
from ..session.session import Session
from .controls import Controls, Received

SPEED_LABELS = {
    "1/8×": 0.125,
    "1/4×": 0.25,
    "1/2×": 0.5,
    "1×": 1.0,
    "2×": 2.0,
    "4×": 4.0,
    "8×": 8.0,
}
assert tuple(SPEED_LABELS.values()) == SPEEDS


def speed_label(speed: float) -> str:
    """The Speed dropdown's option for ``speed`` (one of SPEEDS)."""
    return next(name for name, value in SPEED_LABELS.items() if value == speed)


class RunPanel:
    def __init__(
        self, gui: viser.GuiApi, session: Session, controls: Controls, scenario: Scenario
    ) -> None:
        self.session, self.controls = session, controls
        compare = session.compare
        with gui.add_folder("Run"):
            self.status_md = gui.add_markdown("starting…")
            self.message_md = gui.add_markdown("")
            names = list(preset_names())
            if scenario.name not in names:
                names.insert(0, scenario.name)
            #: What the dropdown offers while the settings are a preset's (or the file's).
            self.names = tuple(names)
            self.preset = gui.add_dropdown("Preset", self.names, initial_value=scenario.name)
            self.pause_button = gui.add_button("Pause")
            self.resume_button = gui.add_button("Resume")
            self.step_button = gui.add_button("Step")
            self.reset_button = gui.add_button(reset_label(2 if compare else 1))
            self.replay_button = gui.add_button("Replay")
            self.speed = gui.add_dropdown("Speed", tuple(SPEED_LABELS), initial_value="1×")
            self.stop_at_end = gui.add_checkbox(
                f"Stop at the end ({scenario.duration:g} s), then Replay", compare
            )
        h = controls.handler
        self.preset.on_update(h(self._on_preset))
        self.replay_button.on_click(h(lambda e: session.replay()))
        self.stop_at_end.on_update(h(lambda e: session.set_stop_at_end(e.value)))
        self.pause_button.on_click(h(lambda e: session.pause()))
        self.resume_button.on_click(h(lambda e: session.resume()))
        self.step_button.on_click(h(lambda e: session.step_once()))
        self.reset_button.on_click(h(lambda e: session.reset()))
        self.speed.on_update(h(lambda e: session.set_speed(SPEED_LABELS[e.value])))

    def _on_preset(self, received: Received) -> None:
        name = received.value
        if name in preset_names():
            self.show_message(f"loading preset {name}…")
            self.session.load(load_preset(name))

    def show_preset(self, name: str) -> None:
        """Show ``name`` (Session.preset_name: the preset, marked edited while the settings
        differ from it). An edited name is offered next to its preset, so that choosing the
        preset loads it again. The value is always one of the options: viser would set a
        value that is not to the first option."""
        if name in self.names:
            options = self.names
        else:
            plain = next((p for p in self.names if edited_name(p) == name), None)
            at = self.names.index(plain) + 1 if plain is not None else 0
            options = (*self.names[:at], name, *self.names[at:])
        if options == tuple(self.preset.options):
            self.controls.show(self.preset, name)
        elif name in self.preset.options:
            self.controls.show(self.preset, name)
            self.preset.options = options
        else:
            self.preset.options = options
            self.controls.show(self.preset, name)

    def show_message(self, text: str) -> None:
        if self.message_md.content != text:
            self.message_md.content = text

    def show_rejected(self, message: str) -> None:
        self.show_message(
            "⚠ **Rejected, the simulation keeps the previous settings:**\n\n```\n"
            + message
            + "\n```"
        )

    def show_status(self, status: Status) -> None:
        text = status.text()
        if status.diverged:
            text = f"**{text}**"
        self.status_md.content = text
