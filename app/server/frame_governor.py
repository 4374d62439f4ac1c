"""How often every tab is drawn: one frame rate for the whole server, lowered evenly under load.

Every session of a playground steps its simulation and draws its tab in turns on one
scheduler thread (session/scheduler.py), and they share one Python interpreter (one GIL) and
viser's one event loop. When they ask for more than the machine has, something has to give;
the order here is: the simulations keep real time first, then every tab's frame rate falls by
the same amount (never a slideshow for some and 30 frames/s for others), then plots and the
status line, which run at a fraction of it.

:class:`FrameGovernor` watches the sessions it is given: each records the largest backlog of
simulation time it could not step in time (``Session.backlog_peak``); a probe measures how
late viser's event loop runs a callback, and the scheduler how late the turns run. Every
``PERIOD`` s it lowers the frame rate by ``DECREASE`` (multiplicative) while any simulation
fell behind, the loop lagged or the turns ran late, and raises it by ``INCREASE`` frames/s
once all is well (additive), between ``MIN_HZ`` and ``MAX_HZ``.
"""

from __future__ import annotations

import asyncio
import threading
import time
import weakref
from collections.abc import Callable
from typing import Any

from ..session.clock import Pace

#: Frame rates a tab may get (frames/s).
MAX_HZ, MIN_HZ = 30.0, 3.0
#: Plots and the status line run at these fractions of the frame rate, at most these rates
#: (a plot update costs as much as two frames: three charts of a 20 s window).
PLOT_FRACTION, MAX_PLOT_HZ = 1 / 6, 5.0
STATUS_FRACTION, MAX_STATUS_HZ = 1 / 8, 4.0
#: Control period (s) and steps.
PERIOD = 0.5
DECREASE = 0.85
INCREASE = 1.0
#: A simulation whose unstepped backlog passed this (s of sim time) fell behind real time.
BEHIND = 0.05
#: Tabs are short of frames when more than this share of the frames due was skipped because
#: the tab had not yet been sent the previous one (viser's event loop is behind).
SKIPPED = 0.5
#: Viser's event loop is late when a callback waits this long (s) before it runs.
LOOP_LATE = 0.1
#: The sessions' turns are late (their thread has more work than time) when they run, on
#: average, this share of a frame period after they were due.
TURNS_LATE = 0.25


def pace_at(frame_hz: float) -> Pace:
    plot_hz = min(MAX_PLOT_HZ, PLOT_FRACTION * frame_hz)
    status_hz = min(MAX_STATUS_HZ, STATUS_FRACTION * frame_hz)
    return Pace(1.0 / frame_hz, 1.0 / plot_hz, 1.0 / status_hz)


class FrameGovernor:
    """One per server; sessions read :attr:`pace` before every frame."""

    def __init__(
        self,
        loop: asyncio.AbstractEventLoop | None = None,
        lateness: Callable[[], float] | None = None,
    ) -> None:
        """``loop``: viser's event loop (probed); ``lateness``: the sessions' scheduler's
        ``take_lateness``."""
        self.frame_hz = MAX_HZ
        self.pace = pace_at(self.frame_hz)
        self.loop_lag = 0.0  # the last probe's delay (s)
        self.turns_late = 0.0  # the turns' mean lateness at the last control step (s)
        self._lateness = lateness
        self.behind = 0  # sessions behind real time at the last control step
        self.skipped = 0.0  # share of due frames skipped as unread at the last step
        self._loop = loop
        self._sessions: weakref.WeakSet[Any] = weakref.WeakSet()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="frame-governor", daemon=True)
        self._thread.start()

    def add(self, session: Any) -> None:
        with self._lock:
            self._sessions.add(session)

    def discard(self, session: Any) -> None:
        with self._lock:
            self._sessions.discard(session)

    @property
    def sessions(self) -> list[Any]:
        with self._lock:
            return list(self._sessions)

    def close(self) -> None:
        self._stop.set()

    def _probe_loop(self) -> float:
        """How late viser's event loop runs a callback queued now (s; 0 without a loop)."""
        if self._loop is None or self._loop.is_closed():
            return 0.0
        ran = threading.Event()
        queued = time.monotonic()
        try:
            self._loop.call_soon_threadsafe(ran.set)
        except RuntimeError:
            return 0.0
        ran.wait(timeout=1.0)
        return time.monotonic() - queued

    def step(
        self, behind: int, loop_lag: float, skipped: float = 0.0, turns_late: float = 0.0
    ) -> float:
        """One control step (pure but for the state it updates); the new frame rate.
        ``behind``: simulations that fell behind real time; ``loop_lag``: the event loop's
        delay (s); ``skipped``: the share of due frames skipped as unread; ``turns_late``:
        the sessions' turns' mean lateness (s)."""
        self.behind, self.loop_lag, self.skipped = behind, loop_lag, skipped
        self.turns_late = turns_late
        late = turns_late > TURNS_LATE * self.pace.frame
        if behind or loop_lag > LOOP_LATE or skipped > SKIPPED or late:
            self.frame_hz = max(MIN_HZ, self.frame_hz * DECREASE)
        else:
            self.frame_hz = min(MAX_HZ, self.frame_hz + INCREASE)
        self.pace = pace_at(self.frame_hz)
        return self.frame_hz

    def _measure(self) -> tuple[int, float]:
        """(simulations behind real time, share of due frames skipped) since the last call.
        A function of its own: its locals (the sessions) are gone when it returns, so the
        governor never keeps a closed tab's session alive."""
        behind, due, skipped = 0, 0, 0
        for session in self.sessions:
            if session.take_backlog_peak() > BEHIND:
                behind += 1
            d, s = session.take_frame_counts()
            due, skipped = due + d, skipped + s
        return behind, skipped / due if due else 0.0

    def _run(self) -> None:
        while not self._stop.wait(PERIOD):
            lag = self._probe_loop()
            behind, skipped = self._measure()
            late = self._lateness() if self._lateness is not None else 0.0
            self.step(behind, lag, skipped, late)
