"""Wires one Session to what a tab shows: control panel, plots, 3D scene, cameras, drag gizmo.

In the default mode every tab gets its own SessionView on its own ``client.gui`` and
``client.scene``; with ``--shared`` one SessionView lives on ``server.gui``/``server.scene``
and follows every connected camera.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable
from contextlib import AbstractContextManager
from typing import Any

import numpy as np
import viser

from formation_playground import Certificate, Scenario

from .gui import ControlPanel
from .plots import PlotPanel
from .scene import FormationScene, ViewOptions
from .session import Hooks, Session
from .snapshot import Snapshot

#: Where a new camera sits relative to the formation (NED: -z is up): behind, left, above.
CAMERA_OFFSET = np.array([-6.0, -5.0, -4.5])


class SessionView:
    def __init__(
        self,
        session: Session,
        gui: viser.GuiApi,
        scene: viser.SceneApi,
        cameras: Callable[[], list[viser.CameraHandle]],
        atomic: Callable[[], AbstractContextManager[None]] | None = None,
    ) -> None:
        self.session = session
        self.cameras = cameras
        self.follow = True
        self._last_centroid: np.ndarray | None = None
        self._dragging = False
        self._lock = threading.Lock()
        self.scene = FormationScene(scene, atomic=atomic)
        self.panel = ControlPanel(
            gui, session, on_view=self._on_view, on_drag_toggle=self._on_drag_toggle
        )
        self.plots = PlotPanel(gui, session.scenario.n, folder=self.panel.plots_folder)
        self.plots.set_epsilon(session.certificate.epsilon)
        self.gizmo = scene.add_transform_controls(
            "/world/drag", scale=0.9, disable_rotations=True, depth_test=False, visible=False
        )
        self.gizmo.on_update(self._on_gizmo)
        session.hooks = Hooks(
            on_frame=self._on_frame,
            on_plot=self.plots.update,
            on_status=self.panel.show_status,
            on_scenario=self._on_scenario,
            on_rejected=self.panel.on_rejected,
        )

    # ---- hooks from the session --------------------------------------------------------------
    def _on_frame(self, snap: Snapshot) -> None:
        self.scene.render(snap)
        if self.gizmo.visible and not self._dragging:
            i = self.panel.selected_uav()
            if i < snap.n:
                self.gizmo.position = snap.position[i]
        self._last_centroid = snap.position.mean(axis=0)

    def _on_scenario(self, scenario: Scenario, certificate: Certificate, reset: bool) -> None:
        self.plots.set_epsilon(certificate.epsilon)
        self.panel.on_scenario(scenario, certificate, reset)

    # ---- GUI-side events ---------------------------------------------------------------------
    def _on_view(self, options: ViewOptions, follow: bool) -> None:
        self.scene.set_options(options)
        self.scene.set_follow(follow)

    def _on_drag_toggle(self, enabled: bool) -> None:
        self.gizmo.visible = enabled
        if not enabled:
            self._dragging = False
            self.session.release()

    def _on_gizmo(self, event: Any) -> None:
        phase = getattr(event, "phase", "update")
        if phase == "start":
            self._dragging = True
        position = np.asarray(event.target.position, dtype=float)
        if phase == "end":
            self._dragging = False
            self.session.release()
            return
        self.session.hold(self.panel.selected_uav(), position)

    def place_camera(self, camera: viser.CameraHandle) -> None:
        """Point a newly connected camera at the formation (at the origin while following)."""
        centroid = np.zeros(3)
        if not self.scene.follow and self._last_centroid is not None:
            centroid = self._last_centroid
        with contextlib.suppress(Exception):
            camera.position = centroid + CAMERA_OFFSET
            camera.look_at = centroid
