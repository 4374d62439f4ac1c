"""The control panel of one session (or of the shared session).

Callbacks only turn a widget value into a pure draft edit (``session.edit``) or a queued
command; validation and the simulation happen elsewhere.

What a page sends is handled in the order it came, with the value it carried. viser stores a
sent value in the control and would then run a plain callback on its thread pool, later and in
no set order; meanwhile the panel may resync its widgets from the session's draft (a new
scenario came in), and a resync from a draft made before the message set the control back, so
the callback read the old value and the user's change was lost. Here each control's handler is
async: viser awaits it on its event loop as the message arrives, the handler takes the value
the message carried (``inputs.sent_value``) and queues the callback on the panel's inbox, one
thread that handles the messages one at a time. A resync leaves a control with a queued message
as the user set it; the server's own writes to a control never count as edits.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Coroutine
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser

from formation_playground import Certificate, Scenario, load_preset, preset_names

from ..scene.camera import PRESETS
from ..scene.scene import BODY_SIZE, ViewOptions
from ..session import edits
from ..session.clock import SPEEDS, Status
from ..session.edits import Draft
from ..session.session import Session
from . import communication, guarantee, inputs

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

Callback = Callable[["Received"], None]


@dataclass(frozen=True)
class Received:
    """One message from a page: the control it changed, the value it sent, the sending tab."""

    target: Any
    value: Any
    client: Any

    def value_of(self, control: Any) -> Any:
        """``control``'s value: the one sent if it is this message's control (the control
        itself may hold an older value meanwhile, see the top), else the one it holds."""
        return self.value if control is self.target else control.value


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
        #: The page's messages, handled one at a time in the order they came (see the top).
        self.inbox = ThreadPoolExecutor(max_workers=1, thread_name_prefix="panel-inbox")
        self._queued: dict[int, list[int]] = {}  # id(control): [messages queued, handled]
        self._queued_lock = threading.Lock()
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
        self.communication = communication.CommunicationPanel(
            gui, lambda change: self._edit(change), self._handler
        )
        self._build_disturb()
        self._build_route()
        self._build_view()
        self._build_export()
        self.sync_from_draft(session.draft(), structure=True)

    # ---- the page's messages --------------------------------------------------------------
    def _handler(self, callback: Callback) -> Callable[[Any], Coroutine[Any, Any, None]]:
        """A control's handler: ``callback`` runs on the inbox with the value the page sent.

        A newer message from the same control (a slider dragged on) makes an older one still
        queued moot: only the newest value is applied, as a user expects. Buttons send no
        value to supersede, so every click is handled."""

        async def on_message(event: Any) -> None:
            if event.client_id is None:  # the server wrote the control: not an edit
                return
            control = event.target
            received = Received(control, inputs.sent_value(control), event.client)
            with self._queued_lock:
                counts = self._queued.setdefault(id(control), [0, 0])
                counts[0] += 1
                number = counts[0]
            try:
                self.inbox.submit(self._handle, callback, received, number)
            except RuntimeError:  # the panel is closed (its tab has gone)
                return

        return on_message

    def _handle(self, callback: Callback, received: Received, number: int) -> None:
        with self._queued_lock:
            newest = self._queued[id(received.target)][0]
        try:
            if number == newest or received.target._impl.is_button:
                callback(received)
        except Exception as exc:  # a bad input shows a message, never kills anything
            self.show_message(f"⚠ {type(exc).__name__}: {exc}")
        finally:
            with self._queued_lock:
                self._queued[id(received.target)][1] = number

    def _has_queued(self, control: Any) -> bool:
        """Whether a message from the page for ``control`` is queued and not yet handled."""
        with self._queued_lock:
            queued, handled = self._queued.get(id(control), (0, 0))
        return handled < queued

    def close(self) -> None:
        """Drop the messages not yet handled (the tab has gone)."""
        self.inbox.shutdown(wait=False, cancel_futures=True)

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
        self.preset.on_update(self._handler(self._on_preset))
        self.replay_button.on_click(self._handler(lambda e: self.session.replay()))
        self.stop_at_end.on_update(self._handler(lambda e: self.session.set_stop_at_end(e.value)))
        self.pause_button.on_click(self._handler(lambda e: self.session.pause()))
        self.resume_button.on_click(self._handler(lambda e: self.session.resume()))
        self.step_button.on_click(self._handler(lambda e: self.session.step_once()))
        self.reset_button.on_click(self._handler(lambda e: self.session.reset()))
        self.speed.on_update(self._handler(lambda e: self.session.set_speed(SPEED_LABELS[e.value])))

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
        g = self._handler
        if self.fleet_choice is not None:
            self.fleet_choice.on_update(g(lambda e: self._choose_fleet(e.value)))
        self.alpha_all.on_update(g(lambda e: self._edit_all("alpha", e.value)))
        self.beta_all.on_update(g(lambda e: self._edit_all("beta", e.value)))
        self.alpha_one.on_update(g(lambda e: self._edit_one("alpha", e.value)))
        self.beta_one.on_update(g(lambda e: self._edit_one("beta", e.value)))
        self.mass_one.on_update(g(lambda e: self._edit_one("mass", e.value, every=True)))
        self.count.on_update(g(lambda e: self._edit(lambda d: edits.resize(d, int(e.value)))))
        self.selected.on_update(g(lambda e: self._sync_selected(self.session.draft(self.fleet))))
        self.K_omega.on_update(g(lambda e: self._change_gains(K_omega=(e.value,) * 3)))
        for box in self.k:
            box.on_update(g(lambda e: self._change_gains(k=self._k_values(e))))
        for w in (self.sigma_kind, self.sigma_k0, self.sigma_kinf):
            w.on_update(g(self._edit_sigma))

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
                self._handler(
                    lambda e, graph=graph: self._edit(
                        lambda d: edits.set_topology(d, graph, e.value), edges=True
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
            self._handler(
                lambda e: self.session.kick(
                    self.selected_uav(), inputs.kick_vector(self.kick_vector.value, KICK_LIMIT)
                )
            )
        )
        self.drag.on_update(self._handler(lambda e: self.on_drag_toggle(e.value)))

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
            self._handler(lambda e: self._edit(lambda d: edits.set_route_speed(d, e.value)))
        )
        for k, box in enumerate(self.waypoints):
            box.on_update(
                self._handler(
                    lambda e, k=k: self._edit(lambda d: edits.set_waypoint(d, k, tuple(e.value)))
                )
            )

    def _sync_route(self, draft: Draft) -> None:
        formation = draft.get("formation") or {}
        route = formation.get("kind") == "path"
        self.show_value(self.route_folder, route, "visible")
        if not route:
            return
        points = formation["waypoints"]
        for k, box in enumerate(self.waypoints):
            shown = k < len(points)
            self.show_value(box, shown, "visible")
            if shown:
                limits = (-ROUTE_LIMIT, ROUTE_LIMIT, 0.0)
                self.show_value(box, tuple(_clip(x, limits) for x in points[k]))
        if formation.get("speed") is not None:
            self.show_value(self.route_speed, _clip(formation["speed"], ROUTE_SPEED_RANGE))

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
            w.on_update(self._handler(lambda e: self._view_changed()))
        self.camera_buttons.on_click(self._handler(self._on_camera_button))
        self.frame_button.on_click(self._handler(lambda e: self.on_frame_fleet(e.client)))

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
        self.download_json.on_click(self._handler(self._send_json))
        self.download_npz.on_click(self._handler(self._send_npz))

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

    def _k_values(self, received: Received) -> tuple[float, float, float]:
        k1, k2, k3 = (received.value_of(box) for box in self.k)
        return (k1, k2, k3)

    def _on_camera_button(self, event: Any) -> None:
        preset = PRESETS[event.value]
        self.show_value(self.follow, preset.follow)
        self._view_changed()
        self.on_camera(preset.name, event.client)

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
        self.session.set_gains(change, fleet=fleet)

    def _edit_all(self, field: str, value: float) -> None:
        self._change_gains(fleet=self.fleet, **{field: value})
        self.show_value(self.alpha_one if field == "alpha" else self.beta_one,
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
            return guarantee.markdown(session.certificate, disconnected=self.live_disconnected)
        lines = [
            f"- **{spec.title}**: {guarantee.verdict(session.fleet_certificate(k))}"
            for k, spec in enumerate(session.specs)
        ]
        detail = guarantee.markdown(session.fleet_certificate(self.fleet))
        return "\n".join([*lines, "", f"Details for *{session.specs[self.fleet].title}*:", "",
                          detail])  # fmt: skip

    def _edit_sigma(self, received: Received) -> None:
        kind = received.value_of(self.sigma_kind)
        self.sigma_kinf.disabled = kind == "linear"
        k0, kinf = received.value_of(self.sigma_k0), received.value_of(self.sigma_kinf)
        try:
            change = edits.sigma_change(kind, k0, kinf)
        except ValueError as exc:
            self.on_rejected(str(exc))
            return
        self.show_message("")
        self.session.set_gains(change)

    def _on_preset(self, event: Any) -> None:
        name = event.value
        if name in preset_names():
            self.show_message(f"loading preset {name}…")
            self.session.load(load_preset(name))

    def _send_json(self, event: Any) -> None:
        text = self.session.export_json(self.fleet, with_expect=self.export_expect.value)
        name = f"{self.session.exported_scenario(self.fleet).name}.json"
        self._download(event, name, text.encode())

    def _send_npz(self, event: Any) -> None:
        try:
            content = self.session.export_npz(self.fleet)
        except ValueError as exc:
            self.show_message(f"⚠ {exc}")
            return
        name = self.session.exported_scenario(self.fleet).name
        self._download(event, f"{name}-recent.npz", content)

    def _download(self, event: Any, name: str, content: bytes) -> None:
        client = event.client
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

    def show_value(self, handle: Any, value: Any, prop: str = "value") -> None:
        """Show ``value`` in a control (the server's write: never an edit). A control whose
        message from the page is still queued keeps the user's value: the resync that would
        set it back was made from a draft older than that message."""
        if prop == "value" and self._has_queued(handle):
            return
        if getattr(handle, prop) != value:
            setattr(handle, prop, value)

    def sync_from_draft(self, draft: Draft, structure: bool = False) -> None:
        n = edits.n_uavs(draft)
        uavs = draft["uavs"]
        if draft["name"] in self.preset.options:
            self.show_value(self.preset, draft["name"])
        self.show_value(self.count, n)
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
            self.show_value(self.alpha_all, _clip(alphas.pop(), GAIN_RANGE))
        if len(betas) == 1:
            self.show_value(self.beta_all, _clip(betas.pop(), GAIN_RANGE))
        c = draft["controller"]
        k = c["k"]
        for box, value in zip(self.k, k, strict=True):
            self.show_value(box, _clip(value, K_RANGE))
        K = np.asarray(c["K_omega"], dtype=float)
        self.show_value(
            self.K_omega, _clip(float(np.mean(np.diag(K) if K.ndim == 2 else K)), K_OMEGA_RANGE)
        )
        sigma = c["sigma"]
        self.show_value(self.sigma_kind, sigma["kind"])
        self.show_value(self.sigma_k0, _clip(sigma["k0"], SIGMA_RANGE))
        if sigma["kind"] == "bounded":
            self.show_value(self.sigma_kinf, _clip(sigma["kinf"], SIGMA_RANGE))
        self.sigma_kinf.disabled = sigma["kind"] == "linear"
        self._sync_selected(draft)
        self._sync_edges(draft)
        self._sync_route(draft)
        self.communication.sync(draft, self.show_value)

    def _sync_selected(self, draft: Draft) -> None:
        i = self.selected_uav()
        if i >= edits.n_uavs(draft):
            return
        u = draft["uavs"][i]
        self.show_value(self.alpha_one, _clip(u["alpha"], GAIN_RANGE))
        self.show_value(self.beta_one, _clip(u["beta"], GAIN_RANGE))
        self.show_value(self.mass_one, _clip(u["mass"], MASS_RANGE))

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
                            self._handler(
                                lambda e, graph=graph, i=i, j=j: self._edit(
                                    lambda d: edits.set_edge(d, graph, i, j, e.value)
                                )
                            )
                        )
                        self._edge_pool[(graph, i, j)] = box

    def _rebuild_edges(self, n: int) -> None:
        if not hasattr(self, "_edge_pool"):
            self._build_edge_pool()
        too_many = n > edits.MAX_UAVS_WITH_EDGE_CHECKBOXES
        self.show_value(self._edge_note, too_many, prop="visible")
        self.edge_boxes = {}
        for key, box in self._edge_pool.items():
            shown = not too_many and key[2] < n
            self.show_value(box, shown, prop="visible")
            if shown:
                self.edge_boxes[key] = box

    def _sync_edges(self, draft: Draft) -> None:
        present = {
            "position": set(edits.position_edges(draft)),
            "velocity": set(edits.velocity_edges(draft)),
        }
        for (graph, i, j), box in list(self.edge_boxes.items()):
            self.show_value(box, (i, j) in present[graph])


def _clip(value: float, bounds: tuple[float, float, float]) -> float:
    return float(min(bounds[1], max(bounds[0], value)))
