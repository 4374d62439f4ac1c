"""The control panel of one session (or of the shared one): its GUI folders, in page order.

Each folder is a module of its own (run, gains, graphs, communication, disturb, route, view,
export; plots, the trade-off curve and the guarantee). Their callbacks only turn a widget value
into a session request (a gain change, a pure edit of the settings, a command); validation and
the simulation happen elsewhere. This class builds them and shows the session's settings in
all of them when a new scenario comes in.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

import viser

from formation_playground import Certificate, Scenario

from ..scene.scene import ViewOptions
from ..session.clock import Status
from ..session.edits import Draft
from ..session.session import Session
from .communication import CommunicationPanel
from .controls import Controls
from .disturb import DisturbPanel
from .export import ExportPanel
from .gains import GainsPanel
from .graphs import GraphsPanel
from .guarantee import GuaranteePanel
from .route import RoutePanel
from .run import RunPanel
from .view import ViewPanel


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
        self.session = session
        self.controls = Controls(on_error=self.show_message)
        self._structure_lock = threading.Lock()
        scenario = session.scenario
        gui.configure_theme(show_share_button=False, control_width="large")
        before_run()  # the Lesson folder, when there is one, comes first
        self.run = RunPanel(gui, session, self.controls, scenario)
        self.gains = GainsPanel(
            gui, session, self.controls, edit=self._edit, on_rejected=self.on_rejected,
            on_fleet=self._choose_fleet,
        )  # fmt: skip
        # The lesson is in the plots, the trade-off and the guarantee: right after Gains.
        self.plots_folder = gui.add_folder("Plots")
        self.tradeoff_folder = gui.add_folder("Trade-off curve", expand_by_default=True)
        self.guarantee = GuaranteePanel(gui, session)
        self.graphs = GraphsPanel(gui, self.controls, self._edit)
        self.communication = CommunicationPanel(
            gui, lambda change: self._edit(change), self.controls.handler
        )
        self.disturb = DisturbPanel(
            gui, session, self.controls, selected_uav=self.selected_uav,
            on_drag_toggle=on_drag_toggle,
        )  # fmt: skip
        self.route = RoutePanel(gui, self.controls, self._edit)
        self.view = ViewPanel(
            gui, self.controls, session.compare, on_view=on_view, on_camera=on_camera,
            on_frame_fleet=on_frame_fleet,
        )  # fmt: skip
        self.export = ExportPanel(
            gui, session, self.controls, fleet=lambda: self.fleet, on_message=self.show_message
        )
        self.sync_from_draft(session.draft(), structure=True)

    @property
    def fleet(self) -> int:
        """The fleet the Gains edit, the guarantee details and the exports are of."""
        return self.gains.fleet

    @property
    def inbox(self) -> Any:
        return self.controls.inbox

    def selected_uav(self) -> int:
        return self.gains.selected_uav()

    def close(self) -> None:
        """Drop the messages not yet handled (the tab has gone)."""
        self.controls.close()

    # ---- requests ------------------------------------------------------------------------
    def _edit(
        self, change: Callable[[Draft], Draft], edges: bool = False, fleet: int | None = None
    ) -> None:
        """A validated edit of every fleet (fleet None: the fleets stay comparable)."""
        self.show_message("")
        self.session.edit(change, fleet=fleet)
        if edges:
            self.graphs.sync(self.session.draft(self.fleet))

    def _choose_fleet(self, fleet: int) -> None:
        # The controls show the chosen fleet's settings before the choice takes effect: once
        # ``fleet`` reads the new one, a slider moved edits it from the value it shows.
        self.sync_from_draft(self.session.draft(fleet))
        self.gains.fleet = fleet
        self.show_certificate()

    # ---- showing the session -------------------------------------------------------------
    def show_value(self, handle: Any, value: Any, prop: str = "value") -> None:
        self.controls.show(handle, value, prop)

    def show_message(self, text: str) -> None:
        self.run.show_message(text)

    def on_rejected(self, message: str) -> None:
        """A refused edit: say why, and show the settings the simulation kept (a refused
        waypoint must not stay in its box)."""
        self.run.show_rejected(message)
        self.sync_from_draft(self.session.draft(self.fleet))

    def show_status(self, status: Status) -> None:
        self.run.show_status(status)

    def show_certificate(self) -> None:
        self.guarantee.show(self.fleet)

    def show_links(self, states: Any, connected: bool | None) -> None:
        """Each frame: the Communication folder's live line; the guarantee panel when the live
        graph connects or disconnects."""
        self.communication.show_live(states, connected)
        disconnected = None if connected is None else not connected
        if disconnected != self.guarantee.disconnected:
            self.guarantee.disconnected = disconnected
            self.show_certificate()

    def on_scenario(
        self, fleet: int, scenario: Scenario, certificate: Certificate, reset: bool
    ) -> None:
        """The sim accepted new settings: update the panel (the names that state the
        settings too); resync widgets after a load."""
        self.gains.show_titles()
        self.run.show_preset(self.session.preset_name())
        self.show_certificate()
        if fleet != self.fleet:
            return
        if reset or scenario.n != self.gains.n:
            self.show_message("")
            structure = scenario.n != self.gains.n
            self.sync_from_draft(self.session.draft(self.fleet), structure=structure)

    def sync_from_draft(self, draft: Draft, structure: bool = False) -> None:
        """Show ``draft`` (the fleet's settings) in every folder (the Preset dropdown names
        every fleet's settings at once: on_scenario shows it)."""
        with self._structure_lock:
            n = len(draft["uavs"])
            resized = structure or n != self.gains.n
            self.gains.sync(draft, structure=structure)
            if resized:
                self.graphs.resize(n)
        self.graphs.sync(draft)
        self.route.sync(draft)
        self.communication.sync(draft, self.show_value)
