"""The Disturb folder: kick the selected UAV, or drag it with a gizmo in the scene."""

from __future__ import annotations

from collections.abc import Callable

import viser

from ..session.session import Session
from . import inputs
from .controls import Controls

#: The largest kick per axis, m (the server refuses more, whatever the page sends).
KICK_LIMIT = 20.0


class DisturbPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        session: Session,
        controls: Controls,
        *,
        selected_uav: Callable[[], int],
        on_drag_toggle: Callable[[bool], None],
    ) -> None:
        with gui.add_folder("Disturb"):
            gui.add_markdown("Acts on the **Selected UAV** (Gains).")
            self.kick_vector = gui.add_vector3(
                "Kick (m, NED)", (0.0, 3.0, 0.0), min=(-KICK_LIMIT,) * 3, max=(KICK_LIMIT,) * 3,
                step=0.5,
            )  # fmt: skip
            self.kick_button = gui.add_button("Kick")
            self.drag = gui.add_checkbox("Drag gizmo on selected UAV", False)
        self.kick_button.on_click(
            controls.handler(
                lambda e: session.kick(
                    selected_uav(), inputs.kick_vector(self.kick_vector.value, KICK_LIMIT)
                )
            )
        )
        self.drag.on_update(controls.handler(lambda e: on_drag_toggle(e.value)))
