"""The View folder: camera presets, framing the fleet, following the formation, and what the
scene draws (body size, ghosts, lines to them, trails, thrust arrows, labels, graph edges)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import viser

from ..scene.camera import PRESETS
from ..scene.scene import BODY_SIZE, ViewOptions
from .controls import Controls, Received

BODY_SIZE_RANGE = (0.1, 1.5, 0.05)
#: Compare mode draws small bodies: a body much wider than the departures it should show
#: hides them (the paper's social UAV 1 leaves its reference by 0.16 m).
COMPARE_BODY_SIZE = 0.22
#: How long the line from each ghost is drawn, against the UAV's true departure: the lesson's
#: departures are centimetres (the social UAV 1 leaves its ghost by 0.16 m, the selfish one by
#: millimetres), too small on a projector; the fleet's title says when they are scaled.
DEPARTURE_SCALES = {"true length": 1.0, "×3": 3.0, "×10": 10.0}
COMPARE_DEPARTURE_SCALE = "×3"


class ViewPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        controls: Controls,
        compare: bool,
        *,
        on_view: Callable[[ViewOptions, bool], None],
        on_camera: Callable[[str, Any], None],
        on_frame_fleet: Callable[[Any], None],
    ) -> None:
        """``on_view(options, follow)``: what the scene draws changed; ``on_camera(preset,
        client)``: a camera preset for the clicking tab; ``on_frame_fleet(client)``."""
        self.controls, self.on_view, self.on_camera = controls, on_view, on_camera
        with gui.add_folder("View", expand_by_default=compare):
            self.camera_buttons = gui.add_button_group("Camera", tuple(PRESETS))
            self.frame_button = gui.add_button("Frame the fleet")
            self.follow = gui.add_checkbox("Camera follows formation", True)
            self.body_size = gui.add_slider(
                "Body size (m)", *BODY_SIZE_RANGE, COMPARE_BODY_SIZE if compare else BODY_SIZE
            )
            self.show_ghost_lines = gui.add_checkbox("Line from UAV to its ghost", True)
            self.departure_scale = gui.add_dropdown(
                "Lines drawn", tuple(DEPARTURE_SCALES),
                initial_value=COMPARE_DEPARTURE_SCALE if compare else "true length",
            )  # fmt: skip
            self.show_trails = gui.add_checkbox("Trails (formation frame)", True)
            self.show_thrust = gui.add_checkbox("Thrust arrows", False)
            self.show_ghosts = gui.add_checkbox("Reference ghosts", True)
            self.show_labels = gui.add_checkbox("Labels", True)
            self.show_edges = gui.add_checkbox("Graph edges", True)
        h = controls.handler
        for w in (
            self.follow, self.body_size, self.show_ghost_lines, self.departure_scale,
            self.show_trails,
            self.show_thrust, self.show_ghosts, self.show_labels, self.show_edges,
        ):  # fmt: skip
            w.on_update(h(lambda e: self._changed()))
        self.camera_buttons.on_click(h(self._on_camera_button))
        self.frame_button.on_click(h(lambda e: on_frame_fleet(e.client)))

    def options(self) -> ViewOptions:
        return ViewOptions(
            trails=self.show_trails.value,
            thrust_arrows=self.show_thrust.value,
            labels=self.show_labels.value,
            ghosts=self.show_ghosts.value,
            edges=self.show_edges.value,
            ghost_lines=self.show_ghost_lines.value,
            departure_scale=DEPARTURE_SCALES[self.departure_scale.value],
            body_size=float(self.body_size.value),
        )

    def _changed(self) -> None:
        self.on_view(self.options(), self.follow.value)

    def _on_camera_button(self, received: Received) -> None:
        preset = PRESETS[received.value]
        self.controls.show(self.follow, preset.follow)
        self._changed()
        self.on_camera(preset.name, received.client)
