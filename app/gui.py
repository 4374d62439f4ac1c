"""The control panel of one session (or of the shared session).

Callbacks only turn a widget value into a pure draft edit (``session.edit``) or a queued
command; validation and the simulation happen elsewhere. Syncing widgets from a preset sets
many values, and setting ``handle.value`` runs that handle's callback inline, so syncing runs
under a thread-local guard that makes those inline callbacks no-ops.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import numpy as np
import viser

from formation_playground import Certificate, Scenario, load_preset, preset_names

from . import communication_panel, edits, guarantee_panel, inputs
from .camera import PRESETS
from .edits import Draft
from .scene import BODY_SIZE, ViewOptions
from .session import SPEEDS, Session, Status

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
TOPOLOGY_BUTTONS = ("chain", "ring", "star", "complete", "none")

#: Widget ranges: the widgets make out-of-range values impossible (the models check again).
GAIN_RANGE = (0.0, 10.0, 0.01)
MASS_RANGE = (0.1, 10.0, 0.05)
K_RANGE = (0.05, 5.0, 0.05)
K_OMEGA_RANGE = (0.05, 10.0, 0.05)
SIGMA_RANGE = (0.05, 10.0, 0.05)
BODY_SIZE_RANGE = (0.1, 1.5, 0.05)
#: Waypoint coordinates (m) and cruise speeds (m/s, step) the Route controls offer.
ROUTE_LIMIT = 1000.0
ROUTE_SPEED_RANGE = (0.5, 20.0, 0.5)
KICK_LIMIT = 20.0
#: Compare mode draws small bodies: a body much wider than the departures it should show
#: hides them (the paper's social UAV 1 leaves its reference by 0.16 m).
COMPARE_BODY_SIZE = 0.22


class ControlPanel:
    def __init__(
        self,
        gui: viser.GuiApi,
        session: Session,
        *,
        on_view: Callable[[ViewOptions, bool], None] = lambda options, follow: None,
        on_drag_toggle: Callable[[bool], None] = lambda enabled: None,
        on_camera: Callable[[str, Any], None] = lambda preset, client: None,
        on_frame_fleet: Callable[[Any], None] = lambda client: None,
        before_run: Callable[[], None] = lambda: None,
    ) -> None:
        self.gui, self.session = gui, session
        self.on_view, self.on_drag_toggle = on_view, on_drag_toggle
        self.on_camera, self.on_frame_fleet = on_camera, on_frame_fleet
        self.fleet = 0  # the fleet the Gains controls edit (compare mode)
        self.live_disconnected: bool | None = None  # range-limited links: the graph now
        self._local = threading.local()
        self._structure_lock = threading.Lock()
        self.edge_boxes: dict[tuple[str, int, int], viser.GuiCheckboxHandle] = {}
        self.n = 0
        scenario = session.scenario
        gui.configure_theme(show_share_button=False, control_width="large")
        before_run()  # the Lesson folder, when there is one, comes first
        self._build_run(scenario)
        self._build_gains(scenario)
        # The lesson is in the plots, the trade-off and the guarantee: right after Gains.
        self.plots_folder = gui.add_folder("Plots")
        self.tradeoff_folder = gui.add_folder("Trade-off curve", expand_by_default=True)
        self.guarantee = gui.add_folder("Guarantee (Proposition 15)", expand_by_default=False)
        with self.guarantee:
            self.guarantee_md = gui.add_markdown(self._guarantee_text())
        self._build_graphs()
        self.communication = communication_panel.CommunicationPanel(
            gui, lambda change: self._edit(change), self._guarded
        )
        self._build_disturb()
        self._build_route()
        self._build_view()
        self._build_export()
        self.sync_from_draft(session.draft(), structure=True)

    # ---- guard ---------------------------------------------------------------------------
    @property
    def syncing(self) -> bool:
        return getattr(self._local, "syncing", False)

    def _guarded(self, callback: Callable[[Any], None]) -> Callable[[Any], None]:
        def run(event: Any) -> None:
            if self.syncing:
                return
            try:
                callback(event)
            except Exception as exc:  # a bad input shows a message, never kills anything
                self.show_message(f"⚠ {type(exc).__name__}: {exc}")

        return run

    # ---- building ------------------------------------------------------------------------
    def _build_run(self, scenario: Scenario) -> None:
        gui = self.gui
        with gui.add_folder("Run"):
            self.status_md = gui.add_markdown("starting…")
            self.message_md = gui.add_markdown("")
            names = list(preset_names())
            if scenario.name not in names:
                names.insert(0, scenario.name)
            self.preset = gui.add_dropdown("Preset", tuple(names), initial_value=scenario.name)
            self.pause_button = gui.add_button("Pause")
            self.resume_button = gui.add_button("Resume")
            self.step_button = gui.add_button("Step")
            compare = self.session.compare
            self.reset_button = gui.add_button("Restart all" if compare else "Reset")
            self.replay_button = gui.add_button("Replay")
            self.speed = gui.add_dropdown("Speed", tuple(SPEED_LABELS), initial_value="1×")
            self.stop_at_end = gui.add_checkbox(
                f"Stop at the end ({scenario.duration:g} s), then Replay", compare
            )
        self.preset.on_update(self._guarded(self._on_preset))
        self.replay_button.on_click(self._guarded(lambda e: self.session.replay()))
        self.stop_at_end.on_update(
            self._guarded(lambda e: self.session.set_stop_at_end(e.target.value))
        )
        self.pause_button.on_click(self._guarded(lambda e: self.session.pause()))
        self.resume_button.on_click(self._guarded(lambda e: self.session.resume()))
        self.step_button.on_click(self._guarded(lambda e: self.session.step_once()))
        self.reset_button.on_click(self._guarded(lambda e: self.session.reset()))
        self.speed.on_update(
            self._guarded(lambda e: self.session.set_speed(SPEED_LABELS[e.target.value]))
        )

    def _build_gains(self, scenario: Scenario) -> None:
        gui, lo, hi, st = self.gui, *GAIN_RANGE
        with gui.add_folder("Gains"):
            self.fleet_choice = None
            if self.session.compare:
                titles = tuple(spec.title for spec in self.session.specs)
                gui.add_markdown(
                    "α, β and α_i, β_i apply to the **fleet** chosen here; every other "
                    "setting applies to all fleets, so they stay comparable."
                )
                self.fleet_choice = gui.add_dropdown("Fleet", titles, initial_value=titles[0])
            self.alpha_all = gui.add_slider("α (all UAVs)", lo, hi, st, 1.0)
            self.beta_all = gui.add_slider("β (all UAVs)", lo, hi, st, 1.0)
            self.count = gui.add_slider("UAV count", edits.MIN_UAVS, edits.MAX_UAVS, 1, 1)
            self.selected = gui.add_dropdown("Selected UAV", ("1",), initial_value="1")
            self.alpha_one = gui.add_slider("α_i (selected)", lo, hi, st, 1.0)
            self.beta_one = gui.add_slider("β_i (selected)", lo, hi, st, 1.0)
            self.mass_one = gui.add_slider("mass_i (kg, selected)", *MASS_RANGE, 1.0)
            self.K_omega = gui.add_slider("K_ω (× I)", *K_OMEGA_RANGE, 1.0)
            self.k = [gui.add_slider(f"k{j + 1}", *K_RANGE, 1.0) for j in range(3)]
            self.sigma_kind = gui.add_dropdown(
                "σ kind", ("bounded", "linear"), initial_value="bounded"
            )
            self.sigma_k0 = gui.add_slider("σ k0 (slope at 0)", *SIGMA_RANGE, 1.0)
            self.sigma_kinf = gui.add_slider("σ k∞ (bound)", *SIGMA_RANGE, 1.0)
        g = self._guarded
        if self.fleet_choice is not None:
            self.fleet_choice.on_update(g(lambda e: self._choose_fleet(e.target.value)))
        self.alpha_all.on_update(g(lambda e: self._edit_all("alpha", e.target.value)))
        self.beta_all.on_update(g(lambda e: self._edit_all("beta", e.target.value)))
        self.alpha_one.on_update(g(lambda e: self._edit_one("alpha", e.target.value)))
        self.beta_one.on_update(g(lambda e: self._edit_one("beta", e.target.value)))
        self.mass_one.on_update(g(lambda e: self._edit_one("mass", e.target.value, every=True)))
        self.count.on_update(
            g(lambda e: self._edit(lambda d: edits.resize(d, int(e.target.value))))
        )
        self.selected.on_update(g(lambda e: self._sync_selected(self.session.draft(self.fleet))))
        self.K_omega.on_update(g(lambda e: self._change_gains(K_omega=(e.target.value,) * 3)))
        for box in self.k:
            box.on_update(g(lambda e: self._change_gains(k=self._k_values())))
        for w in (self.sigma_kind, self.sigma_k0, self.sigma_kinf):
            w.on_update(g(lambda e: self._edit_sigma()))

    def _build_graphs(self) -> None:
        gui = self.gui
        with gui.add_folder("Graphs"):
            gui.add_markdown(
                "**A** (positions, a_ij): thick blue lines. **B** (velocities, b_ij): thin "
                "orange lines, drawn slightly above."
            )
            self.topology_both = gui.add_button_group("Both graphs", TOPOLOGY_BUTTONS)
            self.topology_a = gui.add_button_group("Graph A", TOPOLOGY_BUTTONS)
            self.topology_b = gui.add_button_group("Graph B", TOPOLOGY_BUTTONS)
            self.edges_folder = gui.add_folder("Edges", expand_by_default=False)
        for graph, group in (
            ("both", self.topology_both),
            ("position", self.topology_a),
            ("velocity", self.topology_b),
        ):
            group.on_click(
                self._guarded(
                    lambda e, graph=graph: self._edit(
                        lambda d: edits.set_topology(d, graph, e.target.value), edges=True
                    )
                )
            )

    def _build_disturb(self) -> None:
        gui = self.gui
        with gui.add_folder("Disturb"):
            gui.add_markdown("Acts on the **Selected UAV** (Gains).")
            self.kick_vector = gui.add_vector3(
                "Kick (m, NED)", (0.0, 3.0, 0.0), min=(-KICK_LIMIT,) * 3, max=(KICK_LIMIT,) * 3,
                step=0.5,
            )  # fmt: skip
            self.kick_button = gui.add_button("Kick")
            self.drag = gui.add_checkbox("Drag gizmo on selected UAV", False)
        self.kick_button.on_click(
            self._guarded(
                lambda e: self.session.kick(
                    self.selected_uav(), inputs.kick_vector(self.kick_vector.value, KICK_LIMIT)
                )
            )
        )
        self.drag.on_update(self._guarded(lambda e: self.on_drag_toggle(e.target.value)))

    def _build_route(self) -> None:
        """A route's waypoints and cruise speed (formation kind 'path'; hidden otherwise): a
        fixed pool of controls, shown or hidden, never removed (see _build_edge_pool)."""
        gui = self.gui
        self.route_folder = gui.add_folder("Route (waypoints)", expand_by_default=False)
        with self.route_folder:
            gui.add_markdown(
                "The formation frame flies a smooth curve through these points (m, NED: z is "
                "down). A point that makes the route unflyable is refused with the reason."
            )
            self.route_speed = gui.add_slider("Cruise speed (m/s)", *ROUTE_SPEED_RANGE, 4.0)
            self.waypoints = [
                gui.add_vector3(
                    f"Waypoint {k + 1}",
                    (0.0, 0.0, 0.0),
                    min=(-ROUTE_LIMIT,) * 3,
                    max=(ROUTE_LIMIT,) * 3,
                    step=0.5,
                    visible=False,
                )
                for k in range(edits.MAX_WAYPOINTS)
            ]
        self.route_folder.visible = False
        self.route_speed.on_update(
            self._guarded(lambda e: self._edit(lambda d: edits.set_route_speed(d, e.target.value)))
        )
        for k, box in enumerate(self.waypoints):
            box.on_update(
                self._guarded(
                    lambda e, k=k: self._edit(
                        lambda d: edits.set_waypoint(d, k, tuple(e.target.value))
                    )
                )
            )

    def _sync_route(self, draft: Draft) -> None:
        formation = draft.get("formation") or {}
        route = formation.get("kind") == "path"
        self._set(self.route_folder, route, "visible")
        if not route:
            return
        points = formation["waypoints"]
        for k, box in enumerate(self.waypoints):
            shown = k < len(points)
            self._set(box, shown, "visible")
            if shown:
                self._set(box, tuple(_clip(x, (-ROUTE_LIMIT, ROUTE_LIMIT, 0)) for x in points[k]))
        if formation.get("speed") is not None:
            self._set(self.route_speed, _clip(formation["speed"], ROUTE_SPEED_RANGE))

    def _build_view(self) -> None:
        gui = self.gui
        compare = self.session.compare
        with gui.add_folder("View", expand_by_default=compare):
            self.camera_buttons = gui.add_button_group("Camera", tuple(PRESETS))
            self.frame_button = gui.add_button("Frame the fleet")
            self.follow = gui.add_checkbox("Camera follows formation", True)
            self.body_size = gui.add_slider(
                "Body size (m)", *BODY_SIZE_RANGE, COMPARE_BODY_SIZE if compare else BODY_SIZE
            )
            self.show_ghost_lines = gui.add_checkbox("Line from UAV to its ghost", True)
            self.show_trails = gui.add_checkbox("Trails (formation frame)", True)
            self.show_thrust = gui.add_checkbox("Thrust arrows", False)
            self.show_ghosts = gui.add_checkbox("Reference ghosts", True)
            self.show_labels = gui.add_checkbox("Labels", True)
            self.show_edges = gui.add_checkbox("Graph edges", True)
        view_widgets = (
            self.follow, self.body_size, self.show_ghost_lines, self.show_trails,
            self.show_thrust, self.show_ghosts, self.show_labels, self.show_edges,
        )  # fmt: skip
        for w in view_widgets:
            w.on_update(self._guarded(lambda e: self._view_changed()))
        self.camera_buttons.on_click(self._guarded(self._on_camera_button))
        self.frame_button.on_click(
            self._guarded(lambda e: self.on_frame_fleet(getattr(e, "client", None)))
        )

    def _build_export(self) -> None:
        gui = self.gui
        with gui.add_folder("Export", expand_by_default=False):
            gui.add_markdown(
                "The JSON runs headless: `formation-playground run FILE.json`. With measured "
                "values it also carries an `expect` section (what a headless run of it gives, "
                "with a margin): `formation-playground check FILE.json` then guards the setting. "
                "The npz holds the samples since the last change or reset."
            )
            self.export_expect = gui.add_checkbox("…with measured values as 'expect'", False)
            self.download_json = gui.add_button("Download scenario (JSON)")
            self.download_npz = gui.add_button("Download recent run (npz)")
        self.download_json.on_click(self._guarded(self._send_json))
        self.download_npz.on_click(self._guarded(self._send_npz))

    # ---- helpers -------------------------------------------------------------------------
    def selected_uav(self) -> int:
        try:
            k = inputs.uav_index(self.selected.value, max(self.n, 1))
        except inputs.InputRejectedError:  # never from the page (inputs.py refuses it first)
            k = 0
        return max(0, min(self.n - 1, k))

    def view_options(self) -> ViewOptions:
        return ViewOptions(
            trails=self.show_trails.value,
            thrust_arrows=self.show_thrust.value,
            labels=self.show_labels.value,
            ghosts=self.show_ghosts.value,
            edges=self.show_edges.value,
            ghost_lines=self.show_ghost_lines.value,
            body_size=float(self.body_size.value),
        )

    def _view_changed(self) -> None:
        self.on_view(self.view_options(), self.follow.value)

    def _k_values(self) -> tuple[float, float, float]:
        return (self.k[0].value, self.k[1].value, self.k[2].value)

    def _on_camera_button(self, event: Any) -> None:
        preset = PRESETS[event.target.value]
        self._set_guarded(self.follow, preset.follow)
        self._view_changed()
        self.on_camera(preset.name, getattr(event, "client", None))

    def _set_guarded(self, handle: Any, value: Any) -> None:
        previous = self.syncing
        self._local.syncing = True
        try:
            self._set(handle, value)
        finally:
            self._local.syncing = previous

    def _edit(
        self, change: Callable[[Draft], Draft], edges: bool = False, fleet: int | None = None
    ) -> None:
        """Structure and controller edits go to every fleet (fleet None), gains to one."""
        self.show_message("")
        self.session.edit(change, fleet=fleet)
        if edges:
            self._sync_edges(self.session.draft(self.fleet))

    def _change_gains(self, fleet: int | None = None, **values: Any) -> None:
        """Gains take the short path: straight into the running simulation (no validation of
        the whole scenario, no new reference); K_omega, k and sigma go to every fleet."""
        try:
            change = edits.gain_change(**values)
        except ValueError as exc:
            self.on_rejected(str(exc))
            return
        self.show_message("")
        self.session.change_gains(change, fleet=fleet)

    def _edit_all(self, field: str, value: float) -> None:
        self._change_gains(fleet=self.fleet, **{field: value})
        self._set_guarded(self.alpha_one if field == "alpha" else self.beta_one,
                          _clip(value, GAIN_RANGE))  # fmt: skip

    def _edit_one(self, field: str, value: float, every: bool = False) -> None:
        i = self.selected_uav()
        if field == "mass":
            fleet = None if every else self.fleet
            self._edit(lambda d: edits.set_uav_field(d, i, field, value), fleet=fleet)
        else:
            self._change_gains(fleet=self.fleet, uav=i, **{field: value})

    def _choose_fleet(self, title: str) -> None:
        titles = [spec.title for spec in self.session.specs]
        fleet = titles.index(title)
        # The controls show the chosen fleet's gains before the choice takes effect: once
        # ``fleet`` reads the new one, a slider moved edits it from the value it shows.
        self.sync_from_draft(self.session.draft(fleet))
        self.fleet = fleet
        self.show_certificate()

    def _guarantee_text(self) -> str:
        session = self.session
        if not session.compare:
            return guarantee_panel.markdown(
                session.certificate, disconnected=self.live_disconnected
            )
        lines = [
            f"- **{spec.title}**: {guarantee_panel.verdict(session.fleet_certificate(k))}"
            for k, spec in enumerate(session.specs)
        ]
        detail = guarantee_panel.markdown(session.fleet_certificate(self.fleet))
        return "\n".join([*lines, "", f"Details for *{session.specs[self.fleet].title}*:", "",
                          detail])  # fmt: skip

    def _edit_sigma(self) -> None:
        kind = self.sigma_kind.value
        self.sigma_kinf.disabled = kind == "linear"
        k0, kinf = self.sigma_k0.value, self.sigma_kinf.value
        try:
            change = edits.sigma_change(kind, k0, kinf)
        except ValueError as exc:
            self.on_rejected(str(exc))
            return
        self.show_message("")
        self.session.change_gains(change)

    def _on_preset(self, event: Any) -> None:
        name = event.target.value
        if name in preset_names():
            self.show_message(f"loading preset {name}…")
            self.session.load(load_preset(name))

    def _send_json(self, event: Any) -> None:
        text = self.session.export_json(self.fleet, with_expect=self.export_expect.value)
        name = f"{self.session.fleet_scenario(self.fleet).name}.json"
        self._download(event, name, text.encode())

    def _send_npz(self, event: Any) -> None:
        try:
            content = self.session.export_npz(self.fleet)
        except ValueError as exc:
            self.show_message(f"⚠ {exc}")
            return
        name = self.session.fleet_scenario(self.fleet).name
        self._download(event, f"{name}-recent.npz", content)

    def _download(self, event: Any, name: str, content: bytes) -> None:
        client = getattr(event, "client", None)
        if client is not None:
            client.send_file_download(name, content, save_immediately=True)

    # ---- syncing from the session --------------------------------------------------------
    def show_message(self, text: str) -> None:
        if self.message_md.content != text:
            self.message_md.content = text

    def show_status(self, status: Status) -> None:
        text = status.text()
        if status.diverged:
            text = f"**{text}**"
        self.status_md.content = text

    def show_links(self, states: Any, connected: bool | None) -> None:
        """Each frame: the Communication folder's live line; the guarantee panel when the live
        graph connects or disconnects."""
        self.communication.show_live(states, connected)
        disconnected = None if connected is None else not connected
        if disconnected != self.live_disconnected:
            self.live_disconnected = disconnected
            self.show_certificate()

    def show_certificate(self, certificate: Certificate | None = None) -> None:
        text = self._guarantee_text()
        if self.guarantee_md.content != text:
            self.guarantee_md.content = text

    def on_scenario(
        self, fleet: int, scenario: Scenario, certificate: Certificate, reset: bool
    ) -> None:
        """The sim accepted new settings: update the panel; resync widgets after a load."""
        self.show_certificate()
        if fleet != self.fleet:
            return
        if reset or scenario.n != self.n:
            self.show_message("")
            self.sync_from_draft(self.session.draft(self.fleet), structure=scenario.n != self.n)

    def on_rejected(self, message: str) -> None:
        self.show_message(
            "⚠ **Rejected, the simulation keeps the previous settings:**\n\n```\n"
            + message
            + "\n```"
        )

    def _set(self, handle: Any, value: Any, prop: str = "value") -> None:
        if getattr(handle, prop) != value:
            setattr(handle, prop, value)

    def sync_from_draft(self, draft: Draft, structure: bool = False) -> None:
        self._local.syncing = True
        try:
            n = edits.n_uavs(draft)
            uavs = draft["uavs"]
            if draft["name"] in self.preset.options:
                self._set(self.preset, draft["name"])
            self._set(self.count, n)
            if structure or n != self.n:
                with self._structure_lock:
                    self.n = n
                    self.selected.options = tuple(str(i + 1) for i in range(n))
                    if int(self.selected.value) > n:
                        self.selected.value = "1"
                    self._rebuild_edges(n)
            alphas = {u["alpha"] for u in uavs}
            betas = {u["beta"] for u in uavs}
            if len(alphas) == 1:
                self._set(self.alpha_all, _clip(alphas.pop(), GAIN_RANGE))
            if len(betas) == 1:
                self._set(self.beta_all, _clip(betas.pop(), GAIN_RANGE))
            c = draft["controller"]
            k = c["k"]
            for box, value in zip(self.k, k, strict=True):
                self._set(box, _clip(value, K_RANGE))
            K = np.asarray(c["K_omega"], dtype=float)
            self._set(
                self.K_omega, _clip(float(np.mean(np.diag(K) if K.ndim == 2 else K)), K_OMEGA_RANGE)
            )
            sigma = c["sigma"]
            self._set(self.sigma_kind, sigma["kind"])
            self._set(self.sigma_k0, _clip(sigma["k0"], SIGMA_RANGE))
            if sigma["kind"] == "bounded":
                self._set(self.sigma_kinf, _clip(sigma["kinf"], SIGMA_RANGE))
            self.sigma_kinf.disabled = sigma["kind"] == "linear"
            self._sync_selected(draft)
            self._sync_edges(draft)
            self._sync_route(draft)
            self.communication.sync(draft, self._set)
        finally:
            self._local.syncing = False

    def _sync_selected(self, draft: Draft) -> None:
        previous = getattr(self._local, "syncing", False)
        self._local.syncing = True
        try:
            i = self.selected_uav()
            if i >= edits.n_uavs(draft):
                return
            u = draft["uavs"][i]
            self._set(self.alpha_one, _clip(u["alpha"], GAIN_RANGE))
            self._set(self.beta_one, _clip(u["beta"], GAIN_RANGE))
            self._set(self.mass_one, _clip(u["mass"], MASS_RANGE))
        finally:
            self._local.syncing = previous

    def _build_edge_pool(self) -> None:
        """One checkbox per possible edge of the largest fleet that gets checkboxes, made
        once and shown or hidden as the fleet changes. Removing and re-adding them on every
        count change made viser's client log "Tried to update non-existent component"."""
        m = edits.MAX_UAVS_WITH_EDGE_CHECKBOXES
        self._edge_pool: dict[tuple[str, int, int], viser.GuiCheckboxHandle] = {}
        with self.edges_folder:
            self._edge_note = self.gui.add_markdown(
                f"Per-edge checkboxes are shown for up to {m} UAVs; use the topology buttons.",
                visible=False,
            )
            for graph, tag in (("position", "A"), ("velocity", "B")):
                for i in range(m):
                    for j in range(i + 1, m):
                        box = self.gui.add_checkbox(f"{tag}: {i + 1}–{j + 1}", False, visible=False)
                        box.on_update(
                            self._guarded(
                                lambda e, graph=graph, i=i, j=j: self._edit(
                                    lambda d: edits.set_edge(d, graph, i, j, e.target.value)
                                )
                            )
                        )
                        self._edge_pool[(graph, i, j)] = box

    def _rebuild_edges(self, n: int) -> None:
        if not hasattr(self, "_edge_pool"):
            self._build_edge_pool()
        too_many = n > edits.MAX_UAVS_WITH_EDGE_CHECKBOXES
        self._set(self._edge_note, too_many, prop="visible")
        self.edge_boxes = {}
        for key, box in self._edge_pool.items():
            shown = not too_many and key[2] < n
            self._set(box, shown, prop="visible")
            if shown:
                self.edge_boxes[key] = box

    def _sync_edges(self, draft: Draft) -> None:
        previous = getattr(self._local, "syncing", False)
        self._local.syncing = True
        try:
            present = {
                "position": set(edits.position_edges(draft)),
                "velocity": set(edits.velocity_edges(draft)),
            }
            for (graph, i, j), box in list(self.edge_boxes.items()):
                self._set(box, (i, j) in present[graph])
        finally:
            self._local.syncing = previous


def _clip(value: float, bounds: tuple[float, float, float]) -> float:
    return float(min(bounds[1], max(bounds[0], value)))
