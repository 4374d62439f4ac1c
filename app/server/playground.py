"""The playground server: a ViserServer, one Session per tab (or one shared), cleanup on close."""

from __future__ import annotations

import gc
import os
import threading
import time
from dataclasses import dataclass

import viser

from formation_playground import Scenario, Simulation

from .. import viser_adapter
from ..panels import inputs
from ..session.fleets import FleetSpec, compare_fleets, fleet_title
from ..session.scheduler import SimScheduler
from ..session.session import Session
from ..session.tradeoff import TradeoffService, has_curve
from ..tab.view import SessionView
from .frame_governor import FrameGovernor
from .security import (
    WebSocketGuard,
    check_bindable,
    disable_share_url,
    exposure_warning,
    guarded_viser_server,
    token_for,
)

LOADING_NOTE = "**formation-playground**: loading the simulation…"
#: Sessions (tabs with their own simulation; tabs watching in --shared mode) served at once.
#: Measured on a 2-core machine (benchmarks/classroom_load.py): 40 tabs hold 14–15 frames/s
#: and real time; past the cap a new tab is told the server is busy instead of slowing all.
MAX_SESSIONS = 50
#: Seconds between two log lines on the open sessions and their rates (while there are any).
LOG_PERIOD = 60.0
#: Seconds between two log lines on tabs told the server is busy.
BUSY_LOG_PERIOD = 10.0
#: The --workers hint: at least this many sessions, the frame rate below this (frames/s), at
#: two checks HINT_CHECK s apart.
HINT_SESSIONS, HINT_FRAME_HZ, HINT_CHECK = 10, 20.0, 5.0


def busy_note(sessions: int, cap: int) -> str:
    return (
        f"**server busy: {sessions} sessions** (at most {cap} at once on this server, "
        "`serve --max-sessions`). Reload this page in a while."
    )


def plain_busy_note(sessions: int, cap: int) -> str:
    """The busy note as plain text (the HTTP page of a refused tab)."""
    return busy_note(sessions, cap).replace("**", "").replace("`", "")


def warm_up(scenario: Scenario, dt: float) -> None:
    """One step before anyone needs it, so a JIT backend compiles early."""
    try:
        Simulation(scenario, dt=dt).step(1)
    except Exception as exc:  # the sessions report their own failures
        print(f"formation-playground: warm-up step failed: {exc!r}")


def workers_hint(sessions: int, frame_hz: float, cores: int) -> str | None:
    """The line that says ``serve --workers`` would help: many tabs in this one process, its
    frame rate down (the core is full) and other cores idle; None otherwise."""
    if cores < 2 or sessions < HINT_SESSIONS or frame_hz >= HINT_FRAME_HZ:
        return None
    return (
        f"note: {sessions} tabs share one process here, at {frame_hz:.0f} frames/s each; this "
        f"machine has {cores} cores: serve --workers {min(cores, 4)} spreads the tabs over "
        "that many processes"
    )


def port_moved(requested_port: int, port: int) -> bool:
    """The port asked for (0: any) was taken and another one is in use."""
    return requested_port != 0 and port != requested_port


def tab_url(host: str, port: int, token: str | None) -> str:
    """The URL a tab opens (with the token, if any)."""
    name = "localhost" if host in ("0.0.0.0", "::") else host
    name = f"[{name}]" if ":" in name else name
    return f"http://{name}:{port}" + (f"/?token={token}" if token else "")


def start_messages(
    scenario_name: str,
    host: str,
    requested_port: int,
    port: int,
    token: str | None,
    shared: bool,
    fleets: tuple[FleetSpec, ...] | None,
    workers: int = 1,
) -> list[str]:
    """What ``serve`` prints at start: the URL, a moved port, an exposure warning, the mode."""
    out = [f"formation-playground: serving {scenario_name!r} at {tab_url(host, port, token)}"]
    if port_moved(requested_port, port):
        out.append(f"warning: port {requested_port} is taken; using port {port} instead")
    warning = exposure_warning(host, token is not None)
    if warning:
        out.append(warning)
    mode = "one shared simulation for every tab" if shared else "one simulation per tab"
    if workers > 1:
        mode += f", spread over {workers} worker processes"
    if fleets:
        mode += "; compare mode: " + " vs ".join(fleet_title(f) for f in fleets)
    out.append(f"sessions: {mode}")
    return out


@dataclass(frozen=True)
class Behind:
    """The front a worker server sits behind (``serve --workers``): the port the tabs open and
    the token every worker shares (None: no token)."""

    port: int
    token: str | None = None


class Playground:
    """Build with ``port=0`` in tests; ``self.port`` is the port actually bound."""

    def __init__(
        self,
        scenario: Scenario,
        *,
        host: str = "127.0.0.1",
        port: int = 8080,
        shared: bool = False,
        dt: float = 0.02,
        require_token: bool | None = None,
        compare: bool | str = False,
        max_sessions: int = MAX_SESSIONS,
        log_period: float = LOG_PERIOD,
        behind: Behind | None = None,
        allow_no_origin: bool = False,
    ) -> None:
        """``require_token``: None means a random token exactly when ``host`` is not loopback;
        False is ``serve --no-token``. ``behind``: this server is a worker behind a front
        (front.py) that listens on ``host:behind.port``; it binds a loopback port of its own
        and checks the tabs' Origin and token as if it were at the front's address.
        ``allow_no_origin``: accept WebSocket clients that send no Origin (not browsers)."""
        self.scenario, self.host, self.shared, self.dt = scenario, host, shared, dt
        self.behind = behind
        if max_sessions < 1:
            raise ValueError(f"max_sessions = {max_sessions}: must be at least 1")
        self.max_sessions = max_sessions
        self.refused_busy = 0  # tabs told the server is busy
        self._busy_logged = -float("inf")  # when that was last logged
        self._building: set[int] = set()  # tabs whose session is being built
        #: Compare mode: the lesson's fleets (non-social and social) on one clock; "links":
        #: ideal links against positions only with the observer (Remark 16).
        self.fleets: tuple[FleetSpec, ...] | None = compare_fleets(compare)
        self.requested_port = port
        bind = host if behind is None else "127.0.0.1"
        if behind is not None:
            port, token = 0, behind.token
        else:
            token = token_for(host, require_token)
        check_bindable(bind, port)  # an address that cannot be bound fails now, not never
        self.guard = WebSocketGuard(host, token=token, allow_no_origin=allow_no_origin)
        # A JIT backend compiles on the first step (tens of seconds): do it now, in the
        # background, so the URL is printed at once and tabs show the initial state meanwhile.
        threading.Thread(target=warm_up, args=(scenario, dt), daemon=True, name="warm-up").start()
        self.server = guarded_viser_server(self.guard, host=bind, port=port, verbose=False)
        #: The port the tabs open (the front's, behind one); the server's own is server.get_port().
        self.port = self.server.get_port() if behind is None else behind.port
        self.guard.port = self.port
        self.share_refusal = disable_share_url(self.server)
        inputs.guard(self.server.gui)  # every GUI value is checked before viser applies it
        self.server.scene.set_up_direction("-z")
        self._lock = threading.Lock()
        #: One thread runs every session's turns (session/scheduler.py: a thread per session made
        #: forty tabs forty threads queueing for the GIL).
        self.scheduler = SimScheduler()
        #: One frame rate for every tab, lowered evenly under load (frame_governor.py).
        self.governor = FrameGovernor(
            loop=viser_adapter.event_loop(self.server), lateness=self.scheduler.take_lateness
        )
        self.guard.status_page = self.status_text
        self.guard.status_json = self.status_json
        if shared:
            self.guard.busy = self._shared_full
        self._watchers: set[int] = set()  # --shared: the tabs watching
        #: One trade-off computation for every tab (they share the scenario). It starts now,
        #: so the first tab finds the curve of the starting scenario ready (or nearly).
        self.tradeoff = TradeoffService()
        started = time.monotonic()
        if has_curve(scenario):
            self.tradeoff.request_curve(
                scenario,
                self,
                lambda curve: print(
                    f"trade-off curve ready ({len(curve.points)} runs, "
                    f"{time.monotonic() - started:.1f} s after start)",
                    flush=True,
                ),
            )
        self.views: dict[int, SessionView] = {}
        self.shared_view: SessionView | None = None
        if shared:
            session = self._session("shared")
            self.shared_view = SessionView(
                session,
                self.server.gui,
                self.server.scene,
                cameras=lambda: [c.camera for c in self.server.get_clients().values()],
                atomic=self.server.atomic,
                tradeoff=self.tradeoff,
            )
            session.start()
        self._closed = threading.Event()
        threading.Thread(target=self._log, args=(log_period,), daemon=True, name="log").start()
        self.server.on_client_connect(self._connect)
        self.server.on_client_disconnect(self._disconnect)

    @property
    def port_moved(self) -> bool:
        return port_moved(self.requested_port, self.port)

    @property
    def url(self) -> str:
        return tab_url(self.host, self.port, self.guard.token)

    def messages(self) -> list[str]:
        """What the CLI prints at start: the URL, a moved port, an exposure warning."""
        return start_messages(
            self.scenario.name, self.host, self.requested_port, self.port, self.guard.token,
            self.shared, self.fleets,
        )  # fmt: skip

    # ---- sessions ----------------------------------------------------------------------------
    def _session(self, name: str) -> Session:
        session = Session(
            self.scenario, fleets=self.fleets, dt=self.dt, name=name,
            stop_at_end=self.fleets is not None, pacer=self.governor, scheduler=self.scheduler,
        )  # fmt: skip
        self.governor.add(session)
        return session

    @property
    def session_count(self) -> int:
        with self._lock:
            return len(self._watchers) if self.shared else len(self.views)

    def _admit(self, client: viser.ClientHandle) -> bool:
        """Reserve a place for the tab, or tell it the server is busy."""
        with self._lock:
            # A tab is in _building until its view is in views, and briefly in both.
            taken = len(self._watchers) if self.shared else len(self._building | set(self.views))
            if taken < self.max_sessions:
                (self._watchers if self.shared else self._building).add(client.client_id)
                return True
            self.refused_busy += 1
        client.gui.configure_theme(show_share_button=False)
        client.gui.add_markdown(busy_note(taken, self.max_sessions))
        self._log_busy(taken)
        return False

    def _log_busy(self, taken: int) -> None:
        now = time.monotonic()
        if now - self._busy_logged >= BUSY_LOG_PERIOD:  # a class reloading: one line, not 50
            self._busy_logged = now
            print(
                f"formation-playground: {busy_note(taken, self.max_sessions)} "
                f"({self.refused_busy} tabs told so since the start)",
                flush=True,
            )

    def _shared_full(self) -> str | None:
        """--shared: past the cap, a new tab's page and WebSocket are refused (HTTP 503)."""
        with self._lock:
            watching = len(self._watchers)
            if watching < self.max_sessions:
                return None
            self.refused_busy += 1
        self._log_busy(watching)
        return f"formation-playground: {plain_busy_note(watching, self.max_sessions)}\n"

    def sessions(self) -> list[Session]:
        """The sessions that run: the shared one, or one per tab."""
        if self.shared_view is not None:
            return [self.shared_view.session]
        with self._lock:
            return [v.session for v in self.views.values()]

    def status_text(self) -> str:
        """The unlisted status page (``/_status``) and the periodic log line."""
        g = self.governor
        with self._lock:
            views = list(self.views.values())  # a line per tab below (none in --shared)
        sessions = self.sessions()
        rtf = [s.status.real_time_factor for s in sessions]
        measured = [r for r in rtf if r is not None]
        lines = [
            f"formation-playground: {self.session_count} sessions "
            f"({'shared' if self.shared else 'one simulation per tab'}; cap {self.max_sessions}, "
            f"{self.refused_busy} tabs told busy); frame rate {g.frame_hz:.1f}/s per tab, "
            f"{len(measured)} running simulations at "
            + (f"{min(measured):.2f}–{max(measured):.2f}× real time" if measured else "–")
            + f"; event loop lag {1e3 * g.loop_lag:.0f} ms, turns late by"
            f" {1e3 * g.turns_late:.0f} ms",
        ]
        for v in views:
            st = v.session.status
            r = "–" if st.real_time_factor is None else f"{st.real_time_factor:.2f}×"
            lines.append(
                f"  {v.session.name}: t = {st.t:.1f} s, {r} real time, "
                f"{v.session.frames_published} frames, {v.reader.skipped} skipped unread"
                + (", in the background" if v.hidden else "")
            )
        return "\n".join(lines)

    def status_json(self) -> dict:
        """``/_status.json``: what the status page says, as data (rates in frames/s, t in s)."""
        g = self.governor
        sessions = self.sessions()
        return {
            "sessions": self.session_count,
            "shared": self.shared,
            "max_sessions": self.max_sessions,
            "refused_busy": self.refused_busy,
            "frame_hz": g.frame_hz,
            "event_loop_lag_s": g.loop_lag,
            "turns_late_s": g.turns_late,
            "simulations": [
                {
                    "name": s.name,
                    "t": s.sim_time,
                    "real_time_factor": s.status.real_time_factor,
                    "frames": s.frames_published,
                }
                for s in sessions
            ],
        }

    def _log(self, period: float) -> None:
        """The status line every ``period`` s while tabs are open, and once, when one process
        is full and the machine has cores to spare, the flag that uses them."""
        check = min(period, HINT_CHECK)
        last, hinted = time.monotonic(), self.behind is not None or self.shared
        full = 0  # checks in a row that found the process full (one can be a start's dip)
        while not self._closed.wait(check):
            if not hinted:
                hint = workers_hint(self.session_count, self.governor.frame_hz,
                                    os.cpu_count() or 1)  # fmt: skip
                full = full + 1 if hint else 0
                if full >= 2:
                    print(hint, flush=True)
                    hinted = True
            if time.monotonic() - last >= period - 1e-3:
                last = time.monotonic()
                if self.session_count:
                    print(self.status_text().split("\n", 1)[0], flush=True)

    def session_for(self, client_id: int) -> Session | None:
        if self.shared_view is not None:
            return self.shared_view.session
        with self._lock:
            view = self.views.get(client_id)
        return None if view is None else view.session

    def _connect(self, client: viser.ClientHandle) -> None:
        if not self._admit(client):
            return
        try:
            self._open(client)
        finally:
            with self._lock:
                self._building.discard(client.client_id)

    def _open(self, client: viser.ClientHandle) -> None:
        if self.shared_view is not None:
            self.shared_view.place_camera(client.camera)
            if self.shared_view.compare:
                self.shared_view.watch_first_camera(client)
            return
        # The tab shows the playground's own panel and a note at once: building the session
        # (validation, the first evaluation) takes a moment.
        inputs.guard(client.gui)  # before it has a control
        client.gui.configure_theme(show_share_button=False, control_width="large")
        client.scene.set_up_direction("-z")
        note = client.gui.add_markdown(LOADING_NOTE)
        label = client.scene.add_label("/loading", "loading the simulation…", position=(0, 0, 0))
        session = self._session(f"tab{client.client_id}")
        view = SessionView(
            session, client.gui, client.scene, cameras=lambda: [client.camera],
            atomic=client.atomic, message_buffer=viser_adapter.message_buffer(client),
            tradeoff=self.tradeoff,
        )  # fmt: skip
        # Hidden, not removed: viser's client applies a removal before the other updates of the
        # same batch, so removing the note just after creating it can leave its content update
        # pointing at a component that no longer exists (a console error).
        note.visible = False
        label.visible = False
        view.place_camera(client.camera)
        if view.compare:
            view.watch_first_camera(client)
        with self._lock:
            self.views[client.client_id] = view
        session.start()
        if client.client_id not in self.server.get_clients():  # closed while we built it
            self._disconnect(client)

    def _disconnect(self, client: viser.ClientHandle) -> None:
        with self._lock:
            view = self.views.pop(client.client_id, None)
            self._watchers.discard(client.client_id)
        if view is not None:
            self.governor.discard(view.session)
            view.close()

    def close(self) -> None:
        self._closed.set()
        self.governor.close()
        with self._lock:
            views, self.views = list(self.views.values()), {}
        for view in views:
            view.close()
        if self.shared_view is not None:
            self.shared_view.close()
        self.scheduler.close()
        self.tradeoff.close()
        self.server.stop()


def freeze_long_lived_objects() -> None:
    """Keep the objects alive now (modules, numba, scipy, viser, pydantic: about 130 000) out
    of the garbage collector's full collections, which walked them all, 80-170 ms with the
    GIL held: a slider tick that fell on one took that long (benchmarks/slider_latency.py).
    ``serve`` (and each ``--workers`` process) calls it once its playground is built, before
    any tab connects: what a tab makes later stays collectable. A notebook's playground does
    not: there the objects are the user's."""
    gc.collect()
    gc.freeze()
