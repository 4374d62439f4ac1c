"""Wires one Session to what a tab shows: lesson, control panel, plots, trade-off curve, the
3D scene of each fleet, camera presets and the drag gizmo.

In the default mode every tab gets its own SessionView on its own ``client.gui`` and
``client.scene``; with ``--shared`` one SessionView lives on ``server.gui``/``server.scene``
and follows every connected camera.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager
from typing import Any

import numpy as np
import viser

from formation_playground import Certificate, Scenario

from .. import viser_adapter
from ..panels import guarantee, inputs
from ..panels.control_panel import ControlPanel
from ..panels.lesson import LessonPanel
from ..panels.lesson_steps import Step
from ..panels.plots import PlotPanel
from ..panels.run import speed_label
from ..panels.tradeoff import TradeoffPanel
from ..panels.view import COMPARE_BODY_SIZE, COMPARE_DEPARTURE_SCALE, DEPARTURE_SCALES
from ..scene import camera as cameras_math
from ..scene.scene import FormationScene, SceneRoot, ViewOptions
from ..session.fleets import COMPARE_FLEETS
from ..session.session import Hooks, Session
from ..session.snapshot import Snapshot
from ..session.tradeoff import FleetTradeoff, TradeoffService
from .reader import TabReader
from .visibility import TabVisibility

#: Canvas aspect assumed until a client reports its own (the lesson's 1600 × 1000).
DEFAULT_ASPECT = 1.6
#: Viser's camera keys (arrows) also fire while a GUI slider has focus: the camera listens on
#: ``document``. React handles the key at its root (inside <body>), so stopping the event on
#: <body> keeps the slider working and the camera still.
SLIDER_KEYS_JS = """
if (!window.__formationPlaygroundKeys) {
  window.__formationPlaygroundKeys = true;
  const arrows = new Set(["ArrowUp", "ArrowDown", "ArrowLeft", "ArrowRight"]);
  const widgets = '[role="slider"], [role="combobox"], [role="listbox"], [role="option"],'
    + ' [role="radiogroup"], [role="radio"], input, textarea, select, button';
  const stop = (event) => {
    if (!arrows.has(event.key) && !arrows.has(event.code)) return;
    const target = event.target;
    if (target && target.closest && target.closest(widgets)) event.stopPropagation();
  };
  document.body.addEventListener("keydown", stop);
  document.body.addEventListener("keyup", stop);
}
"""


def inject_slider_keys_fix(gui: viser.GuiApi) -> None:
    viser_adapter.run_javascript(gui, SLIDER_KEYS_JS)


class SessionView:
    def __init__(
        self,
        session: Session,
        gui: viser.GuiApi,
        scene: viser.SceneApi,
        cameras: Callable[[], list[viser.CameraHandle]],
        atomic: Callable[[], AbstractContextManager[None]] | None = None,
        message_buffer: Any = None,
        tradeoff: TradeoffService | None = None,
    ) -> None:
        self.session = session
        self.cameras = cameras
        self.atomic = atomic or contextlib.nullcontext
        self.compare = session.compare
        self._message_buffer = message_buffer
        #: Frames and plots go out only once the tab has read the last ones.
        self.reader = TabReader(message_buffer)
        self._detached = False
        self._render_lock = threading.RLock()
        self._last: tuple[Snapshot, ...] = ()
        self._initial: tuple[Snapshot, ...] = ()  # the fleets at t = 0 of the current run
        self._pending_camera: tuple[str, Any] | None = None
        #: Fleets whose new scenario the pending camera waits for (a lesson step's).
        self._camera_waits_for: set[int] = set()
        #: The UAV count the camera was last framed for (None: no frame yet).
        self._framed_n: int | None = None
        self._dragging = False
        self.camera_preset = "broadside" if self.compare else "follow"
        options = (
            ViewOptions(body_size=COMPARE_BODY_SIZE,
                        departure_scale=DEPARTURE_SCALES[COMPARE_DEPARTURE_SCALE])
            if self.compare
            else ViewOptions()
        )  # fmt: skip
        self.root = SceneRoot(scene)
        self.scenes = [
            FormationScene(
                scene, atomic=atomic, options=options, root=f"/world/fleet{k}",
                title=session.fleet_title(k), offset=spec.offset,
                color=spec.color if self.compare else None,
            )
            for k, spec in enumerate(session.specs)
        ]  # fmt: skip
        self.scene = self.scenes[0]
        inject_slider_keys_fix(gui)
        self.lesson: LessonPanel | None = None

        def lesson_first() -> None:
            if self.compare and tuple(session.specs) == COMPARE_FLEETS:  # the lesson's fleets
                self.lesson = LessonPanel(
                    gui, session, self.apply_camera_after_load, self._on_lesson
                )

        self.panel = ControlPanel(
            gui, session, on_view=self._on_view, on_drag_toggle=self._on_drag_toggle,
            on_camera=self.apply_camera, on_frame_fleet=self.frame_fleet, before_run=lesson_first,
        )  # fmt: skip
        fleets = session.specs if self.compare else ()
        self.plots = PlotPanel(gui, session.scenario.n, folder=self.panel.plots_folder,
                               fleets=fleets, atomic=atomic)  # fmt: skip
        for k in range(session.fleet_count):
            self.plots.set_epsilon(session.fleet_certificate(k).epsilon, k)
        self.tradeoff = TradeoffPanel(gui, session.specs, self.panel.tradeoff_folder)
        self._own_service = tradeoff is None
        self.tradeoff_service = tradeoff or TradeoffService()
        self.tradeoff_worker = FleetTradeoff(
            self.tradeoff_service, session.fleet_count, self._on_curve, self._on_dots,
            self._on_no_curve,
        )  # fmt: skip
        for k in range(session.fleet_count):
            self.tradeoff_worker.request(k, session.fleet_scenario(k))
        self.gizmo = scene.add_transform_controls(
            "/world/drag", scale=0.9, disable_rotations=True, depth_test=False, visible=False
        )
        self.gizmo.on_update(self._on_gizmo)
        session.hooks = Hooks(
            on_frame=self._guard(self._marked(self._on_frame)),
            on_plot=self._guard(self._marked(self.plots.update)),
            on_status=self._guard(self.panel.show_status),
            on_scenario=self._guard(self._on_scenario),
            on_rejected=self._guard(self.panel.on_rejected),
            frame_wanted=self.wants_frame,
            tab_hidden=lambda: self.hidden,
        )
        # A tab of its own (not the shared scene): it says when it goes to the background.
        self.hidden = False
        if message_buffer is not None:
            self.visibility = TabVisibility(gui, self._on_visibility)

    def _on_visibility(self, hidden: bool) -> None:
        self.hidden = hidden

    def wants_frame(self) -> bool:
        return not self._detached and self.reader.caught_up()

    def _marked(self, hook: Callable[..., None]) -> Callable[..., None]:
        def run(*args: Any) -> None:
            hook(*args)
            self.reader.mark()

        return run

    # ---- lifetime ----------------------------------------------------------------------------
    def _guard(self, hook: Callable[..., None]) -> Callable[..., None]:
        """A hook that does nothing once the view is detached (its tab closed)."""

        def run(*args: Any) -> None:
            with self._render_lock, self._dead_writes_ok():
                if not self._detached:
                    hook(*args)

        return run

    @contextlib.contextmanager
    def _dead_writes_ok(self) -> Iterator[None]:
        # A frame already on its way when the tab closes is harmless: it is dropped. Viser
        # warns about any write to a closed connection; this one is expected, so say so.
        if self._message_buffer is None:
            yield
            return
        with viser_adapter.dead_writes_ok(self._message_buffer):
            yield

    def detach(self) -> None:
        """Stop drawing (the tab closed); call before closing the session."""
        with self._render_lock:
            self._detached = True
        self.panel.close()
        self.tradeoff_worker.close()
        if self._own_service:
            self.tradeoff_service.close()

    def close(self) -> None:
        self.detach()
        self.session.close()

    # ---- hooks from the session --------------------------------------------------------------
    def _on_frame(self, snaps: tuple[Snapshot, ...]) -> None:
        selected = self.panel.selected_uav()
        # One atomic group: the frame goes to the tab as one window, with one wake-up of
        # viser's event loop (each wake-up costs it a loop turn, and forty tabs make many).
        with self.atomic():
            self.root.track(snaps[0])
            for scene, snap in zip(self.scenes, snaps, strict=True):
                scene.set_selected(selected)
                scene.render(snap, self.root.shift)
            if self.gizmo.visible and not self._dragging:
                if selected < snaps[0].n:
                    self.gizmo.position = snaps[0].position[selected] + self.scenes[0].offset
            shown = snaps[min(self.panel.fleet, len(snaps) - 1)]
            self.panel.show_links(shown.link_states, shown.graph_connected)
        self._last = snaps
        if snaps[0].t == 0.0:
            self._initial = snaps
            if self._pending_camera is not None and not self._camera_waits_for:
                preset, client = self._pending_camera
                self._pending_camera = None
                self.apply_camera(preset, client)
            elif not self.compare and snaps[0].n != self._framed_n:
                # the tab's first frame or a new UAV count: a fleet larger than the chase
                # view is framed, and a new count is framed whatever its size (fifty UAVs ran
                # off the chase view; five after fifty were a speck)
                first = self._framed_n is None
                self._framed_n = snaps[0].n
                preset = self._large_fleet_view(snaps)
                if preset is not None or not first:
                    self.apply_camera(preset or self.camera_preset)

    def _on_scenario(
        self, fleet: int, scenario: Scenario, certificate: Certificate, reset: bool
    ) -> None:
        if reset:
            self._camera_waits_for.discard(fleet)
        self.plots.set_epsilon(certificate.epsilon, fleet)
        # The names that state the settings follow them: the fleet's title (its gains) in
        # the scene and, in on_scenario, the Fleet and Preset dropdowns and the guarantee.
        with self.atomic():
            self.scenes[fleet].set_title(self.session.fleet_title(fleet))
            self.panel.on_scenario(fleet, scenario, certificate, reset)
        self.tradeoff_worker.request(fleet, scenario, certificate)

    # The picture is drawn on the trade-off service's thread, without the render lock: the
    # sim thread must never wait for matplotlib.
    def _on_curve(self, curve: Any) -> None:
        if not self._detached:
            with self._dead_writes_ok():
                self.tradeoff.show_curve(curve)

    def _on_dots(self, dots: Any) -> None:
        if not self._detached:
            with self._dead_writes_ok():
                self.tradeoff.show_dots(dots)

    def _on_no_curve(self, n: int) -> None:
        if not self._detached:
            with self._dead_writes_ok():
                self.tradeoff.show_not_computed(n)

    def _on_lesson(self, step: Step) -> None:
        self.panel.show_value(self.panel.run.stop_at_end, True)
        self.panel.show_value(self.panel.run.speed, speed_label(step.show_me.speed))
        if step.show_me.open_folder == guarantee.FOLDER:
            self.panel.guarantee.folder.expand_by_default = True

    # ---- GUI-side events ---------------------------------------------------------------------
    def _on_view(self, options: ViewOptions, follow: bool) -> None:
        for scene in self.scenes:
            scene.set_options(options)
        self.root.set_follow(follow)

    def _on_drag_toggle(self, enabled: bool) -> None:
        self.gizmo.visible = enabled
        if not enabled:
            self._dragging = False
            self.session.release()

    def _on_gizmo(self, event: Any) -> None:
        phase = getattr(event, "phase", "update")
        if phase == "start":  # the updates that follow carry the positions
            self._dragging = True
            return
        if phase == "end":
            self._dragging = False
            self.session.release()
            return
        try:  # the page is not trusted to send a pose within bounds
            inputs.check_pose(tuple(event.target.position), tuple(event.target.wxyz))
        except inputs.InputRejectedError as exc:
            inputs.REFUSED.append(str(exc))
            return
        position = np.asarray(event.target.position, dtype=float) - self.scenes[0].offset
        self.session.hold(self.panel.selected_uav(), position)

    # ---- cameras -----------------------------------------------------------------------------
    def scene_points(self, snaps: tuple[Snapshot, ...]) -> np.ndarray:
        """Every UAV and ghost of every fleet where the scene draws (or drew) them, padded
        by half a body and room for the labels."""
        pts = [
            np.concatenate([snap.position, snap.reference_position])
            + scene.offset
            - (snap.formation_position if self.root.follow else 0.0)
            for scene, snap in zip(self.scenes, snaps, strict=False)
        ]
        if not pts:
            return np.zeros((1, 3))
        size = self.scenes[0].options.body_size
        return cameras_math.fleet_points(np.concatenate(pts), size)

    def _targets(self, client: Any) -> list[viser.CameraHandle]:
        """The clicking tab's camera, or (no client: a lesson step, a new tab) every camera
        this view drives."""
        if client is not None:
            return [client.camera]
        return list(self.cameras())

    def apply_camera(self, preset_name: str, client: Any = None) -> None:
        """Point the cameras (the clicking client's, or all) along a preset, framing the
        fleets as they are at the start of the run (the whole transient stays in view)."""
        preset = cameras_math.PRESETS[preset_name]
        self.camera_preset = preset_name
        self.root.set_follow(preset.follow)
        self.panel.show_value(self.panel.view.follow, preset.follow)
        for cam in self._targets(client):
            self._place(cam, preset, self._initial or self._last)

    def apply_camera_after_reset(self, preset_name: str, client: Any = None) -> None:
        """As apply_camera, once the next run's first frame (t = 0) has been drawn."""
        with self._render_lock:
            self._pending_camera = (preset_name, client)
            self._camera_waits_for = set()

    def apply_camera_after_load(self, preset_name: str, client: Any = None) -> None:
        """As apply_camera, on the first frame of the scenarios about to be loaded into every
        fleet (a lesson step's; call it before loading them). Not the first frame at t = 0:
        Run after a finished run restarts the old scenarios first, and a camera framed on
        their start frames the wrong fleets."""
        with self._render_lock:
            self._pending_camera = (preset_name, client)
            self._camera_waits_for = set(range(self.session.fleet_count))

    def frame_fleet(self, client: Any = None) -> None:
        """Frame the fleets where they are now, along the current preset's direction."""
        preset = cameras_math.PRESETS[self.camera_preset]
        for cam in self._targets(client):
            self._place(cam, preset, self._last)

    def _place(
        self,
        cam: viser.CameraHandle,
        preset: cameras_math.CameraPreset,
        snaps: tuple[Snapshot, ...] = (),
    ) -> None:
        fov = np.radians(preset.fov_deg)
        aspect = _aspect(cam)
        points = self.scene_points(snaps or self._initial or self._last)
        width = viser_adapter.canvas_size(cam)[0] or DEFAULT_ASPECT * 1000
        centre_u = cameras_math.visible_centre(width)
        position, look_at = cameras_math.frame(
            points, preset.direction, fov, aspect, preset.margin, centre_u
        )
        near, far = cameras_math.clip_planes(float(np.linalg.norm(position - look_at)))
        with contextlib.suppress(Exception):
            cam.up_direction = cameras_math.WORLD_UP
        with contextlib.suppress(Exception):
            cam.near, cam.far = near, far
            cam.fov = float(fov)
            cam.position = position
            cam.look_at = look_at

    def watch_first_camera(self, client: viser.ClientHandle) -> None:
        """Frame the current preset again once the tab has reported its canvas size (the
        first placement had to assume an aspect ratio)."""
        placed = threading.Event()

        def on_update(cam: viser.CameraHandle) -> None:
            if placed.is_set() or self._detached or viser_adapter.canvas_size(cam)[0] <= 0:
                return
            if not self._initial:  # no frame yet: the first frame places the camera
                return
            placed.set()
            self._place(cam, cameras_math.PRESETS[self.camera_preset], self._initial)

        client.camera.on_update(on_update)

    def place_camera(self, camera: viser.CameraHandle) -> None:
        """Point a newly connected camera: the lesson's broadside in compare mode, else the
        chase view at the formation (at the origin while following)."""
        if self.compare:
            if self._initial:
                self._place(camera, cameras_math.PRESETS["broadside"], self._initial)
            else:
                self.apply_camera_after_reset("broadside")
            return
        large = self._large_fleet_view(self._initial) if self._initial else None
        if large is not None:  # (before the first frame, that frame frames a large fleet)
            self._place(camera, cameras_math.PRESETS[large], self._initial)
            return
        centroid = np.zeros(3)
        if not self.root.follow and self._last:
            centroid = self._last[0].position.mean(axis=0)
        with contextlib.suppress(Exception):
            camera.position = centroid + cameras_math.CAMERA_OFFSET
            camera.look_at = centroid

    def _large_fleet_view(self, snaps: tuple[Snapshot, ...]) -> str | None:
        """For a fleet that reaches further than the chase view's few metres show, the preset
        to frame it along: the current one while the user has chosen one, else the view that
        shows it widest. None for a fleet the chase view shows."""
        points = self.scene_points(snaps)
        reach = np.linalg.norm(points - points.mean(axis=0), axis=1).max()
        if reach <= np.linalg.norm(cameras_math.CAMERA_OFFSET):
            return None
        if self.camera_preset != "follow":
            return self.camera_preset
        return cameras_math.widest_view(points, DEFAULT_ASPECT)


def _aspect(cam: viser.CameraHandle) -> float:
    width, height = viser_adapter.canvas_size(cam)  # once the tab has reported one
    return width / height if width > 0 and height > 0 else DEFAULT_ASPECT
