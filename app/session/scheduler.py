"""One thread that steps and draws many sessions in turn, the one due soonest first.

A session's work between two frames is small (a few compiled steps, one frame, now and then a
plot): for paper-social about a millisecond, most of it Python. With a thread per session,
forty tabs were forty threads taking turns at one GIL: each compiled step releases it, and
getting it back waits behind the others (the switch interval is 5 ms). At 40 tabs the
threads spent more time waiting for the GIL than working, and the frames fell to 3/s
(benchmarks/classroom_load.py --profile). Here one thread runs the sessions' turns
(:meth:`Session.tick <formation_playground.app.session.Session.tick>`) one after the other,
earliest due first: no hand-offs, and under load every session's next turn is late by the
same amount, so the frame rates fall evenly.

A session asks for its next turn by returning the time it is due; a command put on its queue
(a slider, a button) makes it due at once.
"""

from __future__ import annotations

import heapq
import itertools
import threading
import time
import traceback
from typing import Protocol


class Ticking(Protocol):
    def tick(self) -> float:
        """Do what is due now; return when (time.monotonic()) the next turn is due."""
        ...


class SimScheduler:
    """Runs the turns of the sessions added to it on one thread (started on the first add)."""

    def __init__(self, name: str = "sessions-sim") -> None:
        self._cond = threading.Condition()
        self._due: dict[Ticking, float] = {}  # session -> when its next turn is due
        self._heap: list[tuple[float, int, Ticking]] = []  # (due, tie-break, session)
        self._order = itertools.count()
        self._current: Ticking | None = None  # the session whose turn is running
        self._woken = False  # the current session was woken during its turn
        self._late, self._turns = 0.0, 0  # summed lateness (s) and turns since take_lateness
        self._closed = False
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)

    # ---- any thread ---------------------------------------------------------------------------
    def add(self, session: Ticking) -> None:
        with self._cond:
            if self._closed:
                raise RuntimeError("the scheduler is closed")
            self._schedule(session, time.monotonic())
            if not self._thread.is_alive():
                self._thread.start()
            self._cond.notify()

    def wake(self, session: Ticking) -> None:
        """Make ``session`` due now (a command is waiting for it)."""
        with self._cond:
            if session is self._current:
                self._woken = True  # its turn is running: the next one straight after
            elif session in self._due and self._due[session] > time.monotonic():
                self._schedule(session, time.monotonic())
                self._cond.notify()

    def remove(self, session: Ticking) -> None:
        """Stop running ``session``'s turns; waits for a turn of it in progress to end (unless
        called from that turn)."""
        with self._cond:
            self._due.pop(session, None)
            if threading.current_thread() is self._thread:
                return
            while self._current is session:
                self._cond.wait()

    def __len__(self) -> int:
        """Sessions whose turns it runs."""
        with self._cond:
            return len(self._due)

    def has(self, session: Ticking) -> bool:
        with self._cond:
            return session in self._due and self._thread.is_alive()

    def close(self) -> None:
        with self._cond:
            self._closed = True
            self._due.clear()
            self._cond.notify()
        if self._thread.is_alive() and threading.current_thread() is not self._thread:
            self._thread.join(timeout=5)

    def take_lateness(self) -> float:
        """How late (s) the turns ran after their due time, on average, since the last call:
        above a small fraction of a frame the thread has more work than time."""
        with self._cond:
            late, turns = self._late, self._turns
            self._late, self._turns = 0.0, 0
        return late / turns if turns else 0.0

    @property
    def thread(self) -> threading.Thread:
        return self._thread

    # ---- the thread ---------------------------------------------------------------------------
    def _schedule(self, session: Ticking, due: float) -> None:
        """(With the lock.) A stale heap entry is skipped when popped: ``_due`` is the truth."""
        self._due[session] = due
        heapq.heappush(self._heap, (due, next(self._order), session))

    def _next(self) -> Ticking | None:
        """(With the lock.) Wait until a session is due and take it; None once closed. No
        local here or in :meth:`_run` holds a session while the thread waits: a closed tab's
        session must be freed (tests/app/test_app_load.py)."""
        while not self._closed:
            while self._heap and self._due.get(self._heap[0][2]) != self._heap[0][0]:
                heapq.heappop(self._heap)  # removed, or rescheduled since
            if not self._heap:
                self._cond.wait()
                continue
            wait = self._heap[0][0] - time.monotonic()
            if wait > 0:
                self._cond.wait(wait)
                continue
            due, _, session = heapq.heappop(self._heap)
            self._late += time.monotonic() - due
            self._turns += 1
            self._current = session
            return session
        return None

    def _run(self) -> None:
        while True:
            with self._cond:
                session = self._next()
            if session is None:
                return
            try:
                due = session.tick()
            except Exception:  # a session's tick handles its own errors: this is a bug
                traceback.print_exc()
                due = time.monotonic() + 0.1
            with self._cond:
                if session in self._due:  # not removed during its turn
                    self._schedule(session, time.monotonic() if self._woken else due)
                self._current, self._woken = None, False
                self._cond.notify_all()
            session = None  # see _next
