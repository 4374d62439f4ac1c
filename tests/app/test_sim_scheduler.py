"""The scheduler that runs many sessions' turns on one thread (app/session/scheduler.py)."""

from __future__ import annotations

import threading
import time

from formation_playground.app.session.scheduler import SimScheduler
from support import wait_until


class Recorder:
    """A session double: each turn records (name, time) and asks for the next in ``period``."""

    def __init__(self, name: str, log: list, period: float, hold: threading.Event | None = None):
        self.name, self.log, self.period, self.hold = name, log, period, hold
        self.turns = 0

    def tick(self) -> float:
        self.turns += 1
        self.log.append((self.name, time.monotonic()))
        if self.hold is not None:
            self.hold.wait(5)
        return time.monotonic() + self.period


def test_turns_come_at_the_asked_period_and_on_one_thread() -> None:
    log: list = []
    threads: set = set()
    s = SimScheduler(name="t-sim")

    class Where(Recorder):
        def tick(self) -> float:
            threads.add(threading.current_thread().name)
            return super().tick()

    a, b = Where("a", log, 0.05), Where("b", log, 0.02)
    s.add(a)
    s.add(b)
    time.sleep(0.5)
    s.close()
    assert threads == {"t-sim"}
    # 0.5 s at 20 and 50 turns/s: about 10 and 25 (one at once on adding)
    assert 7 <= a.turns <= 12 and 18 <= b.turns <= 27, (a.turns, b.turns)


def test_the_session_due_first_runs_first() -> None:
    log: list = []
    s = SimScheduler()
    late, early = Recorder("late", log, 10.0), Recorder("early", log, 10.0)
    s._schedule(late, time.monotonic() + 0.2)  # as add() does, with chosen due times
    s._schedule(early, time.monotonic() + 0.1)
    s.add(Recorder("now", log, 10.0))
    time.sleep(0.4)
    s.close()
    assert [name for name, _ in log] == ["now", "early", "late"]


def test_wake_makes_a_waiting_session_due_at_once() -> None:
    log: list = []
    s = SimScheduler()
    r = Recorder("r", log, 10.0)
    s.add(r)
    wait_until(lambda: r.turns == 1, "the first turn", timeout=2.0)
    woken = time.monotonic()
    s.wake(r)
    wait_until(lambda: r.turns == 2, "a turn after the wake", timeout=2.0)
    assert log[1][1] - woken < 0.05
    s.close()


def test_a_wake_during_a_turn_gives_another_turn_straight_after() -> None:
    log: list = []
    hold = threading.Event()
    s = SimScheduler()
    r = Recorder("r", log, 10.0, hold=hold)
    s.add(r)
    wait_until(lambda: r.turns == 1, "the first turn", timeout=2.0)
    s.wake(r)  # while the turn waits on ``hold``: it asked for the next in 10 s
    hold.set()
    wait_until(lambda: r.turns == 2, "the turn the wake asked for", timeout=1.0)
    s.close()


def test_remove_waits_for_the_running_turn_and_stops_the_turns() -> None:
    log: list = []
    hold = threading.Event()
    s = SimScheduler()
    r = Recorder("r", log, 0.01, hold=hold)
    s.add(r)
    wait_until(lambda: r.turns == 1, "the first turn", timeout=2.0)
    removed = threading.Event()
    remover = threading.Thread(target=lambda: (s.remove(r), removed.set()))
    remover.start()
    time.sleep(0.1)
    assert not removed.is_set()  # the turn is still running
    hold.set()
    remover.join(2)
    assert removed.is_set() and not s.has(r) and len(s) == 0
    turns = r.turns
    time.sleep(0.1)
    assert r.turns == turns
    s.close()


def test_a_failing_turn_does_not_stop_the_others(capsys) -> None:
    log: list = []
    s = SimScheduler()

    class Broken:
        def tick(self) -> float:
            raise RuntimeError("boom")

    s.add(Broken())
    good = Recorder("good", log, 0.01)
    s.add(good)
    wait_until(lambda: good.turns > 5, "the good session's turns", timeout=2.0)
    s.close()
    assert "boom" in capsys.readouterr().err


def test_lateness_says_how_late_the_turns_ran() -> None:
    log: list = []
    s = SimScheduler()

    class Busy(Recorder):
        def tick(self) -> float:
            super().tick()
            time.sleep(0.02)  # a turn of 20 ms ...
            return time.monotonic()  # ... due again at once: the other waits behind it

    s.add(Busy("a", log, 0.0))
    s.add(Busy("b", log, 0.0))
    time.sleep(0.3)
    late = s.take_lateness()
    s.close()
    assert 0.01 < late < 0.05  # each waits about one turn of the other (20 ms)
    idle = SimScheduler()
    idle.add(Recorder("r", log, 0.05))
    time.sleep(0.3)
    assert idle.take_lateness() < 0.005
    idle.close()


def test_a_removed_session_is_not_kept_alive_by_the_scheduler() -> None:
    import gc
    import weakref

    s = SimScheduler()
    held = [Recorder("r", [], 0.01)]  # the only reference, dropped below
    s.add(held[0])
    wait_until(lambda: held[0].turns > 2, "some turns", timeout=2.0)
    gone = weakref.ref(held[0])
    s.remove(held[0])
    held.clear()
    time.sleep(0.1)  # the thread is back waiting (with no session left)
    gc.collect()
    assert gone() is None
    s.close()
